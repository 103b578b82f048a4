"""Vulkan faults: running out of device memory (for real, by asking for more than the heap, and
injected at every allocation of a render) and losing the device (injected at a submission).

Contract (the Renderer's docstring): each gives one DeviceError line; out of memory frees what the
failed call allocated (live object counts back to what they were) and leaves the renderer usable,
the next render giving the same image as before; a lost device frees everything and closes the
renderer, whose later calls raise VkvolError. The CLI prints one line and exits 2. Faults are
injected through ``Context.faults`` (``VKVOL_FAULT`` for a subprocess), which raises the binding's
own VkErrorOutOfDeviceMemory / VkErrorDeviceLost where vkAllocateMemory / vkQueueSubmit would
return it.
"""

from __future__ import annotations

import os
import subprocess
import sys

import numpy as np
import pytest

import vkvol
from vkvol.errors import DeviceError, VkvolError
from vkvol.scene.framing import default_camera
from vkvol.scene.settings import Environment

SIZE = (8, 8)


def _scene():
    """Settings that use every resource a frame can allocate: precomputed gradients, empty-space
    skipping (bricks), an environment (cube maps) and AOVs (three outputs)."""
    from vkvol.lighting.envload import load_environment
    env = Environment(load_environment("sky", size=8), intensity=0.5)
    return dict(size=SIZE, gradient="precomputed16", env=env, aov=True)


def _volume(seed: int):
    return vkvol.Volume(np.random.default_rng(seed).random((6, 7, 8)).astype(np.float32))


def _clean(r) -> None:
    errors = [m for level, m in r.ctx.messages if level == "error"]
    assert not errors, errors[0]


@pytest.fixture
def fresh():
    r = vkvol.Renderer(validation=True)
    yield r
    _clean(r)
    r.close()


def test_volume_beyond_the_budget_is_refused_before_allocating(fresh):
    """A 1024^3 uint16 volume (2 GiB, a broadcast view holding no memory) is over the share of the
    heap one volume may use on a 2 GiB device: one VkvolError naming the budget, nothing
    allocated, and the renderer renders on."""
    r = fresh
    small = vkvol.phantom("sphere", 8)
    want = r.render(small, size=SIZE).rgba
    heap = r.ctx.device_local_heap_bytes()
    side = 1024 if heap < 2 * 1024**3 * 1.1 else int(np.ceil((heap / 2) ** (1 / 3))) + 1
    if side > r.ctx.max_image_dimension_3d:
        pytest.skip("this device's heap is too large for a volume within its 3D image limit")
    huge = vkvol.Volume(np.broadcast_to(np.zeros((1, 1, 1), np.uint16), (side, side, side)))
    before = r.live_counts()
    with pytest.raises(VkvolError, match=r"volume needs \d+ MiB of device memory, over the \d+ MiB"):
        r.render(huge, size=SIZE)
    assert r.live_counts() == before
    assert np.array_equal(r.render(small, size=SIZE).rgba, want)


def test_image_beyond_the_heap_is_refused_and_the_renderer_renders_on(fresh):
    """A 16384 x 16384 RGBA32F output (4 GiB) is more than a 2 GiB heap: one DeviceError, asked of
    the driver never (no validation message, not even the resource-size warning); the previous
    output was released, and the next render at the old size restores the same objects and
    image."""
    r = fresh
    vol = vkvol.phantom("sphere", 8)
    want = r.render(vol, size=SIZE).rgba
    before = r.live_counts()
    if 16384 * 16384 * 16 <= r.ctx.device_local_heap_bytes():
        pytest.skip("this device's heap holds a 16384^2 RGBA32F image")
    with pytest.raises(DeviceError, match="out of memory on .*more than its whole"):
        r.render(vol, size=(16384, 16384))
    assert not r.ctx.messages
    assert all(r.live_counts().get(k, 0) <= n for k, n in before.items())
    assert np.array_equal(r.render(vol, size=SIZE).rgba, want)
    assert r.live_counts() == before


def test_out_of_memory_at_every_allocation_of_a_first_render(fresh):
    """Out of device memory injected at the 1st, 2nd, ... allocation of a new volume's first
    render (value image, its staging buffer, gradient image, pass temporaries, brick grid):
    each gives one DeviceError, and once the volume is released the live objects are exactly
    those before; the renderer keeps rendering the warm volume unchanged, and when no allocation
    is left to fail the new volume renders as it does without faults."""
    r = fresh
    scene = _scene()
    warm, new = _volume(0), _volume(1)
    warm_cam, new_cam = default_camera(warm, azimuth=30), default_camera(new, azimuth=30)
    want_new = r.render(new, new_cam, **scene).rgba
    r.release(new)
    want_warm = r.render(warm, warm_cam, **scene).rgba
    base = r.live_counts()
    failures = 0
    for n in range(1, 40):
        r.ctx.faults.arm("alloc", n)
        try:
            got = r.render(new, new_cam, **scene).rgba
        except DeviceError as exc:
            assert str(exc).startswith("out of memory on ") and "\n" not in str(exc)
            failures += 1
            r.release(new)
            assert r.live_counts() == base, f"allocation {n}"
            assert np.array_equal(r.render(warm, warm_cam, **scene).rgba, want_warm), f"allocation {n}"
            continue
        assert r.ctx.faults.armed  # the render allocated fewer than n times: nothing fired
        r.ctx.faults.disarm()
        break
    assert failures >= 5, "the sweep met fewer allocation points than a first render makes"
    assert np.array_equal(got, want_new)
    _clean(r)


@pytest.mark.parametrize("nth", [1, 2], ids=["image", "readback buffer"])
def test_out_of_memory_making_an_output(fresh, nth):
    """The first render with AOVs makes two more outputs (image + readback buffer each); out of
    memory at the image or at its buffer: one DeviceError, the objects alive are those before,
    and the same render then works."""
    r = fresh
    vol = vkvol.phantom("sphere", 8)
    r.render(vol, size=SIZE)
    base = r.live_counts()
    r.ctx.faults.arm("alloc", nth)
    with pytest.raises(DeviceError, match="out of memory"):
        r.render(vol, size=SIZE, aov=True)
    assert r.live_counts() == base
    result = r.render(vol, size=SIZE, aov=True)
    assert set(result.aov) == {"N", "P", "Z", "A"}


def test_out_of_memory_resizing_the_output(fresh):
    """Out of memory making a larger output: the old output is already released (its memory was
    given back first); the next render at the old size has the same objects and image again."""
    r = fresh
    vol = vkvol.phantom("sphere", 8)
    want = r.render(vol, size=SIZE).rgba
    base = r.live_counts()
    r.ctx.faults.arm("alloc", 1)
    with pytest.raises(DeviceError, match="out of memory"):
        r.render(vol, size=(12, 12))
    assert all(r.live_counts().get(k, 0) <= n for k, n in base.items())
    assert np.array_equal(r.render(vol, size=SIZE).rgba, want)
    assert r.live_counts() == base


@pytest.mark.parametrize("when", ["upload", "frame"])
def test_lost_device_frees_everything_and_closes(when):
    """VK_ERROR_DEVICE_LOST at a submission (a new volume's upload, or a frame of a resident one):
    one DeviceError saying the device was lost and the renderer closed; every object is
    destroyed (live counts empty) with validation clean; later calls raise VkvolError; a new
    Renderer renders the same image as before."""
    vol = vkvol.phantom("sphere", 8)
    r = vkvol.Renderer(validation=True)
    try:
        want = r.render(vol, size=SIZE).rgba
        target = vol if when == "frame" else _volume(2)
        r.ctx.faults.arm("submit", 1)
        with pytest.raises(DeviceError, match="device .*was lost.*this Renderer has closed") as info:
            r.render(target, size=SIZE)
        assert "\n" not in str(info.value)
        assert r.ctx.closed and r.live_counts() == {}
        _clean(r)
        with pytest.raises(VkvolError, match="closed when its Vulkan device was lost"):
            r.render(vol, size=SIZE)
        r.close()  # idempotent
    finally:
        r.close()
    with vkvol.Renderer(validation=True) as again:
        assert np.array_equal(again.render(vol, size=SIZE).rgba, want)


def test_fault_spec_in_the_environment(monkeypatch):
    """VKVOL_FAULT arms faults when a context is made, counted from its creation; a malformed one
    is refused in one line."""
    from vkvol import gpu
    monkeypatch.setenv("VKVOL_FAULT", "alloc:1")
    with gpu.Context(validation=True) as ctx:
        with pytest.raises(DeviceError, match="out of memory"):
            gpu.Buffer(ctx, 64, gpu.buffer_usage("storage"))
        assert not ctx.live_counts()
        gpu.Buffer(ctx, 64, gpu.buffer_usage("storage")).destroy()  # fired once
    monkeypatch.setenv("VKVOL_FAULT", "oom")
    with pytest.raises(DeviceError, match="VKVOL_FAULT='oom': expected EVENT:N"):
        gpu.Context(validation=True)


def _events_of_a_new_renderer() -> dict:
    with vkvol.Renderer(validation=True) as r:
        return dict(r.ctx.faults.counts)


@pytest.mark.parametrize("event", ["alloc", "submit"])
def test_cli_fault_prints_one_line_and_exits_2(tmp_path, event):
    """``vkvol render`` with the first allocation / submission after the renderer's own set-up
    failing (the volume's upload): exit 2, one line on stderr, no output file."""
    nth = _events_of_a_new_renderer()[event] + 1
    env = dict(os.environ, VKVOL_FAULT=f"{event}:{nth}")
    out = tmp_path / "f.png"
    proc = subprocess.run([sys.executable, "-m", "vkvol", "render", "phantom:sphere:16", "--size", "16x16",
                           "-o", str(out)], capture_output=True, text=True, env=env, timeout=120)
    assert proc.returncode == 2, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("vkvol: error: "), proc.stderr
    assert ("out of memory" if event == "alloc" else "was lost") in lines[0]
    assert list(tmp_path.iterdir()) == []
