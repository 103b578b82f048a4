"""Command recording and submission: a reusable command buffer + fence, barriers, timestamps."""

from __future__ import annotations

import numpy as np
import vulkan as vk

from ..errors import DeviceError
from .context import Context, Resource, vulkan_error

# A generous bound: a 4096^2 frame of a big volume on lavapipe takes minutes, not hours.
FENCE_TIMEOUT_NS = 600 * 10**9


class Submitter(Resource):
    """One primary command buffer and a fence, recorded and submitted again and again.

    ``with submitter.record() as cmd: ...`` records into ``cmd``; leaving the block submits it
    and waits for the fence, then checks the validation layer's messages.
    """

    kind = "submitter"

    def __init__(self, ctx: Context):
        super().__init__(ctx)
        ainfo = vk.VkCommandBufferAllocateInfo(commandPool=ctx.command_pool,
                                               level=vk.VK_COMMAND_BUFFER_LEVEL_PRIMARY,
                                               commandBufferCount=1)
        self.cmd = vk.vkAllocateCommandBuffers(ctx.device, ainfo)[0]
        self.own(self._free_cmd, self.cmd)
        self.fence = vk.vkCreateFence(ctx.device, vk.VkFenceCreateInfo(), None)
        self.own(vk.vkDestroyFence, self.fence)
        self.pending = False  # a submission in flight (record(wait=False)) not yet waited for
        ctx.register(self)

    def _free_cmd(self, device, cmd, allocator):
        vk.vkFreeCommandBuffers(device, self.ctx.command_pool, 1, [cmd])

    def record(self, wait: bool = True) -> "_Recording":
        """Record into the command buffer; leaving the block submits it, and with ``wait`` (the
        default) waits for it. With ``wait=False`` the submission stays in flight until
        :meth:`wait` (or the next ``record``) waits for it."""
        return _Recording(self, wait)

    def submit_and_wait(self) -> None:
        self.submit()
        self.wait()

    def submit(self) -> None:
        """Submit the recorded command buffer without waiting for it (one in flight at a time)."""
        cmds = [self.cmd]
        info = vk.VkSubmitInfo(commandBufferCount=1, pCommandBuffers=cmds)
        infos = [info]
        fences = [self.fence]
        try:
            self.ctx.faults.hit("submit")
            vk.vkQueueSubmit(self.ctx.queue, 1, infos, self.fence)
        except vk.VkError as exc:  # out of memory (nothing was submitted) or a lost device
            raise vulkan_error(self.ctx, exc) from None
        self.pending = True

    def wait(self) -> None:
        """Wait for the submission in flight, if any, then check the validation layer's messages."""
        if not self.pending:
            return
        self.pending = False
        fences = [self.fence]
        try:
            vk.vkWaitForFences(self.ctx.device, 1, fences, vk.VK_TRUE, FENCE_TIMEOUT_NS)
        except vk.VkTimeout:
            raise DeviceError("the GPU did not finish within 10 minutes; use a smaller image, "
                              "a larger --step or a smaller volume") from None
        except vk.VkError as exc:  # a lost device (marked by vulkan_error), or out of memory
            raise vulkan_error(self.ctx, exc) from None
        vk.vkResetFences(self.ctx.device, 1, fences)
        self.ctx.check()


class _Recording:
    def __init__(self, submitter: Submitter, wait: bool = True):
        self.s = submitter
        self.wait = wait

    def __enter__(self):
        self.s.wait()  # the command buffer is reused: its last submission must have finished
        vk.vkResetCommandBuffer(self.s.cmd, 0)
        begin = vk.VkCommandBufferBeginInfo(flags=vk.VK_COMMAND_BUFFER_USAGE_ONE_TIME_SUBMIT_BIT)
        vk.vkBeginCommandBuffer(self.s.cmd, begin)
        return self.s.cmd

    def __exit__(self, exc_type, exc, tb):
        vk.vkEndCommandBuffer(self.s.cmd)
        if exc_type is None:
            self.s.submit()
            if self.wait:
                self.s.wait()


def image_barrier(cmd, image, old_layout, new_layout, src_access, dst_access, src_stage, dst_stage,
                  layers: int = 1, mips: int = 1) -> None:
    """One image memory barrier (and layout transition) over all layers and mips."""
    rng = vk.VkImageSubresourceRange(aspectMask=vk.VK_IMAGE_ASPECT_COLOR_BIT, baseMipLevel=0,
                                     levelCount=mips, baseArrayLayer=0, layerCount=layers)
    barrier = vk.VkImageMemoryBarrier(srcAccessMask=src_access, dstAccessMask=dst_access,
                                      oldLayout=old_layout, newLayout=new_layout,
                                      srcQueueFamilyIndex=vk.VK_QUEUE_FAMILY_IGNORED,
                                      dstQueueFamilyIndex=vk.VK_QUEUE_FAMILY_IGNORED,
                                      image=image, subresourceRange=rng)
    barriers = [barrier]
    vk.vkCmdPipelineBarrier(cmd, src_stage, dst_stage, 0, 0, None, 0, None, 1, barriers)


def buffer_barrier(cmd, buffer, size, src_access, dst_access, src_stage, dst_stage) -> None:
    barrier = vk.VkBufferMemoryBarrier(srcAccessMask=src_access, dstAccessMask=dst_access,
                                       srcQueueFamilyIndex=vk.VK_QUEUE_FAMILY_IGNORED,
                                       dstQueueFamilyIndex=vk.VK_QUEUE_FAMILY_IGNORED,
                                       buffer=buffer, offset=0, size=size)
    barriers = [barrier]
    vk.vkCmdPipelineBarrier(cmd, src_stage, dst_stage, 0, 0, None, 1, barriers, 0, None)


def memory_barrier(cmd, src_access, dst_access, src_stage, dst_stage) -> None:
    """One global memory barrier: covers every buffer at once (several updates, one hazard)."""
    barrier = vk.VkMemoryBarrier(srcAccessMask=src_access, dstAccessMask=dst_access)
    barriers = [barrier]
    vk.vkCmdPipelineBarrier(cmd, src_stage, dst_stage, 0, 1, barriers, 0, None, 0, None)


class Timestamps(Resource):
    """A query pool of ``count`` GPU timestamps, read back in nanoseconds."""

    kind = "query_pool"

    def __init__(self, ctx: Context, count: int = 2):
        super().__init__(ctx)
        self.count = count
        info = vk.VkQueryPoolCreateInfo(queryType=vk.VK_QUERY_TYPE_TIMESTAMP, queryCount=count)
        self.pool = vk.vkCreateQueryPool(ctx.device, info, None)
        self.own(vk.vkDestroyQueryPool, self.pool)
        ctx.register(self)

    @property
    def supported(self) -> bool:
        return self.ctx.timestamp_bits > 0

    def reset(self, cmd) -> None:
        vk.vkCmdResetQueryPool(cmd, self.pool, 0, self.count)

    def write(self, cmd, index: int) -> None:
        vk.vkCmdWriteTimestamp(cmd, vk.VK_PIPELINE_STAGE_BOTTOM_OF_PIPE_BIT if index % 2
                               else vk.VK_PIPELINE_STAGE_TOP_OF_PIPE_BIT, self.pool, index)

    def read_ns(self) -> np.ndarray:
        """The timestamps in nanoseconds (after the submission finished)."""
        data = vk.ffi.new("uint64_t[]", self.count)
        flags = vk.VK_QUERY_RESULT_64_BIT | vk.VK_QUERY_RESULT_WAIT_BIT
        vk.vkGetQueryPoolResults(self.ctx.device, self.pool, 0, self.count, 8 * self.count,
                                 data, 8, flags)
        ticks = np.array([data[i] for i in range(self.count)], dtype=np.float64)
        bits = self.ctx.timestamp_bits
        if bits < 64:  # only the low bits are valid
            ticks = np.mod(ticks, float(2 ** bits))
        return ticks * self.ctx.timestamp_period_ns
