"""Object lifetimes: every Vulkan object has one owner; nothing grows over many frames; closing
leaves the validation layer nothing to report."""

from __future__ import annotations

import resource

import numpy as np

import vkvol
from vkvol.scene.framing import default_camera


def _rss_mib() -> float:
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * resource.getpagesize() / 2**20


def test_200_frames_do_not_grow_memory_or_objects():
    """200 frames in one process with changing cameras, transfer functions, modes and sizes: after
    a warm-up that has met every configuration, the count of live Vulkan objects stays the same
    and the process's resident memory grows by less than 20 MiB; closing the renderer destroys
    everything with no validation message (the layer reports leaked objects at vkDestroyDevice)."""
    vol = vkvol.phantom("marschner-lobb", 12)
    tfs = [vkvol.TransferFunction.preset(n) for n in ("iso-like", "grayscale", "hot", "default")]
    configs = [dict(gradient="none"), dict(gradient="central"), dict(gradient="precomputed"),
               dict(mode="mip", gradient="none"), dict(mode="iso", iso=[vkvol.Iso(0.5)], gradient="forward")]
    r = vkvol.Renderer(validation=True)

    def frame(i):
        cam = default_camera(vol, azimuth=7.0 * i, elevation=10 + i % 30)
        size = (16, 12) if i % 2 else (12, 16)
        r.render(vol, cam, tfs[i % len(tfs)], size=size, **configs[i % len(configs)])

    try:
        for i in range(40):
            frame(i)
        counts = r.live_counts()
        rss = _rss_mib()
        for i in range(40, 200):
            frame(i)
            assert r.live_counts() == counts, f"frame {i}"
        grown = _rss_mib() - rss
        assert grown < 20, f"resident memory grew {grown:.1f} MiB over 160 frames"
    finally:
        r.close()
    assert r.ctx.closed and not r.ctx.live_counts()
    assert not [m for level, m in r.ctx.messages if level in ("error", "warning")]


def test_release_and_garbage_collection_free_volume_images():
    """release() frees a volume's images at once; dropping the Volume frees them too."""
    import gc
    with vkvol.Renderer(validation=True) as r:
        base = r.live_counts().get("image", 0)
        a = vkvol.Volume(np.random.default_rng(0).random((6, 7, 8)).astype(np.float32))
        r.render(a, size=(8, 8), gradient="precomputed16")
        assert r.live_counts()["image"] == base + 2 + 1  # value + gradient images, + output
        r.release(a)
        assert r.live_counts()["image"] == base + 1
        b = vkvol.Volume(np.ones((4, 4, 4), np.float32))
        r.render(b, size=(8, 8), gradient="none")
        assert r.live_counts()["image"] == base + 2
        del b
        gc.collect()
        assert r.live_counts()["image"] == base + 1


def test_close_is_idempotent_and_with_closes():
    """A renderer closes once; close() again and leaving ``with`` again do nothing."""
    with vkvol.Renderer(validation=True) as r:
        r.render(vkvol.phantom("sphere", 8), size=(8, 8))
    assert r.ctx.closed
    r.close()
    r.close()


def test_dropped_gpu_objects_are_released_and_counted():
    """Create and drop every kind of gpu object many times without destroying them: the safety
    net (``__del__``) releases each once, ``Context.live_counts()`` returns to the same counts
    after every cycle, and the validation layer reports nothing when the device is destroyed."""
    import gc
    from vkvol import gpu
    from vkvol.contract import layout
    ctx = gpu.Context(validation=True)
    try:
        submitter = gpu.Submitter(ctx)
        base = ctx.live_counts()
        for i in range(20):
            program = gpu.Program(ctx, layout.PROBE, "fetch_probe.spv")
            program.pipeline({layout.spec_id("LOCAL_SIZE_X"): 4 + i % 2, layout.spec_id("LOCAL_SIZE_Y"): 4})
            dset = gpu.DescriptorSet(program)
            host = gpu.Buffer(ctx, 64, gpu.buffer_usage("storage"))
            device = gpu.Buffer(ctx, 64, gpu.buffer_usage("storage"), location="device")
            device.upload(submitter, bytes(range(64)))
            image = gpu.Image(ctx, (2, 2, 2), "r8", gpu.SAMPLED, view="3d")
            sampler = gpu.Sampler(ctx)
            timestamps = gpu.Timestamps(ctx, 2)
            assert ctx.live_counts()["pipeline"] == base.get("pipeline", 0) + 1
            del program, dset, host, device, image, sampler, timestamps
            gc.collect()
            assert ctx.live_counts() == base, f"cycle {i}"
        submitter.destroy()
        assert not ctx.live_counts()
    finally:
        ctx.close()
    assert not [m for level, m in ctx.messages if level in ("error", "warning")]
