"""The CLI as a user meets it: good renders write files; bad input gets one line on stderr,
exit code 2, no traceback and no output file."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from vkvol.util.imageio import read_image, read_metadata

ROOT = Path(__file__).resolve().parents[2]


def run(*args, env=None, cwd=None):
    e = dict(os.environ)
    e.update(env or {})
    return subprocess.run([sys.executable, "-m", "vkvol.cli", *map(str, args)], capture_output=True, text=True,
                          env=e, cwd=cwd, timeout=300)


def assert_one_line_error(proc, *words):
    assert proc.returncode == 2, (proc.returncode, proc.stderr)
    lines = [l for l in proc.stderr.splitlines() if l.strip()]
    assert len(lines) == 1, proc.stderr
    assert "Traceback" not in proc.stderr
    for w in words:
        assert w.lower() in lines[0].lower(), lines[0]


def test_render_default_scene_png(tmp_path):
    """No volume: the built-in head renders to an 8-bit sRGB PNG of the requested size that is
    neither empty nor saturated, with the scene's settings in its metadata."""
    out = tmp_path / "head.png"
    proc = run("render", "-o", out, "--size", "48x40", "--validate")
    assert proc.returncode == 0, proc.stderr
    img = read_image(out)
    assert img.shape == (40, 48, 3)
    assert 0.02 < img.mean() < 0.8
    meta = read_metadata(out)
    assert meta.get("vkvol:gradient") == "central" and "vkvol:version" in meta


@pytest.mark.parametrize("mode", ["none", "central", "forward", "backward", "central4", "precomputed",
                                  "precomputed16", "directional-forward", "directional-backward",
                                  "directional-central"])
def test_every_gradient_mode_renders_from_the_cli(tmp_path, mode):
    """Each gradient mode renders an isosurface of the sphere phantom from the CLI."""
    out = tmp_path / f"{mode}.png"
    proc = run("render", "phantom:sphere:24", "--mode", "iso", "--iso", "0.5", "--gradient", mode,
               "--size", "24x24", "-o", out, "--validate")
    assert proc.returncode == 0, proc.stderr
    assert read_image(out).max() > 0.2


def test_exr_with_aovs_and_npy_input(tmp_path):
    """A .npy volume with --spacing renders to EXR with linear RGBA plus N, P and Z channels;
    missed pixels hold NaN normals and +inf depth."""
    vol = tmp_path / "v.npy"
    z, y, x = np.mgrid[0:16, 0:16, 0:16]
    np.save(vol, (1 - np.sqrt((x - 7.5) ** 2 + (y - 7.5) ** 2 + (z - 7.5) ** 2) / 8).astype(np.float32))
    out = tmp_path / "v.exr"
    proc = run("render", vol, "--spacing", "1,1,2", "--mode", "iso", "--iso", "0.5", "--aov",
               "normal,position,depth", "--size", "24x24", "-o", out, "--tf", "grayscale")
    assert proc.returncode == 0, proc.stderr
    import OpenImageIO as oiio
    inp = oiio.ImageInput.open(str(out))
    names = list(inp.spec().channelnames)
    px = inp.read_image(format="float")
    inp.close()
    assert sorted(names) == sorted(["R", "G", "B", "A", "N.x", "N.y", "N.z", "P.x", "P.y", "P.z", "Z"])
    z_ch = px[..., names.index("Z")]
    hit = np.isfinite(z_ch)
    assert hit.any() and (~hit).any()
    assert np.all(np.isnan(px[..., names.index("N.x")][~hit]))
    n = np.stack([px[..., names.index(c)] for c in ("N.x", "N.y", "N.z")], axis=-1)[hit]
    np.testing.assert_allclose(np.linalg.norm(n, axis=1), 1.0, atol=1e-4)


def test_info_lists_device_and_limits():
    """``vkvol info`` names the device vkvol renders on: its ``device:`` line holds the name and
    type that ``vkvol.gpu.Context()`` reports (the same VKVOL_DEVICE choice), and its limit lines
    the context's numbers."""
    from vkvol.gpu import Context
    with Context() as ctx:
        name, kind, dim3d = ctx.device_name, ctx.device_type, ctx.max_image_dimension_3d
    proc = run("info")
    assert proc.returncode == 0, proc.stderr
    lines = {line.split(":", 1)[0]: line.split(":", 1)[1].strip() for line in proc.stdout.splitlines() if ":" in line}
    assert name and lines["device"] == f"{name} ({kind})"
    assert lines["max 3D image"] == f"{dim3d} per axis" and "vkvol" in lines


def test_info_describes_a_phantom_as_render_takes_it():
    """``vkvol info phantom:NAME[:SIZE]`` describes the volume ``vkvol render`` would draw (issue 25:
    it said "no such file"): the phantom's own name, dims and value range; a wrong name is one line."""
    import numpy as np

    import vkvol
    proc = run("info", "phantom:sphere:16")
    assert proc.returncode == 0, proc.stderr
    lines = {line.split(":", 1)[0].strip(): line.split(":", 1)[1].strip() for line in proc.stdout.splitlines()
             if ":" in line}
    vol = vkvol.phantom("sphere", 16)
    assert lines["volume"] == vol.name and lines["dims"].startswith("16 x 16 x 16 voxels")
    lo, hi = (float(np.min(vol.data)), float(np.max(vol.data)))
    assert lines["values"] == f"float32, {lo:g} .. {hi:g}"
    assert_one_line_error(run("info", "phantom:nope"), "unknown phantom 'nope'")


def _npy(tmp_path, arr, name="v.npy"):
    p = tmp_path / name
    np.save(p, arr)
    return p


BAD_CASES = {
    "missing file": (lambda t: ["render", t / "nope.npy", "-o", t / "o.png"], ("no such file",)),
    "not 3D": (lambda t: ["render", _npy(t, np.zeros((4, 4), np.float32)), "-o", t / "o.png"], ("3D",)),
    "complex dtype": (lambda t: ["render", _npy(t, np.zeros((4, 4, 4), np.complex64)), "-o", t / "o.png"],
                      ("dtype",)),
    "NaN values": (lambda t: ["render", _npy(t, np.full((4, 4, 4), np.nan, np.float32)), "-o", t / "o.png"],
                   ("NaN",)),
    # beyond the device's largest 3D image a volume is bricked; a brick that is itself too large is refused
    "too large for the device": (lambda t: ["render", _npy(t, np.arange(20000, dtype=np.float32).reshape(2, 2, 5000)),
                                            "--brick-size", "4096", "-o", t / "o.png"], ("3D image limit",)),
    "zero size": (lambda t: ["render", "phantom:sphere:8", "--size", "0x10", "-o", t / "o.png"], ("size",)),
    "negative step": (lambda t: ["render", "phantom:sphere:8", "--step", "-1", "-o", t / "o.png"], ("step",)),
    "broken TF file": (lambda t: ["render", "phantom:sphere:8", "--tf", _write(t / "tf.json", "{not json"),
                                  "-o", t / "o.png"], ("tf.json",)),
    "unknown TF preset": (lambda t: ["render", "phantom:sphere:8", "--tf", "nosuch", "-o", t / "o.png"],
                          ("nosuch",)),
    "unwritable output": (lambda t: ["render", "phantom:sphere:8", "-o", t / "missing-dir" / "o.png"],
                          ("does not exist",)),
    "unknown extension": (lambda t: ["render", "phantom:sphere:8", "-o", t / "o.bmpx"], ("extension",)),
    "unknown phantom": (lambda t: ["render", "phantom:cube", "-o", t / "o.png"], ("phantom",)),
    "bad light": (lambda t: ["render", "phantom:sphere:8", "--light", "spot:1,2", "-o", t / "o.png"], ("light",)),
    "iso without value": (lambda t: ["render", "phantom:sphere:8", "--mode", "iso", "-o", t / "o.png"], ("iso",)),
    "env with directional": (lambda t: ["render", "phantom:sphere:8", "--env", "white", "--gradient",
                                        "directional-central", "-o", t / "o.png"], ("normal",)),
    "aov on png": (lambda t: ["render", "phantom:sphere:8", "--aov", "normal", "-o", t / "o.png"], ("exr",)),
    "bad flag value": (lambda t: ["render", "--size", "big", "-o", t / "o.png"], ("size",)),
}


def _write(path, text):
    path.write_text(text)
    return path


@pytest.mark.parametrize("case", sorted(BAD_CASES))
def test_bad_input_gives_one_line_and_exit_2(tmp_path, case):
    """Each bad input: exit code 2, exactly one line on stderr naming the problem, no traceback,
    and no output file (nor temporary file) left in the output folder; inputs are unchanged."""
    make, words = BAD_CASES[case]
    args = make(tmp_path)
    before = {p: p.read_bytes() for p in tmp_path.iterdir() if p.is_file()}
    proc = run(*args)
    assert_one_line_error(proc, *words)
    after = {p: p.read_bytes() for p in tmp_path.iterdir() if p.is_file()}
    assert after == before, "nothing may be written, nothing the user gave modified"


def test_no_vulkan_driver_is_one_line(tmp_path):
    """With no Vulkan driver visible (the loader pointed at no ICD) the error names the Debian
    package to install."""
    env = {"VK_ICD_FILENAMES": str(tmp_path / "none.json"), "VK_DRIVER_FILES": str(tmp_path / "none.json")}
    proc = run("render", "phantom:sphere:8", "-o", tmp_path / "o.png", env=env)
    assert_one_line_error(proc, "mesa-vulkan-drivers")
    assert not (tmp_path / "o.png").exists()


def test_debug_shows_the_traceback(tmp_path):
    proc = run("--debug", "render", tmp_path / "nope.npy", "-o", tmp_path / "o.png")
    assert proc.returncode == 2 and "Traceback" in proc.stderr


@pytest.mark.parametrize("unbuffered", ["1", ""])
def test_a_closed_stdout_pipe_ends_quietly(unbuffered):
    """``vkvol info | head -c 1``: the reader leaves at once; vkvol stops without an error line and
    exits 141 (128 + SIGPIPE), as a command killed by SIGPIPE would, whether its stdout is
    line-by-line or block-buffered (then the write happens at the final flush)."""
    import os
    import subprocess
    import sys
    env = dict(os.environ, PYTHONUNBUFFERED=unbuffered)
    proc = subprocess.Popen([sys.executable, "-m", "vkvol", "info"], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            env=env)
    proc.stdout.close()  # the reader leaves before anything is written: every write hits a closed pipe
    err = proc.stderr.read().decode()
    assert proc.wait(timeout=60) == 141 and err == "", err
