"""vkvol.classify.colorspace on its own: the VTK curve and colour formulas against known answers, with no
TransferFunction around them."""

import numpy as np
import pytest

from vkvol.classify.colorspace import (
    COLOR_SPACES,
    check_color_space,
    check_opacity_points,
    eval_color,
    eval_opacity,
    interpolate_color,
)


def test_eval_opacity_is_linear_between_points_and_clamps_outside():
    """Midpoint 0.5, sharpness 0: straight lines between the points, the end values outside."""
    points = check_opacity_points([(0.0, 0.0), (0.5, 1.0), (2.0, 0.25)])
    x = np.array([-1.0, 0.0, 0.25, 0.5, 1.25, 2.0, 3.0])
    np.testing.assert_allclose(eval_opacity(points, x), [0, 0, 0.5, 1, 0.625, 0.25, 0.25],
                               rtol=0, atol=1e-15)


def test_eval_color_rgb_is_linear_and_a_single_point_is_constant():
    """RGB space interpolates each channel linearly; one colour point colours everything."""
    points = np.array([(0.0, 1.0, 0.0, 0.0), (1.0, 0.0, 0.0, 1.0)])
    np.testing.assert_allclose(eval_color(points, "rgb", [0.25]), [[0.75, 0.0, 0.25]], atol=1e-15)
    single = np.array([(0.3, 0.1, 0.2, 0.3)])
    np.testing.assert_array_equal(eval_color(single, "lab", np.zeros((2, 3))),
                                  np.broadcast_to([0.1, 0.2, 0.3], (2, 3, 3)))


@pytest.mark.parametrize("space", ["rgb", "hsv", "lab", "diverging"])
def test_interpolate_color_ends_are_the_end_colours(space):
    """At s = 0 and s = 1 every space returns the end colours (to rounding of the round trip
    through the space)."""
    rgb1, rgb2 = np.array([0.2, 0.4, 0.8]), np.array([0.9, 0.3, 0.1])
    with np.errstate(divide="ignore", invalid="ignore"):  # Msh hue spin at s = 0 (as eval_color)
        out = interpolate_color(space, np.array([0.0, 1.0]), rgb1, rgb2)
    np.testing.assert_allclose(out, [rgb1, rgb2], atol=2e-3)


def test_color_space_spellings():
    """ParaView's spellings map to vkvol's four spaces; anything else is a ValueError."""
    assert {check_color_space(k.upper()) for k in COLOR_SPACES} == {"rgb", "hsv", "lab", "diverging"}
    with pytest.raises(ValueError, match="unknown colour space"):
        check_color_space("cmyk")
