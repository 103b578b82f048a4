"""The glue: scene + volume -> GPU calls -> numpy image.

A :class:`Renderer` owns one Vulkan context and everything it creates on it. Volumes stay
resident on the GPU across renders (keyed by the Volume object), pipelines are created once per
combination of specialization constants. A frame is packed as data by
:func:`vkvol.frame.pack.pack_frame` and run here pass by pass; :meth:`Renderer.render` only binds,
dispatches and reads back. The Renderer is a facade over its parts (each its own object, none of
which imports this module): :mod:`~vkvol.rendering.programs`, :mod:`~vkvol.rendering.resident`,
:mod:`~vkvol.rendering.outputs`, :mod:`~vkvol.rendering.executors`, :mod:`~vkvol.rendering.light_executors`,
:mod:`~vkvol.rendering.segments`, :mod:`~vkvol.rendering.progressive` and :mod:`~vkvol.rendering.probes`.
"""

from __future__ import annotations

import threading
import time
import weakref

import numpy as np

from ..classify.transfer import TransferFunction
from ..contract import layout
from ..errors import DeviceError, VkvolError
from ..frame.pack import pack_frame
from ..scene.framing import default_camera
from ..scene.objects import Camera
from ..scene.settings import RenderSettings
from ..sources.volume import Volume
from . import bricked
from .device import Device
from .executors import Executors, Passes
from .light_executors import LightExecutors
from .locking import serialized
from .multivolume import MultiVolumeFrames
from .outputs import Outputs
from .probes import Probes
from .programs import Programs
from .progressive import Tracer
from .resident import BrickSet, Resident
from .result import RenderResult
from .segments import Segments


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

    Compiled pipelines persist in a VkPipelineCache file (see :func:`vkvol.rendering.programs.pipeline_cache_dir`;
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
        self.gpu = gpu
        self.lock = threading.RLock()  # see "Threads" above; reentrant: render() calls upload()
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
        gpu, ctx = self.gpu, self.ctx
        if precision not in ("auto", "half"):
            raise VkvolError(f"precision must be auto or half, got {precision!r}")
        self.precision = precision
        self.workgroup = tuple(int(w) for w in workgroup)
        if self.workgroup[0] * self.workgroup[1] > ctx.max_compute_workgroup_invocations:
            raise VkvolError(f"workgroup {self.workgroup} exceeds the device's limit")
        self.device = d = Device(gpu, ctx, self.workgroup, precision)
        self.submitter, self.timestamps, self.sampler = d.submitter, d.timestamps, d.sampler
        self.programs = Programs(gpu, ctx)
        self.pipeline_cache, self.program = self.programs.pipeline_cache, self.programs.program
        self.resident = Resident(d, self.lock)
        self.outputs = Outputs(d, self.program)
        self.dset, self.params, self.counters = self.outputs.dset, self.outputs.params, self.outputs.counters
        self.executors = Executors(d, self.programs, self.resident)
        self.lights = LightExecutors(d, self.programs, self.executors)
        # One executor per pass name of vkvol.frame.pack (see Passes).
        self.passes = Passes(self.executors, self.lights)
        self.segments = Segments(d, self.programs, self.resident, self.outputs, self.executors, self.passes)
        self.tracer = Tracer(d, self.programs, self.outputs, self.executors, self.passes)
        self.probes = Probes(d, self.programs, self.resident, self.executors, self.outputs)
        self._multivolume = None  # multi-volume frames' resources (vkvol.rendering.multivolume), made on first use

    @property
    def light_volume_sweeps(self) -> int:
        """Light volumes swept so far (tests check the caching)."""
        return self.lights.light_volume_sweeps

    @property
    def last_light_volume_ms(self) -> float:
        """GPU time of the last light volume swept."""
        return self.lights.last_light_volume_ms

    @property
    def last_env_light_volumes_ms(self) -> float:
        """GPU time of the last environment occlusion sweeps."""
        return self.lights.last_env_light_volumes_ms

    # -- resources ------------------------------------------------------------------------------

    @serialized
    def upload(self, volume: Volume):
        """Make ``volume`` resident (done by :meth:`render` on first use)."""
        return self.resident.upload(volume)

    @serialized(needs_open=False)
    def release(self, volume: Volume) -> None:
        """Free a volume's GPU images (its bricks' too) now rather than when the Volume is garbage-collected."""
        self.resident.release(volume)

    # -- rendering ------------------------------------------------------------------------------

    @serialized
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
        settings = self.settings(settings, size, options)
        brick_size = self.resident.brick_size(volume, settings)
        if brick_size is not None:  # several 3D images, one dispatch per brick (vkvol.rendering.bricked)
            result = self.segments.render_bricked(volume, camera or default_camera(volume), settings, brick_size)
            result.wall_ms = (time.perf_counter() - wall0) * 1e3
            return result
        gv = self.upload(volume)
        camera = camera or default_camera(volume)
        frame = pack_frame(settings, gv.facts, camera, workgroup=self.workgroup,
                           cpu_device=self.ctx.device_type == "cpu")
        *prepare, raycast = frame.passes
        written = self.passes.run(prepare, gv)
        if raycast.name == "pathtrace":
            result = None
            for result in self.tracer.trace(frame, gv, settings, every=settings.spp, output="rgba", written=written):
                pass
        else:
            result = self._raycast(frame, gv, settings, written)
        result.wall_ms = (time.perf_counter() - wall0) * 1e3
        return result

    def _raycast(self, frame, gv, settings: RenderSettings, written: dict) -> RenderResult:
        """The frame's raycast pass: bind what the passes before it ``written``, dispatch, read back."""
        raycast = frame.passes[-1]
        resources, images = self.outputs.raycast_bindings(written, gv, settings, self.executors.bricks)
        pipeline = self.programs.raycast_program(frame.constants).pipeline(frame.constants)
        if settings.count:
            self.counters.fill_zero()
        self.dset.update(resources)
        w, h = settings.size
        whole = raycast.args["rect"] == (0, 0, w, h)
        self.gpu.run_to_host(self.submitter, pipeline, self.dset, raycast.args["groups"], images=images,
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
        return result

    @serialized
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
        settings = self.settings(settings, size, options)
        if self._multivolume is None:
            self._multivolume = MultiVolumeFrames(self)
        return self._multivolume.render(scene, camera, settings)

    @serialized
    def render_segment(self, volume, placement, whole, camera: Camera | None = None,
                       settings: RenderSettings | None = None, size=None, **options):
        """Render one brick's ray segments: the segment API of sort-last rendering.

        The rays are the whole volume's (same box, clipping, sample grid and jitter), and only
        the samples inside the brick's interior are taken, from an empty ray, with no early ray
        termination. Composite the segments of all bricks front to back with
        :func:`vkvol.rendering.compositing.composite_segments`, in :func:`vkvol.rendering.bricked.visibility_order`.

        Parameters
        ----------
        volume : Volume or array_like
            The brick's array with its ghost voxels, indexed [z, y, x], of shape
            ``placement.shape[::-1]``; or the Volume :func:`vkvol.rendering.bricked.brick_volume` made of it
            (keep that to keep the brick resident between frames).
        placement : vkvol.rendering.bricked.Placement
            Where the array and its interior lie in the whole volume; ghosts of at least
            :func:`vkvol.rendering.bricked.ghost_voxels` (settings) on every inner face.
        whole : vkvol.rendering.bricked.WholeVolume
            The whole volume's geometry, value range and dtype.
        camera, settings, size, **options
            As :meth:`render` (default camera: the whole volume's orbit camera). Shadows, ambient
            occlusion, the path tracer and attenuated MIP are refused.

        Returns
        -------
        vkvol.rendering.compositing.Segment
            ``rgba`` premultiplied (h, w, 4); ``state`` (the projections' running value); the
            AOVs of the brick's first surface when ``aov``.
        """
        settings = self.settings(settings, size, options)
        return self.segments.render_segment(volume, placement, whole, camera, settings)

    def render_progressive(self, volume: Volume, camera: Camera | None = None,
                           settings: RenderSettings | None = None, every: int = 16, size=None, **options):
        """Path-trace (``mode="pathtrace"``) and yield the image every ``every`` samples per pixel:
        a :class:`RenderResult` of the mean so far, with ``metadata["vkvol:spp"]``, the last one
        after ``spp`` samples, equal to :meth:`render`'s. Each batch runs under the renderer's
        lock, so other calls may come between batches."""
        if isinstance(every, bool) or not isinstance(every, (int, np.integer)) or every < 1:
            raise VkvolError(f"every must be a positive integer, got {every!r}")
        settings = self.settings(settings, size, {"mode": "pathtrace", **options})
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
                with self.lock:
                    for resource in own:
                        resource.destroy()

    def _trace_steps(self, volume, camera, settings, every):
        """render_progressive's work: first the (image, readback) it owns, then each batch's result,
        each step under the lock."""
        start = serialized(lambda self: self._trace_start(volume, camera, settings, every))
        gen, own = start(self)
        yield own
        step = serialized(lambda self: next(gen, None))
        while True:
            result = step(self)
            if result is None:
                return
            yield result

    def _trace_start(self, volume, camera, settings, every):
        gv = self.upload(volume)
        if isinstance(gv, BrickSet):
            bricked.check_settings(settings)  # refuses the path tracer in words
        camera = camera or default_camera(volume)
        frame = pack_frame(settings, gv.facts, camera, workgroup=self.workgroup,
                           cpu_device=self.ctx.device_type == "cpu")
        own = self.outputs.new_output(settings.size)
        return self.tracer.trace(frame, gv, settings, every=every, output=own), own

    @staticmethod
    def settings(settings, size, options: dict) -> RenderSettings:
        """The render's settings: ``settings`` (or a TF as its shorthand) with ``options`` applied."""
        if isinstance(settings, TransferFunction) or isinstance(settings, str):
            options = {"tf": settings, **options}
            settings = None
        elif settings is not None and not isinstance(settings, RenderSettings):
            raise VkvolError(f"settings must be a vkvol RenderSettings, got {type(settings).__name__}")
        if size is not None:
            options["size"] = size
        return RenderSettings.build(settings, **options) if options or settings is None else settings

    # -- probes ---------------------------------------------------------------------------------

    @serialized
    def sample_gradients(self, volume: Volume, points, gradient: str = "central", *, h: float = 1.0,
                         value_range=None, tf=None, gradient_of: str = "value") -> tuple[np.ndarray, np.ndarray]:
        """Evaluate a gradient estimator of the ray caster at world points (the gradient oracle).

        Returns ``(gradient, u)``: the world-space gradient of the data value, ``(n, 3)``, and the
        windowed value u at each point. Directional modes give their derivatives along the three
        axes; ``precomputed`` (RGBA8) and ``encoded`` keep only a unit direction, so they return that.
        """
        return self.probes.sample_gradients(volume, points, gradient, h=h, value_range=value_range, tf=tf,
                                            gradient_of=gradient_of)

    @serialized
    def fetch_probe(self, fmt: str = "r32f", size: int = 128, grid: tuple[int, int] = (256, 256),
                    fetches: int = 256, repeat: int = 3) -> dict:
        """Raw trilinear-fetch throughput of this device: ``grid`` invocations each make
        ``fetches`` dependent fetches walking through a ``size^3`` volume of format ``fmt``
        (r8, r16, r16f, r32f, or rgba8 / rgba16f as the precomputed-gradient textures). Returns the
        best of ``repeat`` runs as fetches per second."""
        return self.probes.fetch_probe(fmt, size, grid, fetches, repeat)

    # -- facts and teardown ---------------------------------------------------------------------

    @serialized
    def memory_bytes(self, volume: Volume) -> dict[str, int]:
        """Device memory of the volume's resources and of the current outputs, in bytes."""
        out = dict(self.upload(volume).memory_bytes())
        out["tf"] = self.executors.tf_image.memory_bytes
        for name, (img, _) in self.outputs.outputs.items():
            out[f"output_{name}"] = img.memory_bytes
        return out

    @serialized
    def precompute_ms(self, volume: Volume) -> dict[str, float]:
        return dict(self.upload(volume).precompute_ms)

    @serialized(needs_open=False)
    def live_counts(self) -> dict[str, int]:
        return self.ctx.live_counts()

    def close(self) -> None:
        """Destroy every GPU object; the renderer is unusable afterwards. Idempotent."""
        lock = getattr(self, "lock", None)
        if lock is None:  # __init__ failed before anything existed
            return
        with lock:
            self._close()

    def _close(self) -> None:
        ctx = getattr(self, "ctx", None)
        if ctx is None or ctx.closed:
            return
        self.resident.pending.clear()  # ctx.close() destroys what they hold
        try:
            ctx.wait_idle()
        except DeviceError:
            if not ctx.lost:
                raise
        if not ctx.lost:  # a lost device's cache holds nothing worth keeping
            self.programs.pipeline_cache.save()
        for gv in list(self.resident.volumes.values()):
            gv.destroy()
        self.resident.volumes = weakref.WeakKeyDictionary()
        ctx.close()
        ctx.check()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
