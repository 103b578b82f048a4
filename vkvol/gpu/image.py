"""Images: 3D volumes, 2D outputs, thin 2D tables and cube maps, with views and samplers.

Formats are named by strings ("r32f", "rgba8", ...) so code outside gpu/ never sees a VkFormat.
An image tracks its current layout; uploads and the renderer's barriers keep it current.
"""

from __future__ import annotations

import numpy as np
import vulkan as vk

from ..errors import DeviceError
from .commands import Submitter, buffer_barrier, image_barrier
from .context import Context, Resource
from .memory import DEVICE, HOST, Buffer, Prefault, allocate

# Staging buffers of a slab upload: the host fills one while the device copies the other.
STAGING_BUFFERS = 2

# name -> (VkFormat, bytes per texel, numpy dtype of one channel, channels)
FORMATS = {
    "r8": (vk.VK_FORMAT_R8_UNORM, 1, np.uint8, 1),
    "r16": (vk.VK_FORMAT_R16_UNORM, 2, np.uint16, 1),
    "r16f": (vk.VK_FORMAT_R16_SFLOAT, 2, np.float16, 1),
    "r32f": (vk.VK_FORMAT_R32_SFLOAT, 4, np.float32, 1),
    "rgba8": (vk.VK_FORMAT_R8G8B8A8_UNORM, 4, np.uint8, 4),
    # multi-channel volumes (vkvol.classify.channels): 2 or 4 components of the scalar formats
    "rg16": (vk.VK_FORMAT_R16G16_UNORM, 4, np.uint16, 2),
    "rgba16": (vk.VK_FORMAT_R16G16B16A16_UNORM, 8, np.uint16, 4),
    "rg16f": (vk.VK_FORMAT_R16G16_SFLOAT, 4, np.float16, 2),
    "rg32f": (vk.VK_FORMAT_R32G32_SFLOAT, 8, np.float32, 2),
    "rgba16f": (vk.VK_FORMAT_R16G16B16A16_SFLOAT, 8, np.float16, 4),
    "rgba32f": (vk.VK_FORMAT_R32G32B32A32_SFLOAT, 16, np.float32, 4),
}

SAMPLED = vk.VK_IMAGE_USAGE_SAMPLED_BIT | vk.VK_IMAGE_USAGE_TRANSFER_DST_BIT
STORAGE = (vk.VK_IMAGE_USAGE_STORAGE_BIT | vk.VK_IMAGE_USAGE_TRANSFER_SRC_BIT
           | vk.VK_IMAGE_USAGE_TRANSFER_DST_BIT)  # transfer dst: cleared when partly written
STORAGE_SAMPLED = vk.VK_IMAGE_USAGE_STORAGE_BIT | vk.VK_IMAGE_USAGE_SAMPLED_BIT
READBACK = vk.VK_IMAGE_USAGE_TRANSFER_SRC_BIT  # or'ed in where a test reads an image back (download)


class Image(Resource):
    """A device-local image with one view.

    Parameters
    ----------
    extent : (width, height, depth)
        Texel counts; depth is 1 unless ``view == "3d"``.
    view : str
        ``"2d"``, ``"3d"`` or ``"cube"`` (six square 2D layers, cube-compatible).
    fmt : str
        A key of :data:`FORMATS`.
    usage : int
        ``SAMPLED`` (uploaded, read by shaders), ``STORAGE`` (written by shaders, copied out) or
        ``STORAGE_SAMPLED`` (written by one pass, sampled by the next).
    """

    kind = "image"

    def __init__(self, ctx: Context, extent, fmt: str, usage: int, *, view: str = "2d",
                 mips: int = 1, host_fill: bool = False):
        super().__init__(ctx)
        self.extent = tuple(int(e) for e in extent)
        self.fmt = fmt
        self.vk_format, self.texel_bytes, self.channel_dtype, self.channels = FORMATS[fmt]
        cube = view == "cube"
        self.cube = cube
        self.layers = 6 if cube else 1
        self.mips = mips
        w, h, d = self.extent
        self.is_3d = view == "3d"
        # The texels alone beyond the heap: refuse before vkCreateImage warns of a resource beyond
        # the format's limits and the allocation fails.
        texels = self.texel_bytes * w * h * (d if self.is_3d else 1) * self.layers
        heap = ctx.device_local_heap_bytes()
        if texels > heap:
            raise DeviceError(f"out of memory on {ctx.device_name}: a {w}x{h}x{d} {fmt} image needs "
                              f"{texels / 2**20:.0f} MiB, more than its whole {heap / 2**20:.0f} MiB heap; "
                              "use a smaller volume or image")
        image_type = vk.VK_IMAGE_TYPE_3D if self.is_3d else vk.VK_IMAGE_TYPE_2D
        # host_fill on a CPU device (lavapipe: device memory is host memory, and its textures are
        # stored linearly whatever the tiling): a LINEAR image in host-visible device memory that
        # upload_slabs writes directly, with no staging buffer and no copy (docs/scaling.md)
        self.linear = bool(host_fill) and self.is_3d and mips == 1 and _linear_fill_ok(ctx, self.vk_format, usage, self.extent)
        wanted = DEVICE | HOST if self.linear else DEVICE
        info = vk.VkImageCreateInfo(
            flags=vk.VK_IMAGE_CREATE_CUBE_COMPATIBLE_BIT if cube else 0,
            imageType=image_type, format=self.vk_format,
            extent=vk.VkExtent3D(width=w, height=h, depth=d if self.is_3d else 1),
            mipLevels=mips, arrayLayers=self.layers, samples=vk.VK_SAMPLE_COUNT_1_BIT,
            tiling=vk.VK_IMAGE_TILING_LINEAR if self.linear else vk.VK_IMAGE_TILING_OPTIMAL, usage=usage,
            sharingMode=vk.VK_SHARING_MODE_EXCLUSIVE,
            initialLayout=vk.VK_IMAGE_LAYOUT_PREINITIALIZED if self.linear else vk.VK_IMAGE_LAYOUT_UNDEFINED)
        self.layout = info.initialLayout
        self.handle = vk.vkCreateImage(ctx.device, info, None)
        self.own(vk.vkDestroyImage, self.handle)
        try:
            req = vk.vkGetImageMemoryRequirements(ctx.device, self.handle)
            self.memory_bytes = int(req.size)
            self.memory_type = ctx.memory_type(req.memoryTypeBits, wanted, DEVICE)  # the type allocate() picks
            if self.linear and not ctx.memory_properties.memoryTypes[self.memory_type].propertyFlags & HOST:
                self.linear = False  # not mappable after all: filled through staging like any image
            self.memory = allocate(ctx, req, wanted, DEVICE)
            self.fresh = True  # never written: its pages are not faulted in yet on a CPU device
            self.own(vk.vkFreeMemory, self.memory, first=True)
            vk.vkBindImageMemory(ctx.device, self.handle, self.memory, 0)
            view_type = (vk.VK_IMAGE_VIEW_TYPE_CUBE if cube else
                         vk.VK_IMAGE_VIEW_TYPE_3D if self.is_3d else vk.VK_IMAGE_VIEW_TYPE_2D)
            rng = vk.VkImageSubresourceRange(aspectMask=vk.VK_IMAGE_ASPECT_COLOR_BIT, baseMipLevel=0,
                                             levelCount=mips, baseArrayLayer=0, layerCount=self.layers)
            vinfo = vk.VkImageViewCreateInfo(image=self.handle, viewType=view_type,
                                             format=self.vk_format, subresourceRange=rng)
            self.view = vk.vkCreateImageView(ctx.device, vinfo, None)
            self.own(vk.vkDestroyImageView, self.view)
        except Exception:
            handles = self.take_handles()  # swap first: released once, never again
            for fn, h in reversed(handles):
                fn(ctx.device, h, None)
            raise
        ctx.register(self)

    def transition(self, cmd, new_layout, src_access, dst_access, src_stage, dst_stage) -> None:
        image_barrier(cmd, self.handle, self.layout, new_layout, src_access, dst_access, src_stage,
                      dst_stage, layers=self.layers, mips=self.mips)
        self.layout = new_layout

    def upload(self, submitter: Submitter, levels: list[np.ndarray]) -> None:
        """Fill every mip level from host arrays and leave the image ready for sampling.

        ``levels[m]`` holds mip ``m``: shape (d, h, w[, c]) for 3D, (layers, h, w[, c]) for a
        cube, (h, w[, c]) for 2D, of the format's channel dtype.
        """
        arrays = [np.ascontiguousarray(a, dtype=self.channel_dtype) for a in levels]
        if len(arrays) != self.mips:
            raise ValueError("one array per mip level")
        total = sum(a.nbytes for a in arrays)
        self.fresh = False
        staging = Buffer(self.ctx, total, vk.VK_BUFFER_USAGE_TRANSFER_SRC_BIT)
        try:
            offsets, off = [], 0
            for a in arrays:
                staging.write(a, off)
                offsets.append(off)
                off += a.nbytes
            with submitter.record() as cmd:
                # host write -> transfer read is ordered by the submission itself;
                # undefined -> transfer-dst before the copy. Every texel is rewritten, so the old
                # contents do not matter, nor the layout a failed submission left unknown.
                self.layout = vk.VK_IMAGE_LAYOUT_UNDEFINED
                self.transition(cmd, vk.VK_IMAGE_LAYOUT_TRANSFER_DST_OPTIMAL, 0,
                                vk.VK_ACCESS_TRANSFER_WRITE_BIT, vk.VK_PIPELINE_STAGE_TOP_OF_PIPE_BIT,
                                vk.VK_PIPELINE_STAGE_TRANSFER_BIT)
                regions = []
                w, h, d = self.extent
                for m, off in enumerate(offsets):
                    sub = vk.VkImageSubresourceLayers(aspectMask=vk.VK_IMAGE_ASPECT_COLOR_BIT,
                                                      mipLevel=m, baseArrayLayer=0,
                                                      layerCount=self.layers)
                    ext = vk.VkExtent3D(width=max(w >> m, 1), height=max(h >> m, 1),
                                        depth=max(d >> m, 1) if self.is_3d else 1)
                    regions.append(vk.VkBufferImageCopy(bufferOffset=off, imageSubresource=sub,
                                                        imageOffset=vk.VkOffset3D(x=0, y=0, z=0),
                                                        imageExtent=ext))
                vk.vkCmdCopyBufferToImage(cmd, staging.handle, self.handle,
                                          vk.VK_IMAGE_LAYOUT_TRANSFER_DST_OPTIMAL, len(regions), regions)
                # transfer write -> compute shader read
                self.transition(cmd, vk.VK_IMAGE_LAYOUT_SHADER_READ_ONLY_OPTIMAL,
                                vk.VK_ACCESS_TRANSFER_WRITE_BIT, vk.VK_ACCESS_SHADER_READ_BIT,
                                vk.VK_PIPELINE_STAGE_TRANSFER_BIT, vk.VK_PIPELINE_STAGE_COMPUTE_SHADER_BIT)
        finally:
            staging.destroy()

    def upload_slabs(self, submitter: Submitter, fill, depth: int, buffers: int | None = None) -> None:
        """Fill a single-mip 3D image slab by slab of ``depth`` z-slices and leave it ready for
        sampling; the host holds ``buffers`` (default :data:`STAGING_BUFFERS`) staging slabs of
        texels, never more.

        ``fill(z0, z1, out)`` writes texels ``z0 .. z1 - 1`` into ``out``, an array of shape
        ``(z1 - z0, h, w[, c])`` of the format's channel dtype that maps the staging memory
        (write it in place; it is unmapped when ``fill`` returns). With two buffers the host
        fills slab k + 1 while the device copies slab k (each buffer has its own command buffer
        and fence, waited on before the buffer is rewritten). On a CPU device the first upload
        into the image also faults its pages in on a background thread (:class:`Prefault`).
        """
        upload_slabs_together(submitter, [(self, fill, depth)], buffers)

    def download(self, submitter: Submitter) -> np.ndarray:
        """Mip 0, layer 0 as a numpy array of shape (d, h, w[, c]) (3D) or (h, w[, c]); the image
        needs :data:`READBACK` usage. Its layout is restored afterwards (tests read uploads back)."""
        w, h, d = self.extent
        d = d if self.is_3d else 1
        buf = Buffer(self.ctx, self.texel_bytes * w * h * d, vk.VK_BUFFER_USAGE_TRANSFER_DST_BIT)
        try:
            with submitter.record() as cmd:
                old = self.layout
                # earlier transfer and shader writes -> this copy's transfer read
                self.transition(cmd, vk.VK_IMAGE_LAYOUT_TRANSFER_SRC_OPTIMAL,
                                vk.VK_ACCESS_TRANSFER_WRITE_BIT | vk.VK_ACCESS_SHADER_WRITE_BIT,
                                vk.VK_ACCESS_TRANSFER_READ_BIT, vk.VK_PIPELINE_STAGE_ALL_COMMANDS_BIT,
                                vk.VK_PIPELINE_STAGE_TRANSFER_BIT)
                self.record_copy_to_buffer(cmd, buf)
                # transfer write -> host read after the fence
                buffer_barrier(cmd, buf.handle, buf.size, vk.VK_ACCESS_TRANSFER_WRITE_BIT,
                               vk.VK_ACCESS_HOST_READ_BIT, vk.VK_PIPELINE_STAGE_TRANSFER_BIT,
                               vk.VK_PIPELINE_STAGE_HOST_BIT)
                if old != vk.VK_IMAGE_LAYOUT_UNDEFINED:  # transfer read -> later shader reads
                    self.transition(cmd, old, 0, vk.VK_ACCESS_SHADER_READ_BIT, vk.VK_PIPELINE_STAGE_TRANSFER_BIT,
                                    vk.VK_PIPELINE_STAGE_COMPUTE_SHADER_BIT)
            shape = (d, h, w) if self.is_3d else (h, w)
            return buf.read(self.channel_dtype).reshape(shape + ((self.channels,) if self.channels > 1 else ()))
        finally:
            buf.destroy()

    def record_copy_to_buffer(self, cmd, buffer: Buffer) -> None:
        """Copy mip 0, layer 0 into ``buffer`` (tightly packed); the image must be TRANSFER_SRC."""
        w, h, d = self.extent
        sub = vk.VkImageSubresourceLayers(aspectMask=vk.VK_IMAGE_ASPECT_COLOR_BIT, mipLevel=0,
                                          baseArrayLayer=0, layerCount=1)
        region = vk.VkBufferImageCopy(bufferOffset=0, imageSubresource=sub,
                                      imageOffset=vk.VkOffset3D(x=0, y=0, z=0),
                                      imageExtent=vk.VkExtent3D(width=w, height=h,
                                                                depth=d if self.is_3d else 1))
        regions = [region]
        vk.vkCmdCopyImageToBuffer(cmd, self.handle, vk.VK_IMAGE_LAYOUT_TRANSFER_SRC_OPTIMAL,
                                  buffer.handle, 1, regions)

    def record_clear(self, cmd, rgba=(0.0, 0.0, 0.0, 0.0)) -> None:
        """Fill every texel with ``rgba``; the image must be in TRANSFER_DST_OPTIMAL."""
        color = vk.VkClearColorValue(float32=[float(c) for c in rgba])
        rng = vk.VkImageSubresourceRange(aspectMask=vk.VK_IMAGE_ASPECT_COLOR_BIT, baseMipLevel=0,
                                         levelCount=self.mips, baseArrayLayer=0, layerCount=self.layers)
        ranges = [rng]
        vk.vkCmdClearColorImage(cmd, self.handle, vk.VK_IMAGE_LAYOUT_TRANSFER_DST_OPTIMAL, color, 1, ranges)


def _linear_fill_ok(ctx: Context, vk_format, usage: int, extent) -> bool:
    """Whether a 3D image of this format can be LINEAR and host-filled with the same sampling
    as an optimal one: only on a CPU device, with the optimal tiling's sampling features."""
    if ctx.device_type != "cpu":
        return False
    try:
        props = vk.vkGetPhysicalDeviceImageFormatProperties(
            ctx.physical_device, vk_format, vk.VK_IMAGE_TYPE_3D, vk.VK_IMAGE_TILING_LINEAR, usage, 0)
    except vk.VkError:
        return False
    m = props.maxExtent
    if any(e > lim for e, lim in zip(extent, (m.width, m.height, m.depth))):
        return False
    feats = vk.vkGetPhysicalDeviceFormatProperties(ctx.physical_device, vk_format)
    need = feats.optimalTilingFeatures & (vk.VK_FORMAT_FEATURE_SAMPLED_IMAGE_BIT
                                          | vk.VK_FORMAT_FEATURE_SAMPLED_IMAGE_FILTER_LINEAR_BIT)
    return (feats.linearTilingFeatures & need) == need


class _HostFill:
    """The mapped texels of a LINEAR image still in PREINITIALIZED layout: slabs are written
    straight into the image's memory (its row and slice pitches from the driver)."""

    def __init__(self, image: "Image"):
        ctx = image.ctx
        self.image = image
        sub = vk.VkImageSubresource(aspectMask=vk.VK_IMAGE_ASPECT_COLOR_BIT, mipLevel=0, arrayLayer=0)
        lay = vk.vkGetImageSubresourceLayout(ctx.device, image.handle, sub)
        w, h, d = image.extent
        raw = vk.vkMapMemory(ctx.device, image.memory, 0, image.memory_bytes, 0)
        self.mapped = True
        self.address = int(vk.ffi.cast("uintptr_t", vk.ffi.from_buffer(raw)))
        item = np.dtype(image.channel_dtype).itemsize
        shape, strides = (d, h, w), (int(lay.depthPitch), int(lay.rowPitch), image.texel_bytes)
        if image.channels > 1:
            shape, strides = shape + (image.channels,), strides + (item,)
        self.texels = np.ndarray(shape, image.channel_dtype, buffer=raw, offset=int(lay.offset), strides=strides)

    def close(self) -> None:
        if self.mapped:
            self.mapped = False
            self.texels = None
            vk.vkUnmapMemory(self.image.ctx.device, self.image.memory)


def upload_slabs_together(submitter: Submitter, jobs, buffers: int | None = None, after_step=None) -> None:
    """:meth:`Image.upload_slabs` of several images in lockstep through one set of staging buffers:
    slab 0 of every image, then slab 1 of every image, ... ``jobs`` holds ``(image, fill, depth)``.
    ``after_step(k)`` runs once every image's slab ``k`` has been filled (the bricks of one
    volume read the same source slices at step k: the caller lets their pages go there).
    """
    plans = []
    for image, fill, depth in jobs:
        if not image.is_3d or image.mips != 1:
            raise ValueError("upload_slabs fills single-mip 3D images; use upload()")
        w, h, d = image.extent
        depth = max(1, min(int(depth), d))
        plans.append((image, fill, depth, -(-d // depth)))
    if not plans:
        return
    steps = max(p[3] for p in plans)
    # LINEAR images never written yet are filled in place; the others through staging buffers
    direct = {i for i, p in enumerate(plans) if p[0].linear and p[0].layout == vk.VK_IMAGE_LAYOUT_PREINITIALIZED}
    staged = [p for i, p in enumerate(plans) if i not in direct]
    n = max(1, min(int(buffers or STAGING_BUFFERS), sum(p[3] for p in staged))) if staged else 0
    slab_bytes = max([p[2] * p[0].texel_bytes * p[0].extent[0] * p[0].extent[1] for p in staged] or [0])
    ctx = plans[0][0].ctx
    stagings, subs, prefaults, fills = [], [submitter], {}, {}
    try:
        for _ in range(n):
            stagings.append(Buffer(ctx, slab_bytes, vk.VK_BUFFER_USAGE_TRANSFER_SRC_BIT))
        subs += [Submitter(ctx) for _ in range(n - 1)]
        queued = 0
        for k in range(steps):
            for i, (image, fill, depth, count) in enumerate(plans):
                if k >= count:
                    continue
                if k == 0 and i in direct:
                    fills[i] = _HostFill(image)
                if k == 0 and image.fresh:
                    prefaults[i] = Prefault(ctx, image.memory, image.memory_bytes, image.memory_type,
                                            fills[i].address if i in direct else None)
                image.fresh = False
                z0, z1 = k * depth, min((k + 1) * depth, image.extent[2])
                if i in direct:
                    fill(z0, z1, fills[i].texels[z0:z1])
                    if k == count - 1:
                        if i in prefaults:  # it uses the mapping: stopped before the unmap
                            prefaults.pop(i).join()
                        fills.pop(i).close()
                        with submitter.record() as cmd:
                            # host writes -> shader reads: the submission makes them visible; the
                            # preinitialized -> read-only transition keeps the texels
                            image.transition(cmd, vk.VK_IMAGE_LAYOUT_SHADER_READ_ONLY_OPTIMAL,
                                             vk.VK_ACCESS_HOST_WRITE_BIT, vk.VK_ACCESS_SHADER_READ_BIT,
                                             vk.VK_PIPELINE_STAGE_HOST_BIT, vk.VK_PIPELINE_STAGE_COMPUTE_SHADER_BIT)
                else:
                    staging, sub = stagings[queued % n], subs[queued % n]
                    queued += 1
                    _queue_slab(image, staging, sub, fill, z0, depth)
                if i in prefaults:
                    w, h, d = image.extent
                    prefaults[i].written = min((k + 1) * depth, d) * image.texel_bytes * w * h
                    if k == count - 1:
                        prefaults.pop(i).join()
            if after_step is not None:
                after_step(k)
        for sub in subs:
            sub.wait()
    finally:
        for sub in subs:  # nothing is destroyed while a copy from it may still run
            try:
                sub.wait()
            except Exception:  # only after another error (a failed fill or wait): that one propagates
                pass
        for p in prefaults.values():
            p.join()
        for f in fills.values():
            f.close()
        for sub in subs[1:]:
            sub.destroy()
        for staging in stagings:
            staging.destroy()


def _queue_slab(image: Image, staging: Buffer, sub: Submitter, fill, z0: int, depth: int) -> None:
    """Fill slices ``z0 .. z0 + depth - 1`` (clipped) of ``image`` into ``staging`` and submit their
    copy on ``sub`` without waiting for it."""
    w, h, d = image.extent
    z1 = min(z0 + depth, d)
    texel_shape = (h, w) if image.channels == 1 else (h, w, image.channels)
    sub.wait()  # this buffer's previous copy has finished before it is rewritten
    with staging.mapped(image.channel_dtype) as flat:
        fill(z0, z1, flat[:(z1 - z0) * h * w * image.channels].reshape((z1 - z0,) + texel_shape))
    with sub.record(wait=False) as cmd:
        # host write -> transfer read is ordered by the submission itself.
        if z0 == 0:  # undefined -> transfer-dst once: every texel is written. A barrier orders
            # every later command in submission order, so it also precedes the other command
            # buffers' copies into this image.
            image.layout = vk.VK_IMAGE_LAYOUT_UNDEFINED
            image.transition(cmd, vk.VK_IMAGE_LAYOUT_TRANSFER_DST_OPTIMAL, 0, vk.VK_ACCESS_TRANSFER_WRITE_BIT,
                             vk.VK_PIPELINE_STAGE_TOP_OF_PIPE_BIT, vk.VK_PIPELINE_STAGE_TRANSFER_BIT)
        layers = vk.VkImageSubresourceLayers(aspectMask=vk.VK_IMAGE_ASPECT_COLOR_BIT, mipLevel=0,
                                             baseArrayLayer=0, layerCount=1)
        region = vk.VkBufferImageCopy(bufferOffset=0, imageSubresource=layers,
                                      imageOffset=vk.VkOffset3D(x=0, y=0, z=z0),
                                      imageExtent=vk.VkExtent3D(width=w, height=h, depth=z1 - z0))
        regions = [region]
        vk.vkCmdCopyBufferToImage(cmd, staging.handle, image.handle, vk.VK_IMAGE_LAYOUT_TRANSFER_DST_OPTIMAL,
                                  1, regions)
        if z1 == d:  # transfer write -> compute shader read; the barrier's first scope holds every
            # copy submitted before it (slabs go to disjoint texels: the copies need no order
            # among themselves)
            image.transition(cmd, vk.VK_IMAGE_LAYOUT_SHADER_READ_ONLY_OPTIMAL, vk.VK_ACCESS_TRANSFER_WRITE_BIT,
                             vk.VK_ACCESS_SHADER_READ_BIT, vk.VK_PIPELINE_STAGE_TRANSFER_BIT,
                             vk.VK_PIPELINE_STAGE_COMPUTE_SHADER_BIT)


class Sampler(Resource):
    """Linear (or nearest) filtering, clamp-to-edge, unnormalized coordinates off."""

    kind = "sampler"

    def __init__(self, ctx: Context, linear: bool = True, max_lod: float = 0.0):
        super().__init__(ctx)
        f = vk.VK_FILTER_LINEAR if linear else vk.VK_FILTER_NEAREST
        clamp = vk.VK_SAMPLER_ADDRESS_MODE_CLAMP_TO_EDGE
        info = vk.VkSamplerCreateInfo(
            magFilter=f, minFilter=f,
            mipmapMode=vk.VK_SAMPLER_MIPMAP_MODE_LINEAR if linear else vk.VK_SAMPLER_MIPMAP_MODE_NEAREST,
            addressModeU=clamp, addressModeV=clamp, addressModeW=clamp,
            minLod=0.0, maxLod=float(max_lod), borderColor=vk.VK_BORDER_COLOR_FLOAT_TRANSPARENT_BLACK)
        self.handle = vk.vkCreateSampler(ctx.device, info, None)
        self.own(vk.vkDestroySampler, self.handle)
        ctx.register(self)


def format_supported(ctx: Context, fmt: str, usage: int, is_3d: bool) -> bool:
    """Whether the device can create an image of this format and usage."""
    try:
        vk.vkGetPhysicalDeviceImageFormatProperties(
            ctx.physical_device, FORMATS[fmt][0],
            vk.VK_IMAGE_TYPE_3D if is_3d else vk.VK_IMAGE_TYPE_2D, vk.VK_IMAGE_TILING_OPTIMAL, usage, 0)
    except vk.VkErrorFormatNotSupported:
        return False
    return True


def check_extent_3d(ctx: Context, extent) -> None:
    """Refuse volumes beyond maxImageDimension3D (the per-format query can claim more)."""
    limit = ctx.max_image_dimension_3d
    if max(extent) > limit:
        raise DeviceError(f"volume of {extent[0]}x{extent[1]}x{extent[2]} voxels exceeds this "
                          f"device's maximum 3D image size of {limit} per axis; downsample or crop it")
