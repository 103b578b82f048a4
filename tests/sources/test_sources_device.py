"""Device choice (issue 16 part 5): --device N / VKVOL_DEVICE pick the Vulkan device by the
index `vkvol info` lists, so that each worker of a multi-GPU node can own one."""

from __future__ import annotations

import os
import subprocess
import sys

import numpy as np
import pytest

from vkvol.util.imageio import read_image


def _cli(*args, **env):
    e = {k: v for k, v in os.environ.items() if k != "VKVOL_DEVICE"}
    e.update(env)
    return subprocess.run([sys.executable, "-m", "vkvol.cli", *map(str, args)], capture_output=True, text=True,
                          timeout=300, env=e)


def test_info_lists_every_device_by_index_and_marks_the_one_used():
    """`vkvol info` prints one `N: name (type)` line per device, the used one marked, and
    `--device 0` describes device 0."""
    proc = _cli("info", "--device", "0")
    assert proc.returncode == 0, proc.stderr
    lines = [line for line in proc.stdout.splitlines() if line.startswith(("devices:", " " * 19))]
    assert lines and lines[0].split()[1] == "0:" and lines[0].endswith("<- used")
    assert proc.stdout.splitlines()[0].startswith("device:")


def test_device_flag_and_variable_render_on_the_chosen_device(tmp_path):
    """--device 0 and VKVOL_DEVICE=0 render the default scene's pixels exactly; an index past
    the last device, by flag or variable, and a name matching none, exit 2 with one line and
    write no file."""
    base = ["render", "phantom:sphere:24", "--size", "32x24"]
    plain = _cli(*base, "-o", tmp_path / "plain.png")
    flag = _cli(*base, "-o", tmp_path / "flag.png", "--device", "0")
    var = _cli(*base, "-o", tmp_path / "var.png", VKVOL_DEVICE="0")
    for proc in (plain, flag, var):
        assert proc.returncode == 0, proc.stderr
    want = read_image(tmp_path / "plain.png")
    for name in ("flag.png", "var.png"):
        np.testing.assert_array_equal(read_image(tmp_path / name), want)
    for proc in (_cli(*base, "-o", tmp_path / "bad.png", "--device", "99"),
                 _cli(*base, "-o", tmp_path / "bad.png", VKVOL_DEVICE="99"),
                 _cli(*base, "-o", tmp_path / "bad.png", "--device", "no-such-gpu")):
        assert proc.returncode == 2 and len(proc.stderr.strip().splitlines()) == 1, proc.stderr
        assert "--device / VKVOL_DEVICE" in proc.stderr and "Traceback" not in proc.stderr
    assert not (tmp_path / "bad.png").exists()


def test_renderer_device_keyword_overrides_the_variable(monkeypatch):
    """Renderer(device=...) wins over VKVOL_DEVICE (a worker pins its own device)."""
    import vkvol
    monkeypatch.setenv("VKVOL_DEVICE", "no-such-gpu")
    with pytest.raises(vkvol.DeviceError, match="matches no device"):
        vkvol.Renderer(validation=False)
    with vkvol.Renderer(validation=False, device="0") as r:
        assert r.ctx.device_index == 0 and r.ctx.device_name == r.ctx.devices[0][0]
