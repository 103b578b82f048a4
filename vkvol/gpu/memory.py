"""Device memory and buffers: memory-type choice, host-visible buffers, mapped reads and writes."""

from __future__ import annotations

import numpy as np
import vulkan as vk

from ..errors import DeviceError
from .context import Context, Resource

HOST = vk.VK_MEMORY_PROPERTY_HOST_VISIBLE_BIT | vk.VK_MEMORY_PROPERTY_HOST_COHERENT_BIT
DEVICE = vk.VK_MEMORY_PROPERTY_DEVICE_LOCAL_BIT


def allocate(ctx: Context, requirements, wanted: int, fallback: int = 0):
    """Allocate memory for ``requirements``; out-of-memory becomes a DeviceError saying so."""
    index = ctx.memory_type(requirements.memoryTypeBits, wanted, fallback)
    info = vk.VkMemoryAllocateInfo(allocationSize=requirements.size, memoryTypeIndex=index)
    try:
        return vk.vkAllocateMemory(ctx.device, info, None)
    except (vk.VkErrorOutOfDeviceMemory, vk.VkErrorOutOfHostMemory):
        raise DeviceError(f"out of memory on {ctx.device_name} allocating "
                          f"{requirements.size / 2**20:.1f} MiB; use a smaller volume or image") from None


class Buffer(Resource):
    """A host-visible, coherent buffer (uniforms, staging, readback, counters).

    On a discrete GPU these live in system memory; vkvol only streams through them, the volume
    itself lives in a device-local image.
    """

    kind = "buffer"

    def __init__(self, ctx: Context, size: int, usage: int):
        super().__init__(ctx)
        self.size = int(size)
        info = vk.VkBufferCreateInfo(size=self.size, usage=usage,
                                     sharingMode=vk.VK_SHARING_MODE_EXCLUSIVE)
        self.handle = vk.vkCreateBuffer(ctx.device, info, None)
        self._handles.append((vk.vkDestroyBuffer, self.handle))
        try:
            req = vk.vkGetBufferMemoryRequirements(ctx.device, self.handle)
            self.memory = allocate(ctx, req, HOST)
            # Freed after the buffer: _handles are destroyed newest first.
            self._handles.insert(0, (vk.vkFreeMemory, self.memory))
            vk.vkBindBufferMemory(ctx.device, self.handle, self.memory, 0)
        except Exception:
            self._destroy_unregistered()
            raise
        ctx.register(self)

    def _destroy_unregistered(self):
        for fn, h in reversed(self._handles):
            fn(self.ctx.device, h, None)
        self._handles = []

    def write(self, data, offset: int = 0) -> None:
        """Copy bytes-like ``data`` into the buffer at ``offset``."""
        raw = memoryview(data).cast("B")
        if offset + raw.nbytes > self.size:
            raise ValueError("write past the end of the buffer")
        mapped = vk.vkMapMemory(self.ctx.device, self.memory, offset, raw.nbytes, 0)
        try:
            mapped[:] = raw
        finally:
            vk.vkUnmapMemory(self.ctx.device, self.memory)

    def read(self, dtype=np.uint8, count: int | None = None, offset: int = 0) -> np.ndarray:
        """A copy of the buffer's contents as a numpy array (copied before unmapping)."""
        dtype = np.dtype(dtype)
        nbytes = (self.size - offset) if count is None else count * dtype.itemsize
        mapped = vk.vkMapMemory(self.ctx.device, self.memory, offset, nbytes, 0)
        try:
            return np.frombuffer(mapped, dtype=dtype, count=nbytes // dtype.itemsize).copy()
        finally:
            vk.vkUnmapMemory(self.ctx.device, self.memory)

    def fill_zero(self) -> None:
        self.write(bytes(self.size))
