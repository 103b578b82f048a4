"""Every file vkvol writes goes through vkvol.util.atomic: one permission (0666 less the umask) and no
temporary left behind by a failure. Covers images (vkvol.util.imageio), bench reports and plots
(vkvol.bench.report, vkvol.bench.plot) and frame/video outputs (vkvol.cli.video), without a device:
frames are plain arrays."""

import json
import os
import stat
import sys
from contextlib import contextmanager
from types import SimpleNamespace

import numpy as np
import OpenImageIO as oiio
import pytest

from vkvol.util import atomic
from vkvol.bench.report import write_json, write_markdown
from vkvol.errors import VkvolError
from vkvol.util.imageio import check_output_path, display_pixels, write_image
from vkvol.cli.video import ImageFrames, VideoFile, oiio_writes_gif, open_output


def _has(module: str) -> bool:
    try:
        __import__(module)
    except ImportError:
        return False
    return True


@contextmanager
def _umask(mask: int):
    old = os.umask(mask)
    try:
        yield
    finally:
        os.umask(old)


def _frame(seed: int = 0, h: int = 16, w: int = 16):
    """A stand-in for a RenderResult: what vkvol.save and the video writers read."""
    rng = np.random.default_rng(seed)
    rgb = rng.random((h, w, 3), dtype=np.float32)
    alpha = rng.random((h, w, 1), dtype=np.float32)
    return SimpleNamespace(rgba=np.concatenate([rgb * alpha, alpha], axis=2), background=(0.1, 0.2, 0.3),
                           aov={}, metadata={"vkvol:device": "none"})


# The smallest report format_markdown accepts: no probes, no scenes.
EMPTY_REPORT = {
    "schema": "vkvol-bench/1", "created": "2025-01-01T00:00:00+00:00", "vkvol_version": "0",
    "git_commit": None, "git_dirty": None, "device": {"name": "dev", "driver_version": "1", "api_version": "1.3"},
    "settings": {"size": [8, 8], "volume_size": 8, "step": 0.5, "warmup": 1, "repeat": 1, "validation": False,
                 "reference": {"gradient": "central4", "step_divisor": 4}},
    "probe": {}, "scenes": {}, "results": [],
}


def _mode(path) -> int:
    return stat.S_IMODE(os.stat(path).st_mode)


def _write_every_kind(folder) -> list:
    """One file of each kind vkvol writes without a device; returns their paths."""
    paths = [folder / "a.png", folder / "a.exr", folder / "a.tif", folder / "b.json", folder / "b.md"]
    write_image(paths[0], _frame().rgba)
    write_image(paths[1], _frame().rgba, aov={"Z": np.zeros((16, 16))})
    write_image(paths[2], _frame().rgba)
    write_json(paths[3], {"schema": "vkvol-bench/1", "x": 1})
    write_markdown(paths[4], EMPTY_REPORT)
    frames = ImageFrames(str(folder / "f_%03d.png"), 2, [])
    gif = VideoFile(str(folder / "t.gif"), 2, 10.0, (16, 16))
    for k in range(2):
        frames.add(_frame(k), {})
        gif.add(_frame(k), {})
    frames.close()
    gif.close()
    paths += [folder / "f_000.png", folder / "f_001.png", folder / "t.gif"]
    if _has("imageio_ffmpeg"):
        mp4 = VideoFile(str(folder / "t.mp4"), 2, 10.0, (16, 16))
        mp4.add(_frame(0), {})
        mp4.add(_frame(1), {})
        mp4.close()
        paths.append(folder / "t.mp4")
    return paths


@pytest.mark.parametrize("mask, expected", [(0o022, 0o644), (0o027, 0o640)])
def test_every_written_file_gets_0666_less_the_umask(tmp_path, mask, expected):
    """PNG, EXR, TIFF, bench JSON and Markdown, numbered PNG frames, a GIF and (with imageio-ffmpeg) an
    MP4 all get 0666 less the umask: 0644 under 022, 0640 under 027 (so the umask is honoured, not
    a fixed mode; mkstemp's 0600 would fail both). Only the targets remain in the folder."""
    with _umask(mask):
        paths = _write_every_kind(tmp_path)
    assert {p.name: oct(_mode(p)) for p in paths} == {p.name: oct(expected) for p in paths}
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(p.name for p in paths)


def test_failing_write_leaves_no_temporary_and_keeps_the_old_file(tmp_path):
    """A writer that fails halfway (OSError) is one VkvolError naming the file; one interrupted
    (KeyboardInterrupt) propagates as is. Either way the partial temporary is gone and the file
    already there is untouched."""
    target = tmp_path / "report.json"
    target.write_text("old")

    def half_then(exc):
        def write(tmp):
            tmp.write_text("partial")
            raise exc
        return write

    with pytest.raises(VkvolError, match="cannot write bench JSON .*report.json: disk full"):
        atomic.write_atomic(target, half_then(OSError(28, "disk full")), "bench JSON")
    with pytest.raises(KeyboardInterrupt):
        atomic.write_atomic(target, half_then(KeyboardInterrupt()))
    assert [p.name for p in tmp_path.iterdir()] == ["report.json"] and target.read_text() == "old"


def test_failed_rename_of_reports_leaves_no_temporary(tmp_path):
    """When the rename fails (a directory holds the name), bench JSON and Markdown writes raise
    one VkvolError and leave only that directory."""
    (tmp_path / "b.json").mkdir()
    (tmp_path / "b.md").mkdir()
    with pytest.raises(VkvolError, match="b.json"):
        write_json(tmp_path / "b.json", {"x": 1})
    with pytest.raises(VkvolError, match="b.md"):
        write_markdown(tmp_path / "b.md", EMPTY_REPORT)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["b.json", "b.md"]


@pytest.mark.parametrize("gif_via_oiio", [True, False])
def test_aborted_and_failed_videos_leave_nothing(tmp_path, gif_via_oiio):
    """A GIF aborted after two frames (Ctrl-C in a turntable) leaves no file; one whose target
    became a directory while rendering fails at close with one VkvolError and no temporary.
    Both GIF writers (OpenImageIO, imageio) behave alike."""
    if gif_via_oiio and not oiio_writes_gif():
        pytest.skip("this OpenImageIO has no GIF writer")
    if not gif_via_oiio and not _has("imageio"):
        pytest.skip("imageio is not installed")
    gif = VideoFile(str(tmp_path / "t.gif"), 3, 10.0, (16, 16), gif_via_oiio=gif_via_oiio)
    gif.add(_frame(0), {})
    gif.add(_frame(1), {})
    # At most the growing temporary (imageio may buffer until close), never the target.
    assert all(p.name.startswith(".t.") for p in tmp_path.iterdir())
    gif.abort()
    assert list(tmp_path.iterdir()) == []
    gif = VideoFile(str(tmp_path / "t.gif"), 1, 10.0, (16, 16), gif_via_oiio=gif_via_oiio)
    gif.add(_frame(0), {})
    (tmp_path / "t.gif").mkdir()
    with pytest.raises(VkvolError, match="cannot write video .*t.gif"):
        gif.close()
    gif.abort()  # what render_command does after a failed close: must be harmless
    assert [p.name for p in tmp_path.iterdir()] == ["t.gif"]


def test_video_frames_are_the_png_pixels(tmp_path):
    """display_pixels is exactly what a PNG of the frame holds (8-bit sRGB over the background),
    so the GIF writer, fed display_pixels, gets the PNG's pixels; 16 bits is what TIFF holds."""
    frame = _frame(3)
    write_image(tmp_path / "f.png", frame.rgba, background=frame.background)
    write_image(tmp_path / "f.tif", frame.rgba, background=frame.background)
    png = oiio.ImageInput.open(str(tmp_path / "f.png")).read_image(format="uint8")
    tif = oiio.ImageInput.open(str(tmp_path / "f.tif")).read_image(format="uint16")
    np.testing.assert_array_equal(display_pixels(frame.rgba, frame.background), png)
    np.testing.assert_array_equal(display_pixels(frame.rgba, frame.background, bits=16), tif)
    assert display_pixels(frame.rgba).dtype == np.uint8
    with pytest.raises(VkvolError, match="8 or 16"):
        display_pixels(frame.rgba, bits=12)


def test_gif_through_imageio_has_every_frame(tmp_path):
    """The imageio GIF writer (imageio.v2's public get_writer) writes one frame per add, close to
    the PNG pixels (GIF's palette: mean error under 3 of 255)."""
    if not _has("imageio"):
        pytest.skip("imageio is not installed")
    import imageio.v2 as iio
    gif = VideoFile(str(tmp_path / "t.gif"), 3, 10.0, (16, 16), gif_via_oiio=False)
    for k in range(3):
        gif.add(_frame(k), {})
    gif.close()
    frames = iio.mimread(tmp_path / "t.gif")
    assert len(frames) == 3
    expected = display_pixels(_frame(0).rgba, _frame(0).background).astype(float)
    assert np.abs(frames[0][..., :3].astype(float) - expected).mean() < 3


def test_video_without_imageio_says_how_to_install_it(monkeypatch, tmp_path):
    """With imageio missing, an MP4 (and a GIF when OpenImageIO is not to write it) fails when
    opened, before any rendering, naming ``pip install 'vkvol[video]'``; nothing is written."""
    for name in ("imageio", "imageio.v2", "imageio_ffmpeg"):
        monkeypatch.setitem(sys.modules, name, None)
    for name, via in (("v.mp4", None), ("v.gif", False)):
        with pytest.raises(VkvolError, match=r"pip install 'vkvol\[video\]'"):
            open_output(str(tmp_path / name), 2, [], fps=10.0, size=(16, 16), gif_via_oiio=via)
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("name, words", [
    ("x.jpg", "cannot write image {t}/x.jpg: unknown extension '.jpg'; use .png, .exr, .tif/.tiff"),
    ("missing/x.png", "cannot write image {t}/missing/x.png: directory {t}/missing does not exist"),
    ("folder", "cannot write image {t}/folder: it is a directory"),     # issue 25: not "unknown extension ''"
    ("folder.png", "cannot write image {t}/folder.png: it is a directory"),
])
def test_check_output_path_messages(tmp_path, name, words):
    """check_output_path is atomic.check_writable with the image extensions: one line naming the
    file and what to do."""
    (tmp_path / "folder").mkdir()
    (tmp_path / "folder.png").mkdir()
    with pytest.raises(VkvolError) as info:
        check_output_path(tmp_path / name)
    assert str(info.value).startswith(words.format(t=tmp_path))


def test_written_json_is_the_report_verbatim(tmp_path):
    """write_json writes the report as indented JSON with a final newline (the bench schema's
    byte format) and refuses NaN instead of writing an invalid file."""
    report = {"schema": "vkvol-bench/1", "a": [1, 2.5, None], "b": {"c": "d"}}
    write_json(tmp_path / "b.json", report)
    assert (tmp_path / "b.json").read_text() == json.dumps(report, indent=2) + "\n"
    with pytest.raises(ValueError):
        write_json(tmp_path / "n.json", {"x": float("nan")})
    assert [p.name for p in tmp_path.iterdir()] == ["b.json"]
