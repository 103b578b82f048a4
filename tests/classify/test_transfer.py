"""Transfer functions: exact tables, VTK curve semantics, colour spaces, ParaView JSON, helpers."""

import json
import os
import sys

import numpy as np
import pytest

from vkvol.classify.classification import auto_window
from vkvol.config.parsers import resolve_tf
from vkvol.errors import VkvolError
from vkvol.classify.presets import PRESETS
from vkvol.classify.transfer import TransferFunction, parse_opacity

# float32 table entries against float64 answers
F32 = 1e-6


def _gpu_lookup(table, u):
    """What the GPU's linear sampler returns for a 1D table at normalized u (texel centres at
    i / (n - 1), as the renderer maps them)."""
    rows = np.linspace(0.0, 1.0, len(table))
    return np.stack([np.interp(u, rows, table[:, c]) for c in range(4)], axis=-1)


def _opacity_tf(points):
    return TransferFunction.from_points([[0, 1, 1, 1], [1, 1, 1, 1]], points)


def test_table_is_exact_piecewise_linear():
    """RGB colour and linear opacity: row i equals np.interp of the points at u = i/(n-1), and
    with breakpoints on rows the GPU's linear interpolation of the table equals np.interp at any
    u (tolerance: float32 rounding)."""
    rng = np.random.default_rng(7)
    n = 256
    cx = np.sort(rng.choice(np.arange(1, n - 1), 5, replace=False)) / (n - 1)
    ox = np.sort(rng.choice(np.arange(1, n - 1), 4, replace=False)) / (n - 1)
    color = np.column_stack([np.r_[0, cx, 1], rng.uniform(0, 1, (7, 3))])
    opacity = np.column_stack([np.r_[0, ox, 1], rng.uniform(0, 1, 6)])
    table = TransferFunction.from_points(color, opacity).table(n)
    assert table.shape == (n, 4) and table.dtype == np.float32

    rows = np.linspace(0, 1, n)
    for c in range(3):
        np.testing.assert_allclose(table[:, c], np.interp(rows, color[:, 0], color[:, c + 1]),
                                   atol=F32)
    np.testing.assert_allclose(table[:, 3], np.interp(rows, opacity[:, 0], opacity[:, 1]), atol=F32)

    u = rng.uniform(0, 1, 1000)
    got = _gpu_lookup(table.astype(np.float64), u)
    want = np.column_stack([np.interp(u, color[:, 0], color[:, c + 1]) for c in range(3)]
                           + [np.interp(u, opacity[:, 0], opacity[:, 1])])
    np.testing.assert_allclose(got, want, atol=F32)


def test_domain_table_samples_data_units():
    """A TF in data units with domain (lo, hi): row i is the TF at x = lo + u_i (hi - lo), and
    values outside the points clamp to the end points (tolerance: float32)."""
    color = [[-500, 0, 0, 0], [1000, 1, 0.5, 0.25], [2000, 1, 1, 1]]
    opacity = [[-200, 0], [300, 0.7], [1500, 0.2]]
    tf = TransferFunction.from_points(color, opacity, domain=(-1000, 3000))
    table = tf.table(81)
    x = -1000 + np.linspace(0, 1, 81) * 4000
    c = np.asarray(color, float)
    np.testing.assert_allclose(table[:, 0], np.interp(x, c[:, 0], c[:, 1]), atol=F32)
    np.testing.assert_allclose(table[:, 3], np.interp(x, [-200, 300, 1500], [0, 0.7, 0.2]),
                               atol=F32)


def test_midpoint_half_sharpness_zero_is_linear():
    """Opacity points with midpoint 0.5 and sharpness 0 give the plain linear curve."""
    pts = np.array([[0, 0.1, 0.5, 0], [0.3, 0.9, 0.5, 0], [0.7, 0.2, 0.5, 0], [1, 0.6, 0.5, 0]])
    table = _opacity_tf(pts).table(256)
    np.testing.assert_allclose(table[:, 3], np.interp(np.linspace(0, 1, 256), pts[:, 0], pts[:, 1]),
                               atol=F32)


def test_sharpness_one_is_step_at_midpoint():
    """Sharpness 1: the left value before the midpoint (x = 0.2 + 0.3 * 0.6 = 0.38) and the right
    value from it on; clamped to the end values outside [0.2, 0.8]."""
    tf = _opacity_tf([[0.2, 0.1, 0.3, 1.0], [0.8, 0.9, 0.5, 0.0]])
    u = np.linspace(0, 1, 1001)
    a = tf.table(1001)[:, 3]
    want = np.where(u < 0.38, 0.1, 0.9)
    away = np.abs(u - 0.38) > 1e-9
    np.testing.assert_allclose(a[away], want[away], atol=F32)


@pytest.mark.parametrize("sharpness", [0.0, 0.5, 0.9])
def test_midpoint_quarter_reaches_half_at_quarter(sharpness):
    """Midpoint 0.25 puts the halfway value (0.2 + 0.8) / 2 = 0.5 at a quarter of the segment,
    for any sharpness below 1, and the curve rises monotonically through it."""
    a = _opacity_tf([[0, 0.2, 0.25, sharpness], [1, 0.8, 0.5, 0]]).table(401)[:, 3]
    assert a[100] == pytest.approx(0.5, abs=F32)  # u = 100 / 400
    assert np.all(np.diff(a) >= -F32)
    assert a[0] == pytest.approx(0.2, abs=F32) and a[-1] == pytest.approx(0.8, abs=F32)


def test_hermite_sharpness_known_value():
    """Sharpness 0.5, midpoint 0.5 at s = 0.25 of a 0 -> 1 segment: VTK's curve, evaluated by
    hand, gives s' = 0.5 * 0.5**6 = 0.0078125 and h2 + 0.5 (h3 + h4) = 0.0039973259."""
    a = _opacity_tf([[0, 0, 0.5, 0.5], [1, 1, 0.5, 0]]).table(5)[:, 3]
    assert a[1] == pytest.approx(0.003997325897, abs=F32)
    assert a[2] == pytest.approx(0.5, abs=F32)
    assert a[3] == pytest.approx(1 - 0.003997325897, abs=F32)


def test_hsv_red_to_blue_goes_through_magenta():
    """HSV from red to blue takes the short way round the hue circle: magenta (1, 0, 1) at the
    middle and no green anywhere (tolerance: float32)."""
    table = TransferFunction.from_points([[0, 1, 0, 0], [1, 0, 0, 1]], [[0, 1], [1, 1]],
                                         color_space="hsv").table(257)
    np.testing.assert_allclose(table[128, :3], [1, 0, 1], atol=F32)
    assert np.abs(table[:, 1]).max() < F32


def test_lab_black_to_white_is_monotone_grey():
    """CIELAB black -> white: grey all the way, strictly brighter at every row, and L* = 50 at
    the middle, i.e. sRGB 1.055 * Y**(1/2.4) - 0.055 = 0.46633 with Y = (66/116)**3 (tolerance
    1e-3 for VTK's rounded matrix constants)."""
    table = TransferFunction.from_points([[0, 0, 0, 0], [1, 1, 1, 1]], [[0, 1], [1, 1]],
                                         color_space="lab").table(101)
    rgb = table[:, :3].astype(np.float64)
    assert np.abs(rgb - rgb.mean(axis=1, keepdims=True)).max() < 1e-4
    assert np.all(np.diff(rgb.mean(axis=1)) > 0)
    y = (66 / 116) ** 3
    assert rgb[50].mean() == pytest.approx(1.055 * y ** (1 / 2.4) - 0.055, abs=1e-3)


def _cie_lab(rgb):
    """Textbook sRGB (IEC 61966-2-1) -> CIELAB with the D65 white, for checking Lab paths."""
    rgb = np.asarray(rgb, float)
    lin = np.where(rgb <= 0.04045, rgb / 12.92, ((rgb + 0.055) / 1.055) ** 2.4)
    m = np.array([[0.4124564, 0.3575761, 0.1804375], [0.2126729, 0.7151522, 0.0721750],
                  [0.0193339, 0.1191920, 0.9503041]])
    t = (m @ lin) / (m @ np.ones(3))
    f = np.where(t > (6 / 29) ** 3, np.cbrt(t), t / (3 * (6 / 29) ** 2) + 4 / 29)
    return np.array([116 * f[1] - 16, 500 * (f[0] - f[1]), 200 * (f[1] - f[2])])


def test_lab_path_is_straight_in_cielab():
    """Lab interpolation between two in-gamut colours: at a fraction s of the way the colour's
    CIELAB coordinates are that fraction between the ends' (tolerance 0.05 in L*a*b* for VTK's
    rounded matrices and float32; a straight RGB path misses by about 9)."""
    rust, teal = [0.8, 0.3, 0.2], [0.2, 0.5, 0.7]
    table = TransferFunction.from_points([[0, *rust], [1, *teal]], [[0, 1], [1, 1]],
                                         color_space="lab").table(5)
    for i, s in enumerate(np.linspace(0, 1, 5)):
        want = (1 - s) * _cie_lab(rust) + s * _cie_lab(teal)
        np.testing.assert_allclose(_cie_lab(table[i, :3]), want, atol=0.05)


def test_equal_x_makes_a_jump():
    """Two points at the same x make a jump: the TF takes the left value at that x (VTK's
    rule) and the right value just after it."""
    tf = _opacity_tf([[0, 0], [0.5, 0.2], [0.5, 0.8], [1, 1]])
    a = tf.table(3)[:, 3]
    np.testing.assert_allclose(a, [0, 0.2, 1], atol=F32)
    assert tf.max_opacity_between(0.5, 0.5) == pytest.approx(0.2)
    assert tf.max_opacity_between(0.5, 0.5001) == pytest.approx(0.8, abs=1e-3)


def test_diverging_cool_to_warm_passes_white():
    """Moreland's diverging interpolation between ParaView's Cool to Warm end colours passes
    ParaView's known mid colour (0.865, 0.865, 0.865) at the middle (tolerance 0.02) and returns
    to the end colours (tolerance 1e-3: VTK's rounded sRGB/XYZ matrices make the Lab round trip
    inexact)."""
    cool, warm = [0.23137254902, 0.298039215686, 0.752941176471], [0.705882352941,
                                                                    0.0156862745098,
                                                                    0.149019607843]
    table = TransferFunction.from_points([[0, *cool], [1, *warm]], [[0, 1], [1, 1]],
                                         color_space="Diverging").table(101)
    np.testing.assert_allclose(table[50, :3], [0.865, 0.865, 0.865], atol=0.02)
    np.testing.assert_allclose(table[0, :3], cool, atol=1e-3)
    np.testing.assert_allclose(table[-1, :3], warm, atol=1e-3)


PARAVIEW_TEXT = """[
  {
    "Name": "Categorical",
    "IndexedColors": [1, 0, 0, 0, 1, 0,],
  },
  {
    "ColorSpace": "Diverging",
    "Name": "Cool to Warm",
    "NanColor": [1, 1, 0,],
    "RGBPoints": [
      0, 0.23137254902, 0.298039215686, 0.752941176471,
      0.5, 0.865, 0.865, 0.865,
      1, 0.705882352941, 0.0156862745098, 0.149019607843,
    ],
  },
  {
    "ColorSpace": "Lab",
    "Name": "Opaque, in HU, with a comma in its name, ]",
    "RGBPoints": [-1000, 0, 0, 0, 3000, 1, 1, 1],
    "Points": [-1000, 0, 0.5, 0, 1000, 0.8, 0.25, 0.5, 3000, 1, 0.5, 0,],
  },
]
"""


def test_paraview_list_with_trailing_commas_loads(tmp_path):
    """ParaView's shipped-file style (a list, trailing commas, entries without RGBPoints) loads
    the first preset with RGBPoints; no Points means an opacity ramp 0 -> 1 over the colour
    range; name= picks by Name."""
    path = tmp_path / "ColorMaps.json"
    path.write_text(PARAVIEW_TEXT)
    tf = TransferFunction.load(path)
    assert tf.name == "Cool to Warm" and tf.color_space == "diverging" and tf.domain is None
    assert tf.color_points.shape == (3, 4) and tf.color_points[1, 1] == 0.865
    np.testing.assert_array_equal(tf.opacity_points[:, :2], [[0, 0], [1, 1]])

    hu = TransferFunction.load(path, name="Opaque, in HU, with a comma in its name, ]")
    assert hu.color_space == "lab" and hu.domain is None
    np.testing.assert_allclose(hu.color_points[:, 0], [0, 1])
    np.testing.assert_allclose(hu.opacity_points, [[0, 0, 0.5, 0], [0.5, 0.8, 0.25, 0.5],
                                                   [1, 1, 0.5, 0]])


def test_paraview_absolute_keeps_data_units(tmp_path):
    """absolute=True keeps x in data units and makes the colour range the domain; the table is
    then the same as the rescaled TF's."""
    path = tmp_path / "hu.json"
    path.write_text(PARAVIEW_TEXT)
    name = "Opaque, in HU, with a comma in its name, ]"
    hu = TransferFunction.load(path, name=name, absolute=True)
    assert hu.domain == (-1000.0, 3000.0)
    np.testing.assert_array_equal(hu.opacity_points[:, 0], [-1000, 1000, 3000])
    np.testing.assert_allclose(hu.table(64), TransferFunction.load(path, name=name).table(64),
                               atol=F32)


def test_unknown_preset_name_in_file_lists_names(tmp_path):
    """name= that matches nothing raises VkvolError naming the file and the names it has."""
    path = tmp_path / "maps.json"
    path.write_text(PARAVIEW_TEXT)
    with pytest.raises(VkvolError, match="maps.json.*Cool to Warm"):
        TransferFunction.load(path, name="Jet")


@pytest.mark.parametrize("tf", [
    TransferFunction.from_points([[0, 1, 0, 0], [0.4, 0.2, 0.3, 0.4], [1, 0, 0, 1]],
                                 [[0, 0, 0.3, 0.2], [0.5, 0.7, 0.5, 1.0], [1, 0.1, 0.5, 0]],
                                 color_space="hsv", name="hsv test"),
    TransferFunction.preset("ct-bone"),
], ids=["normalized-hsv", "ct-bone-in-HU"])
def test_save_load_round_trip(tmp_path, tf):
    """save then load gives back the same points, colour space, name and domain exactly, the
    file is ParaView's layout (a list with one object), and no temporary file is left."""
    path = tmp_path / "saved.json"
    tf.save(path)
    back = TransferFunction.load(path)
    np.testing.assert_array_equal(back.color_points, tf.color_points)
    np.testing.assert_array_equal(back.opacity_points, tf.opacity_points)
    assert (back.color_space, back.name, back.domain) == (tf.color_space, tf.name, tf.domain)
    np.testing.assert_array_equal(back.table(), tf.table())
    data = json.loads(path.read_text())
    assert isinstance(data, list) and len(data) == 1
    assert len(data[0]["RGBPoints"]) == 4 * len(tf.color_points)
    assert len(data[0]["Points"]) == 4 * len(tf.opacity_points)
    assert [p.name for p in tmp_path.iterdir()] == ["saved.json"]


def test_saved_file_is_0644_under_umask_022(tmp_path):
    """A saved TF is readable by everyone, as any file open() makes: mode 0666 less the umask,
    0644 under umask 022 (not mkstemp's 0600), also when it replaces an older file."""
    path = tmp_path / "shared.json"
    old = os.umask(0o022)
    try:
        TransferFunction.preset("hot").save(path)
        assert path.stat().st_mode & 0o777 == 0o644
        path.chmod(0o600)
        TransferFunction.preset("grayscale").save(path)
        assert path.stat().st_mode & 0o777 == 0o644
    finally:
        os.umask(old)


def test_save_into_missing_folder_raises(tmp_path):
    """Writing where no folder exists raises VkvolError naming the path."""
    with pytest.raises(VkvolError, match="nowhere"):
        TransferFunction.preset("grayscale").save(tmp_path / "nowhere" / "tf.json")


BAD_JSON = {
    "not-json": "{ this is not json",
    "not-a-preset": "42",
    "missing-rgbpoints": '[{"Name": "x", "Points": [0, 0, 0.5, 0, 1, 1, 0.5, 0]}]',
    "rgbpoints-odd-length": '{"RGBPoints": [0, 0, 0, 0, 1, 1, 1]}',
    "points-odd-length": '{"RGBPoints": [0, 0, 0, 0, 1, 1, 1, 1], "Points": [0, 0, 1, 1, 0.5, 0]}',
    "rgbpoints-not-numbers": '{"RGBPoints": [0, "red", 0, 0]}',
    "rgbpoints-empty": '{"RGBPoints": []}',
    "color-x-decreasing": '{"RGBPoints": [0.5, 0, 0, 0, 0.2, 1, 1, 1]}',
    "opacity-x-decreasing":
        '{"RGBPoints": [0, 0, 0, 0, 1, 1, 1, 1], "Points": [1, 0, 0.5, 0, 0, 1, 0.5, 0]}',
    "colour-above-one": '{"RGBPoints": [0, 0, 0, 0, 1, 1.5, 1, 1]}',
    "colour-negative": '{"RGBPoints": [0, -0.1, 0, 0, 1, 1, 1, 1]}',
    "opacity-above-one":
        '{"RGBPoints": [0, 0, 0, 0, 1, 1, 1, 1], "Points": [0, 0, 0.5, 0, 1, 2, 0.5, 0]}',
    "sharpness-above-one":
        '{"RGBPoints": [0, 0, 0, 0, 1, 1, 1, 1], "Points": [0, 0, 0.5, 3, 1, 1, 0.5, 0]}',
    "nan": '{"RGBPoints": [0, NaN, 0, 0, 1, 1, 1, 1]}',
    "infinity": '{"RGBPoints": [0, 0, 0, 0, Infinity, 1, 1, 1]}',
    "unknown-colour-space": '{"RGBPoints": [0, 0, 0, 0, 1, 1, 1, 1], "ColorSpace": "CMYK"}',
    "single-value-range": '{"RGBPoints": [5, 0, 0, 0, 5, 1, 1, 1]}',
}


@pytest.mark.parametrize("case", sorted(BAD_JSON))
def test_bad_json_raises_naming_file(tmp_path, case):
    """Every malformed preset file raises VkvolError whose message names the file."""
    path = tmp_path / f"{case}.json"
    path.write_text(BAD_JSON[case])
    with pytest.raises(VkvolError, match=f"{case}.json"):
        TransferFunction.load(path)


def test_missing_file_raises(tmp_path):
    """A file that does not exist raises VkvolError naming it."""
    with pytest.raises(VkvolError, match="absent.json"):
        TransferFunction.load(tmp_path / "absent.json")


def test_parse_opacity():
    """'x:a,...' becomes (m, 2) rows; spaces are allowed."""
    np.testing.assert_array_equal(parse_opacity("0:0, 0.3:0,0.5:0.8 ,1:1"),
                                  [[0, 0], [0.3, 0], [0.5, 0.8], [1, 1]])


@pytest.mark.parametrize("text", ["", "0:0,1", "0:0,,1:1", "0:0:0,1:1", "a:b", "0:0,0.5:0.2,0.4:1",
                                  "0:0,1:1.5", "-0.1:0,1:1", "0:nan,1:1", "0:0,2:1"])
def test_parse_opacity_errors(text):
    """Malformed text, decreasing x, values outside [0, 1] or NaN raise VkvolError quoting it."""
    with pytest.raises(VkvolError, match="opacity"):
        parse_opacity(text)


@pytest.mark.parametrize("name", sorted(PRESETS))
def test_presets_make_valid_tables(name):
    """Every preset gives a float32 (256, 4) table within [0, 1] that is not fully transparent."""
    table = TransferFunction.preset(name).table()
    assert table.shape == (256, 4) and table.dtype == np.float32
    assert table.min() >= 0 and table.max() <= 1 and table[:, 3].max() > 0


def test_iso_like_preset_is_exact():
    """iso-like is the benchmark scene: opacity 0 to 0.45, 0.6 at 0.5, 0.9 from 0.55; grey 0.2 at
    0, 0.9 at 0.5, 1.0 at 1 (rows of a 201-row table hit those u exactly)."""
    table = TransferFunction.preset("iso-like").table(201)
    u = np.linspace(0, 1, 201)
    np.testing.assert_allclose(table[:, 3], np.interp(u, [0, 0.45, 0.5, 0.55, 1],
                                                      [0, 0, 0.6, 0.9, 0.9]), atol=F32)
    for c in range(3):
        np.testing.assert_allclose(table[:, c], np.interp(u, [0, 0.5, 1], [0.2, 0.9, 1.0]),
                                   atol=F32)


def test_ct_presets_are_in_hounsfield_units():
    """CT presets carry a HU domain; ct-bone is transparent for soft tissue (0 HU) and opaque for
    cortical bone (1000 HU)."""
    for name in ("ct-bone", "ct-skin", "ct-soft-tissue"):
        assert TransferFunction.preset(name).domain == (-1024.0, 3071.0)
    tf = TransferFunction.preset("ct-bone")
    lo, hi = tf.domain
    assert tf.max_opacity_between(0, (-20 - lo) / (hi - lo)) == 0
    assert tf.max_opacity_between((1000 - lo) / (hi - lo), (1001 - lo) / (hi - lo)) > 0.7


def test_unknown_preset_lists_names():
    """An unknown preset name raises VkvolError listing the known names."""
    with pytest.raises(VkvolError, match="ct-bone"):
        TransferFunction.preset("no-such-preset")


def test_max_opacity_between_linear_equals_dense_max():
    """For a piecewise-linear curve, max_opacity_between equals the max of np.interp on a dense
    grid over [u0, u1] (never below it; above it by at most slope * grid step)."""
    rng = np.random.default_rng(3)
    pts = np.column_stack([np.r_[0, np.sort(rng.uniform(0, 1, 8)), 1], rng.uniform(0, 1, 10)])
    tf = _opacity_tf(pts)
    for _ in range(200):
        u0, u1 = np.sort(rng.uniform(-0.1, 1.1, 2))
        grid = np.linspace(np.clip(u0, 0, 1), np.clip(u1, 0, 1), 20001)
        dense = np.interp(grid, pts[:, 0], pts[:, 1]).max()
        exact = tf.max_opacity_between(u0, u1)
        assert dense - 1e-12 <= exact <= dense + 1e-3


def test_max_opacity_between_midpoint_curves_equals_dense_max():
    """With midpoints and sharpness (steps included), max_opacity_between equals the max of a
    dense table over the same rows (never below it; tolerance 1e-3 for the grid step)."""
    rng = np.random.default_rng(4)
    m = 8
    pts = np.column_stack([np.r_[0, np.sort(rng.uniform(0, 1, m - 2)), 1], rng.uniform(0, 1, m),
                           rng.uniform(0, 1, m), rng.choice([0, 0.3, 0.8, 1.0], m)])
    tf = _opacity_tf(pts)
    n = 100001
    dense = tf.table(n)[:, 3].astype(np.float64)
    grid = np.linspace(0, 1, n)
    for _ in range(200):
        i0, i1 = np.sort(rng.integers(0, n, 2))
        exact = tf.max_opacity_between(grid[i0], grid[i1])
        assert dense[i0:i1 + 1].max() - F32 <= exact <= dense[i0:i1 + 1].max() + 1e-3


def _otsu_brute_force(values, candidates):
    """Threshold among candidates minimizing the weighted within-class variance of the values."""
    best, best_score = None, np.inf
    for t in candidates:
        lo, hi = values[values < t], values[values >= t]
        if lo.size == 0 or hi.size == 0:
            continue
        score = lo.size * lo.var() + hi.size * hi.var()
        if score < best_score:
            best, best_score = t, score
    return best


def test_auto_window_bimodal_uint8():
    """Background around 60 and material around 170: the window starts at the Otsu threshold,
    between the modes and equal to a brute-force within-class-variance search over half-integer
    thresholds, and ends at the data maximum."""
    rng = np.random.default_rng(5)
    data = np.concatenate([rng.normal(60, 8, 40000), rng.normal(170, 12, 20000)])
    data = np.clip(np.round(data), 0, 255).astype(np.uint8).reshape(60, 40, 25)
    lo, hi = auto_window(data)
    assert 60 + 3 * 8 < lo < 170 - 3 * 12
    assert hi == data.max()
    assert lo == _otsu_brute_force(data.ravel().astype(float), np.arange(data.min(), hi) + 0.5)


def test_auto_window_bimodal_float():
    """Float data (CT-like HU): the threshold separates air (-1000) from tissue (40)."""
    rng = np.random.default_rng(6)
    data = np.concatenate([rng.normal(-1000, 20, 30000), rng.normal(40, 30, 30000)])
    lo, hi = auto_window(data.astype(np.float32))
    assert -1000 + 3 * 20 < lo < 40 - 3 * 30 and hi == pytest.approx(data.max(), rel=1e-6)


def test_auto_window_constant_raises():
    """Constant data has no surface: VkvolError."""
    with pytest.raises(VkvolError, match="constant"):
        auto_window(np.full((4, 4, 4), 7, np.uint8))


def test_resolve_tf(tmp_path):
    """A preset name gives the preset; a path gives the file; a missing .json or unknown word
    raises VkvolError saying which."""
    assert resolve_tf("CT-Bone").name == "ct-bone"
    path = tmp_path / "mine.json"
    TransferFunction.preset("hot").save(path)
    assert resolve_tf(str(path)).name == "hot"
    with pytest.raises(VkvolError, match="does not exist"):
        resolve_tf(str(tmp_path / "gone.json"))
    with pytest.raises(VkvolError, match="not a preset"):
        resolve_tf("sparkly")


def test_from_points_rejects_bad_points():
    """Decreasing x, colour outside [0, 1] or a bad shape raise VkvolError naming the TF."""
    with pytest.raises(VkvolError, match="'bad'.*must not decrease"):
        TransferFunction.from_points([[1, 0, 0, 0], [0, 1, 1, 1]], [[0, 0], [1, 1]], name="bad")
    with pytest.raises(VkvolError, match="colour values"):
        TransferFunction.from_points([[0, 0, 0, 2]], [[0, 0]])
    with pytest.raises(VkvolError, match="shape"):
        TransferFunction.from_points([[0, 0, 0]], [[0, 0]])
    with pytest.raises(VkvolError, match="domain"):
        TransferFunction.from_points([[0, 0, 0, 0]], [[0, 0]], domain=(5, 5))


def test_from_cmap_without_matplotlib(monkeypatch):
    """Without matplotlib, from_cmap raises VkvolError telling the user to pip install it."""
    monkeypatch.setitem(sys.modules, "matplotlib", None)
    with pytest.raises(VkvolError, match="pip install matplotlib"):
        TransferFunction.from_cmap("viridis")


def test_from_cmap_matches_viridis_preset():
    """matplotlib's viridis sampled by from_cmap agrees with the hard-coded viridis preset to
    0.02 (the preset's 9 stops are linear between); an unknown name raises VkvolError."""
    pytest.importorskip("matplotlib")
    cmap_table = TransferFunction.from_cmap("viridis", "0:0,1:1").table()
    np.testing.assert_allclose(cmap_table, TransferFunction.preset("viridis").table(), atol=0.02)
    with pytest.raises(VkvolError, match="no-such-map"):
        TransferFunction.from_cmap("no-such-map")


def test_moved_names_left_transfer():
    """The names that moved to their own modules (issue 11) live only there now."""
    import vkvol.classify.transfer
    for name in ("TransferFunction2D", "auto_window", "resolve_tf", "PRESETS"):
        assert not hasattr(vkvol.classify.transfer, name), name

