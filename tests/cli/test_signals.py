"""Signals: SIGTERM and SIGHUP in the middle of writing a video clean up exactly like Ctrl-C (the
temporary beside the output is removed, nothing is left in the folder) and exit 128 + the
signal's number: 143 for SIGTERM, 129 for SIGHUP."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from vkvol.cli import video
from vkvol.cli.main import Terminated, _catch_termination, _restore_handlers


def _has(module: str) -> bool:
    try:
        __import__(module)
    except ImportError:
        return False
    return True


FORMATS = [pytest.param(".gif", marks=pytest.mark.skipif(
               not (video.oiio_writes_gif() or _has("imageio")), reason="GIF needs OpenImageIO's GIF writer or imageio")),
           pytest.param(".mp4", marks=pytest.mark.skipif(
               not (_has("imageio") and _has("imageio_ffmpeg")), reason="mp4 needs imageio and imageio-ffmpeg"))]
# Far more frames than the test waits for (about 3 ms each): the signal always finds it writing.
FRAMES = 20000


def _start(folder: Path, ext: str) -> subprocess.Popen:
    env = dict(os.environ, VKVOL_VALIDATION="0")  # signals are the subject here, not the layer
    return subprocess.Popen([sys.executable, "-m", "vkvol", "render", "phantom:sphere:16", "--size", "16x16",
                             "--turntable", str(FRAMES), "--no-progress", "-o", str(folder / f"turn{ext}")],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)


def _wait_for_temporary(proc: subprocess.Popen, folder: Path, timeout: float = 60.0) -> Path:
    """The video's hidden temporary, once frames are going into it."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        tmps = [p for p in folder.iterdir() if p.name.startswith(".turn.") and ".tmp." in p.name]
        if tmps and tmps[0].stat().st_size > 0:
            return tmps[0]
        if proc.poll() is not None:
            raise AssertionError(f"vkvol ended before writing (exit {proc.returncode}): {proc.stderr.read()}")
        time.sleep(0.02)
    proc.kill()
    raise AssertionError("no temporary video appeared")


@pytest.mark.parametrize("ext", FORMATS)
@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGHUP], ids=["SIGTERM", "SIGHUP"])
def test_signal_mid_video_cleans_up_and_exits_128_plus_signal(tmp_path, sig, ext):
    """A turntable video being written when SIGTERM / SIGHUP arrives: exit 143 / 129, one line on
    stderr naming the signal, and the folder empty (no video, no temporary)."""
    proc = _start(tmp_path, ext)
    try:
        _wait_for_temporary(proc, tmp_path)
        proc.send_signal(sig)
        _, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == 128 + sig, err
    assert err.strip().splitlines() == [f"vkvol: terminated by {signal.Signals(sig).name}"]
    assert sorted(p.name for p in tmp_path.iterdir()) == []


def test_handlers_are_restored_and_raise_terminated():
    """main() installs its handlers only while a command runs: a signal then raises Terminated (a
    KeyboardInterrupt, so Ctrl-C's clean-up runs), and afterwards the previous handlers are back."""
    before = signal.getsignal(signal.SIGTERM)
    previous = _catch_termination()
    try:
        with pytest.raises(Terminated) as info:
            os.kill(os.getpid(), signal.SIGTERM)
            time.sleep(1)  # the handler runs at the next bytecode boundary
        assert isinstance(info.value, KeyboardInterrupt) and info.value.signum == signal.SIGTERM
        # a second signal during the clean-up is ignored, not raised in the middle of it
        assert signal.getsignal(signal.SIGTERM) == signal.SIG_IGN
    finally:
        _restore_handlers(previous)
    assert signal.getsignal(signal.SIGTERM) == before
