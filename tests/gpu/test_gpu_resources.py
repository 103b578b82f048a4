"""vkvol.gpu on its own: resource ids, pipeline counting, device-local buffers filled through
staging or inside the frame's command buffer, and the one-shot pass helper. Every test runs with
the validation layer on, which turns any validation error into a DeviceError at the next submit,
and ends by checking that closing the context leaves nothing alive and nothing reported."""

from __future__ import annotations

import numpy as np
import pytest

from vkvol.contract import layout
from vkvol.rendering import reference
from vkvol.classify.skipping import decode_ordered, ordered_init

gpu = pytest.importorskip("vkvol.gpu")


@pytest.fixture
def ctx():
    c = gpu.Context(validation=True)
    yield c
    c.close()  # destroys what a failing test left; the layer reports leaks at vkDestroyDevice
    assert not c.live_counts()
    assert not [m for level, m in c.messages if level in ("error", "warning")]


@pytest.fixture
def submitter(ctx):
    s = gpu.Submitter(ctx)
    yield s
    s.destroy()


def _volume(ctx, submitter, data: np.ndarray):
    """An r32f 3D image holding ``data`` (z, y, x) and a sampler for it."""
    image = gpu.Image(ctx, data.shape[::-1], "r32f", gpu.SAMPLED, view="3d")
    image.upload(submitter, [data])
    return image, gpu.Sampler(ctx, linear=False)


def _brick_params(dims_xyz) -> tuple[np.ndarray, tuple[int, int, int]]:
    grid = tuple(-(-d // layout.BRICK_SIZE) for d in dims_xyz)
    params = layout.BRICK_PARAMS.zeros()
    params["dims"][:3] = dims_xyz
    params["grid"][:3] = grid
    return params, grid


def _groups(grid):
    return [(g + 3) // 4 for g in grid]  # brick_minmax.comp: local size 4x4x4


def test_uids_are_unique_per_context_in_creation_order_and_never_reused(ctx):
    """Resource.uid is set at registration, grows with creation order, and a resource made after
    another was destroyed never gets its uid back (so it can key a cache)."""
    usage = gpu.buffer_usage("storage")
    first = [gpu.Buffer(ctx, 16, usage) for _ in range(3)]
    uids = [b.uid for b in first]
    assert uids == sorted(uids) and len(set(uids)) == 3 and min(uids) >= 0
    for b in first:
        b.destroy()
        b.destroy()  # idempotent
    second = [gpu.Buffer(ctx, 16, usage), gpu.Sampler(ctx)]
    assert min(r.uid for r in second) > max(uids)
    assert not hasattr(second[0], "_order")
    for r in second:
        r.destroy()


def test_pipeline_count_counts_specialization_variants(ctx):
    """Program.pipeline_count() is the number of distinct constant sets asked for; the context's
    live "pipeline" count follows, and destroying the program returns both."""
    program = gpu.Program(ctx, layout.PROBE, "fetch_probe.spv")
    x, y = layout.spec_id("LOCAL_SIZE_X"), layout.spec_id("LOCAL_SIZE_Y")
    assert program.pipeline_count() == 0
    a = program.pipeline({x: 8, y: 8})
    assert program.pipeline({y: 8, x: 8}) == a  # same constants, any order: one pipeline
    assert program.pipeline_count() == 1
    program.pipeline({x: 4, y: 4})
    assert program.pipeline_count() == 2
    assert ctx.live_counts()["pipeline"] == 2
    program.destroy()
    program.destroy()
    assert program.pipeline_count() == 0 and "pipeline" not in ctx.live_counts()


def test_limits_are_plain_numbers(ctx):
    """The device limits callers need come as ints (and tuples of ints), not a cffi struct."""
    assert isinstance(ctx.max_compute_workgroup_invocations, int)
    size = ctx.max_compute_workgroup_size
    assert isinstance(size, tuple) and len(size) == 3 and all(isinstance(v, int) and v >= 1 for v in size)
    assert len(ctx.max_compute_workgroup_count) == 3
    assert ctx.max_image_dimension_3d >= 256 and ctx.max_image_dimension_2d >= 4096
    assert ctx.max_storage_buffer_range >= 2**27 and ctx.max_uniform_buffer_range >= 16384
    assert ctx.timestamp_period_ns > 0
    assert not hasattr(ctx, "limits")


def test_device_buffer_upload_download_round_trip(ctx, submitter):
    """A device-local buffer takes bytes through staging (also at an offset) and gives back
    exactly those bytes; its size rounds up to whole words; write/read refuse it with a message
    naming what to use; the staging buffers are gone afterwards."""
    base = ctx.live_counts()
    buf = gpu.Buffer(ctx, 1001, gpu.buffer_usage("storage"), location="device")
    assert buf.size == 1004 and buf.location == "device"
    data = np.random.default_rng(0).integers(0, 256, 1001, dtype=np.uint8)
    buf.upload(submitter, data)
    buf.upload(submitter, b"\x01\x02\x03\x04", offset=8)
    want = data.copy()
    want[8:12] = (1, 2, 3, 4)
    np.testing.assert_array_equal(buf.download(submitter, np.uint8, 1001), want)
    with pytest.raises(TypeError, match="device-local.*upload"):
        buf.write(b"1234")
    with pytest.raises(TypeError, match="device-local.*download"):
        buf.read()
    with pytest.raises(ValueError, match="past the end"):
        buf.upload(submitter, bytes(1008))
    host = gpu.Buffer(ctx, 8, gpu.buffer_usage("storage"))
    with pytest.raises(TypeError, match="device-local"):
        host.upload(submitter, b"12345678")
    host.destroy()
    buf.destroy()
    assert ctx.live_counts() == base


def test_shader_reads_parameters_from_an_uploaded_device_buffer(ctx, submitter):
    """brick_minmax reads its parameters from a device-local buffer filled by upload(): the
    brick ranges equal numpy's exactly."""
    data = np.random.default_rng(1).normal(size=(9, 13, 20)).astype(np.float32)
    image, sampler = _volume(ctx, submitter, data)
    params, grid = _brick_params(data.shape[::-1])
    pbuf = gpu.Buffer(ctx, params.nbytes, gpu.buffer_usage("storage"), location="device")
    program = gpu.Program(ctx, layout.BRICK_MINMAX, "brick_minmax.spv")
    try:
        pbuf.upload(submitter, params)
        out = gpu.run_once(submitter, program, {}, {
            "BM_PARAMS": (pbuf,), "BM_VOLUME": (image, sampler),
            "BM_OUT": ordered_init((grid[2], grid[1], grid[0]))}, _groups(grid), read=["BM_OUT"])
        np.testing.assert_array_equal(decode_ordered(out["BM_OUT"]), reference.brick_ranges(data))
    finally:
        for r in (program, pbuf, sampler, image):
            r.destroy()


def test_updates_are_written_in_the_frames_own_command_buffer(ctx, submitter):
    """run_to_host(updates=[(buffer, bytes)]) writes the bytes before the dispatch reads them, in
    the same submission: a parameter buffer holding an empty grid (the shader writes nothing)
    is rewritten per frame to the real grid, then to the empty one again."""
    data = np.random.default_rng(2).random((8, 17, 11)).astype(np.float32)
    image, sampler = _volume(ctx, submitter, data)
    params, grid = _brick_params(data.shape[::-1])
    empty = layout.BRICK_PARAMS.zeros()
    n = grid[0] * grid[1] * grid[2]
    pbuf = gpu.Buffer(ctx, params.nbytes, gpu.buffer_usage("storage"), location="device")
    out = gpu.Buffer(ctx, 8 * n, gpu.buffer_usage("storage"))
    program = gpu.Program(ctx, layout.BRICK_MINMAX, "brick_minmax.spv")
    dset = gpu.DescriptorSet(program)
    try:
        pbuf.upload(submitter, empty)
        dset.update({"BM_PARAMS": (pbuf,), "BM_VOLUME": (image, sampler), "BM_OUT": (out,)})
        want = reference.brick_ranges(data)

        def frame(p) -> np.ndarray:
            out.write(ordered_init(want.shape[:-1]))
            gpu.run_to_host(submitter, program.pipeline({}), dset, _groups(grid), images=[], buffers=[out],
                            updates=[(pbuf, p.tobytes()[:-2])])  # odd length: padded to words
            return out.read(np.uint32, 2 * n).reshape(want.shape)

        np.testing.assert_array_equal(decode_ordered(frame(params)), want)
        assert np.array_equal(frame(empty), ordered_init(want.shape[:-1]))  # untouched
        np.testing.assert_array_equal(decode_ordered(frame(params)), want)
        with pytest.raises(ValueError, match="at most 65536"):
            gpu.run_to_host(submitter, program.pipeline({}), dset, (1, 1, 1), images=[],
                            updates=[(pbuf, bytes(65540))])
    finally:
        for r in (dset, program, out, pbuf, sampler, image):
            r.destroy()


def test_run_once_matches_numpy_and_frees_its_temporaries(ctx, submitter, monkeypatch):
    """gpu.run_once with raw parameter bytes and a numpy output: the brick ranges equal numpy's,
    the output keeps its dtype and shape, bytes come back as bytes, and the live counts return to
    what they were: after a normal call, after a call whose submission raises, and after a call
    refused for reading a binding that is not a temporary."""
    data = np.random.default_rng(3).normal(size=(10, 9, 17)).astype(np.float32)
    image, sampler = _volume(ctx, submitter, data)
    params, grid = _brick_params(data.shape[::-1])
    program = gpu.Program(ctx, layout.BRICK_MINMAX, "brick_minmax.spv")
    program.pipeline({})  # the cached pipeline is the program's, not a temporary
    timestamps = gpu.Timestamps(ctx, 2)
    shape = (grid[2], grid[1], grid[0], 2)
    bindings = {"BM_PARAMS": params.tobytes(), "BM_VOLUME": (image, sampler),
                "BM_OUT": ordered_init(shape[:-1])}
    base = ctx.live_counts()
    try:
        got = gpu.run_once(submitter, program, {}, bindings, _groups(grid), read=["BM_OUT", "BM_PARAMS"],
                           timestamps=timestamps)
        assert got["BM_OUT"].dtype == np.uint32 and got["BM_OUT"].shape == shape
        np.testing.assert_array_equal(decode_ordered(got["BM_OUT"]), reference.brick_ranges(data))
        assert got["BM_PARAMS"] == params.tobytes()
        t = timestamps.read_ns()
        assert t[1] >= t[0]
        assert ctx.live_counts() == base

        def fail(*args, **kwargs):
            raise RuntimeError("submission failed")

        monkeypatch.setattr(gpu.frame, "run_to_host", fail)
        with pytest.raises(RuntimeError, match="submission failed"):
            gpu.run_once(submitter, program, {}, bindings, _groups(grid), read=["BM_OUT"])
        assert ctx.live_counts() == base
        monkeypatch.undo()
        with pytest.raises(ValueError, match="BM_VOLUME.*not temporary"):
            gpu.run_once(submitter, program, {}, bindings, _groups(grid), read=["BM_VOLUME"])
        with pytest.raises(TypeError, match="BM_VOLUME is an image"):
            gpu.run_once(submitter, program, {}, {**bindings, "BM_VOLUME": b"1234"}, _groups(grid))
        assert ctx.live_counts() == base
    finally:
        for r in (timestamps, program, sampler, image):
            r.destroy()
