"""Blank images: vkvol.frame.diagnostics names every cause of an image that shows nothing before
rendering (iso values outside the data, constant volumes, transfer functions transparent over the
data, boxes of no thickness), the renderer agrees, and ``vkvol render`` warns in one line on
stderr and still writes the image, or with --strict exits 2 and writes nothing."""

from __future__ import annotations

import numpy as np
import pytest

import vkvol
from vkvol.cli import main as cli
from vkvol.classify.classification import TransferFunction2D
from vkvol.frame.diagnostics import blank_reasons, check_extent
from vkvol.errors import VkvolError
from vkvol.frame.facts import VolumeFacts
from vkvol.classify.transfer import TransferFunction
from vkvol.sources.upload import Upload

OPAQUE = TransferFunction.from_points([(0, 1, 1, 1), (1, 1, 1, 1)], [(0, 0.5), (1, 0.5)])
CLEAR = TransferFunction.from_points([(0, 1, 1, 1), (1, 1, 1, 1)], [(0, 0.0), (1, 0.0)])
# opacity only in the top tenth of the window
TOP = TransferFunction.from_points([(0, 1, 1, 1), (1, 1, 1, 1)], [(0, 0.0), (0.9, 0.0), (1, 0.5)])


def _ramp(shape=(8, 8, 8)) -> vkvol.Volume:
    """uint8 values 0..255 rising along x (data range exactly 0 to 255)."""
    nz, ny, nx = shape
    x = np.round(np.linspace(0, 255, nx)).astype(np.uint8)
    return vkvol.Volume(np.broadcast_to(x, shape).copy(), name="ramp")


def _plateau() -> vkvol.Volume:
    """uint8 rising along x from 0 to 255 at x = 4, then 255 up to x = 7 (a plateau at the maximum)."""
    x = np.array([0, 64, 128, 192, 255, 255, 255, 255], np.uint8)
    return vkvol.Volume(np.broadcast_to(x, (8, 8, 8)).copy(), name="plateau")


def _constant(value=7.0) -> vkvol.Volume:
    return vkvol.Volume(np.full((6, 6, 6), value, np.float32), name="constant")


def _reasons(volume, **options):
    settings = vkvol.RenderSettings.build(**options)
    return blank_reasons(settings, VolumeFacts.of(volume, Upload.choose(volume.data)))


# Each blank case: (volume, render options, the one sentence blank_reasons gives).
BLANK = {
    "iso above the data": (_ramp, dict(mode="iso", iso=[vkvol.Iso(99999)]),
                           "iso value 99999 is above the data's maximum 255: nothing to show"),
    "iso below the data": (_ramp, dict(mode="iso", iso=[vkvol.Iso(-3)]),
                           "iso value -3 is below the data's minimum 0: nothing to show"),
    "two isos outside": (_ramp, dict(mode="iso", iso=[vkvol.Iso(300), vkvol.Iso(400)]),
                         "iso values 300 and 400 are above the data's maximum 255: nothing to show"),
    "iso of opacity 0": (_ramp, dict(mode="iso", iso=[vkvol.Iso(100, opacity=0.0)]),
                         "iso surface at 100 has opacity 0: nothing to show"),
    "constant volume, DVR": (_constant, dict(),
                             "the volume is constant (every voxel is 7) and the transfer function is "
                             "transparent at that value (u = 0 in the window 7 to 8): nothing to show"),
    "constant volume, iso": (_constant, dict(mode="iso", iso=[vkvol.Iso(7)]),
                             "iso value 7 has no surface in a constant volume (every voxel is 7): "
                             "nothing to show"),
    "TF transparent everywhere": (_ramp, dict(tf=CLEAR),
                                  "the transfer function is transparent everywhere (its opacity never "
                                  "reaches 1e-05): nothing to show"),
    "TF transparent over the data": (_ramp, dict(tf=TOP, value_range=(0, 1000)),
                                     "the transfer function is transparent over the data's values 0 to 255 "
                                     "(u 0 to 0.255 in the window 0 to 1000): nothing to show"),
    "window above the data, MIP": (_ramp, dict(mode="mip", tf=TOP, value_range=(1000, 2000)),
                                   "the transfer function is transparent over the data's values 0 to 255 "
                                   "(u -1 to -0.745 in the window 1000 to 2000): nothing to show"),
    "2D TF transparent over the data": (_ramp, dict(tf2d=TransferFunction2D.from_boxes(
        [(0.5, 1, 0, 10, (1, 1, 1, 1))], m_max=1.0), value_range=(0, 1000)),
        "the 2D transfer function is transparent over the data's values 0 to 255 (u 0 to 0.255 in the "
        "window 0 to 1000): nothing to show"),
    "gradient opacity 0": (_ramp, dict(tf=OPAQUE, gradient_opacity=[(0, 0), (1, 0)]),
                           "the gradient-opacity curve is 0 at every gradient magnitude, so every sample "
                           "is transparent: nothing to show"),
}
# Scenes that show something: no reason, and the renderer draws pixels.
SHOWN = {
    "default DVR": (_ramp, dict()),
    "iso at the data's maximum": (_plateau, dict(mode="iso", iso=[vkvol.Iso(255)])),
    "iso inside": (_ramp, dict(mode="iso", iso=[vkvol.Iso(100)])),
    "constant volume in an opaque window": (_constant, dict(tf=OPAQUE, value_range=(0, 10))),
    "TF opaque only at the data's top": (_ramp, dict(tf=TOP)),
    "transparent DVR with an iso surface": (_ramp, dict(tf=CLEAR, iso=[vkvol.Iso(100)])),
    "MIP": (_ramp, dict(mode="mip", tf=OPAQUE)),
    "data above the window (u clamped to 1)": (_ramp, dict(tf=TOP, value_range=(-1000, -500))),
}
CAMERA = dict(azimuth=30.0, elevation=20.0)


@pytest.mark.parametrize("case", sorted(BLANK))
def test_each_cause_gets_its_sentence(case):
    """Each cause alone gives exactly one sentence, in the library's words (no flags), saying what
    was asked, what the data holds, and that nothing shows."""
    make, options, sentence = BLANK[case]
    assert _reasons(make(), **options) == [sentence]


@pytest.mark.parametrize("case", sorted(SHOWN))
def test_scenes_that_show_something_give_no_reason(case):
    """An iso value at the data's maximum may be crossed (samples on a plateau of the maximum are
    >= it), so it is no certain cause; a
    transparent TF is no fault when an iso surface shows; a constant volume classified opaque is
    a uniform block, not a blank image."""
    make, options = SHOWN[case]
    assert _reasons(make(), **options) == []


def test_an_iso_value_outside_a_visible_scene_is_a_missing_surface():
    """In a DVR image that shows, an iso value outside the data is still named, as one surface
    not drawn (and two as those surfaces)."""
    assert _reasons(_ramp(), tf=OPAQUE, iso=[vkvol.Iso(500)]) == [
        "iso value 500 is above the data's maximum 255: that surface is not drawn"]
    assert _reasons(_ramp(), mode="iso", iso=[vkvol.Iso(100), vkvol.Iso(-1), vkvol.Iso(-2)]) == [
        "iso values -1 and -2 are below the data's minimum 0: those surfaces are not drawn"]


@pytest.mark.parametrize("shape, axes", [((1, 1, 1), "x, y and z"), ((1, 1, 2), "y and z"), ((1, 8, 8), "z")])
def test_a_box_of_no_thickness_is_refused(shape, axes):
    """A volume with one voxel along an axis has a box (the hull of voxel centres) of no thickness:
    check_extent raises, naming the axes and the fix; blank_reasons gives the same sentence."""
    vol = vkvol.Volume(np.zeros(shape, np.float32))
    dims = "x".join(str(n) for n in vol.dims)
    with pytest.raises(VkvolError, match=f"is {dims} voxels: .* no thickness along {axes}, .*repeat a single slice"):
        check_extent(vol)
    [reason] = _reasons(vol)
    assert reason.startswith(f"the volume is {dims} voxels") and reason.endswith(": nothing to show")
    check_extent(_ramp((2, 2, 2)))  # two voxels per axis are enough


def test_the_renderer_refuses_a_box_of_no_thickness(renderer):
    """The library refuses it too, before anything is allocated, and renders on afterwards."""
    before = renderer.live_counts()
    with pytest.raises(VkvolError, match="no thickness"):
        renderer.render(vkvol.Volume(np.zeros((1, 8, 8), np.float32)), size=(8, 8))
    assert renderer.live_counts() == before
    assert renderer.render(_ramp((4, 4, 4)), size=(8, 8)).rgba.shape == (8, 8, 4)


@pytest.mark.parametrize("case", sorted(BLANK))
def test_the_renderer_draws_nothing_where_a_reason_is_given(renderer, case):
    """No false alarm: every scene given a reason renders with alpha 0 everywhere."""
    make, options, _ = BLANK[case]
    vol = make()
    res = renderer.render(vol, vkvol.default_camera(vol, **CAMERA), size=(24, 24), **options)
    assert float(np.max(res.rgba[..., 3])) == 0.0
    renderer.release(vol)


@pytest.mark.parametrize("case", sorted(SHOWN))
def test_the_renderer_draws_something_where_no_reason_is_given(renderer, case):
    make, options = SHOWN[case]
    vol = make()
    res = renderer.render(vol, vkvol.default_camera(vol, **CAMERA), size=(24, 24), **options)
    assert float(np.max(res.rgba[..., 3])) > 0.01
    renderer.release(vol)


# -- the command line ----------------------------------------------------------------------------

def _npy(tmp_path, data, name="v.npy"):
    path = tmp_path / "in" / name
    path.parent.mkdir(exist_ok=True)
    np.save(path, data)
    return path


RAMP = np.broadcast_to(np.round(np.linspace(0, 255, 8)).astype(np.uint8), (8, 8, 8)).copy()
CLI_BLANK = {
    "iso above the data": (lambda t: [_npy(t, RAMP), "--mode", "iso", "--iso", "99999"],
                           "iso value 99999 is above the data's maximum 255: nothing to show"),
    "constant volume": (lambda t: [_npy(t, np.full((6, 6, 6), 7, np.float32))],
                        "the volume is constant (every voxel is 7)"),
    "TF transparent over the window": (lambda t: [_npy(t, RAMP), "--opacity", "0:0,0.9:0,1:0.5",
                                                  "--range", "0,1000"],
                                       "transparent over the data's values 0 to 255"),
    "TF transparent everywhere": (lambda t: [_npy(t, RAMP), "--opacity", "0:0"], "transparent everywhere"),
}


def _main(argv, capsys):
    code = cli.main(["render", *map(str, argv)])
    out, err = capsys.readouterr()
    return code, out, [line for line in err.splitlines() if line.strip()]


@pytest.mark.parametrize("case", sorted(CLI_BLANK))
def test_cli_warns_in_one_line_and_still_writes(tmp_path, capsys, case):
    """Each cause: exit 0, the image written, and one line on stderr, ``vkvol: warning:`` and the
    library's sentence."""
    make, words = CLI_BLANK[case]
    out = tmp_path / "o.png"
    code, stdout, err = _main([*make(tmp_path), "--size", "16x16", "-o", out], capsys)
    assert code == 0 and out.is_file() and "wrote" in stdout
    assert len(err) == 1 and err[0].startswith("vkvol: warning: ") and words in err[0], err


@pytest.mark.parametrize("case", sorted(CLI_BLANK))
def test_cli_strict_exits_2_and_writes_nothing(tmp_path, capsys, case):
    """With --strict the same sentence is a one-line error: exit 2, no file (nor temporary)."""
    make, words = CLI_BLANK[case]
    argv = make(tmp_path)
    code, _, err = _main([*argv, "--size", "16x16", "--strict", "-o", tmp_path / "o.png"], capsys)
    assert code == 2
    assert len(err) == 1 and err[0].startswith("vkvol: error: ") and words in err[0] and "--strict" in err[0], err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["in"]


def test_cli_causes_share_one_line(tmp_path, capsys):
    """Two causes at once still make one stderr line (the CLI's contract), the sentences joined by '; '."""
    code, _, err = _main([_npy(tmp_path, RAMP), "--opacity", "0:0", "--iso", "300", "--size", "16x16",
                          "-o", tmp_path / "o.png"], capsys)
    assert code == 0 and len(err) == 1, err
    assert err[0] == ("vkvol: warning: iso value 300 is above the data's maximum 255: nothing to show; "
                      "the transfer function is transparent everywhere (its opacity never reaches 1e-05): "
                      "nothing to show")


@pytest.mark.parametrize("strict", [False, True])
@pytest.mark.parametrize("shape", [(1, 1, 1), (1, 1, 2)])
def test_cli_refuses_a_box_of_no_thickness(tmp_path, capsys, shape, strict):
    """1x1x1 and 2x1x1 volumes are an error with or without --strict: one line, exit 2, no file."""
    code, _, err = _main([_npy(tmp_path, np.zeros(shape, np.float32)), "--size", "16x16",
                          *(["--strict"] if strict else []), "-o", tmp_path / "o.png"], capsys)
    assert code == 2 and len(err) == 1 and "no thickness" in err[0], err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["in"]


@pytest.mark.parametrize("argv", [[], ["phantom:sphere:16", "--mode", "iso", "--iso", "0.5"]])
def test_cli_normal_scenes_are_quiet(tmp_path, capsys, argv):
    """The default head and a sphere's iso surface: nothing on stderr, also with --strict."""
    out = tmp_path / "o.png"
    code, _, err = _main([*argv, "--size", "16x16", "--strict", "-o", out], capsys)
    assert code == 0 and out.is_file() and err == []
