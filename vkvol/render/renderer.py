"""The glue: scene + volume -> GPU calls -> numpy image.

A :class:`Renderer` owns one Vulkan context and everything it creates on it. Volumes stay
resident on the GPU across renders (keyed by the Volume object), pipelines are created once per
combination of specialization constants. A frame is packed as data by
:func:`vkvol.frame.pack.pack_frame` and run here pass by pass; :meth:`Renderer.render` only binds,
dispatches and reads back.
"""

from __future__ import annotations

import functools
import os
import threading
import time
import weakref
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..contract import layout, modes
from ..frame.diagnostics import check_extent
from ..errors import DeviceError, VkvolError
from ..frame.facts import Pass, VolumeFacts
from ..frame.pack import fill_volume, pack_frame
from ..scene.objects import Camera
from ..scene.settings import Environment, RenderSettings
from ..classify.labels import label_brick_values, overlay_brick_values
from ..classify.skipping import brick_values, decode_ordered, ordered_init
from ..util.slabs import is_lazy
from ..sources.upload import Upload
from ..sources.volume import Volume

# Formats the fetch probe measures: every format a volume or a precomputed gradient is stored in.
PROBE_FORMATS = ("r8", "r16", "r16f", "r32f", "rgba8", "rgba16f")
# The share of the device-local heap one volume may take; the rest is for outputs and the driver.
VOLUME_BUDGET = 0.9


class _GpuVolume:
    """A volume's GPU images (value, lazily the precomputed gradients) and its facts."""

    def __init__(self, renderer: "Renderer", volume: Volume, precision: str, defer: bool = False):
        from .. import gpu
        ctx = renderer.ctx
        check_extent(volume)  # a box without thickness shows nothing: refuse it in words
        gpu.check_extent_3d(ctx, volume.dims)
        # 8- and 16-bit integers map to texels without their range: it is taken from each slab
        # as the upload converts it (one pass over the source instead of two)
        gather = (volume._range is None and not defer and volume.data.ndim == 3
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
        # deferred (bricks uploaded together, Renderer._upload_bricks): the (fill, depth) to run
        self.deferred = upload.slab_filler(volume.data, release=False) if defer else None
        try:
            # Slab by slab: the host holds one slab of texels, never a full-size copy.
            ranges = [] if gather else None
            if not defer:
                self.image.upload_slabs(renderer.submitter, *upload.slab_filler(volume.data, ranges=ranges))
            if ranges:
                volume._range = (min(lo for lo, _ in ranges), max(hi for _, hi in ranges))  # Volume's own cache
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


class _BrickSet:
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


@dataclass
class RenderResult:
    """A rendered frame.

    ``rgba`` is linear, premultiplied float32 (h, w, 4), row 0 at the top. ``aov`` holds
    ``N`` (h, w, 3) world unit normals, ``P`` (h, w, 3) world positions, ``Z`` (h, w) distance
    from the camera and ``A`` (h, w) alpha when AOVs were asked for (NaN / +inf where nothing was
    hit). ``gpu_ms`` is the dispatch time from GPU timestamps, ``wall_ms`` the host time of the
    frame including readback. ``counters`` (bench) counts rays, samples, shaded samples and
    texture fetches.
    """

    rgba: np.ndarray
    aov: dict = field(default_factory=dict)
    gpu_ms: float = float("nan")
    wall_ms: float = float("nan")
    counters: dict | None = None
    metadata: dict = field(default_factory=dict)
    background: tuple = (0.0, 0.0, 0.0)

    def __repr__(self) -> str:
        h, w = self.rgba.shape[:2]
        extra = f", aov={sorted(self.aov)}" if self.aov else ""
        return (f"RenderResult({w}x{h}, mode={self.metadata.get('vkvol:mode', '?')}, "
                f"gpu_ms={self.gpu_ms:.2f}{extra})")

    def _repr_png_(self) -> bytes:
        from ..util.imageio import encode_png
        return encode_png(self.rgba, background=self.background)


def pipeline_cache_dir() -> Path | None:
    """Where compiled pipelines persist between processes: ``VKVOL_PIPELINE_CACHE`` names the
    folder (``0`` or empty turns the cache off); by default ``$XDG_CACHE_HOME/vkvol``, else
    ``~/.cache/vkvol``."""
    env = os.environ.get("VKVOL_PIPELINE_CACHE")
    if env is not None:
        return None if env.strip() in ("", "0") else Path(env)
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "vkvol"


def _serialized(method=None, *, needs_open: bool = True):
    """Run a public :class:`Renderer` method under the renderer's lock, one call at a time, and
    give Vulkan errors one line (a :class:`DeviceError`); when the device is lost, the renderer
    closes (everything on the device is gone) and says so."""
    if method is None:
        return functools.partial(_serialized, needs_open=needs_open)

    @functools.wraps(method)
    def serialized(self, *args, **kwargs):
        with self._lock:
            self._free_pending()
            if needs_open and self.ctx.closed:
                raise VkvolError("this Renderer " + ("closed when its Vulkan device was lost" if self.ctx.lost
                                                     else "is closed") + "; create a new one")
            try:
                return method(self, *args, **kwargs)
            except self._gpu.VulkanError as exc:
                error = self._gpu.vulkan_error(self.ctx, exc)
            except DeviceError as exc:
                if not self.ctx.lost:
                    raise
                error = exc
            if self.ctx.lost and not self.ctx.closed:
                try:
                    self._close()
                except Exception:
                    pass  # the loss is the error to report
                error = DeviceError(f"{error}: this Renderer has closed; try again with a new one "
                                    "(with a smaller image or volume if it recurs)")
            raise error from None
    return serialized


def _free_volume(lock, pending: list, gv: "_GpuVolume") -> None:
    """A Volume's finalizer: free its GPU images now, or, while another thread is inside the
    renderer (the finalizer runs in whichever thread collects the Volume), at its next call."""
    if lock.acquire(blocking=False):
        try:
            gv.destroy()
        finally:
            lock.release()
    else:
        pending.append(gv)


def default_camera(volume: Volume, **kwargs) -> Camera:
    """The orbit camera that frames the volume's bounding sphere."""
    radius = 0.5 * float(np.linalg.norm(volume.world_max - volume.world_min))
    return Camera.orbit(volume.center, max(radius, 1e-6), **kwargs)


class Renderer:
    """Ray-casts volumes with Vulkan compute.

    Parameters
    ----------
    validation : bool, optional
        Run with the Khronos validation layer; any validation error raises. Default:
        ``VKVOL_VALIDATION=1``.
    device : str, optional
        Device index or name substring (default ``VKVOL_DEVICE`` or the best GPU).
    workgroup : (int, int)
        Local size of the ray-casting shader (a specialization constant). 8x8 measured best on
        lavapipe, with 8x2 to 32x2 within a few percent (docs/performance.md).
    precision : ``auto`` or ``half``
        ``half`` stores float volumes as R16F: half the memory, and about 10 % slower on
        lavapipe, which filters 16-bit formats more slowly than R32F.

    Compiled pipelines persist in a VkPipelineCache file (see :func:`pipeline_cache_dir`;
    ``VKVOL_PIPELINE_CACHE=0`` turns it off), written by :meth:`close`.
    Use as a context manager, or call :meth:`close`.

    **Threads.** A Renderer may be shared between threads: its public methods (:meth:`render`,
    :meth:`upload`, :meth:`release`, :meth:`sample_gradients`, :meth:`fetch_probe`,
    :meth:`memory_bytes`, :meth:`precompute_ms`, :meth:`live_counts`, :meth:`close`) hold one
    lock for the whole call, so calls from several threads run one after another, never
    interleaved (one queue, one command buffer). For renders that run at the same time, give
    each thread a Renderer of its own: renderers share nothing.

    **Faults.** Errors of the device are :class:`~vkvol.errors.DeviceError` with one line.
    Running out of device memory (uploading a volume, making an output image, computing
    gradients) frees whatever the failed call allocated and leaves the renderer usable: what it
    held before is still resident, and the next call may try again (with a smaller image or
    volume). A lost device cannot be recovered: the renderer frees everything and closes, and
    every later call but :meth:`close`, :meth:`release` and :meth:`live_counts` raises
    :class:`~vkvol.errors.VkvolError`; create a new Renderer.
    """

    def __init__(self, validation: bool | None = None, device: str | None = None,
                 workgroup: tuple[int, int] = (8, 8), precision: str = "auto"):
        from .. import gpu  # loaded here so ``import vkvol`` needs no libvulkan
        self._gpu = gpu
        self._lock = threading.RLock()  # see "Threads" above; reentrant: render() calls upload()
        self._pending: list[_GpuVolume] = []  # volumes collected while another thread held the lock
        self.ctx = gpu.Context(validation=validation, device=device)
        try:
            self._create(workgroup, precision)
        except gpu.VulkanError as exc:
            self.ctx.close()
            raise gpu.vulkan_error(self.ctx, exc) from None
        except BaseException:
            self.ctx.close()
            raise

    def _create(self, workgroup, precision):
        gpu, ctx = self._gpu, self.ctx
        if precision not in ("auto", "half"):
            raise VkvolError(f"precision must be auto or half, got {precision!r}")
        self.precision = precision
        self.workgroup = tuple(int(w) for w in workgroup)
        if self.workgroup[0] * self.workgroup[1] > ctx.max_compute_workgroup_invocations:
            raise VkvolError(f"workgroup {self.workgroup} exceeds the device's limit")
        self.submitter = gpu.Submitter(ctx)
        self.timestamps = gpu.Timestamps(ctx, 2)
        self.pipeline_cache = gpu.PipelineCache(ctx, pipeline_cache_dir())
        self.program = self._program(layout.RAYCAST, "raycast.spv")
        self.dset = gpu.DescriptorSet(self.program)
        # Read at every sample: device-local, rewritten inside each frame's command buffer.
        self.params = gpu.Buffer(ctx, layout.RENDER_PARAMS.dtype.itemsize, gpu.buffer_usage("storage"),
                                 location="device")
        self.counters = gpu.Buffer(ctx, 4 * layout.N_COUNTERS, gpu.buffer_usage("storage"))
        self.sampler = gpu.Sampler(ctx, linear=True, max_lod=16.0)
        self.tf_image = gpu.Image(ctx, (layout.TF_WIDTH, layout.TF_ROWS, 1), "rgba32f", gpu.SAMPLED)
        self._tf_bytes = b""
        self.tf2d_image = None  # created on the first render with a 2D TF
        self._tf2d_bytes = b""
        self.label_image = None  # the label table, (re)made for the label count of the render
        self._label_bytes = b""
        self.channel_tf_image = None  # created on the first render of a multi-channel volume
        self._channel_tf_bytes = b""
        self._create_dummies()
        # The BRICKS grid of the volume being rendered: one device-local buffer owned by the
        # renderer, grown when a grid needs more room and rewritten when the TF, iso values,
        # window or mode change.
        self.bricks = gpu.Buffer(ctx, 8, gpu.buffer_usage("storage"), location="device")
        self._bricks_key = None
        self._volumes: "weakref.WeakKeyDictionary[Volume, _GpuVolume]" = weakref.WeakKeyDictionary()
        self._outputs: dict[str, tuple] = {}  # name -> (image, readback buffer)
        self._envs: dict[tuple, tuple] = {}    # (id(cube), irradiance) -> (cube ref, irradiance img, reflection img)
        # The path tracer's environment sampling table (vkvol/lighting/envsample.py): (cube ref, buffer).
        self._env_cdf: tuple | None = None
        self.dummy_buffer = gpu.Buffer(ctx, 16, gpu.buffer_usage("storage"), location="device")
        self._programs: dict[str, object] = {}
        self._lean = self._lean_programs()
        # One executor per pass name of vkvol.frame.pack; each returns what it wrote, by the names in
        # the pass's ``writes``, and the raycast pass (render()'s own) binds those.
        self._executors = {"tf": self._run_tf, "tf2d": self._run_tf2d, "gradients": self._run_gradients,
                           "brick_ranges": self._run_brick_ranges, "bricks": self._run_bricks,
                           "env": self._run_env, "light_volume": self._run_light_volume,
                           "labels": self._run_labels, "overlay": self._run_overlay,
                           "label_mask": self._run_label_mask,
                           "channel_tf": self._run_channel_tf, "channel_bricks": self._run_channel_bricks,
                           "env_light_volumes": self._run_env_light_volumes, "majorants": self._run_majorants}
        # Light volumes by slot (one per shadowed light): (key, image), remade only when the
        # volume, the light's direction, the TF, the iso set or the resolution change.
        self._light_volumes: dict[int, tuple] = {}
        self.light_volume_sweeps = 0  # light volumes swept so far (tests check the caching)
        self._env_light_volumes: tuple | None = None  # (key, image): environment occlusion's stacked light volumes
        # The path tracer's majorant per brick (bound at BRICKS), remade when the volume, TF or window change.
        self.majorants = gpu.Buffer(ctx, 16, gpu.buffer_usage("storage"), location="device")
        self._majorants_key = None
        self._trace_dset = None  # the path tracer's descriptor set, made on first use
        self._multivolume = None  # multi-volume frames' resources (vkvol.render.multivolume), made on first use
        # Bricked volumes: the bricks of each whole volume ((size, ghost), [(placement, Volume)]),
        # and the composited prefix a chained segment continues (rgba rows over state rows).
        self._bricked: "weakref.WeakKeyDictionary[Volume, tuple]" = weakref.WeakKeyDictionary()
        self._segment_prefix = None

    def _create_dummies(self) -> None:
        """Bindings a variant does not read still need something bound: 1-texel dummies."""
        gpu, ctx = self._gpu, self.ctx
        self.dummy3d = gpu.Image(ctx, (1, 1, 1), "rgba8", gpu.SAMPLED, view="3d")
        self.dummy3d.upload(self.submitter, [np.zeros((1, 1, 1, 4), np.uint8)])
        self.dummy_storage = gpu.Image(ctx, (1, 1, 1), "rgba32f", gpu.STORAGE)
        gpu.prepare_storage(self.submitter, self.dummy_storage)
        self.dummy2d = gpu.Image(ctx, (1, 1, 1), "rgba8", gpu.SAMPLED)
        self.dummy2d.upload(self.submitter, [np.zeros((1, 1, 4), np.uint8)])
        self.dummy_cube = gpu.Image(ctx, (1, 1, 1), "rgba16f", gpu.SAMPLED, view="cube")
        self.dummy_cube.upload(self.submitter, [np.zeros((6, 1, 1, 4), np.float16)])

    def _program(self, shader_layout, spv_name: str, dispatch_base: bool = False):
        return self._gpu.Program(self.ctx, shader_layout, spv_name, cache=self.pipeline_cache,
                                 dispatch_base=dispatch_base)

    def _lean_programs(self) -> dict:
        """The lean ray casters by .spv name (layout.LEAN_MODULES), loaded (modules only, no
        pipeline) with raycast.spv so that all come from one build; a ``VKVOL_SPV_DIR`` build
        without them (an older tree's, tools/ab_shaders.py) has none and renders with its raycast.spv."""
        programs = {}
        for name in layout.LEAN_MODULES:
            try:
                programs[name] = self._helper_program(name, layout.RAYCAST, name)
            except DeviceError:
                if not os.environ.get("VKVOL_SPV_DIR"):
                    raise
        return programs

    def _raycast_program(self, constants: dict):
        """The lean ray caster for these constants (layout.lean_module), else raycast.spv: a lean
        module's pipelines are two to six times faster to create on lavapipe, and render the same
        pixels. All have RAYCAST's set layout, so self.dset binds to any."""
        return self._lean.get(layout.lean_module(constants), self.program)

    def _helper_program(self, key: str, shader_layout, spv_name: str, dispatch_base: bool = False):
        """A pass's program, created on first use."""
        if key not in self._programs:
            self._programs[key] = self._program(shader_layout, spv_name, dispatch_base)
        return self._programs[key]

    # -- resources ------------------------------------------------------------------------------

    def _free_pending(self) -> None:
        while self._pending:
            self._pending.pop().destroy()

    @_serialized
    def upload(self, volume: Volume) -> _GpuVolume:
        """Make ``volume`` resident (done by :meth:`render` on first use)."""
        if not isinstance(volume, Volume):
            raise VkvolError("render() needs a vkvol.Volume")
        gv = self._volumes.get(volume)
        if gv is None and max(volume.dims) > self.ctx.max_image_dimension_3d:
            # beyond one 3D image: its bricks (those of the last bricked render, else the default settings')
            if volume in self._bricked:
                self._upload_bricks(self._bricked[volume][1])
                return _BrickSet([self.upload(bv) for _, bv in self._bricked[volume][1]])
            from . import bricked
            whole = bricked.WholeVolume(volume.dims, volume.spacing, volume.origin, volume.value_range,
                                        volume.data.dtype)
            ghost = bricked.default_ghost()
            size = bricked.auto_brick_size(volume.dims, self.ctx.max_image_dimension_3d, ghost)
            parts = self._bricks_of(volume, whole, size, ghost)
            self._upload_bricks(parts)
            return _BrickSet([self.upload(bv) for _, bv in parts])
        if gv is None:
            held = self._bricked.pop(volume, None)  # rendered as one image now: its forced bricks go
            for _, bv in held[1] if held is not None else ():
                self.release(bv)
            gv = _GpuVolume(self, volume, self.precision)
            self._volumes[volume] = gv
            weakref.finalize(volume, _free_volume, self._lock, self._pending, gv)
        return gv

    def _upload_bricks(self, parts) -> None:
        """Make the bricks ``(placement, brick Volume)`` of one volume resident together. Bricks
        at the same height are uploaded in lockstep (``gpu.upload_slabs_together``): step k reads
        the same source slices for each of them, so a memory-mapped source's pages are read
        and let go once per step, not once per brick (bricks cut along x each touch every page
        of their slices: 6000x512x512 read the file 12 times). Already resident bricks are kept."""
        from .. import gpu
        from ..util.slabs import SLAB_BYTES, release_pages, shared_mapping, slab_depth
        todo = [(pl, bv) for pl, bv in parts if bv not in self._volumes]
        if len(todo) < 2:
            return
        made = []
        try:
            for _, bv in todo:
                made.append(_GpuVolume(self, bv, self.precision, defer=True))
            rows: dict = {}  # (z offset, z size) -> indices of todo
            for i, (pl, _) in enumerate(todo):
                rows.setdefault((pl.offset[2], pl.shape[2]), []).append(i)
            for members in rows.values():
                source = todo[members[0]][1].data
                whole_slice = int(np.prod(todo[members[0]][0].dims[:2], dtype=np.int64))
                # one depth for the row (step k: the same slices for every brick), its source
                # slices together within SLAB_BYTES
                depth = min([made[i].deferred[1] for i in members]
                            + [slab_depth((todo[members[0]][0].shape[2], 1, whole_slice),
                                          source.dtype.itemsize, SLAB_BYTES)])
                mapped = shared_mapping(source)
                gpu.upload_slabs_together(
                    self.submitter, [(made[i].image, made[i].deferred[0], depth) for i in members],
                    after_step=None if mapped is None else (lambda k, m=mapped: release_pages(m)))
        except Exception:
            for gv in made:
                gv.destroy()
            raise
        for (_, bv), gv in zip(todo, made):
            gv.deferred = None
            self._volumes[bv] = gv
            weakref.finalize(bv, _free_volume, self._lock, self._pending, gv)

    @_serialized(needs_open=False)
    def release(self, volume: Volume) -> None:
        """Free a volume's GPU images (its bricks' too) now rather than when the Volume is garbage-collected."""
        gv = self._volumes.pop(volume, None)
        if gv is not None:
            gv.destroy()
        held = self._bricked.pop(volume, None) if hasattr(self, "_bricked") else None
        for _, bv in held[1] if held is not None else ():
            gv = self._volumes.pop(bv, None)
            if gv is not None:
                gv.destroy()

    def _output(self, name: str, size: tuple[int, int]):
        cur = self._outputs.get(name)
        if cur is not None and cur[0].extent[:2] == size:
            return cur
        if cur is not None:  # out of the table first: never handed out destroyed if what follows fails
            del self._outputs[name]
            cur[0].destroy()
            cur[1].destroy()
        self._outputs[name] = self._new_output(size)
        return self._outputs[name]

    def _new_output(self, size: tuple[int, int]) -> tuple:
        """An RGBA32F storage image of ``size`` and its readback buffer (the caller owns both)."""
        gpu = self._gpu
        img = gpu.Image(self.ctx, (size[0], size[1], 1), "rgba32f", gpu.STORAGE)
        try:
            buf = gpu.Buffer(self.ctx, size[0] * size[1] * 16, gpu.buffer_usage("readback"))
        except BaseException:
            img.destroy()
            raise
        return img, buf

    # -- the passes of a frame (vkvol.frame.pack), one executor each ------------------------------

    def _run_tf(self, p: Pass, gv: _GpuVolume) -> dict:
        raw = p.args["rows"].tobytes()
        if raw != self._tf_bytes:  # re-upload only when the TF changed
            self._tf_bytes = b""  # unknown until the upload succeeds
            self.tf_image.upload(self.submitter, [p.args["rows"]])
            self._tf_bytes = raw
        return {"tf": self.tf_image}

    def _run_tf2d(self, p: Pass, gv: _GpuVolume) -> dict:
        if self.tf2d_image is None:
            self.tf2d_image = self._gpu.Image(self.ctx, (layout.TF2D_WIDTH, layout.TF2D_ROWS, 1), "rgba32f",
                                              self._gpu.SAMPLED)
        raw = p.args["table"].tobytes()
        if raw != self._tf2d_bytes:  # re-upload only when the table changed
            self._tf2d_bytes = b""
            self.tf2d_image.upload(self.submitter, [p.args["table"]])
            self._tf2d_bytes = raw
        return {"tf2d": self.tf2d_image}

    def _run_labels(self, p: Pass, gv: _GpuVolume) -> dict:
        """The label table image: re-uploaded only when the table changed (hiding a label)."""
        table = p.args["image"]
        extent = (table.shape[1], table.shape[0], 1)
        if self.label_image is not None and tuple(self.label_image.extent) != extent:
            old, self.label_image = self.label_image, None
            old.destroy()
        if self.label_image is None:
            self._label_bytes = b""
            self.label_image = self._gpu.Image(self.ctx, extent, "rgba32f", self._gpu.SAMPLED)
        raw = table.tobytes()
        if raw != self._label_bytes:
            self._label_bytes = b""
            self.label_image.upload(self.submitter, [table])
            self._label_bytes = raw
        return {"label_table": self.label_image}

    def _run_label_mask(self, p: Pass, gv: _GpuVolume) -> dict:
        """A label volume's 0/1 visibility mask (label_mask.comp), kept while the visible labels hold."""
        gpu, key = self._gpu, p.args["key"]
        held, gv.label_mask = gv.label_mask, None
        if held is not None and held[0] == key:
            gv.label_mask = held
            return {"label_mask": held[1]}
        img = held[1] if held is not None else gpu.Image(self.ctx, gv.facts.dims, "r32f", gpu.STORAGE_SAMPLED,
                                                         view="3d")
        program = self._helper_program("label_mask", layout.LABEL_MASK, "label_mask.spv")
        try:
            gpu.run_once(self.submitter, program, {}, {
                "LM_PARAMS": p.args["params"], "LM_LABELS": (gv.image, self.sampler),
                "LM_TABLE": (self.label_image, self.sampler), "LM_OUT": (img,)},
                [(d + 3) // 4 for d in gv.facts.dims], target=img, timestamps=self.timestamps)
        except Exception:
            img.destroy()
            raise
        t = self.timestamps.read_ns()
        gv.precompute_ms["label_mask"] = (t[1] - t[0]) / 1e6
        gv.label_mask = (key, img)
        return {"label_mask": img}

    def _run_overlay(self, p: Pass, gv: _GpuVolume) -> dict:
        """The overlay's label volume, resident as any volume (uploaded once)."""
        return {"overlay": self.upload(p.args["volume"]).image}
    def _run_channel_tf(self, p: Pass, gv: _GpuVolume) -> dict:
        """The channels' TF rows (vkvol.classify.channels), re-uploaded only when they change."""
        if self.channel_tf_image is None:
            self.channel_tf_image = self._gpu.Image(self.ctx, (layout.TF_WIDTH, layout.MAX_CHANNELS, 1), "rgba32f",
                                                    self._gpu.SAMPLED)
        raw = p.args["rows"].tobytes()
        if raw != self._channel_tf_bytes:
            self._channel_tf_bytes = b""
            self.channel_tf_image.upload(self.submitter, [p.args["rows"]])
            self._channel_tf_bytes = raw
        return {"channel_tf": self.channel_tf_image}

    def _run_gradients(self, p: Pass, gv: _GpuVolume) -> dict:
        fmt = p.args["format"]
        return {f"gradient_{fmt}": self._gradient_image(gv, fmt)}

    def _gradient_image(self, gv: _GpuVolume, fmt: str):
        """The precomputed-gradient image of ``gv`` in ``fmt`` (made once per volume)."""
        if fmt in gv.gradients:
            return gv.gradients[fmt]
        gpu, f = self._gpu, gv.facts
        program = self._helper_program(f"precompute_{fmt}", layout.PRECOMPUTE, f"precompute_gradients_{fmt}.spv")
        img = gpu.Image(self.ctx, f.dims, fmt, gpu.STORAGE_SAMPLED, view="3d")
        params = layout.PRECOMPUTE_PARAMS.zeros()
        params["dims"][:3] = f.dims
        params["scale"][:3] = min(f.spacing) / np.asarray(f.spacing)
        params["scale"][3] = f.s_scale
        params["offset"][0] = f.s_offset
        try:
            gpu.run_once(self.submitter, program, {}, {"GP_PARAMS": params.tobytes(),
                                                       "GP_VALUE": (gv.image, self.sampler), "GP_OUT": (img,)},
                         [(d + 3) // 4 for d in f.dims], target=img, timestamps=self.timestamps)
        except Exception:
            img.destroy()
            raise
        t = self.timestamps.read_ns()
        gv.precompute_ms[fmt] = (t[1] - t[0]) / 1e6
        gv.gradients[fmt] = img
        return img

    def _run_brick_ranges(self, p: Pass, gv: _GpuVolume) -> dict:
        """The texel range of every brick of ``gv`` (computed on the GPU once, kept on the host)."""
        if gv.brick_ranges is not None:
            return {"brick_ranges": gv.brick_ranges}
        program = self._helper_program("bricks", layout.BRICK_MINMAX, "brick_minmax.spv")
        grid = gv.facts.brick_grid
        params = layout.BRICK_PARAMS.zeros()
        params["dims"][:3] = gv.facts.dims
        params["grid"][:3] = grid
        out = ordered_init((grid[2], grid[1], grid[0]))  # merged into by atomics, decoded below
        got = self._gpu.run_once(self.submitter, program, {}, {
            "BM_PARAMS": params.tobytes(), "BM_VOLUME": (gv.image, self.sampler), "BM_OUT": out},
            [(g + 3) // 4 for g in grid], read=["BM_OUT"], timestamps=self.timestamps)
        t = self.timestamps.read_ns()
        gv.precompute_ms["bricks"] = (t[1] - t[0]) / 1e6
        gv.brick_ranges = decode_ordered(got["BM_OUT"])
        return {"brick_ranges": gv.brick_ranges}

    def _run_channel_bricks(self, p: Pass, gv: _GpuVolume) -> dict:
        """The BRICKS buffer of a multi-channel frame, from every channel's brick ranges (computed
        on the host once per volume)."""
        from ..classify.channels import brick_ranges, skip_bricks
        inputs = p.args["inputs"]
        key = ("channels", gv.image.uid, tuple((w.tobytes(), scale, offset, alpha.tobytes())
                                                for w, scale, offset, alpha in inputs))
        if key == self._bricks_key:
            return {"bricks": self.bricks}
        if gv.channel_brick_ranges is None:
            volume = gv.facts.volume()
            if volume is None:
                raise VkvolError("the volume was released while it was being rendered")
            t0 = time.perf_counter()
            gv.channel_brick_ranges = brick_ranges(volume.data)
            gv.precompute_ms["bricks"] = (time.perf_counter() - t0) * 1e3
        return self._store_bricks(key, skip_bricks(gv.channel_brick_ranges, inputs))

    def _run_bricks(self, p: Pass, gv: _GpuVolume) -> dict:
        """Fill the BRICKS buffer for this volume, mode, TF, window and iso set."""
        a = p.args
        labels, overlay = a.get("labels"), a.get("overlay")
        ov = None if overlay is None else self.upload(overlay)
        key = (gv.image.uid, a["u_scale"], a["u_offset"], a["margin"],
               None if a["alpha"] is None else a["alpha"].tobytes(), tuple(float(v) for v in a["iso_u"]),
               None if labels is None else labels.tobytes(),
               None if ov is None else (ov.image.uid, a["overlay_alpha"].tobytes()))
        if key == self._bricks_key:
            return {"bricks": self.bricks}
        if labels is not None:
            values = label_brick_values(gv.brick_ranges, a["u_scale"], a["u_offset"], labels)
        else:
            values = brick_values(gv.brick_ranges, a["u_scale"], a["u_offset"], a["margin"], a["alpha"], a["iso_u"])
        if ov is not None:  # the overlay's labels make their bricks occupied too
            ranges = self._run_brick_ranges(p, ov)["brick_ranges"]
            values = overlay_brick_values(values, label_brick_values(ranges, *a["overlay_map"], a["overlay_alpha"]))
        return self._store_bricks(key, values)

    def _store_bricks(self, key, values: np.ndarray) -> dict:
        """Upload BRICKS values (growing the buffer when they need more room) and remember their key."""
        self._bricks_key = None  # until the buffer holds this key's values
        if self.bricks.size < values.nbytes:  # the new buffer first: self.bricks is never a destroyed one
            bricks = self._gpu.Buffer(self.ctx, values.nbytes, self._gpu.buffer_usage("storage"), location="device")
            self.bricks.destroy()
            self.bricks = bricks
        self.bricks.upload(self.submitter, values.tobytes())
        self._bricks_key = key
        return {"bricks": self.bricks}

    def _run_light_volume(self, p: Pass, gv: _GpuVolume) -> dict:
        """Sweep light volume ``slot`` for one directional light (kept while its inputs hold)."""
        a, gpu = p.args, self._gpu
        name = f"light_volume{a['slot']}"
        key = (gv.image.uid, a["key"])
        held = self._light_volumes.get(a["slot"])
        if held is not None and held[0] == key:
            return {name: held[1]}
        if held is not None:
            self._light_volumes.pop(a["slot"])
            if tuple(held[1].extent) != a["grid"]:
                held[1].destroy()
                held = None
        img = held[1] if held is not None else gpu.Image(self.ctx, a["grid"], "r32f", gpu.STORAGE_SAMPLED, view="3d")
        program = self._helper_program("light_volume", layout.LIGHT_SWEEP, "light_volume.spv", dispatch_base=True)
        try:
            gpu.run_once(self.submitter, program, a["constants"], {
                "LS_PARAMS": a["params"], "LS_VOLUME": (gv.image, self.sampler), "LS_TF": (self.tf_image, self.sampler),
                "LS_OUT": (img,)}, a["groups"], target=img, slices=a["slices"], timestamps=self.timestamps)
        except Exception:
            img.destroy()
            raise
        t = self.timestamps.read_ns()
        self.last_light_volume_ms = (t[1] - t[0]) / 1e6
        self.light_volume_sweeps += 1
        self._light_volumes[a["slot"]] = (key, img)
        return {name: img}

    def _run_majorants(self, p: Pass, gv: _GpuVolume) -> dict:
        """Fill the path tracer's majorant-per-brick buffer (vkvol/lighting/majorants.py)."""
        from ..lighting.majorants import brick_majorants
        a = p.args
        key = (gv.image.uid, a["u_scale"], a["u_offset"], a["alpha"].tobytes(), a["max_opacity"])
        if key == self._majorants_key:
            return {"majorants": self.majorants}
        values = brick_majorants(gv.brick_ranges, a["u_scale"], a["u_offset"], a["alpha"], a["max_opacity"])
        self._majorants_key = None  # until the buffer holds this key's values
        if self.majorants.size < values.nbytes:  # the new buffer first: never a destroyed one bound
            buf = self._gpu.Buffer(self.ctx, values.nbytes, self._gpu.buffer_usage("storage"), location="device")
            self.majorants.destroy()
            self.majorants = buf
        self.majorants.upload(self.submitter, values.tobytes())
        self._majorants_key = key
        return {"majorants": self.majorants}

    def _run_env_light_volumes(self, p: Pass, gv: _GpuVolume) -> dict:
        """Sweep environment occlusion's light volumes, one per direction, into one image stacked
        along z (kept while the volume, the TF, the iso set, the directions and the grid hold)."""
        a, gpu = p.args, self._gpu
        key = (gv.image.uid, a["key"])
        held = self._env_light_volumes
        if held is not None and held[0] == key:
            return {"env_light_volumes": held[1]}
        self._env_light_volumes = None
        img = held[1] if held is not None and tuple(held[1].extent) == a["grid"] else None
        if held is not None and img is None:
            held[1].destroy()
        if img is None:
            img = gpu.Image(self.ctx, a["grid"], "r32f", gpu.STORAGE_SAMPLED, view="3d")
        program = self._helper_program("light_volume", layout.LIGHT_SWEEP, "light_volume.spv", dispatch_base=True)
        total = 0.0
        try:
            for w in a["sweeps"]:
                gpu.run_once(self.submitter, program, w["constants"], {
                    "LS_PARAMS": w["params"], "LS_VOLUME": (gv.image, self.sampler),
                    "LS_TF": (self.tf_image, self.sampler), "LS_OUT": (img,)},
                    w["groups"], target=img, slices=w["slices"], timestamps=self.timestamps)
                t = self.timestamps.read_ns()
                total += (t[1] - t[0]) / 1e6
        except Exception:
            img.destroy()
            raise
        self.last_env_light_volumes_ms = total
        self.light_volume_sweeps += len(a["sweeps"])
        self._env_light_volumes = (key, img)
        return {"env_light_volumes": img}

    def _run_env(self, p: Pass, gv: _GpuVolume) -> dict:
        out = {"env": self._env_images(p.args["env"])}
        if p.args.get("sampling"):
            out["env_cdf"] = self._env_table(p.args["env"])
        return out

    def _env_table(self, env: Environment):
        """The ENV_CDF buffer of ``env``'s cube (made once per cube): the same texels the
        reflection cube's level 0 holds."""
        cur = self._env_cdf
        if cur is not None and cur[0]() is env.cube:
            return cur[1]
        from ..lighting.envsample import sampling_table
        table = sampling_table(env.cube)
        buf = self._gpu.Buffer(self.ctx, table.nbytes, self._gpu.buffer_usage("storage"), location="device")
        try:
            buf.upload(self.submitter, table.tobytes())
        except BaseException:
            buf.destroy()
            raise
        self._env_cdf = None
        if cur is not None:
            cur[1].destroy()
        self._env_cdf = (weakref.ref(env.cube), buf)
        return buf

    def _env_images(self, env: Environment):
        key = (id(env.cube), env.irradiance)
        cur = self._envs.get(key)
        if cur is not None and cur[0]() is env.cube:
            return cur[1:]
        from ..lighting.envmap import reflection_mips
        from ..lighting.irradiance import irradiance_cube
        gpu = self._gpu
        for old in self._envs.values():
            old[1].destroy()
            old[2].destroy()
        self._envs.clear()
        irr = irradiance_cube(env.cube, size=32, method=env.irradiance)
        mips = reflection_mips(env.cube)
        n = env.cube.faces.shape[1]

        def rgba(faces):
            return np.concatenate([faces, np.ones(faces.shape[:-1] + (1,), faces.dtype)], axis=-1)

        irr_img = gpu.Image(self.ctx, (32, 32, 1), "rgba32f", gpu.SAMPLED, view="cube")
        refl_img = None
        try:
            irr_img.upload(self.submitter, [rgba(irr.faces)])
            refl_img = gpu.Image(self.ctx, (n, n, 1), "rgba32f", gpu.SAMPLED, view="cube", mips=len(mips))
            refl_img.upload(self.submitter, [rgba(m.faces) for m in mips])
        except BaseException:
            irr_img.destroy()
            if refl_img is not None:
                refl_img.destroy()
            raise
        self._envs[key] = (weakref.ref(env.cube), irr_img, refl_img)
        return irr_img, refl_img

    def _raycast_bindings(self, written: dict, gv: _GpuVolume, settings: RenderSettings) -> tuple[dict, list]:
        """Descriptor bindings of the raycast pass, from what the passes before it ``written``
        (a binding no pass wrote gets its dummy), and its (image, readback) outputs."""
        fmt = modes.gradient(settings.gradient).precomputed_format
        w, h = settings.size
        out = self._output("rgba", (w, h))
        images = [out] + ([self._output("nz", (w, h)), self._output("p", (w, h))] if settings.aov else [])
        storage = (self.dummy_storage,)
        env = written.get("env", (self.dummy_cube, self.dummy_cube))
        grad = written.get(f"gradient_{fmt}", self.dummy3d)
        tf2d = written.get("tf2d", self.dummy2d)
        channel_tf = written.get("channel_tf", self.dummy2d)
        lights = {f"LIGHT_VOLUME{i}": (written.get(f"light_volume{i}", self.dummy3d), self.sampler)
                  for i in range(layout.MAX_SHADOW_VOLUMES)}
        labels = {"LABEL_TABLE": (written.get("label_table", self.dummy2d), self.sampler),
                  "OVERLAY": (written.get("overlay", written.get("label_mask", self.dummy3d)), self.sampler)}
        return {**lights, **labels, "PARAMS": (self.params,), "VOLUME": (gv.image, self.sampler), "COUNTERS": (self.counters,),
                "SEGMENT_PREFIX": (self.dummy2d, self.sampler), "SEGMENT_STATE": storage,
                "GRADIENT": (grad, self.sampler), "TF": (written["tf"], self.sampler), "TF2D": (tf2d, self.sampler),
                "CHANNEL_TF": (channel_tf, self.sampler),
                "BRICKS": (written.get("bricks", written.get("majorants", self.bricks)),), "OUTPUT": (out[0],),
                "AOV_NZ": (images[1][0],) if settings.aov else storage, "AOV_P": (images[2][0],) if settings.aov else storage,
                "ENV_IRRADIANCE": (env[0], self.sampler), "ENV_REFLECTION": (env[1], self.sampler),
                "ENV_CDF": (written.get("env_cdf", self.dummy_buffer),),
                "ENV_LIGHT_VOLUMES": (written.get("env_light_volumes", self.dummy3d), self.sampler)}, images

    # -- rendering ------------------------------------------------------------------------------

    @_serialized
    def render(self, volume: Volume, camera: Camera | None = None, settings: RenderSettings | None = None,
               size=None, **options) -> RenderResult:
        """Render ``volume`` and return a :class:`RenderResult`.

        Parameters
        ----------
        volume : Volume
        camera : Camera, optional
            Default: an orbit camera framing the volume.
        settings : RenderSettings, optional
            Every render option (see :class:`vkvol.scene.settings.RenderSettings`). A
            ``TransferFunction`` here is taken as ``tf=`` (a shorthand).
        size, **options
            Any field of :class:`RenderSettings`, and ``tf``, ``tf2d``, ``gradient_opacity``,
            ``value_range`` (the classification's parts), applied over ``settings``.
        """
        wall0 = time.perf_counter()
        settings = self._settings(settings, size, options)
        brick_size = self._brick_size(volume, settings)
        if brick_size is not None:  # several 3D images, one dispatch per brick (vkvol.render.bricked)
            result = self._render_bricked(volume, camera or default_camera(volume), settings, brick_size)
            result.wall_ms = (time.perf_counter() - wall0) * 1e3
            return result
        gv = self.upload(volume)
        camera = camera or default_camera(volume)
        frame = pack_frame(settings, gv.facts, camera, workgroup=self.workgroup,
                           cpu_device=self.ctx.device_type == "cpu")
        *prepare, raycast = frame.passes
        written = {}
        for p in prepare:
            written.update(self._executors[p.name](p, gv))
        if raycast.name == "pathtrace":
            result = None
            for result in self._trace(frame, gv, settings, every=settings.spp, output="rgba", written=written):
                pass
            result.wall_ms = (time.perf_counter() - wall0) * 1e3
            return result
        resources, images = self._raycast_bindings(written, gv, settings)
        pipeline = self._raycast_program(frame.constants).pipeline(frame.constants)
        if settings.count:
            self.counters.fill_zero()
        self.dset.update(resources)
        w, h = settings.size
        whole = raycast.args["rect"] == (0, 0, w, h)
        self._gpu.run_to_host(self.submitter, pipeline, self.dset, raycast.args["groups"], images=images,
                              buffers=[self.counters] if settings.count else [], timestamps=self.timestamps,
                              clear=None if whole else (0.0, 0.0, 0.0, 0.0),
                              updates=[(self.params, frame.params.tobytes())])
        t = self.timestamps.read_ns()
        rgba = images[0][1].read(np.float32, w * h * 4).reshape(h, w, 4)
        result = RenderResult(rgba=rgba, gpu_ms=(t[1] - t[0]) / 1e6, background=settings.background,
                              metadata={**frame.metadata, "vkvol:device": self.ctx.device_name})
        if settings.aov:
            nzv = images[1][1].read(np.float32, w * h * 4).reshape(h, w, 4)
            pv = images[2][1].read(np.float32, w * h * 4).reshape(h, w, 4)
            result.aov = {"N": nzv[..., :3].copy(), "P": pv[..., :3].copy(), "Z": nzv[..., 3].copy(),
                          "A": rgba[..., 3].copy()}
        if settings.count:
            c = self.counters.read(np.uint32, layout.N_COUNTERS)
            result.counters = {k.name.lower(): int(c[k]) for k in layout.Counter}
        result.wall_ms = (time.perf_counter() - wall0) * 1e3
        return result

    @_serialized
    def render_scene(self, scene, camera: Camera | None = None, settings: RenderSettings | None = None,
                     size=None, **options) -> RenderResult:
        """Render several volumes intermixed per sample along each ray (docs/multivolume.md).

        Parameters
        ----------
        scene : vkvol.Scene, or a list of SceneVolume / Volume
            Up to 4 volumes, each with its own placement, TF, window, opacity and material.
        camera : Camera, optional
            Default: an orbit camera framing the union of the volumes' boxes.
        settings, size, **options
            As :meth:`render`: what the volumes share (size, mode ``dvr`` or ``mip``, step factor,
            gradient mode, lights, shading, jitter, ert); the TF there is the default of volumes
            without their own.
        """
        from .multivolume import MultiVolumeFrames
        settings = self._settings(settings, size, options)
        if self._multivolume is None:
            self._multivolume = MultiVolumeFrames(self)
        return self._multivolume.render(scene, camera, settings)

    # -- bricked volumes (vkvol.render.bricked, docs/scaling.md) ------------------------------------------

    def _brick_size(self, volume, settings: RenderSettings) -> int | None:
        """The interior size of the bricks to render ``volume`` as, or None for one image: the
        settings' brick size, else AUTO_BRICK_SIZE when an axis exceeds the device's 3D image."""
        from . import bricked
        if settings.brick_size is not None:
            return settings.brick_size
        if not isinstance(volume, Volume) or volume in self._volumes:
            return None
        if max(volume.dims) <= self.ctx.max_image_dimension_3d:
            return None
        bricked.check_settings(settings)
        ghost = max(bricked.ghost_voxels(settings), bricked.default_ghost())
        return bricked.auto_brick_size(volume.dims, self.ctx.max_image_dimension_3d, ghost)

    def _bricks_budget(self) -> float:
        """Device memory a bricked volume may take: VOLUME_BUDGET of the device-local heap; on a
        CPU device (lavapipe), whose device memory is host memory and whose heap size is nominal
        (2 GiB on Mesa 22.3, whatever the RAM), three quarters of physical memory when that is larger.
        Each brick is one image, and one allocation, of at most a few hundred MiB."""
        budget = self.ctx.device_local_heap_bytes() * VOLUME_BUDGET
        if self.ctx.device_type == "cpu":
            try:
                ram = os.sysconf("SC_PHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
            except (ValueError, OSError, AttributeError):
                ram = 0
            budget = max(budget, 0.75 * ram)
        return budget

    def _bricks_of(self, volume: Volume, whole, size: int, ghost: int) -> list:
        """The (placement, brick Volume) pairs of ``volume`` (made once per size and ghost; each
        brick's array is a view of the volume's, uploaded slab by slab on first use)."""
        from . import bricked
        key = (size, ghost)
        held = self._bricked.get(volume)
        if held is not None and held[0][0] == size and held[0][1] >= ghost:
            return held[1]  # wider ghosts than needed render the same image
        if held is not None:
            del self._bricked[volume]
            for _, bv in held[1]:
                self.release(bv)
        limit = self.ctx.max_image_dimension_3d
        parts = []
        for i, pl in enumerate(bricked.plan(volume.dims, size, ghost)):
            if max(pl.shape) > limit:
                raise VkvolError(f"brick size {size} with {ghost} ghost voxels a side exceeds this device's "
                                 f"3D image limit of {limit}; use a brick size of at most {limit - 2 * ghost}")
            # a view of in-memory and mapped arrays; a lazy source (zarr, dask) stays lazy
            data = bricked.LazyBrick(volume.data, pl) if is_lazy(volume.data) else volume.data[pl.slices]
            parts.append((pl, bricked.brick_volume(data, pl, whole, name=f"{volume.name} brick {i}")))
        upload = Upload.choose(volume.data, self.precision, volume.value_range)
        need = sum(int(np.prod(pl.shape, dtype=np.int64)) for pl, _ in parts) * upload.texel_dtype.itemsize
        budget = self._bricks_budget()
        if need > budget:
            raise VkvolError(f"the bricks need {need / 2**20:.0f} MiB of device memory, over the "
                             f"{budget / 2**20:.0f} MiB one volume may use; downsample the volume")
        self._bricked[volume] = (key, parts)
        return parts

    def _render_bricked(self, volume: Volume, camera: Camera, settings: RenderSettings, size: int) -> RenderResult:
        """Render ``volume`` brick by brick front to back, each dispatch continuing the composited
        prefix of the bricks before it (so early ray termination and iso hits carry over)."""
        from . import bricked
        if not isinstance(volume, Volume):
            raise VkvolError("render() needs a vkvol.Volume")
        bricked.check_settings(settings)
        if volume.channel_axis is not None:
            raise VkvolError("multi-channel volumes do not render bricked yet; drop the brick size")
        check_extent(volume)
        ghost = max(bricked.ghost_voxels(settings), bricked.default_ghost())
        whole = bricked.WholeVolume(volume.dims, volume.spacing, volume.origin, volume.value_range, volume.data.dtype)
        upload = Upload.choose(volume.data, self.precision, volume.value_range)
        facts = VolumeFacts.of(volume, upload)  # the whole volume's: its gradient scale on demand
        frame = pack_frame(settings, facts, camera, workgroup=self.workgroup, cpu_device=self.ctx.device_type == "cpu")
        parts = self._bricks_of(volume, whole, size, ghost)
        w, h = settings.size
        order = bricked.visibility_order([pl for pl, _ in parts], camera, whole, w / h)
        return self._run_segments(frame, settings, whole, [parts[i] for i in order], camera, chained=True)

    @_serialized
    def render_segment(self, volume, placement, whole, camera: Camera | None = None,
                       settings: RenderSettings | None = None, size=None, **options):
        """Render one brick's ray segments: the segment API of sort-last rendering.

        The rays are the whole volume's (same box, clipping, sample grid and jitter), and only
        the samples inside the brick's interior are taken, from an empty ray, with no early ray
        termination. Composite the segments of all bricks front to back with
        :func:`vkvol.render.compositing.composite_segments`, in :func:`vkvol.render.bricked.visibility_order`.

        Parameters
        ----------
        volume : Volume or array_like
            The brick's array with its ghost voxels, indexed [z, y, x], of shape
            ``placement.shape[::-1]``; or the Volume :func:`vkvol.render.bricked.brick_volume` made of it
            (keep that to keep the brick resident between frames).
        placement : vkvol.render.bricked.Placement
            Where the array and its interior lie in the whole volume; ghosts of at least
            :func:`vkvol.render.bricked.ghost_voxels` (settings) on every inner face.
        whole : vkvol.render.bricked.WholeVolume
            The whole volume's geometry, value range and dtype.
        camera, settings, size, **options
            As :meth:`render` (default camera: the whole volume's orbit camera). Shadows, ambient
            occlusion, the path tracer and attenuated MIP are refused.

        Returns
        -------
        vkvol.render.compositing.Segment
            ``rgba`` premultiplied (h, w, 4); ``state`` (the projections' running value); the
            AOVs of the brick's first surface when ``aov``.
        """
        from . import bricked
        settings = self._settings(settings, size, options)
        bricked.check_settings(settings)
        if not isinstance(placement, bricked.Placement) or not isinstance(whole, bricked.WholeVolume):
            raise VkvolError("render_segment needs a vkvol.render.bricked.Placement and a vkvol.render.bricked.WholeVolume")
        if not isinstance(volume, Volume):
            volume = bricked.brick_volume(volume, placement, whole)
        elif tuple(volume.dims) != tuple(placement.shape):
            raise VkvolError(f"brick volume has {volume.dims} voxels, its placement says {placement.shape}")
        if np.dtype(volume.data.dtype) != np.dtype(whole.dtype):
            raise VkvolError(f"brick data is {volume.data.dtype}, the whole volume {np.dtype(whole.dtype)}")
        upload = Upload.choose(volume.data, self.precision, whole.value_range)
        facts = bricked.whole_facts(whole, upload, settings)
        camera = camera or bricked.whole_camera(whole)
        frame = pack_frame(settings, facts, camera, workgroup=self.workgroup, cpu_device=self.ctx.device_type == "cpu")
        return self._run_segments(frame, settings, whole, [(placement, volume)], camera, chained=False)[0]

    def _run_segments(self, frame, settings: RenderSettings, whole, parts, camera: Camera, *, chained: bool):
        """Dispatch raycast.comp with SEGMENT once per (placement, brick Volume) of ``parts``, over
        the pixels whose rays may meet the brick. ``chained``: in visibility order, each
        continuing the prefix (RGBA and state) the ones before left, kept on the host and uploaded
        as SEGMENT_PREFIX; returns the frame's RenderResult. Else each from an empty ray; returns
        a compositing.Segment per part."""
        from .bricked import brick_box, segment_params
        from .compositing import Segment
        from ..frame.pack import row_stride
        from ..scene.screen import screen_rect
        gpu = self._gpu
        *prepare, raycast = frame.passes
        w, h = settings.size
        lo, hi = frame.window
        a = 1.0 / (hi - lo)
        constants = dict(frame.constants)
        constants[layout.spec_id("SEGMENT")] = 1
        pipeline = self.program.pipeline(constants)
        skip = constants.get(layout.spec_id("SKIP"), 0) != 0
        projection = settings.mode not in ("dvr", "iso")
        table = settings.classification.tf_table(layout.TF_WIDTH) if projection else None
        wg = self.workgroup
        cpu = self.ctx.device_type == "cpu"
        x0, y0, x1, y1 = raycast.args["rect"]
        if chained and 2 * h > self.ctx.max_image_dimension_2d:
            raise VkvolError(f"bricked renders keep their prefix in an image of twice the height: at most "
                             f"{self.ctx.max_image_dimension_2d // 2} pixels high on this device, got {h}")
        # the prefix so far: RGBA rows over state rows (a projection's start: +-3e38 or 0, no samples)
        prefix = np.zeros((2 * h, w, 4), np.float32)
        if projection:
            prefix[h:, :, 0] = {"mip": -3.0e38, "minip": 3.0e38}.get(settings.mode, 0.0)
        nz = np.full((h, w, 4), np.nan, np.float32)
        nz[..., 3] = np.inf
        pos = np.full((h, w, 4), np.nan, np.float32)
        pos[..., 3] = 0.0
        gpu_ms, counts, outs = 0.0, None, []
        if chained:  # every brick of the volume: uploaded together (source slabs read once)
            self._upload_bricks(parts)
        for n, (placement, bvol) in enumerate(parts):
            last = chained and n == len(parts) - 1
            gv = self.upload(bvol)
            record = np.array([frame.params])  # a copy of the frame's parameters for this brick
            params = record[0]
            fill_volume(params["volume"], gv.facts, lo, a)
            if skip:
                params["march"]["bricks"] = gv.facts.brick_grid
            if not chained:
                params["march"]["ert"] = 2.0  # no early ray termination inside an independent segment
            segment_params(params["segment"], placement, whole, use_prefix=chained, finish=last, rows=h)
            # only the rays that may meet the brick (the last one adds the background everywhere)
            if last and settings.env is not None and settings.env.background:
                rect = (0, 0, w, h)
            else:
                bx0, by0, bx1, by1 = screen_rect(camera, *brick_box(placement, whole), (w, h))
                rect = (max(bx0, x0), max(by0, y0), min(bx1, x1), min(by1, y1))
                rect = (rect[0], rect[1], max(rect[2], rect[0]), max(rect[3], rect[1]))
            groups = (max(-(-(rect[2] - rect[0]) // wg[0]), 1), max(-(-(rect[3] - rect[1]) // wg[1]), 1), 1)
            params["image"]["rect"] = rect
            params["image"]["tile_rows"], params["image"]["tile_stride"] = groups[1], row_stride(groups[1], cpu)
            written = {}
            for p in prepare:
                written.update(self._executors[p.name](p, gv))
            resources, images = self._raycast_bindings(written, gv, settings)
            state = self._output("segment_state", (w, h))
            resources["SEGMENT_STATE"] = (state[0],)
            if chained:
                if self._segment_prefix is None or tuple(self._segment_prefix.extent[:2]) != (w, 2 * h):
                    if self._segment_prefix is not None:
                        old, self._segment_prefix = self._segment_prefix, None
                        old.destroy()
                    self._segment_prefix = gpu.Image(self.ctx, (w, 2 * h, 1), "rgba32f", gpu.SAMPLED)
                self._segment_prefix.upload(self.submitter, [prefix])
                resources["SEGMENT_PREFIX"] = (self._segment_prefix, self.sampler)
            if settings.count:
                self.counters.fill_zero()
            self.dset.update(resources)
            gpu.run_to_host(self.submitter, pipeline, self.dset, groups, images=images + [state],
                            buffers=[self.counters] if settings.count else [], timestamps=self.timestamps,
                            clear=None if rect == (0, 0, w, h) else (0.0, 0.0, 0.0, 0.0),
                            updates=[(self.params, params.tobytes())])
            t = self.timestamps.read_ns()
            gpu_ms += (t[1] - t[0]) / 1e6
            rgba = images[0][1].read(np.float32, w * h * 4).reshape(h, w, 4)
            st = state[1].read(np.float32, w * h * 4).reshape(h, w, 4)
            ys, xs = slice(rect[1], rect[3]), slice(rect[0], rect[2])
            if settings.aov:
                nz_n = images[1][1].read(np.float32, w * h * 4).reshape(h, w, 4)
                pos_n = images[2][1].read(np.float32, w * h * 4).reshape(h, w, 4)
                if projection or not chained:  # a projection's AOVs are the running state's
                    take = np.zeros((h, w), bool)
                    take[ys, xs] = True
                else:  # DVR / iso: the first surface in visibility order
                    take = (pos[..., 3] != 1.0) & (pos_n[..., 3] == 1.0)
                if not chained:  # this segment's own, NaN where its rays cannot meet the brick
                    nz, pos = nz.copy(), pos.copy()
                nz[take], pos[take] = nz_n[take], pos_n[take]
            if settings.count:
                c = self.counters.read(np.uint32, layout.N_COUNTERS).astype(np.int64)
                counts = c if counts is None else counts + c
            if not chained:
                aov = {}
                if settings.aov:
                    aov = {"N": nz[..., :3].copy(), "P": pos[..., :3].copy(), "Z": nz[..., 3].copy()}
                if projection:  # rays that cannot meet the brick: no samples
                    outside = np.ones((h, w), bool)
                    outside[ys, xs] = False
                    st[outside] = prefix[h:][outside]
                outs.append(Segment(settings.mode, rgba, st, table, placement, aov, (t[1] - t[0]) / 1e6))
            else:  # outside the rectangle the prefix stands
                prefix[:h][ys, xs] = rgba[ys, xs]
                prefix[h:][ys, xs] = st[ys, xs]
        if not chained:
            return outs
        rgba = prefix[:h]
        result = RenderResult(rgba=rgba, gpu_ms=gpu_ms, background=settings.background,
                              metadata={**frame.metadata, "vkvol:device": self.ctx.device_name,
                                        "vkvol:bricks": str(len(parts))})
        if settings.aov:
            result.aov = {"N": nz[..., :3].copy(), "P": pos[..., :3].copy(), "Z": nz[..., 3].copy(),
                          "A": rgba[..., 3].copy()}
        if settings.count:
            result.counters = {k.name.lower(): int(counts[k]) for k in layout.Counter}
        return result

    def _trace(self, frame, gv: _GpuVolume, settings: RenderSettings, *, every: int, output, written=None):
        """Path-trace ``settings.spp`` samples in batches of ``every``, yielding a RenderResult of
        the mean so far after each. ``output`` names the renderer's own output image, or is an
        (image, readback) pair the caller owns. Each batch runs the frame's other passes again
        first (each keeps what it made while its inputs hold), so a render between batches cannot
        leave another TF bound. The caller holds the lock during each step."""
        gpu = self._gpu
        *prepare, p = frame.passes
        program = self._helper_program("pathtrace", layout.RAYCAST, "pathtrace.spv", dispatch_base=True)
        if self._trace_dset is None:
            self._trace_dset = gpu.DescriptorSet(program)
        pipeline = program.pipeline(frame.constants)
        w, h = settings.size
        done = 0
        while done < settings.spp:
            if written is None:
                written = {}
                for q in prepare:
                    written.update(self._executors[q.name](q, gv))
            resources, _ = self._raycast_bindings(written, gv, settings)
            written = None
            image, readback = self._output(output, settings.size) if isinstance(output, str) else output
            resources["OUTPUT"] = (image,)
            n = min(every, settings.spp - done)
            self._trace_dset.update(resources)
            gpu.run_accumulate(self.submitter, pipeline, self._trace_dset, p.args["groups"], done, n, image=image,
                               readback=readback, clear=done == 0, timestamps=self.timestamps,
                               updates=[(self.params, frame.params.tobytes())])
            done += n
            t = self.timestamps.read_ns()
            rgba = readback.read(np.float32, w * h * 4).reshape(h, w, 4) / done
            yield RenderResult(rgba=rgba, gpu_ms=(t[1] - t[0]) / 1e6, background=settings.background,
                               metadata={**frame.metadata, "vkvol:spp": str(done), "vkvol:device": self.ctx.device_name})

    def render_progressive(self, volume: Volume, camera: Camera | None = None,
                           settings: RenderSettings | None = None, every: int = 16, size=None, **options):
        """Path-trace (``mode="pathtrace"``) and yield the image every ``every`` samples per pixel:
        a :class:`RenderResult` of the mean so far, with ``metadata["vkvol:spp"]``, the last one
        after ``spp`` samples, equal to :meth:`render`'s. Each batch runs under the renderer's
        lock, so other calls may come between batches."""
        if isinstance(every, bool) or not isinstance(every, (int, np.integer)) or every < 1:
            raise VkvolError(f"every must be a positive integer, got {every!r}")
        settings = self._settings(settings, size, {"mode": "pathtrace", **options})
        if settings.mode != "pathtrace":
            raise VkvolError("render_progressive path-traces: mode must be pathtrace")
        own = None
        steps = None
        try:
            steps = self._trace_steps(volume, camera, settings, int(every))
            own = next(steps)
            for result in steps:
                yield result
        finally:
            if steps is not None:
                steps.close()
            if own is not None:
                with self._lock:
                    for resource in own:
                        resource.destroy()

    def _trace_steps(self, volume, camera, settings, every):
        """render_progressive's work: first the (image, readback) it owns, then each batch's result,
        each step under the lock."""
        start = _serialized(lambda self: self._trace_start(volume, camera, settings, every))
        gen, own = start(self)
        yield own
        step = _serialized(lambda self: next(gen, None))
        while True:
            result = step(self)
            if result is None:
                return
            yield result

    def _trace_start(self, volume, camera, settings, every):
        gv = self.upload(volume)
        if isinstance(gv, _BrickSet):
            from .bricked import check_settings
            check_settings(settings)  # refuses the path tracer in words
        camera = camera or default_camera(volume)
        frame = pack_frame(settings, gv.facts, camera, workgroup=self.workgroup,
                           cpu_device=self.ctx.device_type == "cpu")
        own = self._new_output(settings.size)
        return self._trace(frame, gv, settings, every=every, output=own), own

    @staticmethod
    def _settings(settings, size, options: dict) -> RenderSettings:
        """The render's settings: ``settings`` (or a TF as its shorthand) with ``options`` applied."""
        from ..classify.transfer import TransferFunction
        if isinstance(settings, TransferFunction) or isinstance(settings, str):
            options = {"tf": settings, **options}
            settings = None
        elif settings is not None and not isinstance(settings, RenderSettings):
            raise VkvolError(f"settings must be a vkvol RenderSettings, got {type(settings).__name__}")
        if size is not None:
            options["size"] = size
        return RenderSettings.build(settings, **options) if options or settings is None else settings

    @_serialized
    def sample_gradients(self, volume: Volume, points, gradient: str = "central", *, h: float = 1.0,
                         value_range=None, tf=None, gradient_of: str = "value") -> tuple[np.ndarray, np.ndarray]:
        """Evaluate a gradient estimator of the ray caster at world points (the gradient oracle).

        Returns ``(gradient, u)``: the world-space gradient of the data value, ``(n, 3)``, and the
        windowed value u at each point. Directional modes give their derivatives along the three
        axes; ``precomputed`` (RGBA8) and ``encoded`` keep only a unit direction, so they return that.
        """
        from ..classify.classification import Classification
        g = modes.gradient(gradient)
        if g.enum == layout.GradientMode.NONE:
            raise VkvolError("gradient mode none estimates no gradient")
        if str(gradient_of) not in modes.GRADIENT_OF:
            raise VkvolError(f"gradient-of must be value or opacity, got {gradient_of!r}")
        cls = Classification(tf=tf, value_range=value_range)
        pts = np.asarray(points, dtype=np.float64).reshape(-1, 3)
        gv = self.upload(volume)
        if isinstance(gv, _BrickSet):
            raise VkvolError("the gradient oracle samples volumes of one 3D image; this one is bricked")
        lo, hi = cls.window(gv.facts.value_range)
        a = 1.0 / (hi - lo)
        rows = np.zeros((layout.TF_ROWS, layout.TF_WIDTH, 4), np.float32)
        rows[0], rows[1, :, 0] = cls.tf_table(layout.TF_WIDTH), 1.0
        self._run_tf(Pass("tf", args={"rows": rows}), gv)
        p = layout.ORACLE_PARAMS.zeros()
        fill_volume(p["volume"], gv.facts, lo, a)
        p["gradient"]["h"] = h
        p["gradient"]["stored_to_u"] = p["volume"]["stored_scale"]
        p["count"] = len(pts)
        idx = np.zeros((len(pts), 4), np.float32)
        idx[:, :3] = (pts - np.asarray(gv.facts.origin)) / np.asarray(gv.facts.spacing)
        grad_img = self._gradient_image(gv, g.precomputed_format) if g.precomputed_format else self.dummy3d
        program = self._helper_program("oracle", layout.GRADIENT_ORACLE, "gradient_probe.spv")
        constants = {layout.spec_id("GRADIENT_MODE"): int(g.enum),
                     layout.spec_id("GRADIENT_OF"): int(modes.GRADIENT_OF[str(gradient_of)])}
        got = self._gpu.run_once(self.submitter, program, constants, {
            "GO_PARAMS": p.tobytes(), "GO_VOLUME": (gv.image, self.sampler), "GO_GRADIENT": (grad_img, self.sampler),
            "GO_TF": (self.tf_image, self.sampler), "GO_POINTS": idx, "GO_RESULTS": np.zeros_like(idx)},
            ((len(pts) + 63) // 64, 1, 1), read=["GO_RESULTS"])
        out = got["GO_RESULTS"].astype(np.float64)
        grad = out[:, :3]
        if not (g.precomputed_format and not g.magnitude) and gradient_of == "value":  # unit directions stay
            grad = grad / (min(gv.facts.spacing) * a)  # u per min-spacing length -> data value per world unit
        return grad, out[:, 3]

    @_serialized
    def fetch_probe(self, fmt: str = "r32f", size: int = 128, grid: tuple[int, int] = (256, 256),
                    fetches: int = 256, repeat: int = 3) -> dict:
        """Raw trilinear-fetch throughput of this device: ``grid`` invocations each make
        ``fetches`` dependent fetches walking through a ``size^3`` volume of format ``fmt``
        (r8, r16, r16f, r32f, or rgba8 / rgba16f as the precomputed-gradient textures). Returns the
        best of ``repeat`` runs as fetches per second."""
        gpu = self._gpu
        if fmt not in PROBE_FORMATS:
            raise VkvolError(f"probe format must be one of {', '.join(PROBE_FORMATS)}, got {fmt!r}")
        program = self._helper_program("probe", layout.PROBE, "fetch_probe.spv")
        img = gpu.Image(self.ctx, (size, size, size), fmt, gpu.SAMPLED, view="3d")
        try:
            dtype = img.channel_dtype
            rng = np.random.default_rng(1)
            data = rng.random((size, size, size) + ((img.channels,) if img.channels > 1 else ()))
            data = (data * np.iinfo(dtype).max).astype(dtype) if dtype in (np.uint8, np.uint16) else data.astype(dtype)
            img.upload(self.submitter, [data])
            params = layout.PROBE_PARAMS.zeros()
            params["dims"][:] = (size, size, size, fetches)
            params["frame"][:2] = grid
            constants = {layout.spec_id("LOCAL_SIZE_X"): self.workgroup[0],
                         layout.spec_id("LOCAL_SIZE_Y"): self.workgroup[1]}
            groups = (-(-grid[0] // self.workgroup[0]), -(-grid[1] // self.workgroup[1]), 1)
            bindings = {"PR_PARAMS": params.tobytes(), "PR_VOLUME": (img, self.sampler),
                        "PR_OUT": np.zeros(grid[0] * grid[1], np.float32)}
            times = []
            for _ in range(repeat + 1):  # the first run includes the driver's shader compilation
                gpu.run_once(self.submitter, program, constants, bindings, groups, timestamps=self.timestamps)
                t = self.timestamps.read_ns()
                times.append((t[1] - t[0]) / 1e9)
        finally:
            img.destroy()
        best = min(times[1:])
        total = grid[0] * grid[1] * fetches
        return {"format": fmt, "volume_size": size, "fetches": total, "seconds": best,
                "fetches_per_second": total / best if best > 0 else float("nan")}

    # -- facts and teardown ---------------------------------------------------------------------

    @_serialized
    def memory_bytes(self, volume: Volume) -> dict[str, int]:
        """Device memory of the volume's resources and of the current outputs, in bytes."""
        out = dict(self.upload(volume).memory_bytes())
        out["tf"] = self.tf_image.memory_bytes
        for name, (img, _) in self._outputs.items():
            out[f"output_{name}"] = img.memory_bytes
        return out

    @_serialized
    def precompute_ms(self, volume: Volume) -> dict[str, float]:
        return dict(self.upload(volume).precompute_ms)

    @_serialized(needs_open=False)
    def live_counts(self) -> dict[str, int]:
        return self.ctx.live_counts()

    def close(self) -> None:
        """Destroy every GPU object; the renderer is unusable afterwards. Idempotent."""
        lock = getattr(self, "_lock", None)
        if lock is None:  # __init__ failed before anything existed
            return
        with lock:
            self._close()

    def _close(self) -> None:
        ctx = getattr(self, "ctx", None)
        if ctx is None or ctx.closed:
            return
        self._pending.clear()  # ctx.close() destroys what they hold
        try:
            ctx.wait_idle()
        except DeviceError:
            if not ctx.lost:
                raise
        if not ctx.lost:  # a lost device's cache holds nothing worth keeping
            self.pipeline_cache.save()
        for gv in list(self._volumes.values()):
            gv.destroy()
        self._volumes = weakref.WeakKeyDictionary()
        ctx.close()
        ctx.check()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
