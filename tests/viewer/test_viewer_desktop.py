"""`vkvol view` in a real desktop window under Xvfb: the window shows what `vkvol render` makes
of the same flags (screenshot pixels against the render's display codes), a key press
switches the render mode and the picture follows, the path tracer accumulates on the window's
event loop, q closes it with exit status 0.

Needs Debian's xvfb and xdotool, and the glfw and mss Python packages (tools/setup.sh installs
them); each one absent skips the test with a line naming it.
"""

from __future__ import annotations

import contextlib
import os
import shutil
import subprocess
import sys
import time

import numpy as np
import pytest

for _tool, _package in (("Xvfb", "xvfb"), ("xdotool", "xdotool")):
    if shutil.which(_tool) is None:
        pytest.skip(f"{_tool} is not installed (Debian package {_package})", allow_module_level=True)
pytest.importorskip("glfw", reason="glfw is not installed (pip install 'vkvol[view]')")
pytest.importorskip("rendercanvas", reason="rendercanvas is not installed (pip install 'vkvol[view]')")
mss = pytest.importorskip("mss", reason="mss is not installed (pip install mss; the test's screenshots)")
MSS = getattr(mss, "MSS", None) or mss.mss  # mss.MSS since 10.2

from vkvol.util.imageio import display_pixels, read_image  # noqa: E402

W, H = 96, 72
# The target is off the sphere's centre, so that turning about it moves the sphere in the view.
CAMERA, TARGET = (-60.0, 20.0, 30.0), (6.0, 10.0, 15.5)
SCENE = ["phantom:sphere:32", "--size", f"{W}x{H}", "--camera-pos", ",".join(map(str, CAMERA)),
         "--camera-target", ",".join(map(str, TARGET))]


def orbited(dx_px: float) -> str:
    """--camera-pos after a left drag of ``dx_px`` pixels to the right: the azimuth about the
    target (up +z) falls by 180 degrees per window width, distance and elevation kept."""
    center = np.asarray(TARGET)
    offset = np.subtract(CAMERA, center)
    r = np.linalg.norm(offset)
    az = np.arctan2(offset[1], offset[0]) - np.radians(180.0 * dx_px / W)
    el = np.arcsin(offset[2] / r)
    pos = center + r * np.array([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)])
    return ",".join(repr(float(v)) for v in pos)


@pytest.fixture
def display(tmp_path):
    """A private X server; yields its environment (DISPLAY, a runtime folder)."""
    proc = subprocess.Popen(["Xvfb", "-displayfd", "1", "-screen", "0", "320x240x24", "-nolisten", "tcp"],
                            stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
    try:
        number = proc.stdout.readline().strip()
        assert number.isdigit(), "Xvfb did not report its display"
        runtime = tmp_path / "xdg"
        runtime.mkdir(mode=0o700)
        yield {**os.environ, "DISPLAY": f":{number}", "XDG_RUNTIME_DIR": str(runtime)}
    finally:
        proc.terminate()
        proc.wait(timeout=30)


def xdotool(env, *args) -> str:
    return subprocess.run(["xdotool", *args], env=env, capture_output=True, text=True, timeout=30).stdout.strip()


def wait_for_title(env, proc, *words, timeout=90.0) -> tuple[str, str]:
    """(window id, title) once the viewer's window title holds every one of ``words``."""
    t0 = time.monotonic()
    title = ""
    while time.monotonic() - t0 < timeout:
        assert proc.poll() is None, proc.communicate()[1]
        wid = xdotool(env, "search", "--name", "^vkvol view").split()
        if wid:
            title = xdotool(env, "getwindowname", wid[0])
            if all(w in title.split() for w in words):
                return wid[0], title
        time.sleep(0.2)
    raise AssertionError(f"the window never showed {words} (last title {title!r})")


def screenshot(env, wid) -> np.ndarray:
    geometry = dict(line.split("=") for line in xdotool(env, "getwindowgeometry", "--shell", wid).splitlines())
    box = {"left": int(geometry["X"]), "top": int(geometry["Y"]), "width": W, "height": H}
    assert (int(geometry["WIDTH"]), int(geometry["HEIGHT"])) == (W, H)
    with MSS(display=env["DISPLAY"]) as grabber:
        shot = np.asarray(grabber.grab(box))  # BGRA
    return shot[..., 2::-1].astype(int)


def wait_for_picture(env, wid, ref, timeout=30.0) -> int:
    """The largest code difference between the window and ``ref``, polled until it is at most 2
    (the title changes as the frame is drawn, a moment before the X server shows it)."""
    t0 = time.monotonic()
    while True:
        diff = int(np.abs(screenshot(env, wid) - ref).max())
        if diff <= 2 or time.monotonic() - t0 > timeout:
            return diff
        time.sleep(0.2)


def expected(tmp_path, *flags) -> np.ndarray:
    """The display codes of `vkvol render` of the same scene (what the viewer presents)."""
    out = tmp_path / f"ref{len(list(tmp_path.iterdir()))}.exr"
    proc = subprocess.run([sys.executable, "-m", "vkvol.cli", "render", *SCENE, *flags, "-o", str(out)],
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    return display_pixels(read_image(out)).astype(int)


@contextlib.contextmanager
def view_window(display, tmp_path, *flags):
    """`vkvol view` of SCENE with ``flags`` in a glfw window; killed on the way out if it is
    still running (a test that passes closes it with quit_window)."""
    proc = subprocess.Popen([sys.executable, "-m", "vkvol.cli", "view", *SCENE, *flags, "--canvas", "glfw"],
                            env=display, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=tmp_path)
    try:
        yield proc
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()


def quit_window(display, wid, proc) -> None:
    """q closes the window, and the command exits 0."""
    xdotool(display, "key", "--window", wid, "q")
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 0, err


def test_vkvol_view_window_shows_the_volume_and_keys_switch_mode(display, tmp_path):
    """The window shows `vkvol render` of the same flags; m switches to MIP; a drag renders
    quarter-size frames, then the orbited view; a wheel notch zooms by 1.1 and refines when the
    wheel rests; q closes the window and the command exits 0."""
    with view_window(display, tmp_path) as proc:
        wid, _ = wait_for_title(display, proc, "dvr", "full")
        dvr = expected(tmp_path)
        assert dvr.max() > 100  # the shaded sphere is in the picture, on black
        assert wait_for_picture(display, wid, dvr) <= 2

        xdotool(display, "windowfocus", "--sync", wid)
        xdotool(display, "key", "--window", wid, "m")
        wid, _ = wait_for_title(display, proc, "mip", "full")
        mip = expected(tmp_path, "--mode", "mip")
        assert np.abs(mip - dvr).max() > 30  # the two pictures differ
        assert wait_for_picture(display, wid, mip) <= 2

        # A left drag of 48 pixels: frames at 1/4 size while the button is down, then the refined
        # frame of the orbited camera.
        xdotool(display, "mousemove", "--window", wid, "10", "36", "mousedown", "1")
        for x in range(16, 59, 6):
            xdotool(display, "mousemove", "--window", wid, str(x), "36")
        wait_for_title(display, proc, "mip", f"{W // 4}x{H // 4}", "interaction")
        xdotool(display, "mouseup", "1")
        wid, _ = wait_for_title(display, proc, "mip", "full")
        turned = expected(tmp_path, "--mode", "mip", "--camera-pos", orbited(48.0))
        assert wait_for_picture(display, wid, turned) <= 2

        # One wheel notch up: the camera 1.1 times closer to the target; the refined frame comes
        # by itself once the wheel has rested (a timer on the window's event loop).
        xdotool(display, "click", "--window", wid, "4")
        pos = np.asarray(TARGET) + (np.asarray([float(v) for v in orbited(48.0).split(",")]) - TARGET) / 1.1
        zoomed = expected(tmp_path, "--mode", "mip", "--camera-pos", ",".join(repr(float(v)) for v in pos))
        assert np.abs(zoomed - turned).max() > 30
        assert wait_for_picture(display, wid, zoomed) <= 2
        quit_window(display, wid, proc)


def test_vkvol_view_path_traces_to_the_render_by_itself(display, tmp_path):
    """`vkvol view --mode pathtrace --spp 6`: with no input the window's event loop draws batch
    after batch until the title says 6/6 spp, and the window then shows `vkvol render` of the
    same flags (the same samples)."""
    flags = ["--mode", "pathtrace", "--spp", "6"]
    with view_window(display, tmp_path, *flags) as proc:
        wid, _ = wait_for_title(display, proc, "pathtrace", "full", "6/6")
        traced = expected(tmp_path, *flags)
        assert traced.max() > 50  # the lit medium is in the picture
        assert wait_for_picture(display, wid, traced) <= 2
        quit_window(display, wid, proc)


def test_vkvol_view_without_a_display_is_one_line(tmp_path):
    """No DISPLAY: one line on stderr, exit 2, no window toolkit errors."""
    env = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY")}
    proc = subprocess.run([sys.executable, "-m", "vkvol.cli", "view", *SCENE], env=env, capture_output=True,
                          text=True, timeout=120)
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and "DISPLAY" in lines[0], proc.stderr


def test_vkvol_view_bad_volume_is_one_line(display, tmp_path):
    """A missing volume file: one line on stderr, exit 2, and no window opened."""
    proc = subprocess.run([sys.executable, "-m", "vkvol.cli", "view", str(tmp_path / "missing.nrrd"), "--canvas", "glfw"],
                          env=display, capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and "missing.nrrd" in lines[0] and "Traceback" not in proc.stderr, proc.stderr
    assert xdotool(display, "search", "--name", "^vkvol view") == ""
