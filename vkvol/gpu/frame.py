"""Recording whole compute passes: dispatch, then copy results out, with one barrier per hazard."""

from __future__ import annotations

import vulkan as vk

from .commands import Submitter, Timestamps, buffer_barrier
from .image import Image
from .memory import Buffer
from .pipeline import DescriptorSet, dispatch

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


def run_to_host(submitter: Submitter, pipeline, dset: DescriptorSet, groups, *,
                images: list[tuple[Image, Buffer]], buffers: list[Buffer] = (),
                timestamps: Timestamps | None = None, clear=None) -> None:
    """Dispatch once; copy each storage image into its readback buffer; make the results and
    the shader-written ``buffers`` visible to the host. Blocks until done. With ``clear`` (an
    RGBA colour) the images are filled with it first, for a dispatch that writes only part."""
    with submitter.record() as cmd:
        if timestamps is not None:
            timestamps.reset(cmd)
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
        for buffer in buffers:
            # shader write (atomic counters) -> host read after the fence
            buffer_barrier(cmd, buffer.handle, buffer.size, vk.VK_ACCESS_SHADER_WRITE_BIT, vk.VK_ACCESS_HOST_READ_BIT,
                           _COMPUTE, _HOST)


def run_to_image(submitter: Submitter, pipeline, dset: DescriptorSet, groups, target: Image,
                 timestamps: Timestamps | None = None) -> None:
    """Dispatch a pass that writes ``target`` (a storage image) and leave it ready for sampling."""
    with submitter.record() as cmd:
        if timestamps is not None:
            timestamps.reset(cmd)
        # nothing to wait for; undefined -> general for the shader's writes
        target.transition(cmd, _GENERAL, 0, vk.VK_ACCESS_SHADER_WRITE_BIT,
                          vk.VK_PIPELINE_STAGE_TOP_OF_PIPE_BIT, _COMPUTE)
        _timed_dispatch(cmd, pipeline, dset, groups, timestamps)
        # shader write -> later passes' sampled reads
        target.transition(cmd, vk.VK_IMAGE_LAYOUT_SHADER_READ_ONLY_OPTIMAL, vk.VK_ACCESS_SHADER_WRITE_BIT,
                          vk.VK_ACCESS_SHADER_READ_BIT, _COMPUTE, _COMPUTE)


def prepare_storage(submitter: Submitter, image: Image) -> None:
    """Put a storage image that is bound but never written (a dummy) into the GENERAL layout."""
    with submitter.record() as cmd:
        image.transition(cmd, _GENERAL, 0, 0, vk.VK_PIPELINE_STAGE_TOP_OF_PIPE_BIT, _COMPUTE)


def buffer_usage(kind: str) -> int:
    """Usage flags by role, so callers outside gpu/ need no Vulkan constants."""
    return {"uniform": vk.VK_BUFFER_USAGE_UNIFORM_BUFFER_BIT,
            "storage": vk.VK_BUFFER_USAGE_STORAGE_BUFFER_BIT,
            "readback": vk.VK_BUFFER_USAGE_TRANSFER_DST_BIT}[kind]
