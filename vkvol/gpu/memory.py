"""Device memory and buffers: memory-type choice, host-visible and device-local buffers.

Host buffers are mapped for reads and writes (readback, counters, staging). Device-local buffers
hold what shaders read at every sample; they are filled through a staging buffer
(:meth:`Buffer.upload`) or, for small per-frame data, by ``vkCmdUpdateBuffer`` inside the frame's
own command buffer (:meth:`Buffer.record_update`, used by ``run_to_host(updates=...)``).
"""

from __future__ import annotations

import contextlib
import ctypes
import sys
import threading

import numpy as np
import vulkan as vk

from ..errors import DeviceError
from .commands import Submitter, buffer_barrier
from .context import Context, Resource

HOST = vk.VK_MEMORY_PROPERTY_HOST_VISIBLE_BIT | vk.VK_MEMORY_PROPERTY_HOST_COHERENT_BIT
DEVICE = vk.VK_MEMORY_PROPERTY_DEVICE_LOCAL_BIT


def allocate(ctx: Context, requirements, wanted: int, fallback: int = 0):
    """Allocate memory for ``requirements``; out-of-memory becomes a DeviceError saying so."""
    index = ctx.memory_type(requirements.memoryTypeBits, wanted, fallback)
    size = int(requirements.size)
    heap = ctx.memory_type_heap_bytes(index)
    if size > heap:  # asking anyway is invalid usage (VUID-vkAllocateMemory-pAllocateInfo-01713)
        raise DeviceError(f"out of memory on {ctx.device_name}: {size / 2**20:.1f} MiB asked for, more "
                          f"than its whole {heap / 2**20:.0f} MiB heap; use a smaller volume or image")
    info = vk.VkMemoryAllocateInfo(allocationSize=size, memoryTypeIndex=index)
    try:
        ctx.faults.hit("alloc")
        return vk.vkAllocateMemory(ctx.device, info, None)
    except (vk.VkErrorOutOfDeviceMemory, vk.VkErrorOutOfHostMemory):
        amount = f"{size / 2**20:.1f} MiB" if size >= 2**20 else f"{-(-size // 1024)} KiB"
        raise DeviceError(f"out of memory on {ctx.device_name} allocating {amount}; "
                          "use a smaller volume or image") from None


class Prefault:
    """Fault in the pages of a freshly allocated host-visible memory object on a CPU device
    (lavapipe keeps "device" memory in anonymous host pages) on a background thread, from the
    end towards the start, while the caller writes it from the start.

    The first write to each 4 KiB page of a new allocation costs a page fault (the kernel
    allocates and zeroes it): 0.3-1 s per GiB here, more than the copy itself. One
    ``madvise(MADV_POPULATE_WRITE)`` per 16 MiB chunk does the same work in bulk, without a
    fault per page, and on another core; it writes nothing, so contents stay whatever the
    caller wrote. Nothing happens on a GPU, on memory that cannot be mapped, or on a kernel
    without MADV_POPULATE_WRITE (Linux < 5.14).
    """

    CHUNK = 16 << 20
    _MADV_POPULATE_WRITE = 23

    def __init__(self, ctx: Context, memory, size: int, memory_type: int, address: int | None = None):
        """``address``: where the caller has the memory mapped already (else it is mapped here)."""
        self.ctx, self.memory = ctx, memory
        self._unmap = address is None
        self.written = 0  # bytes from the start the caller has written (or queued) so far
        self._stop = False
        self._thread = None
        flags = ctx.memory_properties.memoryTypes[memory_type].propertyFlags
        if (ctx.device_type != "cpu" or not sys.platform.startswith("linux") or size < 2 * self.CHUNK
                or not flags & vk.VK_MEMORY_PROPERTY_HOST_VISIBLE_BIT):
            return
        if address is None:
            raw = vk.vkMapMemory(ctx.device, memory, 0, size, 0)  # unmapped in join()
            address = int(vk.ffi.cast("uintptr_t", vk.ffi.from_buffer(raw)))
        start = address
        self._thread = threading.Thread(target=self._run, args=(start, size), daemon=True,
                                        name="vkvol-prefault")
        self._thread.start()

    def _run(self, start: int, size: int) -> None:
        try:
            madvise = ctypes.CDLL(None, use_errno=True).madvise
            madvise.argtypes = [ctypes.c_void_p, ctypes.c_size_t, ctypes.c_int]
        except (OSError, AttributeError):
            return
        page = 4096
        first = start // page * page
        end = start + size
        hi = end
        while not self._stop and hi > first:
            lo = max(first, hi - self.CHUNK) // page * page
            if lo - start < self.written:  # the caller has reached this chunk: it faults the rest itself
                return
            if madvise(lo, hi - lo, self._MADV_POPULATE_WRITE) != 0:
                return  # EINVAL on an old kernel, ENOMEM: leave the pages to their first write
            hi = lo

    def join(self) -> None:
        """Stop (the pages left fault in on first write) and unmap; idempotent."""
        self._stop = True
        thread, self._thread = self._thread, None
        if thread is not None:
            thread.join()
            if self._unmap:
                vk.vkUnmapMemory(self.ctx.device, self.memory)


class Buffer(Resource):
    """A buffer in host-visible or device-local memory.

    Parameters
    ----------
    size : int
        Bytes. A device buffer is rounded up to a multiple of 4 (``vkCmdUpdateBuffer`` writes
        whole words); ``size`` holds the rounded value.
    usage : int
        ``buffer_usage("storage" | "uniform" | "readback")``, or'ed as needed.
    location : str
        ``"host"`` (default): host-visible and coherent, read and written through a mapping; for
        readback, counters, staging. On a discrete GPU this is system memory. ``"device"``:
        device-local memory (video memory on a discrete GPU) for data shaders read at every
        sample; filled with :meth:`upload` or ``run_to_host(updates=...)``, read back with
        :meth:`download`. Transfer usage is added.
    """

    kind = "buffer"

    def __init__(self, ctx: Context, size: int, usage: int, location: str = "host"):
        super().__init__(ctx)
        if location not in ("host", "device"):
            raise ValueError(f"buffer location must be 'host' or 'device', got {location!r}")
        self.location = location
        self.size = int(size)
        if location == "device":
            self.size = -(-self.size // 4) * 4
            usage |= vk.VK_BUFFER_USAGE_TRANSFER_DST_BIT | vk.VK_BUFFER_USAGE_TRANSFER_SRC_BIT
        info = vk.VkBufferCreateInfo(size=self.size, usage=usage,
                                     sharingMode=vk.VK_SHARING_MODE_EXCLUSIVE)
        self.handle = vk.vkCreateBuffer(ctx.device, info, None)
        self.own(vk.vkDestroyBuffer, self.handle)
        try:
            req = vk.vkGetBufferMemoryRequirements(ctx.device, self.handle)
            # By wanted flags, not by type index: on lavapipe every type is both host-visible and
            # device-local; a discrete GPU gives device buffers true video memory.
            self.memory = allocate(ctx, req, HOST if location == "host" else DEVICE)
            # Freed after the buffer: owned handles are destroyed newest first.
            self.own(vk.vkFreeMemory, self.memory, first=True)
            vk.vkBindBufferMemory(ctx.device, self.handle, self.memory, 0)
        except Exception:
            self._destroy_unregistered()
            raise
        ctx.register(self)

    def _destroy_unregistered(self):
        handles = self.take_handles()
        for fn, h in reversed(handles):
            fn(self.ctx.device, h, None)

    def _require_host(self, what: str) -> None:
        if self.location != "host":
            raise TypeError(f"Buffer.{what} maps host-visible memory, but this buffer is "
                              "device-local; use upload(submitter, data) or "
                              "run_to_host(updates=...) to fill it and download(submitter) to read it")

    def write(self, data, offset: int = 0) -> None:
        """Copy bytes-like ``data`` into a host buffer at ``offset``."""
        self._require_host("write")
        raw = byte_view(data)
        if offset + raw.nbytes > self.size:
            raise ValueError("write past the end of the buffer")
        mapped = vk.vkMapMemory(self.ctx.device, self.memory, offset, raw.nbytes, 0)
        try:
            mapped[:] = raw
        finally:
            vk.vkUnmapMemory(self.ctx.device, self.memory)

    @contextlib.contextmanager
    def mapped(self, dtype=np.uint8):
        """The whole host buffer mapped as a writable numpy array of ``dtype`` for the ``with``
        block: data is written in place, without a host-side copy (staging uploads). The
        array must not be used after the block, which unmaps it."""
        self._require_host("mapped")
        dtype = np.dtype(dtype)
        raw = vk.vkMapMemory(self.ctx.device, self.memory, 0, self.size, 0)
        try:
            yield np.frombuffer(raw, dtype=dtype, count=self.size // dtype.itemsize)
        finally:
            vk.vkUnmapMemory(self.ctx.device, self.memory)

    def read(self, dtype=np.uint8, count: int | None = None, offset: int = 0) -> np.ndarray:
        """A copy of a host buffer's contents as a numpy array (copied before unmapping)."""
        self._require_host("read")
        dtype = np.dtype(dtype)
        nbytes = (self.size - offset) if count is None else count * dtype.itemsize
        mapped = vk.vkMapMemory(self.ctx.device, self.memory, offset, nbytes, 0)
        try:
            return np.frombuffer(mapped, dtype=dtype, count=nbytes // dtype.itemsize).copy()
        finally:
            vk.vkUnmapMemory(self.ctx.device, self.memory)

    def fill_zero(self) -> None:
        self.write(bytes(self.size))

    def upload(self, submitter: Submitter, data, offset: int = 0) -> None:
        """Copy bytes-like ``data`` into a device buffer at ``offset`` through a temporary
        staging buffer, in a submission of its own (blocks); afterwards compute shaders see it."""
        raw = byte_view(data)
        if self.location != "device":
            raise TypeError("Buffer.upload fills a device-local buffer; write() a host buffer")
        if offset + raw.nbytes > self.size:
            raise ValueError("upload past the end of the buffer")
        if not raw.nbytes:
            return
        staging = Buffer(self.ctx, raw.nbytes, vk.VK_BUFFER_USAGE_TRANSFER_SRC_BIT)
        try:
            staging.write(raw)
            with submitter.record() as cmd:
                # host write -> transfer read is ordered by the submission itself; earlier shader
                # reads of this buffer finished before their fence was waited on.
                _record_copy(cmd, staging, self, raw.nbytes, dst_offset=offset)
                # transfer write -> compute shader read (as a storage or uniform buffer)
                buffer_barrier(cmd, self.handle, self.size, vk.VK_ACCESS_TRANSFER_WRITE_BIT,
                               vk.VK_ACCESS_SHADER_READ_BIT | vk.VK_ACCESS_UNIFORM_READ_BIT,
                               vk.VK_PIPELINE_STAGE_TRANSFER_BIT, vk.VK_PIPELINE_STAGE_COMPUTE_SHADER_BIT)
        finally:
            staging.destroy()

    def download(self, submitter: Submitter, dtype=np.uint8, count: int | None = None) -> np.ndarray:
        """A copy of a device buffer's contents (from the start) as a numpy array, through a
        temporary readback buffer, in a submission of its own (blocks)."""
        if self.location != "device":
            return self.read(dtype, count)
        dtype = np.dtype(dtype)
        nbytes = self.size if count is None else count * dtype.itemsize
        if nbytes > self.size:
            raise ValueError("download past the end of the buffer")
        staging = Buffer(self.ctx, nbytes, vk.VK_BUFFER_USAGE_TRANSFER_DST_BIT)
        try:
            with submitter.record() as cmd:
                # earlier submissions' shader and transfer writes -> this copy's transfer read
                buffer_barrier(cmd, self.handle, self.size,
                               vk.VK_ACCESS_SHADER_WRITE_BIT | vk.VK_ACCESS_TRANSFER_WRITE_BIT,
                               vk.VK_ACCESS_TRANSFER_READ_BIT, vk.VK_PIPELINE_STAGE_ALL_COMMANDS_BIT,
                               vk.VK_PIPELINE_STAGE_TRANSFER_BIT)
                _record_copy(cmd, self, staging, nbytes)
                # transfer write -> host read after the fence
                buffer_barrier(cmd, staging.handle, staging.size, vk.VK_ACCESS_TRANSFER_WRITE_BIT,
                               vk.VK_ACCESS_HOST_READ_BIT, vk.VK_PIPELINE_STAGE_TRANSFER_BIT,
                               vk.VK_PIPELINE_STAGE_HOST_BIT)
            return staging.read(dtype, nbytes // dtype.itemsize)
        finally:
            staging.destroy()

    def record_update(self, cmd, data, offset: int = 0) -> None:
        """Record ``vkCmdUpdateBuffer`` of small data (at most 65536 bytes, zero-padded to whole
        words) into ``cmd``; the data is copied into the command buffer at once. The caller
        records the barrier (transfer write -> its reader) before the data is read."""
        raw = bytes(byte_view(data))
        raw += bytes(-len(raw) % 4)
        if not raw:
            return
        if len(raw) > UPDATE_LIMIT:
            raise ValueError(f"an in-command-buffer update holds at most {UPDATE_LIMIT} bytes, "
                             f"got {len(raw)}; use Buffer.upload for larger data")
        if offset % 4 or offset + len(raw) > self.size:
            raise ValueError("update offset must be a multiple of 4 and the data must fit the buffer")
        if self.location != "device":  # usage lacks TRANSFER_DST; a host buffer is written directly
            raise TypeError("updates= fills device-local buffers; write() a host buffer")
        pdata = vk.ffi.from_buffer(raw)
        vk.vkCmdUpdateBuffer(cmd, self.handle, offset, len(raw), pdata)


UPDATE_LIMIT = 65536  # vkCmdUpdateBuffer's dataSize bound


def byte_view(data) -> memoryview:
    """A flat byte view of bytes-like data or any numpy array (structured ones included)."""
    if isinstance(data, np.ndarray):
        return memoryview(np.ascontiguousarray(data).reshape(-1).view(np.uint8))
    return memoryview(data).cast("B")


def _record_copy(cmd, src: Buffer, dst: Buffer, nbytes: int, dst_offset: int = 0) -> None:
    region = vk.VkBufferCopy(srcOffset=0, dstOffset=dst_offset, size=nbytes)
    regions = [region]
    vk.vkCmdCopyBuffer(cmd, src.handle, dst.handle, 1, regions)
