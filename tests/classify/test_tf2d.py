"""2D transfer functions over (u, |grad u|): the table built from images and boxes, the ray
caster's classification against 1D TFs and closed forms, and the CLI's flags. Renders run with
validation on (the session's ``renderer`` fixture)."""

from __future__ import annotations

import numpy as np
import pytest

import vkvol
from vkvol.cli import main as cli
from vkvol.errors import VkvolError
from vkvol.util.imageio import read_image, srgb_decode
from vkvol.scene.framing import default_camera
from vkvol.scene.objects import Camera
from vkvol.classify.classification import TransferFunction2D
from vkvol.config.parsers import parse_box
from vkvol.classify.transfer import TransferFunction

WHITE = (1.0, 1.0, 1.0)


def _head_on(nx=8, ny=8):
    """Orthographic camera looking down -z at an (nz, ny, nx) volume with unit voxels, one pixel
    per voxel column: pixel (row, col) sees the column x = col, y = ny - 1 - row."""
    cx, cy = (nx - 1) / 2, (ny - 1) / 2
    return Camera(position=(cx, cy, 100.0), target=(cx, cy, 0.0), up=(0, 1, 0), ortho_height=float(ny))


# -- the table --------------------------------------------------------------------------------


def test_image_rows_run_from_zero_gradient_at_the_bottom():
    """from_image: image row 0 (top) is m = m_max and the last row m = 0; a table of the image's
    own size reproduces it exactly, row order flipped."""
    img = np.random.default_rng(0).random((5, 7, 4))
    t = TransferFunction2D.from_image(img, m_max=0.3).table(7, 5)
    assert t.shape == (5, 7, 4) and t.dtype == np.float32
    np.testing.assert_allclose(t, img[::-1], atol=1e-7)


def test_image_is_resampled_bilinearly():
    """A 2x2 image resampled to 3x3 gives the bilinear midpoints (to 1e-7)."""
    img = np.zeros((2, 2, 4))
    img[1, 1] = 1.0  # bottom right: m = 0, u = 1
    t = TransferFunction2D.from_image(img, m_max=1.0).table(3, 3)
    np.testing.assert_allclose(t[:, :, 3], [[0, 0.5, 1], [0, 0.25, 0.5], [0, 0, 0]], atol=1e-7)


def test_png_colour_is_srgb_decoded_and_alpha_kept(tmp_path):
    """An 8-bit RGBA PNG: colour channels are sRGB-decoded, alpha is taken as stored (k / 255),
    both to 1e-6, with the bottom row at m = 0."""
    import OpenImageIO as oiio
    px = np.zeros((2, 3, 4), np.uint8)
    px[..., 0] = [[10, 100, 200], [30, 60, 90]]
    px[..., 3] = [[0, 128, 255], [64, 32, 16]]
    path = tmp_path / "tf2d.png"
    spec = oiio.ImageSpec(3, 2, 4, oiio.UINT8)
    spec.attribute("oiio:UnassociatedAlpha", 1)  # write the pixels as given, not un-premultiplied
    out = oiio.ImageOutput.create(str(path))
    assert out.open(str(path), spec)
    assert out.write_image(px)
    out.close()
    t = TransferFunction2D.from_image(str(path), m_max=1.0).table(3, 2)
    np.testing.assert_allclose(t[..., 0], srgb_decode(px[::-1, :, 0] / 255.0), atol=1e-6)
    np.testing.assert_allclose(t[..., 3], px[::-1, :, 3] / 255.0, atol=1e-6)


def test_boxes_paint_in_order():
    """Later boxes replace earlier ones where they overlap; outside every box the table is 0."""
    tf = TransferFunction2D.from_boxes([(0.0, 1.0, 0.0, 1.0, (1, 0, 0, 0.5)),
                                        (0.5, 1.0, 0.5, 1.0, (0, 1, 0, 1.0))], m_max=2.0)
    t = tf.table(3, 5)  # u = 0, 0.5, 1; m = 0, 0.5, ..., 2
    assert np.all(t[0:1, :, 0] == 1) and np.all(t[1:3, 1:, 1] == 1) and np.all(t[1:3, 1:, 0] == 0)
    assert np.all(t[1:3, 0, 0] == 1) and np.all(t[3:] == 0)


@pytest.mark.parametrize("boxes", [[], [(0.5, 0.2, 0, 1, (1, 1, 1, 1))], [(0, 1, -1, 1, (1, 1, 1, 1))],
                                   [(0, 1, 0, 1, (1, 1, 2, 1))], [(0, 1, 0, 1)]])
def test_bad_boxes_are_refused(boxes):
    """Empty lists, reversed ranges, negative magnitudes, colours outside [0, 1] and malformed
    tuples raise VkvolError."""
    with pytest.raises(VkvolError):
        TransferFunction2D.from_boxes(boxes, m_max=1.0)


def test_parse_box():
    """The CLI's box text is u0,u1,m0,m1:r,g,b,a."""
    assert parse_box("0,0.5,0.1,1:1,0.5,0,0.25") == (0.0, 0.5, 0.1, 1.0, (1.0, 0.5, 0.0, 0.25))
    for bad in ("0,1,0,1", "0,1,0:1,1,1,1", "a,1,0,1:1,1,1,1", "1,0,0,1:1,1,1,1"):
        with pytest.raises(VkvolError):
            parse_box(bad)


# -- rendering --------------------------------------------------------------------------------


@pytest.mark.parametrize("lit", [True, False])
def test_equal_rows_render_as_the_1d_tf(renderer, lit):
    """A 2D TF whose rows all equal a 1D TF's table renders the same image as that TF, shaded
    (the one gradient estimate is reused for shading) or not, to 1e-5."""
    vol = vkvol.phantom("marschner-lobb", 20)
    tf = TransferFunction.preset("iso-like")
    tf2d = TransferFunction2D.from_image(np.repeat(tf.table(256)[None], 64, axis=0), m_max=0.5)
    cam = default_camera(vol, azimuth=35, elevation=25)
    kw = dict(size=(40, 32), jitter=True, seed=3, lights=None if lit else [])
    a = renderer.render(vol, cam, tf, **kw).rgba
    b = renderer.render(vol, cam, tf, tf2d=tf2d, **kw).rgba
    assert a[..., 3].max() > 0.5
    assert np.abs(a - b).max() < 1e-5


def test_high_gradient_box_keeps_edges_and_hides_flat_regions(renderer):
    """A step along x (0 for x <= 3, 1 for x >= 4, constant along y and z) seen head-on: central
    differences give |grad u| = 0.5 at x = 3 and 4 and exactly 0 elsewhere. A box keeping only
    |grad u| >= 0.1 leaves the flat columns x = 1, 2, 5, 6 transparent (alpha 0) and the edge
    columns x = 3, 4 visible (alpha > 0.5); a 1D TF of the same colour shows them all."""
    data = np.zeros((10, 8, 8), np.float32)
    data[:, :, 4:] = 1.0
    vol = vkvol.Volume(data)
    tf2d = TransferFunction2D.from_boxes([(0.0, 1.0, 0.1, 10.0, WHITE + (0.3,))], m_max=1.0)
    tf1d = TransferFunction.from_points([(0, 1, 1, 1), (1, 1, 1, 1)], [(0, 0.3), (1, 0.3)])
    kw = dict(size=(8, 8), jitter=False, lights=[], value_range=(0, 1))
    a2 = renderer.render(vol, _head_on(), tf2d=tf2d, **kw).rgba[1:7, :, 3]
    a1 = renderer.render(vol, _head_on(), tf1d, **kw).rgba[1:7, :, 3]
    assert np.all(a2[:, [1, 2, 5, 6]] == 0.0)
    assert np.all(a2[:, [3, 4]] > 0.5)
    assert np.all(a1[:, 1:7] > 0.5)


@pytest.mark.parametrize("a,length", [(0.1, 15), (0.3, 7)])
def test_ramp_in_a_magnitude_box_has_slab_alpha(renderer, a, length):
    """u = 0.1 x (a linear ramp across x, constant along the view axis z) has |grad u| = 0.1 per
    voxel everywhere inside. Seen head-on in orthographic projection through L voxels, a box of
    opacity a around m = 0.1 gives alpha 1 - (1 - a)^L in the interior columns (to 1e-5, as
    the 1D slab test), and a box that excludes m = 0.1 gives 0."""
    x = np.arange(8, dtype=np.float32) * 0.1
    vol = vkvol.Volume(np.broadcast_to(x, (length + 1, 8, 8)).copy())
    kw = dict(size=(8, 8), jitter=False, lights=[], value_range=(0, 1), ert=1.0)
    inside = TransferFunction2D.from_boxes([(0.0, 1.0, 0.05, 0.15, WHITE + (a,))], m_max=0.2)
    outside = TransferFunction2D.from_boxes([(0.0, 1.0, 0.15, 0.2, WHITE + (a,))], m_max=0.2)
    rgba = renderer.render(vol, _head_on(), tf2d=inside, **kw).rgba[1:7, 1:7]
    expected = 1 - (1 - a) ** length
    np.testing.assert_allclose(rgba[..., 3], expected, atol=1e-5)
    np.testing.assert_allclose(rgba[..., :3], expected, atol=1e-5)  # white, premultiplied
    assert renderer.render(vol, _head_on(), tf2d=outside, **kw).rgba[..., 3].max() == 0.0


def test_skipping_uses_the_u_intervals_of_any_row(renderer):
    """Opacity only in u in [0.4, 0.6] (at high magnitudes): empty-space skipping drops samples
    yet gives the same image as no skipping, bit for bit."""
    vol = vkvol.phantom("marschner-lobb", 32)
    tf2d = TransferFunction2D.from_boxes([(0.4, 0.6, 0.02, 10.0, (1, 0.8, 0.6, 0.6))], m_max=0.2)
    cam = default_camera(vol, azimuth=20)
    kw = dict(size=(32, 32), jitter=False, tf2d=tf2d, count=True)
    on = renderer.render(vol, cam, skip_empty=True, **kw)
    off = renderer.render(vol, cam, skip_empty=False, **kw)
    assert on.rgba[..., 3].max() > 0.3
    assert on.counters["samples"] < off.counters["samples"]
    assert np.array_equal(on.rgba, off.rgba)


@pytest.mark.parametrize("kw,words", [
    (dict(gradient="none"), ["gradient mode none"]),
    (dict(gradient="directional-central"), ["directional-central"]),
    (dict(gradient="precomputed"), ["precomputed"]),
    (dict(mode="mip"), ["render mode dvr"]),
    (dict(gradient_of="opacity"), ["gradient-of value"]),
])
def test_modes_without_a_gradient_magnitude_are_refused(renderer, kw, words):
    """A 2D TF needs DVR and a gradient vector of the value: other settings raise VkvolError."""
    tf2d = TransferFunction2D.from_boxes([(0, 1, 0, 1, (1, 1, 1, 1))], m_max=1.0)
    with pytest.raises(VkvolError) as exc:
        renderer.render(vkvol.phantom("sphere", 8), size=(8, 8), tf2d=tf2d, **kw)
    for w in words:
        assert w in str(exc.value)


# -- the CLI ----------------------------------------------------------------------------------


def test_cli_box_renders_edges(tmp_path, capsys):
    """--tf2d-box with the default --tf2d-max renders the sphere phantom to a non-empty image."""
    out = tmp_path / "box.png"
    code = cli.main(["render", "phantom:sphere:16", "--size", "16x16", "--tf2d-box", "0,1,0.02,10:1,1,1,0.5",
                     "-o", str(out)])
    assert code == 0, capsys.readouterr().err
    assert read_image(out).max() > 0.1


@pytest.mark.parametrize("extra,words", [
    (["--tf2d-box", "0,1,0.1:1,1,1,1"], ["--tf2d-box"]),
    (["--tf2d-box", "0,1,0,1:1,1,1,1", "--tf2d-max", "-1"], ["--tf2d-max", "> 0"]),
    (["--tf2d-max", "0.5"], ["--tf2d-max needs"]),
    (["--tf2d", "MISSING.png"], ["missing.png"]),
    (["--tf2d-box", "0,1,0,1:1,1,1,1", "--gradient", "none"], ["gradient mode none"]),
    (["--tf2d-box", "0,1,0,1:1,1,1,1", "--tf2d", "x.png"], ["not allowed with"]),
])
def test_cli_bad_input_is_one_line_exit_2_and_writes_nothing(tmp_path, capsys, extra, words):
    """Bad --tf2d input: exit status 2, one line on stderr naming the problem, no output file."""
    out = tmp_path / "o.png"
    try:
        code = cli.main(["render", "phantom:sphere:8", "--size", "8x8", *extra, "-o", str(out)])
    except SystemExit as exc:  # argparse's own errors (exclusive flags) exit from parse_args
        code = exc.code
    err = [line for line in capsys.readouterr().err.splitlines() if line.strip()]
    assert code == 2 and len(err) == 1, err
    for w in words:
        assert w.lower() in err[0].lower(), err[0]
    assert not out.exists()
