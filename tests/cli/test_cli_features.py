"""The render command's transfer-function flags, turntables, videos, scene files and image
metadata, as a user meets them: through ``python -m vkvol`` (or ``vkvol.cli.main`` where a test
has to break something inside). Renders are 16x16 or 20x16 on small phantoms with --no-jitter (or
a fixed seed), so "the same image" is exact equality of the pixels."""

from __future__ import annotations

import json
import subprocess
import sys
import tomllib
from pathlib import Path

import numpy as np
import pytest

import vkvol
from vkvol.cli import main as cli, commands
from vkvol.config import parser
from vkvol.cli import video
from vkvol.config import scenefile
from vkvol.classify.classification import auto_window
from vkvol.util.imageio import read_image, read_metadata
from vkvol.classify.transfer import TransferFunction

SPHERE = ["phantom:sphere:16", "--size", "16x16", "--no-jitter"]


def run(*args, cwd=None):
    return subprocess.run([sys.executable, "-m", "vkvol", *map(str, args)], capture_output=True, text=True,
                          cwd=cwd, timeout=300)


def ok(proc):
    assert proc.returncode == 0, proc.stderr
    return proc


def snapshot(folder: Path) -> dict:
    return {p: p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()}


def assert_one_line_error(returncode, stderr, *words):
    assert returncode == 2, (returncode, stderr)
    lines = [line for line in stderr.splitlines() if line.strip()]
    assert len(lines) == 1, stderr
    assert "Traceback" not in stderr
    for w in words:
        assert w.lower() in lines[0].lower(), lines[0]


def pixels(path) -> np.ndarray:
    return read_image(path)


def scene_of(path) -> dict:
    return json.loads(read_metadata(path)["vkvol:scene"])


def has_module(name: str) -> bool:
    try:
        __import__(name)
    except ImportError:
        return False
    return True


# -- python -m vkvol, --help -----------------------------------------------------------------

def test_python_m_vkvol_is_the_cli(capsys):
    """``python -m vkvol --version`` prints the package version, and ``python -m vkvol --help``
    prints what ``vkvol.cli.main`` prints."""
    proc = ok(run("--version"))
    assert proc.stdout.strip() == f"vkvol {vkvol.__version__}"
    with pytest.raises(SystemExit) as exc:
        cli.main(["--help"])
    assert exc.value.code == 0
    assert ok(run("--help")).stdout == capsys.readouterr().out


def _installed_console_script():
    """The ``vkvol`` script of the vkvol installed in this interpreter: (installed?, path or None).

    An installation (a ``.dist-info`` with a RECORD, as pip writes for normal and editable
    installs) lists the scripts it made; a source tree on ``sys.path`` (its ``.egg-info``, or
    nothing) is no installation and has no script."""
    from importlib import metadata
    installed = False
    for dist in metadata.distributions(name="vkvol"):
        if dist.read_text("RECORD") is None:
            continue
        installed = True
        for f in dist.files or ():
            if f.name in ("vkvol", "vkvol.exe") and f.parent.name in ("bin", "Scripts"):
                return True, Path(f.locate()).resolve()
    return installed, None


def test_console_script_is_the_cli():
    """The installed ``vkvol`` command prints what ``python -m vkvol`` prints for --help. Skipped
    (saying so) only where vkvol is imported from a source tree without being installed in this
    interpreter; an installation without its script, or whose script is gone, fails."""
    installed, script = _installed_console_script()
    if not installed:
        pytest.skip("vkvol is not installed in this interpreter (imported from a source tree), so there is "
                    "no vkvol console script to compare; pip install -e . makes one")
    assert script is not None, "vkvol is installed but records no vkvol console script ([project.scripts])"
    assert script.is_file(), f"the installation records the console script {script}, which is missing; reinstall"
    assert ok(run("--help")).stdout == subprocess.run([script, "--help"], capture_output=True,
                                                      text=True, timeout=60).stdout


@pytest.mark.parametrize("command, words", [
    ("render", ["examples:", "--turntable", "--scene", "--save-scene", "--cmap", "--opacity", "--auto",
                "Otsu", "vkvol[video]", "head_%03d.png"]),
    ("bench", ["examples:", "vkvol bench --quick"]),
    ("info", ["examples:", "vkvol info --validate"]),
])
def test_help_of_every_command_has_examples(capsys, command, words):
    """Each command's --help exits 0 and shows examples and the flags a user looks for."""
    with pytest.raises(SystemExit) as exc:
        cli.main([command, "--help"])
    assert exc.value.code == 0
    out = capsys.readouterr().out
    for w in words:
        assert w in out, w


# -- transfer functions from the command line --------------------------------------------------

def _render(tmp_path, name, *args):
    out = tmp_path / name
    ok(run("render", *SPHERE, "-o", out, *args))
    return out


def test_opacity_replaces_the_opacity_of_a_tf_in_data_units(tmp_path):
    """``--tf ct-bone --opacity X:A`` renders exactly what a TF file with ct-bone's colours and
    those opacity points, x mapped from window units onto the preset's HU domain, renders; and
    differs from plain ct-bone."""
    text = "0:0,0.3:0,0.5:0.8,1:1"
    bone = TransferFunction.preset("ct-bone")
    lo, hi = bone.domain
    pts = np.array([[float(x), float(a)] for x, a in (p.split(":") for p in text.split(","))])
    pts[:, 0] = lo + pts[:, 0] * (hi - lo)
    TransferFunction(bone.color_points, pts, bone.domain, bone.color_space, "expected").save(tmp_path / "tf.json")
    window = ["--range", "0,1"]
    flag = _render(tmp_path, "flag.png", "--tf", "ct-bone", "--opacity", text, *window)
    file = _render(tmp_path, "file.png", "--tf", tmp_path / "tf.json", *window)
    plain = _render(tmp_path, "plain.png", "--tf", "ct-bone", *window)
    assert np.array_equal(pixels(flag), pixels(file))
    assert not np.array_equal(pixels(flag), pixels(plain))


@pytest.mark.skipif(not has_module("matplotlib"), reason="--cmap needs matplotlib")
def test_cmap_with_opacity_is_the_colour_map_tf(tmp_path):
    """``--cmap viridis --opacity ...`` renders exactly what
    ``TransferFunction.from_cmap("viridis", ...)`` saved to a file renders, and differs from
    --cmap magma."""
    text = "0:0,0.5:0.8,1:1"
    TransferFunction.from_cmap("viridis", text).save(tmp_path / "viridis.json")
    flag = _render(tmp_path, "flag.png", "--cmap", "viridis", "--opacity", text)
    file = _render(tmp_path, "file.png", "--tf", tmp_path / "viridis.json")
    magma = _render(tmp_path, "magma.png", "--cmap", "magma", "--opacity", text)
    assert np.array_equal(pixels(flag), pixels(file))
    assert not np.array_equal(pixels(flag), pixels(magma))


def test_auto_window_is_the_histogram_window_unless_range_is_given(tmp_path):
    """--auto renders exactly what --range t,vmax renders, (t, vmax) = auto_window(data), and
    records that window; with --range as well, --range wins."""
    t, vmax = auto_window(vkvol.phantom("sphere", 16).data)
    auto = _render(tmp_path, "auto.png", "--auto")
    explicit = _render(tmp_path, "range.png", "--range", f"{t!r},{vmax!r}")
    both = _render(tmp_path, "both.png", "--auto", "--range", "0,1")
    assert np.array_equal(pixels(auto), pixels(explicit))
    assert read_metadata(auto)["vkvol:window"] == f"{t!r},{vmax!r}"
    assert read_metadata(both)["vkvol:window"] == "0.0,1.0"


# -- bad input ---------------------------------------------------------------------------------

def _file(path: Path, text: str) -> Path:
    path.write_text(text)
    return path


def _plain_png(path: Path) -> Path:
    from vkvol.util.imageio import write_image
    write_image(path, np.zeros((4, 4, 4), np.float32))
    return path


# name -> (arguments given the tmp folder, words the one error line must hold)
BAD = {
    "unknown colour map": (lambda t: ["--cmap", "nosuch"], ["nosuch"]),
    "opacity not pairs": (lambda t: ["--opacity", "0:0,bad"], ["opacity", "bad"]),
    "opacity out of range": (lambda t: ["--opacity", "0:0,2:1"], ["opacity", "[0, 1]"]),
    "tf and cmap": (lambda t: ["--tf", "hot", "--cmap", "magma"], ["--cmap", "--tf"]),
    "scene with tf and cmap": (lambda t: ["--scene", _file(t / "s.toml", 'tf = "hot"\ncmap = "magma"\n')],
                               ["tf", "cmap"]),
    "turntable without pattern": (lambda t: ["--turntable", "3"], ["%03d"]),
    "turntable of 0 frames": (lambda t: ["--turntable", "0"], ["--turntable"]),
    "two frame numbers": (lambda t: ["--turntable", "3", "-o", t / "f_%d_%d.png"], ["pattern"]),
    "turntable with camera-pos": (lambda t: ["--turntable", "2", "--camera-pos", "50,0,0", "-o", t / "f%d.png"],
                                  ["--camera-pos"]),
    "odd-sized mp4": (lambda t: ["--turntable", "2", "--size", "15x16", "-o", t / "v.mp4"], ["mp4"]),
    "bad fps": (lambda t: ["--turntable", "2", "--fps", "0", "-o", t / "v.gif"], ["--fps"]),
    "unknown scene key": (lambda t: ["--scene", _file(t / "s.toml", "azimut = 30\n")], ["s.toml", "azimut",
                                                                                       "azimuth"]),
    "wrong type in scene": (lambda t: ["--scene", _file(t / "s.json", '{"size": "big"}')], ["s.json", "size"]),
    "bool as number": (lambda t: ["--scene", _file(t / "s.toml", "no_jitter = 1\n")], ["s.toml", "no_jitter"]),
    "choice not allowed": (lambda t: ["--scene", _file(t / "s.toml", 'mode = "xray"\n')], ["mode", "dvr"]),
    "broken TOML": (lambda t: ["--scene", _file(t / "s.toml", "mode = = 1\n")], ["s.toml", "TOML"]),
    "broken JSON": (lambda t: ["--scene", _file(t / "s.json", "{")], ["s.json", "JSON"]),
    "scene not a table": (lambda t: ["--scene", _file(t / "s.json", "[1, 2]")], ["s.json", "table"]),
    "missing scene file": (lambda t: ["--scene", t / "none.toml"], ["none.toml"]),
    "scene extension": (lambda t: ["--scene", _file(t / "s.yaml", "")], ["s.yaml", ".toml"]),
    "image without scene": (lambda t: ["--scene", _plain_png(t / "plain.png")], ["plain.png", "vkvol:scene"]),
    "save-scene extension": (lambda t: ["--save-scene", t / "s.yaml"], ["s.yaml", ".json"]),
    "save-scene folder": (lambda t: ["--save-scene", t / "nodir" / "s.json"], ["does not exist"]),
    "error after the scene is read": (lambda t: ["--mode", "iso", "--save-scene", t / "s.json"], ["iso"]),
}


@pytest.mark.parametrize("case", sorted(BAD))
def test_bad_input_is_one_line_exit_2_and_writes_nothing(tmp_path, case):
    """Each bad input: exit code 2, one line on stderr naming the problem (and the file or key),
    no traceback; no image, frame, video, scene or temporary file written, no input changed."""
    make, words = BAD[case]
    args = [str(a) for a in make(tmp_path)]
    if "-o" not in args:
        args += ["-o", str(tmp_path / "out.png")]
    before = snapshot(tmp_path)
    proc = run("render", "phantom:sphere:8", "--size", "16x16", *args)
    assert_one_line_error(proc.returncode, proc.stderr, *words)
    assert snapshot(tmp_path) == before


def _main_error(capsys, tmp_path, argv):
    before = snapshot(tmp_path)
    code = cli.main(argv)
    err = capsys.readouterr().err
    assert snapshot(tmp_path) == before
    return code, err


def test_cmap_without_matplotlib_says_how_to_install_it(monkeypatch, capsys, tmp_path):
    """With matplotlib not importable, --cmap fails before rendering with one line naming
    ``pip install matplotlib``; nothing is written."""
    monkeypatch.setitem(sys.modules, "matplotlib", None)  # import matplotlib -> ImportError
    code, err = _main_error(capsys, tmp_path, ["render", *SPHERE, "--cmap", "viridis", "-o", str(tmp_path / "o.png")])
    assert_one_line_error(code, err, "pip install matplotlib")


@pytest.mark.parametrize("ext", [".mp4", ".gif"])
def test_video_without_imageio_says_how_to_install_it(monkeypatch, capsys, tmp_path, ext):
    """With imageio not importable (and, for GIF, an OpenImageIO without a GIF writer), a video
    output fails before rendering with one line naming ``pip install 'vkvol[video]'``."""
    for name in ("imageio", "imageio.v2", "imageio_ffmpeg"):
        monkeypatch.setitem(sys.modules, name, None)
    monkeypatch.setattr(video, "oiio_writes_gif", lambda: False)
    code, err = _main_error(capsys, tmp_path, ["render", *SPHERE, "--turntable", "2", "-o", str(tmp_path / f"v{ext}")])
    assert_one_line_error(code, err, "pip install 'vkvol[video]'", ext)


# -- turntables and videos ---------------------------------------------------------------------

def test_turntable_writes_numbered_frames_from_one_renderer(monkeypatch, capsys, tmp_path):
    """``--turntable 3 -o f_%03d.png --progress`` at 16x16: one Renderer for all frames, frames
    f_000..f_002.png whose scenes hold azimuths 60, 180, 300 (360/3 apart from the default 60),
    a progress bar reaching 3/3 on stderr; frame 0 is the plain render, each frame differs from
    the others, and each frame's own scene renders it again exactly."""
    made = []

    class CountingRenderer(commands.Renderer):
        def __init__(self, *a, **kw):
            made.append(self)
            super().__init__(*a, **kw)

    monkeypatch.setattr(commands, "Renderer", CountingRenderer)
    frames = tmp_path / "frames"
    frames.mkdir()
    base = ["render", "phantom:marschner-lobb:16", "--size", "16x16", "--no-jitter"]
    assert cli.main([*base, "--turntable", "3", "--progress", "-o", str(frames / "f_%03d.png")]) == 0
    err = capsys.readouterr().err
    assert len(made) == 1
    assert "3/3" in err
    files = sorted(frames.iterdir())
    assert [f.name for f in files] == ["f_000.png", "f_001.png", "f_002.png"]
    assert [scene_of(f)["azimuth"] for f in files] == [60.0, 180.0, 300.0]
    assert "turntable" not in scene_of(files[0])
    imgs = [pixels(f) for f in files]
    assert not np.array_equal(imgs[0], imgs[1]) and not np.array_equal(imgs[1], imgs[2])
    assert cli.main([*base, "-o", str(tmp_path / "plain.png")]) == 0
    assert np.array_equal(pixels(tmp_path / "plain.png"), imgs[0])
    assert cli.main(["render", "--scene", str(files[1]), "-o", str(tmp_path / "again.png")]) == 0
    assert np.array_equal(pixels(tmp_path / "again.png"), imgs[1])


def test_progress_bar_stays_away_from_quick_turntables(tmp_path, monkeypatch, capsys):
    """Without --progress, a turntable quicker than the bar's delay prints no bar on stderr; stderr
    stays empty. The delay (a second) is stretched to a minute here, so that a machine under load,
    where the first frame's pipeline alone can take a second, still runs a "quick" turntable; with
    no delay the bar shows, so the test can fail."""
    monkeypatch.setattr(commands, "PROGRESS_DELAY_S", 60.0)
    assert cli.main(["render", *map(str, SPHERE), "--turntable", "2", "-o", str(tmp_path / "f%d.png")]) == 0
    out = capsys.readouterr()
    assert out.err == ""
    assert "2 frames" in out.out
    monkeypatch.setattr(commands, "PROGRESS_DELAY_S", 0.0)
    assert cli.main(["render", *map(str, SPHERE), "--turntable", "2", "-o", str(tmp_path / "g%d.png")]) == 0
    assert "vkvol render" in capsys.readouterr().err


def test_interrupted_turntable_leaves_only_complete_frames(monkeypatch, capsys, tmp_path):
    """Ctrl-C during frame 2 of 3: exit 130, frames 0 and 1 complete and readable with their
    scenes, no frame 2 and no temporary file; an interrupted GIF leaves no file at all."""
    calls = []
    render = commands.Renderer.render

    def interrupt_third(self, *a, **kw):
        calls.append(1)
        if len(calls) % 3 == 0:
            raise KeyboardInterrupt
        return render(self, *a, **kw)

    monkeypatch.setattr(commands.Renderer, "render", interrupt_third)
    assert cli.main(["render", *SPHERE, "--turntable", "3", "-o", str(tmp_path / "f_%03d.png")]) == 130
    assert sorted(p.name for p in tmp_path.iterdir()) == ["f_000.png", "f_001.png"]
    for p in tmp_path.iterdir():
        assert pixels(p).shape == (16, 16, 3) and "azimuth" in scene_of(p)
    assert cli.main(["render", *SPHERE, "--turntable", "3", "-o", str(tmp_path / "v.gif")]) == 130
    assert sorted(p.name for p in tmp_path.iterdir()) == ["f_000.png", "f_001.png"]
    assert "interrupted" in capsys.readouterr().err


def _gif_frames(path) -> list[np.ndarray]:
    if not video.oiio_writes_gif():  # then imageio wrote it, and reads it
        import imageio.v2 as iio
        return [f[..., :3] for f in iio.mimread(path)]
    import OpenImageIO as oiio
    inp = oiio.ImageInput.open(str(path))
    out = []
    while inp.seek_subimage(len(out), 0):
        out.append(inp.read_image(format="uint8")[..., :3])
    inp.close()
    return out


@pytest.mark.skipif(not (video.oiio_writes_gif() or has_module("imageio")),
                    reason="GIF needs an OpenImageIO with GIF output or imageio")
def test_turntable_gif_has_one_frame_per_step(tmp_path):
    """``--turntable 3 -o t.gif``: one GIF of three 16x16 frames, not all alike, the first
    within 3 of 255 of the PNG render (GIF's palette); no temporary file left beside it."""
    args = ["phantom:marschner-lobb:16", "--size", "16x16", "--no-jitter"]
    ok(run("render", *args, "--turntable", "3", "-o", tmp_path / "t.gif"))
    assert [p.name for p in tmp_path.iterdir()] == ["t.gif"]
    ok(run("render", *args, "-o", tmp_path / "first.png"))
    frames = _gif_frames(tmp_path / "t.gif")
    assert len(frames) == 3 and frames[0].shape == (16, 16, 3)
    assert not np.array_equal(frames[0], frames[1])
    assert np.abs(frames[0].astype(float) - _png_uint8(tmp_path / "first.png")).mean() < 3


@pytest.mark.skipif(not (has_module("imageio") and has_module("imageio_ffmpeg")),
                    reason="MP4 needs vkvol[video]")
def test_turntable_mp4_has_one_frame_per_step(tmp_path):
    """``--turntable 3 --fps 12 -o t.mp4``: an H.264 file of three 16x16 frames at 12 fps whose
    first frame is close to the PNG render (lossy codec: mean error < 8 of 255)."""
    import imageio.v2 as iio
    ok(run("render", *SPHERE, "--turntable", "3", "--fps", "12", "-o", tmp_path / "t.mp4"))
    ok(run("render", *SPHERE, "-o", tmp_path / "first.png"))
    assert sorted(p.name for p in tmp_path.iterdir()) == ["first.png", "t.mp4"]
    reader = iio.get_reader(tmp_path / "t.mp4")
    frames = [f for f in reader]
    assert reader.get_meta_data()["fps"] == 12.0
    reader.close()
    assert len(frames) == 3 and frames[0].shape == (16, 16, 3)
    assert np.abs(frames[0].astype(float) - _png_uint8(tmp_path / "first.png")).mean() < 8


def _png_uint8(path) -> np.ndarray:
    import OpenImageIO as oiio
    inp = oiio.ImageInput.open(str(path))
    px = inp.read_image(format="uint8")
    inp.close()
    return px


# -- scene files ---------------------------------------------------------------------------------

RICH = ["phantom:marschner-lobb:16", "--size", "20x16", "--seed", "3", "--tf", "hot",
        "--opacity", "0:0,0.4:0.1,1:0.9", "--azimuth", "33", "--elevation", "-10", "--zoom", "1.2",
        "--gradient", "central4", "--ks", "0.5", "--shininess", "12", "--light", "directional:1,0,0:0.8",
        "--light", "headlight:0.5", "--iso", "0.6:0.2,0.9,0.3,1", "--background", "0.1,0.2,0.3",
        "--one-sided", "--step", "0.7", "--env", "white", "--env-intensity", "0.4", "--env-size", "8"]


@pytest.mark.parametrize("ext", [".toml", ".json"])
def test_saved_scene_renders_the_same_image(tmp_path, ext):
    """A render with many flags and --save-scene S; rendering --scene S gives the identical image
    (jitter on, fixed seed), saving that scene again gives the same scene, and the scene in the
    first image's metadata is that scene too, with the vkvol version beside it."""
    ok(run("render", *RICH, "-o", tmp_path / "a.png", "--save-scene", tmp_path / f"s{ext}"))
    ok(run("render", "--scene", tmp_path / f"s{ext}", "-o", tmp_path / "b.png", "--save-scene", tmp_path / "t.json"))
    assert np.array_equal(pixels(tmp_path / "a.png"), pixels(tmp_path / "b.png"))
    text = (tmp_path / f"s{ext}").read_text()
    saved = tomllib.loads(text) if ext == ".toml" else json.loads(text)
    assert json.loads((tmp_path / "t.json").read_text()) == saved
    assert scene_of(tmp_path / "a.png") == saved
    assert read_metadata(tmp_path / "a.png")["vkvol:version"] == vkvol.__version__
    assert saved["azimuth"] == 33.0 and saved["light"] == ["directional:1,0,0:0.8", "headlight:0.5"]
    assert saved["two_sided"] is False and saved["size"] == [20, 16] and "output" not in saved


@pytest.mark.parametrize("ext", [".exr", ".tif"])
def test_exr_and_tiff_carry_the_scene_too(tmp_path, ext):
    """EXR attributes and TIFF's packed description carry vkvol:scene and vkvol:version, and
    --scene of the file renders the same pixels."""
    ok(run("render", *SPHERE, "--azimuth", "10", "-o", tmp_path / f"a{ext}"))
    assert scene_of(tmp_path / f"a{ext}")["azimuth"] == 10.0
    assert read_metadata(tmp_path / f"a{ext}")["vkvol:version"] == vkvol.__version__
    ok(run("render", "--scene", tmp_path / f"a{ext}", "-o", tmp_path / f"b{ext}"))
    assert np.array_equal(pixels(tmp_path / f"a{ext}"), pixels(tmp_path / f"b{ext}"))


def test_flags_win_over_the_scene_file_and_replace_alternatives(tmp_path):
    """Flags on the command line override the file's keys; a flag for one of two alternatives
    (--fov vs the file's ortho, --auto vs the file's range) drops the file's other one; keys the
    command line leaves alone keep the file's values."""
    scene = tmp_path / "s.toml"
    scene.write_text('volume = "phantom:sphere:16"\nsize = "16x16"\nazimuth = 10\northo = 2.5\n'
                     'range = [0, 1]\ntf = "hot"\nno_jitter = true\n')
    ok(run("render", "--scene", scene, "--azimuth", "100", "--fov", "40", "--auto",
           "-o", tmp_path / "o.png", "--save-scene", tmp_path / "out.json"))
    out = json.loads((tmp_path / "out.json").read_text())
    assert (out["azimuth"], out["fov"], out["auto"], out["tf"]) == (100.0, 40.0, True, "hot")
    assert "ortho" not in out and "range" not in out
    assert out["size"] == [16, 16] and out["no_jitter"] is True


def test_relative_paths_in_a_scene_file_are_relative_to_it(tmp_path):
    """``volume = "v.npy"`` in scenes/s.json means scenes/v.npy whatever the working folder; the
    effective scene records the absolute path."""
    (tmp_path / "scenes").mkdir()
    z, y, x = np.mgrid[0:12, 0:12, 0:12]
    np.save(tmp_path / "scenes" / "v.npy", (1 - np.sqrt((x - 5.5) ** 2 + (y - 5.5) ** 2 + (z - 5.5) ** 2) / 6)
            .astype(np.float32))
    (tmp_path / "scenes" / "s.json").write_text('{"volume": "v.npy", "size": [16, 16], "no_jitter": true}')
    ok(run("render", "--scene", "scenes/s.json", "-o", "o.png", cwd=tmp_path))
    assert scene_of(tmp_path / "o.png")["volume"] == str(tmp_path / "scenes" / "v.npy")


# -- scenefile on its own --------------------------------------------------------------------------

def test_every_render_flag_is_a_scene_key_except_the_output_ones():
    """The scene keys are the render flags' destinations (dashes as underscores) less output and
    run-time flags, with what to render before the image size."""
    fields = parser.scene_fields()
    for key in ("volume", "camera_pos", "two_sided", "no_jitter", "cmap", "opacity", "auto", "env_up",
                "light", "iso", "size", "background", "precision", "gradient"):
        assert key in fields, key
    assert not set(parser.NOT_SCENE) & set(fields)
    assert next(iter(fields)) == "volume"
    assert fields["size"].kind == "numbers" and fields["light"].kind == "strings"


def test_scene_values_convert_like_the_flags(tmp_path):
    """Flag text, native lists, numbers in repeatable lists, single strings for repeatable keys
    and JSON null (not set) all load to what the parsed flags hold."""
    (tmp_path / "s.json").write_text(json.dumps({"size": "32x24", "spacing": [1, 1, 2], "iso": [0.5, "0.7"],
                                                 "light": "headlight", "zoom": None, "step": 1}))
    got = scenefile.load(tmp_path / "s.json", parser.scene_fields())
    assert got == {"size": (32, 24), "spacing": (1.0, 1.0, 2.0), "iso": ["0.5", "0.7"], "light": ["headlight"],
                   "step": 1.0}


def test_toml_writer_round_trips_through_tomllib():
    """to_toml output parses back with tomllib to the same values: quotes, backslashes, tabs,
    newlines, DEL and non-ASCII in strings; tiny, huge, negative-zero and infinite floats; ints,
    booleans and lists."""
    scene = {"s": 'a "quoted" \\ back\tslash\nnew \x7f del \u00e9\u4e2d', "f": [1e-300, 1.5e20, -0.0, float("inf")],
             "i": 7, "b": False, "l": ["x", "y"], "n": -3.25}
    back = tomllib.loads(scenefile.to_toml(scene, "a comment\nover two lines"))
    assert back == scene
    assert np.isnan(tomllib.loads(scenefile.to_toml({"x": float("nan")}))["x"])


def test_merge_layers_and_alternatives():
    """merge: later layers win; a layer setting one side of an alternative resets the other
    side's keys to their defaults unless that layer sets them as well."""
    defaults = {"tf": None, "cmap": None, "azimuth": None, "step": 0.5}
    got = scenefile.merge(defaults, {"tf": "hot", "step": 1.0}, {"cmap": "magma"},
                          alternatives=[(("tf",), ("cmap",))])
    assert got == {"tf": None, "cmap": "magma", "azimuth": None, "step": 1.0}
    assert scenefile.merge(defaults, {"tf": "hot"}, {"step": 2.0}, alternatives=[(("tf",), ("cmap",))])["tf"] == "hot"
