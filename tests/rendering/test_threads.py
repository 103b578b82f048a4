"""Threads: a Renderer shared between threads serializes its calls; a Renderer per thread renders
concurrently; either way every image equals the one a single thread renders, and the validation
layer reports nothing."""

from __future__ import annotations

import gc
import threading

import numpy as np
import pytest

import vkvol
from vkvol.scene.framing import default_camera

RENDERS = 50  # per thread
SIZE = (16, 16)
GRADIENTS = ("central", "precomputed", "none", "forward")


def _volumes():
    return [vkvol.phantom("sphere", 12), vkvol.phantom("marschner-lobb", 10)]


def _job(i: int, volumes):
    """Render number ``i`` of a thread's sequence: the volume, camera and gradient mode vary; every
    tenth render uses a fresh copy of a volume (an upload and a release, the issue's second crash)."""
    vol = volumes[i % len(volumes)]
    fresh = i % 10 == 9
    if fresh:
        vol = vkvol.Volume(vol.data.copy(), spacing=vol.spacing, origin=vol.origin)
    cam = default_camera(vol, azimuth=7.0 * i, elevation=15.0)
    return vol, cam, dict(size=SIZE, gradient=GRADIENTS[i % len(GRADIENTS)]), fresh


def _render_sequence(r, volumes) -> list[np.ndarray]:
    out = []
    for i in range(RENDERS):
        vol, cam, opts, fresh = _job(i, volumes)
        out.append(r.render(vol, cam, **opts).rgba)
        if fresh:
            r.release(vol)
    return out


@pytest.fixture(scope="module")
def serial():
    """The images of one thread's sequence, rendered by one thread alone."""
    with vkvol.Renderer(validation=True) as r:
        return _render_sequence(r, _volumes())


def _run_threads(renderers, volumes) -> list[list[np.ndarray]]:
    """Run the sequence in one thread per entry of ``renderers`` (started together)."""
    results = [None] * len(renderers)
    errors = []
    start = threading.Barrier(len(renderers))

    def work(k):
        try:
            start.wait()
            results[k] = _render_sequence(renderers[k], volumes)
        except BaseException as exc:  # reported by the main thread
            errors.append(exc)

    threads = [threading.Thread(target=work, args=(k,)) for k in range(len(renderers))]
    for t in threads:
        t.start()
    for t in threads:
        t.join(timeout=300)
    assert not any(t.is_alive() for t in threads), "a render thread hung"
    assert not errors, f"a render thread raised: {errors[0]!r}"
    return results


def _check(results, serial):
    for k, images in enumerate(results):
        assert len(images) == RENDERS
        for i, (got, want) in enumerate(zip(images, serial)):
            assert np.array_equal(got, want), f"thread {k}, render {i} differs from the serial image"


def _close_clean(r):
    messages = list(r.ctx.messages)
    r.close()  # raises DeviceError if the layer reported an error, leaked objects included
    assert not [m for level, m in messages if level == "error"]


def test_shared_renderer_serializes_threads(serial):
    """Two threads x 50 renders on one Renderer (shared volumes, and fresh volumes uploaded and
    released by both threads at once): no crash, every image equals the serial one, the live
    objects afterwards are those of one thread's work, and validation is clean."""
    volumes = _volumes()
    r = vkvol.Renderer(validation=True)
    try:
        _check(_run_threads([r, r], volumes), serial)
        assert r.live_counts()["image"] > 0
    finally:
        _close_clean(r)
    assert not r.live_counts()


def test_renderer_per_thread_renders_concurrently(serial):
    """Two threads, each with its own Renderer, over the same Volume objects: every image equals
    the serial one and both close with validation clean."""
    volumes = _volumes()
    renderers = [vkvol.Renderer(validation=True) for _ in range(2)]
    try:
        _check(_run_threads(renderers, volumes), serial)
    finally:
        for r in renderers:
            _close_clean(r)


def test_validation_messages_reach_their_own_context():
    """The binding keeps one debug callback per process (the last messenger created used to get
    every context's messages); each context still gets its own: an invalid call on the first of
    two validated contexts is reported to the first only (a sampler whose maxLod is below its
    minLod breaks VUID-VkSamplerCreateInfo-maxLod-01973)."""
    from vkvol import gpu
    a = gpu.Context(validation=True)
    b = gpu.Context(validation=True)
    try:
        gpu.Sampler(a, max_lod=-1.0).destroy()
        assert any("maxLod-01973" in m for _, m in a.messages), a.messages
        assert not b.messages
        a.messages.clear()
    finally:
        b.close()
        a.close()


def test_volume_collected_while_another_thread_renders_is_freed_later():
    """A Volume's finalizer runs in whichever thread collects it; while another thread is inside
    the renderer it does not wait for the lock (which could deadlock) but leaves the images to the
    renderer's next call, which frees them."""
    with vkvol.Renderer(validation=True) as r:
        vol = vkvol.Volume(np.ones((4, 4, 4), np.float32))
        r.render(vol, size=(8, 8), gradient="none")
        images = r.live_counts()["image"]
        inside, leave = threading.Event(), threading.Event()

        def hold():
            with r.lock:  # stands for a long render in another thread
                inside.set()
                leave.wait(30)

        t = threading.Thread(target=hold)
        t.start()
        try:
            assert inside.wait(30)
            del vol
            gc.collect()
            assert len(r.resident.pending) == 1 and r.ctx.live_counts()["image"] == images
        finally:
            leave.set()
            t.join(30)
        assert r.live_counts()["image"] == images - 1  # any call frees what was left
