"""Recording whole compute passes: dispatch, then copy results out, with one barrier per hazard.

:func:`run_once` is the one-shot pass (temporary buffers and descriptor set made, used, read and
destroyed); :func:`run_to_host` and :func:`run_to_image` record a pass over resources the caller
keeps.
"""

from __future__ import annotations

import numpy as np
import vulkan as vk

from ..contract.descriptors import Kind
from .commands import Submitter, Timestamps, buffer_barrier, memory_barrier
from .context import Resource
from .image import Image
from .memory import Buffer, byte_view
from .pipeline import DescriptorSet, Program, dispatch

_COMPUTE = vk.VK_PIPELINE_STAGE_COMPUTE_SHADER_BIT
_TRANSFER = vk.VK_PIPELINE_STAGE_TRANSFER_BIT
_HOST = vk.VK_PIPELINE_STAGE_HOST_BIT
_GENERAL = vk.VK_IMAGE_LAYOUT_GENERAL


def _timed_dispatch(cmd, pipeline, dset: DescriptorSet, groups, timestamps: Timestamps | None) -> None:
    """Bind the set and dispatch, between timestamps 0 and 1 when a query pool is given."""
    dset.bind(cmd)
    if timestamps is not None:
        timestamps.write(cmd, 0)
    dispatch(cmd, pipeline, groups)
    if timestamps is not None:
        timestamps.write(cmd, 1)


def _record_updates(cmd, updates) -> None:
    """Write each ``(device buffer, bytes)`` with vkCmdUpdateBuffer, ahead of the dispatch."""
    if not updates:
        return
    # The previous frame's shader reads of these buffers finished before its fence was waited on.
    for buffer, data in updates:
        buffer.record_update(cmd, data)
    # transfer write (the updates) -> compute shader read, storage or uniform
    memory_barrier(cmd, vk.VK_ACCESS_TRANSFER_WRITE_BIT,
                   vk.VK_ACCESS_SHADER_READ_BIT | vk.VK_ACCESS_UNIFORM_READ_BIT, _TRANSFER, _COMPUTE)


def _buffers_to_host(cmd, buffers) -> None:
    for buffer in buffers:
        # shader write (results, atomic counters) -> host read after the fence
        buffer_barrier(cmd, buffer.handle, buffer.size, vk.VK_ACCESS_SHADER_WRITE_BIT, vk.VK_ACCESS_HOST_READ_BIT,
                       _COMPUTE, _HOST)


def run_to_host(submitter: Submitter, pipeline, dset: DescriptorSet, groups, *,
                images: list[tuple[Image, Buffer]], buffers: list[Buffer] = (),
                timestamps: Timestamps | None = None, clear=None,
                updates: list[tuple[Buffer, bytes]] = ()) -> None:
    """Dispatch once; copy each storage image into its readback buffer; make the results and
    the shader-written ``buffers`` visible to the host. Blocks until done. With ``clear`` (an
    RGBA colour) the images are filled with it first, for a dispatch that writes only part.

    ``updates`` lists ``(buffer, data)`` pairs of device-local buffers and small data (at most
    65536 bytes each, zero-padded to whole words) written in this same command buffer before the
    dispatch: per-frame parameters without a submission of their own.
    """
    with submitter.record() as cmd:
        if timestamps is not None:
            timestamps.reset(cmd)
        _record_updates(cmd, updates)
        for image, _ in images:
            image.layout = vk.VK_IMAGE_LAYOUT_UNDEFINED  # the previous frame's contents are discarded
            if clear is not None:
                # previous frame's transfer read -> this frame's clear
                image.transition(cmd, vk.VK_IMAGE_LAYOUT_TRANSFER_DST_OPTIMAL, vk.VK_ACCESS_TRANSFER_READ_BIT,
                                 vk.VK_ACCESS_TRANSFER_WRITE_BIT, _TRANSFER, _TRANSFER)
                image.record_clear(cmd, clear)
                # clear -> shader write
                image.transition(cmd, _GENERAL, vk.VK_ACCESS_TRANSFER_WRITE_BIT, vk.VK_ACCESS_SHADER_WRITE_BIT,
                                 _TRANSFER, _COMPUTE)
            else:
                # previous frame's transfer read -> this frame's shader write
                image.transition(cmd, _GENERAL, vk.VK_ACCESS_TRANSFER_READ_BIT, vk.VK_ACCESS_SHADER_WRITE_BIT,
                                 _TRANSFER, _COMPUTE)
        _timed_dispatch(cmd, pipeline, dset, groups, timestamps)
        for image, buffer in images:
            # shader write -> transfer read of the finished image
            image.transition(cmd, vk.VK_IMAGE_LAYOUT_TRANSFER_SRC_OPTIMAL, vk.VK_ACCESS_SHADER_WRITE_BIT,
                             vk.VK_ACCESS_TRANSFER_READ_BIT, _COMPUTE, _TRANSFER)
            image.record_copy_to_buffer(cmd, buffer)
            # transfer write -> host read after the fence
            buffer_barrier(cmd, buffer.handle, buffer.size, vk.VK_ACCESS_TRANSFER_WRITE_BIT, vk.VK_ACCESS_HOST_READ_BIT,
                           _TRANSFER, _HOST)
        _buffers_to_host(cmd, buffers)


def run_to_image(submitter: Submitter, pipeline, dset: DescriptorSet, groups, target: Image,
                 timestamps: Timestamps | None = None, *, buffers: list[Buffer] = (),
                 updates: list[tuple[Buffer, bytes]] = ()) -> None:
    """Dispatch a pass that writes ``target`` (a storage image) and leave it ready for sampling;
    ``buffers`` and ``updates`` as in :func:`run_to_host`."""
    with submitter.record() as cmd:
        if timestamps is not None:
            timestamps.reset(cmd)
        _record_updates(cmd, updates)
        # nothing to wait for; undefined -> general for the shader's writes
        target.transition(cmd, _GENERAL, 0, vk.VK_ACCESS_SHADER_WRITE_BIT,
                          vk.VK_PIPELINE_STAGE_TOP_OF_PIPE_BIT, _COMPUTE)
        _timed_dispatch(cmd, pipeline, dset, groups, timestamps)
        # shader write -> later passes' sampled reads
        target.transition(cmd, vk.VK_IMAGE_LAYOUT_SHADER_READ_ONLY_OPTIMAL, vk.VK_ACCESS_SHADER_WRITE_BIT,
                          vk.VK_ACCESS_SHADER_READ_BIT, _COMPUTE, _COMPUTE)
        _buffers_to_host(cmd, buffers)


def _record_layers(cmd, pipeline, dset: DescriptorSet, groups, first: int, count: int,
                   timestamps: Timestamps | None) -> None:
    """Dispatch layers ``first .. first + count - 1`` of ``groups`` (x, y) workgroups in order,
    layer k as workgroup z = k (vkCmdDispatchBase: the shader knows its layer without a
    parameter per dispatch; the program made with ``dispatch_base=True``), each after the
    previous layer's shader writes, between timestamps 0 and 1 when a pool is given."""
    gx, gy = (int(g) for g in groups[:2])
    dset.bind(cmd)
    vk.vkCmdBindPipeline(cmd, vk.VK_PIPELINE_BIND_POINT_COMPUTE, pipeline)
    if timestamps is not None:
        timestamps.write(cmd, 0)
    for k in range(int(first), int(first) + int(count)):
        if k > first:
            # layer k - 1's writes -> layer k's reads (and writes) of them
            memory_barrier(cmd, vk.VK_ACCESS_SHADER_WRITE_BIT,
                           vk.VK_ACCESS_SHADER_READ_BIT | vk.VK_ACCESS_SHADER_WRITE_BIT, _COMPUTE, _COMPUTE)
        vk.vkCmdDispatchBase(cmd, 0, 0, k, gx, gy, 1)
    if timestamps is not None:
        timestamps.write(cmd, 1)


def run_sweep(submitter: Submitter, pipeline, dset: DescriptorSet, plane_groups, slices: int, target: Image,
              timestamps: Timestamps | None = None) -> None:
    """Dispatch ``slices`` layers of ``plane_groups`` (x, y) workgroups in order (see
    _record_layers), each after the previous layer's writes to ``target`` (a storage image the
    pass reads and writes), and leave ``target`` ready for sampling."""
    with submitter.record() as cmd:
        if timestamps is not None:
            timestamps.reset(cmd)
        target.transition(cmd, _GENERAL, 0, vk.VK_ACCESS_SHADER_WRITE_BIT,
                          vk.VK_PIPELINE_STAGE_TOP_OF_PIPE_BIT, _COMPUTE)
        _record_layers(cmd, pipeline, dset, plane_groups, 0, slices, timestamps)
        # the sweep's writes -> later passes' sampled reads
        target.transition(cmd, vk.VK_IMAGE_LAYOUT_SHADER_READ_ONLY_OPTIMAL, vk.VK_ACCESS_SHADER_WRITE_BIT,
                          vk.VK_ACCESS_SHADER_READ_BIT, _COMPUTE, _COMPUTE)


def run_accumulate(submitter: Submitter, pipeline, dset: DescriptorSet, groups, first: int, count: int, *,
                   image: Image, readback: Buffer, clear: bool, timestamps: Timestamps | None = None,
                   updates: list[tuple[Buffer, bytes]] = ()) -> None:
    """Dispatch samples ``first .. first + count - 1`` of a pass that adds into ``image`` (a
    storage image), each a layer of workgroups (see _record_layers); then copy ``image`` into
    ``readback``. ``clear`` zeroes the image first; otherwise it keeps what the previous call
    left, so that samples can be added and read in batches."""
    with submitter.record() as cmd:
        if timestamps is not None:
            timestamps.reset(cmd)
        _record_updates(cmd, updates)
        if clear:
            image.layout = vk.VK_IMAGE_LAYOUT_UNDEFINED
            # the previous frame's transfer read -> this clear
            image.transition(cmd, vk.VK_IMAGE_LAYOUT_TRANSFER_DST_OPTIMAL, vk.VK_ACCESS_TRANSFER_READ_BIT,
                             vk.VK_ACCESS_TRANSFER_WRITE_BIT, _TRANSFER, _TRANSFER)
            image.record_clear(cmd, (0.0, 0.0, 0.0, 0.0))
            src_access = vk.VK_ACCESS_TRANSFER_WRITE_BIT
        else:
            src_access = vk.VK_ACCESS_TRANSFER_READ_BIT  # the previous batch's copy out
        # clear or previous copy -> the samples' reads and writes; the contents are kept
        image.transition(cmd, _GENERAL, src_access, vk.VK_ACCESS_SHADER_READ_BIT | vk.VK_ACCESS_SHADER_WRITE_BIT,
                         _TRANSFER, _COMPUTE)
        _record_layers(cmd, pipeline, dset, groups, first, count, timestamps)
        # shader writes -> the copy out
        image.transition(cmd, vk.VK_IMAGE_LAYOUT_TRANSFER_SRC_OPTIMAL, vk.VK_ACCESS_SHADER_WRITE_BIT,
                         vk.VK_ACCESS_TRANSFER_READ_BIT, _COMPUTE, _TRANSFER)
        image.record_copy_to_buffer(cmd, readback)
        buffer_barrier(cmd, readback.handle, readback.size, vk.VK_ACCESS_TRANSFER_WRITE_BIT, vk.VK_ACCESS_HOST_READ_BIT,
                       _TRANSFER, _HOST)


def prepare_storage(submitter: Submitter, image: Image) -> None:
    """Put a storage image that is bound but never written (a dummy) into the GENERAL layout."""
    with submitter.record() as cmd:
        image.transition(cmd, _GENERAL, 0, 0, vk.VK_PIPELINE_STAGE_TOP_OF_PIPE_BIT, _COMPUTE)


def buffer_usage(kind: str) -> int:
    """Usage flags by role, so callers outside gpu/ need no Vulkan constants."""
    return {"uniform": vk.VK_BUFFER_USAGE_UNIFORM_BUFFER_BIT,
            "storage": vk.VK_BUFFER_USAGE_STORAGE_BUFFER_BIT,
            "readback": vk.VK_BUFFER_USAGE_TRANSFER_DST_BIT}[kind]


def run_once(submitter: Submitter, program: Program, constants: dict[int, int], bindings: dict, groups, *,
             read=(), target: Image | None = None, timestamps: Timestamps | None = None,
             slices: int | None = None) -> dict:
    """Run one compute pass once: temporary buffers and descriptor set are made for it and
    destroyed afterwards, also when something raises. Blocks until done.

    Parameters
    ----------
    submitter : Submitter
    program : Program
    constants : dict[int, int]
        Specialization constants of the pipeline variant (``{}`` for none).
    bindings : dict
        Binding name -> either existing resources as :meth:`DescriptorSet.update` takes them
        (``(buffer,)``, ``(image, sampler)``, ``(image,)``; a lone resource is taken as a
        1-tuple), left alone; or bytes-like data / a numpy array, which becomes a temporary
        host-visible buffer of the binding's kind (storage or uniform) holding those bytes. An
        output the shader writes is given as zeros of its size (and dtype).
    groups : (int, int, int)
        Workgroup counts.
    read : iterable of str
        Temporary buffers to read back after the pass: each comes back as a numpy array of the
        given array's dtype and shape, or as bytes where bytes were given.
    target : Image, optional
        A storage image the pass writes, left ready for sampling (see :func:`run_to_image`).
    timestamps : Timestamps, optional
        Written around the dispatch; read them afterwards with ``timestamps.read_ns()``.
    slices : int, optional
        A sweep (see :func:`run_sweep`): ``groups`` is one layer's and ``target`` is required.

    Returns
    -------
    dict
        Each name of ``read`` -> its contents.
    """
    read = [read] if isinstance(read, str) else list(read)
    resources = {n: (v,) if isinstance(v, Resource) else v for n, v in bindings.items()}
    data = {n: v for n, v in resources.items() if not isinstance(v, tuple)}
    unknown = [n for n in read if n not in data]
    if unknown:
        raise ValueError(f"read names {', '.join(unknown)}, which are not temporary buffers of this pass")
    temps: dict[str, Buffer] = {}
    dset = None
    try:
        for name, value in data.items():
            temps[name] = _temporary(submitter.ctx, program, name, value)
        dset = DescriptorSet(program)
        dset.update({n: (temps[n],) if n in temps else v for n, v in resources.items()})
        pipeline = program.pipeline(constants)
        outputs = [temps[n] for n in read]
        if slices is not None:
            run_sweep(submitter, pipeline, dset, groups, slices, target, timestamps)
        elif target is None:
            run_to_host(submitter, pipeline, dset, groups, images=[], buffers=outputs, timestamps=timestamps)
        else:
            run_to_image(submitter, pipeline, dset, groups, target, timestamps, buffers=outputs)
        return {n: _contents(temps[n], data[n]) for n in read}
    finally:
        if dset is not None:
            dset.destroy()
        for buffer in temps.values():
            buffer.destroy()


def _temporary(ctx, program: Program, name: str, value) -> Buffer:
    """A host-visible buffer for binding ``name`` holding ``value``'s bytes."""
    kind = program.shader_layout[name].kind
    if kind not in (Kind.UNIFORM, Kind.STORAGE_BUFFER):
        raise TypeError(f"binding {name} is an image; pass it as (image, sampler) or (image,)")
    raw = byte_view(value)
    if not raw.nbytes:
        raise ValueError(f"binding {name}: a buffer needs at least one byte")
    buffer = Buffer(ctx, raw.nbytes, buffer_usage("uniform" if kind == Kind.UNIFORM else "storage"))
    try:
        buffer.write(raw)
    except Exception:
        buffer.destroy()
        raise
    return buffer


def _contents(buffer: Buffer, given):
    if isinstance(given, np.ndarray):
        return buffer.read(given.dtype, given.size).reshape(given.shape)
    return buffer.read(np.uint8).tobytes()
