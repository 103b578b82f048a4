"""Volumes resident on the device: each volume's images and facts (:class:`GpuVolume`), the
bricks of a volume too large for one 3D image (:class:`BrickSet`), and the table of what a
renderer holds (:class:`Resident`): upload, bricks uploaded together, release."""

from __future__ import annotations

import os
import weakref

import numpy as np

from ..errors import VkvolError
from ..frame.diagnostics import check_extent
from ..frame.facts import VolumeFacts
from ..scene.settings import RenderSettings
from ..sources.upload import Upload
from ..sources.volume import Volume
from ..util import slabs  # read at call time: SLAB_BYTES and the page helpers may be set (tests do)
from ..util.slabs import is_lazy
from . import bricked

# The share of the device-local heap one volume may take; the rest is for outputs and the driver.
VOLUME_BUDGET = 0.9


class GpuVolume:
    """A volume's GPU images (value, lazily the precomputed gradients) and its facts."""

    def __init__(self, device, volume: Volume, precision: str, defer: bool = False):
        gpu, ctx = device.gpu, device.ctx
        check_extent(volume)  # a box without thickness shows nothing: refuse it in words
        gpu.check_extent_3d(ctx, volume.dims)
        # 8- and 16-bit integers map to texels without their range: it is taken from each slab
        # as the upload converts it (one pass over the source instead of two)
        gather = (not volume.range_known and not defer and volume.data.ndim == 3
                  and np.dtype(volume.data.dtype) in (np.dtype(t) for t in ("uint8", "int8", "uint16", "int16")))
        upload = Upload.choose(volume.data, precision, None if gather else volume.value_range)
        need = int(np.prod(volume.data.shape[:3], dtype=np.int64)) * upload.texel_bytes
        budget = ctx.device_local_heap_bytes() * VOLUME_BUDGET
        if need > budget:
            raise VkvolError(f"volume needs {need / 2**20:.0f} MiB of device memory, over the "
                             f"{budget / 2**20:.0f} MiB one volume may use ({VOLUME_BUDGET:.0%} of the "
                             f"{ctx.device_local_heap_bytes() / 2**20:.0f} MiB heap); downsample it, "
                             "or store float data as half precision")
        # host_fill: on a CPU device, texels are written straight into the image (no staging)
        self.image = gpu.Image(ctx, volume.dims, upload.fmt, gpu.SAMPLED, view="3d", host_fill=True)
        # deferred (bricks uploaded together, Resident.upload_bricks): the (fill, depth) to run
        self.deferred = upload.slab_filler(volume.data, release=False) if defer else None
        try:
            # Slab by slab: the host holds one slab of texels, never a full-size copy.
            ranges = [] if gather else None
            if not defer:
                self.image.upload_slabs(device.submitter, *upload.slab_filler(volume.data, ranges=ranges))
            if ranges:
                volume.record_range(min(lo for lo, _ in ranges), max(hi for _, hi in ranges))
            self.facts = VolumeFacts.of(volume, upload)
        except Exception:
            self.image.destroy()
            raise
        self.gradients: dict[str, object] = {}
        self.precompute_ms: dict[str, float] = {}
        self.brick_ranges: np.ndarray | None = None  # (gz, gy, gx, 2) texel min, max
        self.label_mask = None  # (visible-label key, r32f image): a label volume's visibility mask
        self.channel_brick_ranges: np.ndarray | None = None  # (gz, gy, gx, c, 2), data units (vkvol.classify.channels)

    def memory_bytes(self) -> dict[str, int]:
        out = {"value": self.image.memory_bytes}
        for fmt, img in self.gradients.items():
            out[f"gradient_{fmt}"] = img.memory_bytes
        if self.label_mask is not None:
            out["label_mask"] = self.label_mask[1].memory_bytes
        return out

    def destroy(self) -> None:
        for img in self.gradients.values():
            img.destroy()
        self.gradients = {}
        if self.label_mask is not None:
            mask, self.label_mask = self.label_mask[1], None
            mask.destroy()
        self.image.destroy()


class BrickSet:
    """The resident bricks of a bricked volume, as :meth:`Renderer.upload` returns them."""

    def __init__(self, bricks: list):
        self.bricks = bricks

    def memory_bytes(self) -> dict[str, int]:
        out: dict[str, int] = {}
        for gv in self.bricks:
            for k, v in gv.memory_bytes().items():
                out[k] = out.get(k, 0) + v
        return out

    @property
    def precompute_ms(self) -> dict[str, float]:
        out: dict[str, float] = {}
        for gv in self.bricks:
            for k, v in gv.precompute_ms.items():
                out[k] = out.get(k, 0.0) + v
        return out


def _free_volume(lock, pending: list, gv: GpuVolume) -> None:
    """A Volume's finalizer: free its GPU images now, or, while another thread is inside the
    renderer (the finalizer runs in whichever thread collects the Volume), at its next call."""
    if lock.acquire(blocking=False):
        try:
            gv.destroy()
        finally:
            lock.release()
    else:
        pending.append(gv)


class Resident:
    """What one renderer holds on the device, keyed by the Volume objects: ``volumes`` (one
    :class:`GpuVolume` each), ``bricked`` (the bricks of each whole volume: ((size, ghost),
    [(placement, brick Volume)])), and ``pending`` (volumes collected while another thread held
    the renderer's ``lock``). The caller holds ``lock`` in every method."""

    def __init__(self, device, lock):
        self.device = device
        self.lock = lock
        self.pending: list[GpuVolume] = []
        self.volumes: "weakref.WeakKeyDictionary[Volume, GpuVolume]" = weakref.WeakKeyDictionary()
        self.bricked: "weakref.WeakKeyDictionary[Volume, tuple]" = weakref.WeakKeyDictionary()

    def free_pending(self) -> None:
        while self.pending:
            self.pending.pop().destroy()

    def upload(self, volume: Volume):
        """Make ``volume`` resident: its :class:`GpuVolume`, or the :class:`BrickSet` of a volume
        beyond one 3D image."""
        if not isinstance(volume, Volume):
            raise VkvolError("render() needs a vkvol.Volume")
        ctx = self.device.ctx
        gv = self.volumes.get(volume)
        if gv is None and max(volume.dims) > ctx.max_image_dimension_3d:
            # beyond one 3D image: its bricks (those of the last bricked render, else the default settings')
            if volume in self.bricked:
                self.upload_bricks(self.bricked[volume][1])
                return BrickSet([self.upload(bv) for _, bv in self.bricked[volume][1]])
            whole = bricked.WholeVolume(volume.dims, volume.spacing, volume.origin, volume.value_range,
                                        volume.data.dtype)
            ghost = bricked.default_ghost()
            size = bricked.auto_brick_size(volume.dims, ctx.max_image_dimension_3d, ghost)
            parts = self.bricks_of(volume, whole, size, ghost)
            self.upload_bricks(parts)
            return BrickSet([self.upload(bv) for _, bv in parts])
        if gv is None:
            held = self.bricked.pop(volume, None)  # rendered as one image now: its forced bricks go
            for _, bv in held[1] if held is not None else ():
                self.release(bv)
            gv = GpuVolume(self.device, volume, self.device.precision)
            self.volumes[volume] = gv
            weakref.finalize(volume, _free_volume, self.lock, self.pending, gv)
        return gv

    def upload_bricks(self, parts) -> None:
        """Make the bricks ``(placement, brick Volume)`` of one volume resident together. Bricks
        at the same height are uploaded in lockstep (``gpu.upload_slabs_together``): step k reads
        the same source slices for each of them, so a memory-mapped source's pages are read
        and let go once per step, not once per brick (bricks cut along x each touch every page
        of their slices: 6000x512x512 read the file 12 times). Already resident bricks are kept."""
        todo = [(pl, bv) for pl, bv in parts if bv not in self.volumes]
        if len(todo) < 2:
            return
        made = []
        try:
            for _, bv in todo:
                made.append(GpuVolume(self.device, bv, self.device.precision, defer=True))
            rows: dict = {}  # (z offset, z size) -> indices of todo
            for i, (pl, _) in enumerate(todo):
                rows.setdefault((pl.offset[2], pl.shape[2]), []).append(i)
            for members in rows.values():
                source = todo[members[0]][1].data
                whole_slice = int(np.prod(todo[members[0]][0].dims[:2], dtype=np.int64))
                # one depth for the row (step k: the same slices for every brick), its source
                # slices together within SLAB_BYTES
                depth = min([made[i].deferred[1] for i in members]
                            + [slabs.slab_depth((todo[members[0]][0].shape[2], 1, whole_slice),
                                                source.dtype.itemsize, slabs.SLAB_BYTES)])
                mapped = slabs.shared_mapping(source)
                self.device.gpu.upload_slabs_together(
                    self.device.submitter, [(made[i].image, made[i].deferred[0], depth) for i in members],
                    after_step=None if mapped is None else (lambda k, m=mapped: slabs.release_pages(m)))
        except Exception:
            for gv in made:
                gv.destroy()
            raise
        for (_, bv), gv in zip(todo, made):
            gv.deferred = None
            self.volumes[bv] = gv
            weakref.finalize(bv, _free_volume, self.lock, self.pending, gv)

    def release(self, volume: Volume) -> None:
        """Free a volume's GPU images (its bricks' too)."""
        gv = self.volumes.pop(volume, None)
        if gv is not None:
            gv.destroy()
        held = self.bricked.pop(volume, None)
        for _, bv in held[1] if held is not None else ():
            gv = self.volumes.pop(bv, None)
            if gv is not None:
                gv.destroy()

    def brick_size(self, volume, settings: RenderSettings) -> int | None:
        """The interior size of the bricks to render ``volume`` as, or None for one image: the
        settings' brick size, else AUTO_BRICK_SIZE when an axis exceeds the device's 3D image."""
        if settings.brick_size is not None:
            return settings.brick_size
        if not isinstance(volume, Volume) or volume in self.volumes:
            return None
        limit = self.device.ctx.max_image_dimension_3d
        if max(volume.dims) <= limit:
            return None
        bricked.check_settings(settings)
        ghost = max(bricked.ghost_voxels(settings), bricked.default_ghost())
        return bricked.auto_brick_size(volume.dims, limit, ghost)

    def bricks_budget(self) -> float:
        """Device memory a bricked volume may take: VOLUME_BUDGET of the device-local heap; on a
        CPU device (lavapipe), whose device memory is host memory and whose heap size is nominal
        (2 GiB on Mesa 22.3, whatever the RAM), three quarters of physical memory when that is larger.
        Each brick is one image, and one allocation, of at most a few hundred MiB."""
        ctx = self.device.ctx
        budget = ctx.device_local_heap_bytes() * VOLUME_BUDGET
        if ctx.device_type == "cpu":
            try:
                ram = os.sysconf("SC_PHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
            except (ValueError, OSError, AttributeError):
                ram = 0
            budget = max(budget, 0.75 * ram)
        return budget

    def bricks_of(self, volume: Volume, whole, size: int, ghost: int) -> list:
        """The (placement, brick Volume) pairs of ``volume`` (made once per size and ghost; each
        brick's array is a view of the volume's, uploaded slab by slab on first use)."""
        key = (size, ghost)
        held = self.bricked.get(volume)
        if held is not None and held[0][0] == size and held[0][1] >= ghost:
            return held[1]  # wider ghosts than needed render the same image
        if held is not None:
            del self.bricked[volume]
            for _, bv in held[1]:
                self.release(bv)
        limit = self.device.ctx.max_image_dimension_3d
        parts = []
        for i, pl in enumerate(bricked.plan(volume.dims, size, ghost)):
            if max(pl.shape) > limit:
                raise VkvolError(f"brick size {size} with {ghost} ghost voxels a side exceeds this device's "
                                 f"3D image limit of {limit}; use a brick size of at most {limit - 2 * ghost}")
            # a view of in-memory and mapped arrays; a lazy source (zarr, dask) stays lazy
            data = bricked.LazyBrick(volume.data, pl) if is_lazy(volume.data) else volume.data[pl.slices]
            parts.append((pl, bricked.brick_volume(data, pl, whole, name=f"{volume.name} brick {i}")))
        upload = Upload.choose(volume.data, self.device.precision, volume.value_range)
        need = sum(int(np.prod(pl.shape, dtype=np.int64)) for pl, _ in parts) * upload.texel_dtype.itemsize
        budget = self.bricks_budget()
        if need > budget:
            raise VkvolError(f"the bricks need {need / 2**20:.0f} MiB of device memory, over the "
                             f"{budget / 2**20:.0f} MiB one volume may use; downsample the volume")
        self.bricked[volume] = (key, parts)
        return parts
