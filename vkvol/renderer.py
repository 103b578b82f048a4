"""The glue: scene + volume -> GPU calls -> numpy image.

A :class:`Renderer` owns one Vulkan context and everything it creates on it. Volumes stay
resident on the GPU across renders (keyed by the Volume object), pipelines are created once per
combination of specialization constants, and a frame is one dispatch plus a readback.
"""

from __future__ import annotations

import os
import time
import weakref
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from . import layout
from .errors import VkvolError
from .layout import GradientMode, GradientOf, RenderMode, SpecularModel
from .scene import Camera, Iso, Light, Shading
from .skipping import STORED_QUANTUM, brick_values, event_intervals, screen_rect
from .upload import Upload, gradient_scale
from .volume import Volume

GRADIENT_MODES = {m.name.lower().replace("_", "-"): m for m in GradientMode}
RENDER_MODES = {m.name.lower(): m for m in RenderMode}
NORMAL_MODES = {GradientMode.CENTRAL, GradientMode.FORWARD, GradientMode.BACKWARD, GradientMode.CENTRAL4,
                GradientMode.PRECOMPUTED, GradientMode.PRECOMPUTED16}
DIRECTIONAL_MODES = {GradientMode.DIRECTIONAL_FORWARD, GradientMode.DIRECTIONAL_BACKWARD,
                     GradientMode.DIRECTIONAL_CENTRAL}
PRECOMPUTED_FORMAT = {GradientMode.PRECOMPUTED: "rgba8", GradientMode.PRECOMPUTED16: "rgba16f"}
# Formats the fetch probe measures: every format a volume or a precomputed gradient is stored in.
PROBE_FORMATS = ("r8", "r16", "r16f", "r32f", "rgba8", "rgba16f")
MAX_IMAGE_SIDE = 16384


def _opacity_roots(step: float) -> int:
    """k when the step is exactly 2^-k voxels (k = 0..3), else -1 (see raycast.comp's correct_opacity)."""
    for k in range(4):
        if step == 2.0 ** -k:
            return k
    return -1


def _integer_power(shininess: float) -> int:
    """The SPECULAR_POWER constant: the shininess when it is a whole number the shader can raise
    by squaring, else 0 (pow())."""
    s = float(shininess)
    return int(s) if s.is_integer() and 1 <= s <= layout.MAX_INT_SHININESS else 0


class _GpuVolume:
    """A volume's GPU images (value, lazily the precomputed gradients) and derived numbers."""

    def __init__(self, renderer: "Renderer", volume: Volume, precision: str):
        from . import gpu
        ctx = renderer.ctx
        gpu.check_extent_3d(ctx, volume.dims)
        self.upload = Upload.choose(volume.data, precision)
        need = volume.data.size * {"r16": 2, "r16f": 2, "r32f": 4}[self.upload.fmt]
        if need > ctx.device_local_heap_bytes() * 0.9:
            raise VkvolError(f"volume needs {need / 2**20:.0f} MiB but the device has "
                             f"{ctx.device_local_heap_bytes() / 2**20:.0f} MiB; downsample it")
        self.dims = volume.dims
        self.spacing = volume.spacing
        self.origin = volume.origin
        self.value_range = volume.value_range
        self.image = gpu.Image(ctx, self.dims, self.upload.fmt, gpu.SAMPLED, view="3d")
        try:
            self.image.upload(renderer.submitter, [self.upload.texels(volume.data)])
        except Exception:
            self.image.destroy()
            raise
        self.gradients: dict[str, object] = {}
        self.precompute_ms: dict[str, float] = {}
        self._gradient_scale: float | None = None
        self.brick_ranges: np.ndarray | None = None  # (gz, gy, gx, 2) texel min, max; see Renderer
        self._volume_ref = weakref.ref(volume)
        lo, hi = self.value_range
        t_lo, t_hi = self.upload.texel_of(lo), self.upload.texel_of(hi)
        # stored alpha s = t * s_scale + s_offset spans [0, 1] over the data range
        self.s_scale = 1.0 / (t_hi - t_lo) if t_hi > t_lo else 1.0
        self.s_offset = -t_lo * self.s_scale

    def gradient_scale(self) -> float:
        if self._gradient_scale is None:
            vol = self._volume_ref()
            self._gradient_scale = gradient_scale(vol) if vol is not None else 1.0
        return self._gradient_scale

    def memory_bytes(self) -> dict[str, int]:
        out = {"value": self.image.memory_bytes}
        for fmt, img in self.gradients.items():
            out[f"gradient_{fmt}"] = img.memory_bytes
        return out

    def destroy(self) -> None:
        for img in self.gradients.values():
            img.destroy()
        self.gradients = {}
        self.image.destroy()


@dataclass
class Environment:
    """Environment lighting for a render: a cube map plus how to apply it.

    ``cube`` is a :class:`vkvol.envmap.CubeMap` (environment space, +y up); ``up`` is the world
    direction that environment +y maps to (fixed in the world: turning the camera does not turn
    the sky); ``rotate`` turns the environment about it (degrees); ``blur`` in [0, 1] picks a
    reflection mip level; ``emission=True`` adds the terms onto the TF colour (the classic
    fragment program) instead of multiplying the diffuse term by it.
    """

    cube: object
    intensity: float = 1.0
    rotate: float = 0.0
    up: tuple = (0.0, 0.0, 1.0)
    blur: float = 0.0
    background: bool = False
    emission: bool = False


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

    def _repr_png_(self) -> bytes:
        from .imageio import encode_png
        return encode_png(self.rgba, background=self.background)


def _resolve_mode(table: dict, name, what: str):
    if isinstance(name, (GradientMode, RenderMode)):
        return name
    key = str(name).lower()
    if key not in table:
        raise VkvolError(f"unknown {what} {name!r}; choose one of {', '.join(table)}")
    return table[key]


def parse_size(size) -> tuple[int, int]:
    try:
        w, h = (int(v) for v in size)
    except (TypeError, ValueError):
        raise VkvolError(f"image size must be two integers (width, height), got {size!r}") from None
    if not (0 < w <= MAX_IMAGE_SIDE and 0 < h <= MAX_IMAGE_SIDE):
        raise VkvolError(f"image size must be between 1 and {MAX_IMAGE_SIDE} pixels per side, got {w}x{h}")
    return w, h


def pipeline_cache_dir() -> Path | None:
    """Where compiled pipelines persist between processes: ``VKVOL_PIPELINE_CACHE`` names the
    folder (``0`` or empty turns the cache off); by default ``$XDG_CACHE_HOME/vkvol``, else
    ``~/.cache/vkvol``."""
    env = os.environ.get("VKVOL_PIPELINE_CACHE")
    if env is not None:
        return None if env.strip() in ("", "0") else Path(env)
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "vkvol"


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
    """

    def __init__(self, validation: bool | None = None, device: str | None = None,
                 workgroup: tuple[int, int] = (8, 8), precision: str = "auto"):
        from . import gpu  # loaded here so ``import vkvol`` needs no libvulkan
        self._gpu = gpu
        self.ctx = gpu.Context(validation=validation, device=device)
        try:
            self._create(workgroup, precision)
        except Exception:
            self.ctx.close()
            raise

    def _create(self, workgroup, precision):
        gpu, ctx = self._gpu, self.ctx
        if precision not in ("auto", "half"):
            raise VkvolError(f"precision must be auto or half, got {precision!r}")
        self.precision = precision
        self.workgroup = tuple(int(w) for w in workgroup)
        if self.workgroup[0] * self.workgroup[1] > ctx.limits.maxComputeWorkGroupInvocations:
            raise VkvolError(f"workgroup {self.workgroup} exceeds the device's limit")
        self.submitter = gpu.Submitter(ctx)
        self.timestamps = gpu.Timestamps(ctx, 2)
        self.pipeline_cache = gpu.PipelineCache(ctx, pipeline_cache_dir())
        self.program = self._program(layout.RAYCAST, "raycast.spv")
        self.dset = gpu.DescriptorSet(self.program)
        self.ubo = gpu.Buffer(ctx, layout.RENDER_PARAMS.dtype.itemsize, gpu.buffer_usage("storage"))
        self.counters = gpu.Buffer(ctx, 4 * layout.N_COUNTERS, gpu.buffer_usage("storage"))
        self.sampler = gpu.Sampler(ctx, linear=True, max_lod=16.0)
        self.tf_image = gpu.Image(ctx, (layout.TF_WIDTH, layout.TF_ROWS, 1), "rgba32f", gpu.SAMPLED)
        self._tf_bytes = b""
        self.tf2d_image = None  # created on the first render with a 2D TF
        self._tf2d_bytes = b""
        # Bindings a variant does not read still need something bound: 1-texel dummies.
        self.dummy3d = gpu.Image(ctx, (1, 1, 1), "rgba8", gpu.SAMPLED, view="3d")
        self.dummy3d.upload(self.submitter, [np.zeros((1, 1, 1, 4), np.uint8)])
        self.dummy_storage = gpu.Image(ctx, (1, 1, 1), "rgba32f", gpu.STORAGE)
        gpu.prepare_storage(self.submitter, self.dummy_storage)
        self.dummy2d = gpu.Image(ctx, (1, 1, 1), "rgba8", gpu.SAMPLED)
        self.dummy2d.upload(self.submitter, [np.zeros((1, 1, 4), np.uint8)])
        self.dummy_cube = gpu.Image(ctx, (1, 1, 1), "rgba16f", gpu.SAMPLED, view="cube")
        self.dummy_cube.upload(self.submitter, [np.zeros((6, 1, 1, 4), np.float16)])
        # The BRICKS grid of the volume being rendered: one buffer owned by the renderer, grown
        # when a grid needs more room and rewritten when the TF, iso values, window or mode change.
        self.bricks = gpu.Buffer(ctx, 8, gpu.buffer_usage("storage"))
        self._bricks_key = None
        self._brick_pass = None
        self._volumes: "weakref.WeakKeyDictionary[Volume, _GpuVolume]" = weakref.WeakKeyDictionary()
        self._outputs: dict[str, tuple] = {}  # name -> (image, readback buffer)
        self._envs: dict[int, tuple] = {}      # id(cube) -> (cube ref, irradiance img, reflection img, mips)
        self._precompute = None
        self._probe = None
        self._oracle = None

    def _program(self, shader_layout, spv_name: str):
        return self._gpu.Program(self.ctx, shader_layout, spv_name, cache=self.pipeline_cache)

    # -- resources ------------------------------------------------------------------------------

    def upload(self, volume: Volume) -> _GpuVolume:
        """Make ``volume`` resident (done by :meth:`render` on first use)."""
        if not isinstance(volume, Volume):
            raise VkvolError("render() needs a vkvol.Volume")
        gv = self._volumes.get(volume)
        if gv is None:
            gv = _GpuVolume(self, volume, self.precision)
            self._volumes[volume] = gv
            weakref.finalize(volume, gv.destroy)
        return gv

    def release(self, volume: Volume) -> None:
        """Free a volume's GPU images now rather than when the Volume is garbage-collected."""
        gv = self._volumes.pop(volume, None)
        if gv is not None:
            gv.destroy()

    def _output(self, name: str, size: tuple[int, int]):
        gpu = self._gpu
        cur = self._outputs.get(name)
        if cur is not None and cur[0].extent[:2] == size:
            return cur
        if cur is not None:
            cur[0].destroy()
            cur[1].destroy()
        img = gpu.Image(self.ctx, (size[0], size[1], 1), "rgba32f", gpu.STORAGE)
        buf = gpu.Buffer(self.ctx, size[0] * size[1] * 16, gpu.buffer_usage("readback"))
        self._outputs[name] = (img, buf)
        return img, buf

    def _set_tf(self, table: np.ndarray, grad_table: np.ndarray | None) -> None:
        data = np.zeros((layout.TF_ROWS, layout.TF_WIDTH, 4), np.float32)
        data[0] = table
        data[1, :, 0] = 1.0 if grad_table is None else grad_table
        raw = data.tobytes()
        if raw != self._tf_bytes:  # re-upload only when the TF changed
            self.tf_image.upload(self.submitter, [data])
            self._tf_bytes = raw

    def _set_tf2d(self, table: np.ndarray) -> None:
        if self.tf2d_image is None:
            self.tf2d_image = self._gpu.Image(self.ctx, (layout.TF2D_WIDTH, layout.TF2D_ROWS, 1), "rgba32f",
                                              self._gpu.SAMPLED)
        raw = table.tobytes()
        if raw != self._tf2d_bytes:  # re-upload only when the table changed
            self.tf2d_image.upload(self.submitter, [table])
            self._tf2d_bytes = raw

    def _gradient_image(self, gv: _GpuVolume, fmt: str):
        if fmt in gv.gradients:
            return gv.gradients[fmt]
        gpu = self._gpu
        if self._precompute is None:
            self._precompute = {f: self._program(layout.PRECOMPUTE, f"precompute_gradients_{f}.spv")
                                for f in ("rgba8", "rgba16f")}
        program = self._precompute[fmt]
        img = gpu.Image(self.ctx, gv.dims, fmt, gpu.STORAGE_SAMPLED, view="3d")
        params = layout.GRADIENT_PARAMS.zeros()
        params["dims"][:3] = gv.dims
        params["scale"][:3] = min(gv.spacing) / np.asarray(gv.spacing)
        params["scale"][3] = gv.s_scale
        params["offset"][0] = gv.s_offset
        ubo = gpu.Buffer(self.ctx, params.nbytes, gpu.buffer_usage("storage"))
        dset = gpu.DescriptorSet(program)
        try:
            ubo.write(params.tobytes())
            dset.update({"GP_PARAMS": (ubo,), "GP_VALUE": (gv.image, self.sampler), "GP_OUT": (img,)})
            groups = [(d + 3) // 4 for d in gv.dims]
            gpu.run_to_image(self.submitter, program.pipeline({}), dset, groups, img, self.timestamps)
            t = self.timestamps.read_ns()
            gv.precompute_ms[fmt] = (t[1] - t[0]) / 1e6
        except Exception:
            img.destroy()
            raise
        finally:
            dset.destroy()
            ubo.destroy()
        gv.gradients[fmt] = img
        return img

    def _brick_ranges(self, gv: _GpuVolume) -> np.ndarray:
        """The texel range of every brick of ``gv`` (computed on the GPU once, kept on the host)."""
        if gv.brick_ranges is not None:
            return gv.brick_ranges
        gpu = self._gpu
        if self._brick_pass is None:
            self._brick_pass = self._program(layout.BRICK_MINMAX, "brick_minmax.spv")
        grid = tuple(-(-d // layout.BRICK_SIZE) for d in gv.dims)
        n = grid[0] * grid[1] * grid[2]
        params = layout.BRICK_PARAMS.zeros()
        params["dims"][:3] = gv.dims
        params["grid"][:3] = grid
        ubo = gpu.Buffer(self.ctx, params.nbytes, gpu.buffer_usage("storage"))
        out = gpu.Buffer(self.ctx, 8 * n, gpu.buffer_usage("storage"))
        dset = gpu.DescriptorSet(self._brick_pass)
        try:
            ubo.write(params.tobytes())
            dset.update({"BM_PARAMS": (ubo,), "BM_VOLUME": (gv.image, self.sampler), "BM_OUT": (out,)})
            groups = [(g + 3) // 4 for g in grid]
            gpu.run_to_host(self.submitter, self._brick_pass.pipeline({}), dset, groups, images=[],
                            buffers=[out], timestamps=self.timestamps)
            t = self.timestamps.read_ns()
            gv.precompute_ms["bricks"] = (t[1] - t[0]) / 1e6
            ranges = out.read(np.float32, 2 * n).reshape(grid[2], grid[1], grid[0], 2)
        finally:
            dset.destroy()
            out.destroy()
            ubo.destroy()
        gv.brick_ranges = ranges
        return ranges

    def _set_bricks(self, gv: _GpuVolume, p, rmode: RenderMode, gmode: GradientMode, alpha: np.ndarray,
                    iso_u) -> tuple[int, int, int]:
        """Fill the BRICKS buffer for ``gv`` and this mode, TF, window and iso set; returns the grid."""
        ranges = self._brick_ranges(gv)
        grid = (ranges.shape[2], ranges.shape[1], ranges.shape[0])
        vm = p["value_map"]
        # precomputed modes sample the stored value, quantized; vm[2] maps stored alpha to u
        margin = STORED_QUANTUM.get(gmode, 0.0) * abs(float(vm[2]))
        alpha = alpha if rmode == RenderMode.DVR else None
        key = (gv.image._order, float(vm[0]), float(vm[1]), margin,
               None if alpha is None else alpha.tobytes(), tuple(float(v) for v in iso_u))
        if key == self._bricks_key:
            return grid
        values = brick_values(ranges, float(vm[0]), float(vm[1]), margin, alpha, iso_u)
        if self.bricks.size < values.nbytes:
            self.bricks.destroy()
            self.bricks = self._gpu.Buffer(self.ctx, values.nbytes, self._gpu.buffer_usage("storage"))
        self.bricks.write(values.tobytes())
        self._bricks_key = key
        return grid

    def _env_images(self, env: Environment):
        key = id(env.cube)
        cur = self._envs.get(key)
        if cur is not None and cur[0]() is env.cube:
            return cur[1:]
        from .envmap import irradiance_cube, reflection_mips
        gpu = self._gpu
        for old in self._envs.values():
            old[1].destroy()
            old[2].destroy()
        self._envs.clear()
        irr = irradiance_cube(env.cube, size=32)
        mips = reflection_mips(env.cube)
        n = env.cube.faces.shape[1]

        def rgba(faces):
            return np.concatenate([faces, np.ones(faces.shape[:-1] + (1,), faces.dtype)], axis=-1)

        irr_img = gpu.Image(self.ctx, (32, 32, 1), "rgba32f", gpu.SAMPLED, view="cube")
        irr_img.upload(self.submitter, [rgba(irr.faces)])
        refl_img = gpu.Image(self.ctx, (n, n, 1), "rgba32f", gpu.SAMPLED, view="cube", mips=len(mips))
        refl_img.upload(self.submitter, [rgba(m.faces) for m in mips])
        self._envs[key] = (weakref.ref(env.cube), irr_img, refl_img, len(mips))
        return irr_img, refl_img, len(mips)

    # -- rendering ------------------------------------------------------------------------------

    def render(self, volume: Volume, camera: Camera | None = None, tf=None, size=(256, 256), *,
               mode: str = "dvr", step: float = 0.5, gradient: str = "central",
               shading: Shading | None = None, lights: list[Light] | None = None,
               iso: list[Iso] | None = None, value_range=None, jitter: bool = True, seed: int = 0,
               ert: float = 0.99, aov: bool = False, env: Environment | None = None,
               count: bool = False, gradient_of: str = "value", gradient_opacity=None,
               background=(0.0, 0.0, 0.0), skip_empty: bool = True, tf2d=None) -> RenderResult:
        """Render ``volume`` and return a :class:`RenderResult`.

        Parameters
        ----------
        volume : Volume
        camera : Camera, optional
            Default: an orbit camera framing the volume.
        tf : TransferFunction or str, optional
            A TransferFunction, a preset name or a ParaView JSON path. Default preset ``default``.
        size : (width, height)
        mode : ``dvr``, ``mip``, ``minip``, ``average`` or ``iso``
        step : float
            Ray step in voxels (index-space length; opacity is corrected for it).
        gradient : str
            Gradient mode: ``none``, ``central``, ``forward``, ``backward``, ``central4``,
            ``precomputed``, ``precomputed16``, ``directional-forward``, ``directional-backward``,
            ``directional-central``.
        shading : Shading, optional
        lights : list of Light, optional
            Default one headlight; an empty list turns Blinn/Phong lights off.
        iso : list of Iso, optional
            Iso surfaces (required for ``mode="iso"``; composited into DVR otherwise).
        value_range : (lo, hi), optional
            The TF window in data units. Default: the TF's own domain, else the data range.
        jitter, seed : ray-start jitter from a per-pixel hash (deterministic for a seed).
        ert : float
            Early ray termination at this accumulated alpha.
        aov : bool
            Also return normal, position, depth and alpha channels.
        env : Environment, optional
        count : bool
            Count rays, samples and fetches (slower; for the benchmark).
        gradient_of : ``value`` or ``opacity``
        gradient_opacity : (k, 2) array or None
            Piecewise-linear g(|grad u|) as (magnitude, factor) points; opacity is multiplied by it.
        skip_empty : bool
            Empty-space skipping (DVR and iso): rays jump over bricks of the volume where no
            sample can add to the image. The image is the same either way.
        tf2d : TransferFunction2D, optional
            Classify DVR samples by (u, |grad u|) instead of by ``tf`` (which still colours iso
            surfaces without a colour of their own). Every sample whose u can reach a visible
            opacity in some row gets a gradient estimate (``gradient``, which must estimate a
            gradient vector: not none, directional or the magnitude-less precomputed), and
            shading reuses it. A TF without its own ``m_max`` spans the 99th percentile of the
            volume's central-difference |grad u|.
        """
        wall0 = time.perf_counter()
        from .transfer import TransferFunction, resolve_tf
        gpu = self._gpu
        w, h = parse_size(size)
        rmode = _resolve_mode(RENDER_MODES, mode, "render mode")
        gmode = _resolve_mode(GRADIENT_MODES, gradient, "gradient mode")
        shading = shading or Shading()
        lights = [Light.headlight()] if lights is None else list(lights)
        iso = list(iso or [])
        if len(lights) > layout.MAX_LIGHTS:
            raise VkvolError(f"at most {layout.MAX_LIGHTS} lights, got {len(lights)}")
        if len(iso) > layout.MAX_ISO:
            raise VkvolError(f"at most {layout.MAX_ISO} iso values, got {len(iso)}")
        if rmode == RenderMode.ISO and not iso:
            raise VkvolError("--mode iso needs at least one --iso value")
        if rmode in (RenderMode.MIP, RenderMode.MINIP, RenderMode.AVERAGE) and iso:
            raise VkvolError(f"--iso works with --mode dvr or iso, not {rmode.name.lower()}")
        if not (np.isfinite(step) and 0.01 <= float(step) <= 64):
            raise VkvolError(f"step must be between 0.01 and 64 voxels, got {step}")
        if not 0 < float(ert) <= 1:
            raise VkvolError(f"early ray termination alpha must be in (0, 1], got {ert}")
        grad_of = {"value": GradientOf.VALUE, "opacity": GradientOf.OPACITY}.get(str(gradient_of))
        if grad_of is None:
            raise VkvolError(f"gradient-of must be value or opacity, got {gradient_of!r}")
        if grad_of == GradientOf.OPACITY and gmode in PRECOMPUTED_FORMAT:
            raise VkvolError("--gradient-of opacity cannot use precomputed gradients (they hold the "
                             "value's gradient); use central, forward, backward or central4")
        if env is not None and gmode in DIRECTIONAL_MODES:
            raise VkvolError(f"environment lighting needs a normal, and gradient mode "
                             f"{gmode.name.lower().replace('_', '-')} estimates none; use central, "
                             "forward, backward, central4 or precomputed")
        if gradient_opacity is not None and gmode in DIRECTIONAL_MODES | {GradientMode.NONE}:
            raise VkvolError("gradient-magnitude opacity needs a gradient mode that estimates a gradient")

        if tf2d is not None:
            self._check_tf2d(tf2d, rmode, gmode, grad_of)
        if not isinstance(tf, TransferFunction):
            tf = resolve_tf("default" if tf is None else str(tf))
        gv = self.upload(volume)
        camera = camera or default_camera(volume)
        lo, hi = self._window(value_range, tf, gv)
        a = 1.0 / (hi - lo)  # u = (v - lo) * a

        grad_table = None
        grad_max = 1.0
        if gradient_opacity is not None:
            pts = np.asarray(gradient_opacity, dtype=np.float64).reshape(-1, 2)
            if pts.shape[0] < 1 or np.any(np.diff(pts[:, 0]) <= 0) or np.any(pts < 0):
                raise VkvolError("gradient opacity points must be (magnitude, factor) pairs with "
                                 "increasing, non-negative magnitudes")
            grad_max = float(pts[-1, 0]) if pts[-1, 0] > 0 else 1.0
            xs = np.linspace(0.0, grad_max, layout.TF_WIDTH)
            grad_table = np.interp(xs, pts[:, 0], pts[:, 1]).astype(np.float32)
        table = np.asarray(tf.table(layout.TF_WIDTH), dtype=np.float32)
        self._set_tf(table, grad_table)
        # The opacity over u that decides events and empty bricks: with a 2D TF, the largest
        # opacity in any row (a bilinear lookup never exceeds its four texels).
        event_alpha = table[:, 3]
        m_max = 1.0
        if tf2d is not None:
            m_max = tf2d.m_max if tf2d.m_max is not None else gv.gradient_scale() * a
            table2d = tf2d.table(layout.TF2D_WIDTH, layout.TF2D_ROWS, m_max=m_max)
            self._set_tf2d(table2d)
            event_alpha = table2d[..., 3].max(axis=0)

        p = layout.render_params()
        eye, right, up, forward = camera.rays_basis(w / h)
        p["eye"][:3] = eye
        p["eye"][3] = 1.0 if camera.orthographic else 0.0
        p["cam_right"][:3] = right
        p["cam_up"][:3] = up
        p["cam_forward"][:3] = forward
        self._fill_volume_params(p, gv, lo, a)
        p["frame"][:] = (w, h, int(seed) & 0x7FFFFFFF, 1 if jitter else 0)
        p["march"][0] = step
        p["march"][1] = ert
        p["shading"][:] = (shading.ka, shading.kd, shading.ks, shading.shininess)
        directional_scale = 1.0
        if gmode in DIRECTIONAL_MODES:
            directional_scale = gv.gradient_scale() * a
        p["gradient"][:] = (shading.gradient_step, shading.gradient_threshold, directional_scale, grad_max)
        p["ambient"][:3] = shading.ambient_color
        p["specular_color"][:3] = shading.specular_color
        p["flags"][:] = (len(lights), 1 if shading.two_sided else 0, len(iso),
                         1 if env is not None and env.background else 0)
        iso_u = np.zeros(layout.MAX_ISO, np.float32)
        for k, s in enumerate(iso):
            iso_u[k] = (s.value - lo) * a
            u = float(np.clip(iso_u[k], 0, 1))
            rgb = s.color if s.color is not None else [np.interp(u, np.linspace(0, 1, len(table)), table[:, c])
                                                       for c in range(3)]
            p["iso_color"][k][:3] = rgb
            p["iso_color"][k][3] = s.opacity
        p["iso_value"][:] = iso_u.reshape(-1, 4)
        p["event_lo"], p["event_hi"] = event_intervals(event_alpha)
        p["tf2d"][0] = m_max
        skip = bool(skip_empty) and rmode in (RenderMode.DVR, RenderMode.ISO)
        if skip:
            p["bricks"][:3] = self._set_bricks(gv, p, rmode, gmode, event_alpha, iso_u[:len(iso)])
        for k, light in enumerate(lights):
            vec, is_point = light.world_vector(camera)
            p["lights"][k]["position"][:3] = vec
            p["lights"][k]["position"][3] = 1.0 if is_point else 0.0
            p["lights"][k]["color"][:3] = np.asarray(light.color) * light.intensity
            p["lights"][k]["attenuation"][:3] = light.attenuation

        resources = {"PARAMS": (self.ubo,), "VOLUME": (gv.image, self.sampler),
                     "COUNTERS": (self.counters,)}
        grad_img = self._gradient_image(gv, PRECOMPUTED_FORMAT[gmode]) if gmode in PRECOMPUTED_FORMAT else self.dummy3d
        resources["GRADIENT"] = (grad_img, self.sampler)
        resources["TF"] = (self.tf_image, self.sampler)
        resources["TF2D"] = (self.tf2d_image if tf2d is not None else self.dummy2d, self.sampler)
        resources["BRICKS"] = (self.bricks,)
        out_img, out_buf = self._output("rgba", (w, h))
        resources["OUTPUT"] = (out_img,)
        images = [(out_img, out_buf)]
        if aov:
            nz = self._output("nz", (w, h))
            pp = self._output("p", (w, h))
            resources["AOV_NZ"], resources["AOV_P"] = (nz[0],), (pp[0],)
            images += [nz, pp]
        else:
            resources["AOV_NZ"] = resources["AOV_P"] = (self.dummy_storage,)
        if env is not None:
            irr, refl, n_mips = self._env_images(env)
            resources["ENV_IRRADIANCE"] = (irr, self.sampler)
            resources["ENV_REFLECTION"] = (refl, self.sampler)
            from .math3d import world_to_env
            m = np.eye(4)
            m[:3, :3] = world_to_env(env.up, env.rotate)
            p["world_to_env"] = m.T  # GLSL mat4 is column-major
            p["env"][:] = (env.intensity, float(np.clip(env.blur, 0, 1)) * (n_mips - 1), n_mips,
                           1.0 if env.emission else 0.0)
        else:
            resources["ENV_IRRADIANCE"] = resources["ENV_REFLECTION"] = (self.dummy_cube, self.sampler)

        spec = {
            layout.spec_id("LOCAL_SIZE_X"): self.workgroup[0],
            layout.spec_id("LOCAL_SIZE_Y"): self.workgroup[1],
            layout.spec_id("RENDER_MODE"): int(rmode),
            layout.spec_id("GRADIENT_MODE"): int(gmode),
            layout.spec_id("SPECULAR_MODEL"): int(SpecularModel[shading.specular.upper()]),
            layout.spec_id("LIGHT_COUNT"): len(lights),
            layout.spec_id("POINT_LIGHTS"): sum(1 << k for k in range(len(lights))
                                                 if p["lights"][k]["position"][3] > 0.5),
            layout.spec_id("AOV"): 1 if aov else 0,
            layout.spec_id("COUNT"): 1 if count else 0,
            layout.spec_id("GRADIENT_OF"): int(grad_of),
            layout.spec_id("GRADIENT_OPACITY"): 1 if gradient_opacity is not None else 0,
            layout.spec_id("ENV_LIGHTING"): 1 if env is not None else 0,
            layout.spec_id("ISO_COUNT"): len(iso),
            layout.spec_id("SKIP"): 1 if skip else 0,
            layout.spec_id("SPECULAR_POWER"): _integer_power(shading.shininess),
            layout.spec_id("TF2D"): 1 if tf2d is not None else 0,
            layout.spec_id("EVENT_COUNT"): int(np.count_nonzero(p["event_lo"] <= p["event_hi"])),
            layout.spec_id("OPACITY_ROOTS"): _opacity_roots(float(p["march"][0])),
        }
        pipeline = self.program.pipeline(spec)
        if count:
            self.counters.fill_zero()
        self.dset.update(resources)
        # Only the pixels that can see the box are dispatched; AOVs (NaN where nothing is hit) and
        # an environment background need every pixel.
        rect = (0, 0, w, h)
        if not aov and not (env is not None and env.background):
            box_min = np.asarray(gv.origin, float)
            rect = screen_rect(camera, box_min, box_min + np.asarray(gv.spacing) * (np.asarray(gv.dims) - 1), (w, h))
        p["rect"][:] = rect
        groups = (max(-(-(rect[2] - rect[0]) // self.workgroup[0]), 1),
                  max(-(-(rect[3] - rect[1]) // self.workgroup[1]), 1), 1)
        p["tiles"][:2] = groups[1], self._row_stride(groups[1])
        self.ubo.write(p.tobytes())
        gpu.run_to_host(self.submitter, pipeline, self.dset, groups, images=images,
                        buffers=[self.counters] if count else [], timestamps=self.timestamps,
                        clear=None if rect == (0, 0, w, h) else (0.0, 0.0, 0.0, 0.0))
        t = self.timestamps.read_ns()
        rgba = out_buf.read(np.float32, w * h * 4).reshape(h, w, 4)
        result = RenderResult(rgba=rgba, gpu_ms=(t[1] - t[0]) / 1e6, background=tuple(background))
        if aov:
            nzv = images[1][1].read(np.float32, w * h * 4).reshape(h, w, 4)
            pv = images[2][1].read(np.float32, w * h * 4).reshape(h, w, 4)
            result.aov = {"N": nzv[..., :3].copy(), "P": pv[..., :3].copy(), "Z": nzv[..., 3].copy(),
                          "A": rgba[..., 3].copy()}
        if count:
            c = self.counters.read(np.uint32, layout.N_COUNTERS)
            result.counters = {k.name.lower(): int(c[k]) for k in layout.Counter}
        result.metadata = {"vkvol:mode": rmode.name.lower(), "vkvol:gradient": gmode.name.lower().replace("_", "-"),
                           "vkvol:step": repr(float(step)), "vkvol:window": f"{lo!r},{hi!r}",
                           "vkvol:device": self.ctx.device_name}
        result.wall_ms = (time.perf_counter() - wall0) * 1e3
        return result

    @staticmethod
    def _check_tf2d(tf2d, rmode: RenderMode, gmode: GradientMode, grad_of: GradientOf) -> None:
        from .transfer import TransferFunction2D
        if not isinstance(tf2d, TransferFunction2D):
            raise VkvolError(f"tf2d must be a vkvol.transfer.TransferFunction2D, got {type(tf2d).__name__}")
        if rmode != RenderMode.DVR:
            raise VkvolError(f"a 2D transfer function classifies DVR samples; use --mode dvr, not "
                             f"{rmode.name.lower()}")
        if gmode not in NORMAL_MODES or gmode == GradientMode.PRECOMPUTED:
            raise VkvolError(f"a 2D transfer function needs the gradient magnitude, and gradient mode "
                             f"{gmode.name.lower().replace('_', '-')} estimates none; use central, "
                             "forward, backward, central4 or precomputed16")
        if grad_of != GradientOf.VALUE:
            raise VkvolError("a 2D transfer function classifies by the value's gradient; "
                             "use --gradient-of value")

    def _row_stride(self, rows: int) -> int:
        """The workgroup-row permutation stride (see raycast.comp). A CPU driver splits a dispatch
        into one contiguous run of workgroups per thread; a stride near 0.618 rows, coprime with
        the row count, gives every run rows from all over the image. GPUs keep neighbours."""
        if self.ctx.device_type != "cpu" or rows < 3:
            return 1
        stride = max(int(round(rows * 0.618)), 1)
        while np.gcd(stride, rows) != 1:
            stride += 1
        return stride

    @staticmethod
    def _fill_volume_params(p, gv: _GpuVolume, lo: float, a: float) -> None:
        """The volume's geometry and the texel -> u maps, shared by the ray caster and the oracle."""
        p["origin"][:3] = gv.origin
        p["spacing"][:3] = gv.spacing
        p["spacing"][3] = min(gv.spacing)
        p["dims"][:3] = gv.dims
        p["inv_dims"][:3] = 1.0 / np.asarray(gv.dims, dtype=np.float64)
        up_ = gv.upload
        # u = (t * scale + offset - lo) * a;  for stored alpha s: t = (s - s_offset) / s_scale
        p["value_map"][0] = up_.scale * a
        p["value_map"][1] = (up_.offset - lo) * a
        p["value_map"][2] = up_.scale * a / gv.s_scale
        p["value_map"][3] = (up_.offset - lo) * a - up_.scale * a * gv.s_offset / gv.s_scale
        p["march"][2] = p["value_map"][2]  # stored-alpha gradient -> u gradient (precomputed16)

    @staticmethod
    def _window(value_range, tf, gv: _GpuVolume) -> tuple[float, float]:
        if value_range is not None:
            try:
                lo, hi = (float(v) for v in value_range)
            except (TypeError, ValueError):
                raise VkvolError(f"range must be two numbers lo,hi, got {value_range!r}") from None
            if not (np.isfinite(lo) and np.isfinite(hi) and hi > lo):
                raise VkvolError(f"range must be finite with hi > lo, got {lo},{hi}")
            return lo, hi
        if getattr(tf, "domain", None) is not None:
            return tuple(float(v) for v in tf.domain)
        lo, hi = gv.value_range
        return (lo, hi) if hi > lo else (lo, lo + 1.0)

    def sample_gradients(self, volume: Volume, points, gradient: str = "central", *, h: float = 1.0,
                         value_range=None, tf=None, gradient_of: str = "value") -> tuple[np.ndarray, np.ndarray]:
        """Evaluate a gradient estimator of the ray caster at world points (the gradient oracle).

        Returns ``(gradient, u)``: the world-space gradient of the data value, ``(n, 3)``, and the
        windowed value u at each point. Directional modes give their derivatives along the three
        axes; ``precomputed`` (RGBA8) keeps only a unit direction, so it returns that.
        """
        from .transfer import TransferFunction, resolve_tf
        gpu = self._gpu
        gmode = _resolve_mode(GRADIENT_MODES, gradient, "gradient mode")
        if gmode == GradientMode.NONE:
            raise VkvolError("gradient mode none estimates no gradient")
        pts = np.asarray(points, dtype=np.float64).reshape(-1, 3)
        if not isinstance(tf, TransferFunction):
            tf = resolve_tf("default" if tf is None else str(tf))
        gv = self.upload(volume)
        lo, hi = self._window(value_range, tf, gv)
        a = 1.0 / (hi - lo)
        self._set_tf(np.asarray(tf.table(layout.TF_WIDTH), np.float32), None)
        if self._oracle is None:
            self._oracle = self._program(layout.GRADIENT_ORACLE, "gradient_probe.spv")
        p = layout.render_params()
        self._fill_volume_params(p, gv, lo, a)
        p["frame"][0] = len(pts)
        p["gradient"][0] = h
        grad_img = self._gradient_image(gv, PRECOMPUTED_FORMAT[gmode]) if gmode in PRECOMPUTED_FORMAT else self.dummy3d
        n = len(pts)
        ubo = gpu.Buffer(self.ctx, p.nbytes, gpu.buffer_usage("storage"))
        pbuf = gpu.Buffer(self.ctx, 16 * n, gpu.buffer_usage("storage"))
        rbuf = gpu.Buffer(self.ctx, 16 * n, gpu.buffer_usage("storage"))
        dset = gpu.DescriptorSet(self._oracle)
        try:
            ubo.write(p.tobytes())
            idx = np.zeros((n, 4), np.float32)
            idx[:, :3] = (pts - np.asarray(gv.origin)) / np.asarray(gv.spacing)
            pbuf.write(idx.tobytes())
            dset.update({"GO_PARAMS": (ubo,), "GO_VOLUME": (gv.image, self.sampler),
                         "GO_GRADIENT": (grad_img, self.sampler), "GO_TF": (self.tf_image, self.sampler),
                         "GO_POINTS": (pbuf,), "GO_RESULTS": (rbuf,)})
            grad_of = {"value": GradientOf.VALUE, "opacity": GradientOf.OPACITY}[gradient_of]
            pipe = self._oracle.pipeline({layout.spec_id("GRADIENT_MODE"): int(gmode),
                                          layout.spec_id("GRADIENT_OF"): int(grad_of)})
            gpu.run_to_host(self.submitter, pipe, dset, ((n + 63) // 64, 1, 1), images=[], buffers=[rbuf])
            out = rbuf.read(np.float32, 4 * n).reshape(n, 4).astype(np.float64)
        finally:
            dset.destroy()
            rbuf.destroy()
            pbuf.destroy()
            ubo.destroy()
        g = out[:, :3]
        if gmode != GradientMode.PRECOMPUTED and grad_of == GradientOf.VALUE:
            g = g / (min(gv.spacing) * a)  # u per min-spacing length -> data value per world unit
        return g, out[:, 3]

    def fetch_probe(self, fmt: str = "r32f", size: int = 128, grid: tuple[int, int] = (256, 256),
                    fetches: int = 256, repeat: int = 3) -> dict:
        """Raw trilinear-fetch throughput of this device: ``grid`` invocations each make
        ``fetches`` dependent fetches walking through a ``size^3`` volume of format ``fmt``
        (r8, r16, r16f, r32f, or rgba8 / rgba16f as the precomputed-gradient textures). Returns the
        best of ``repeat`` runs as fetches per second."""
        gpu = self._gpu
        if fmt not in PROBE_FORMATS:
            raise VkvolError(f"probe format must be one of {', '.join(PROBE_FORMATS)}, got {fmt!r}")
        if self._probe is None:
            self._probe = self._program(layout.PROBE, "fetch_probe.spv")
        img = gpu.Image(self.ctx, (size, size, size), fmt, gpu.SAMPLED, view="3d")
        dtype = img.channel_dtype
        rng = np.random.default_rng(1)
        data = rng.random((size, size, size) + ((img.channels,) if img.channels > 1 else ()))
        data = (data * np.iinfo(dtype).max).astype(dtype) if dtype in (np.uint8, np.uint16) else data.astype(dtype)
        ubo = gpu.Buffer(self.ctx, layout.PROBE_PARAMS.dtype.itemsize, gpu.buffer_usage("storage"))
        out = gpu.Buffer(self.ctx, grid[0] * grid[1] * 4, gpu.buffer_usage("storage"))
        dset = gpu.DescriptorSet(self._probe)
        try:
            img.upload(self.submitter, [data])
            params = layout.PROBE_PARAMS.zeros()
            params["dims"][:] = (size, size, size, fetches)
            params["frame"][:2] = grid
            ubo.write(params.tobytes())
            dset.update({"PR_PARAMS": (ubo,), "PR_VOLUME": (img, self.sampler), "PR_OUT": (out,)})
            pipe = self._probe.pipeline({layout.spec_id("LOCAL_SIZE_X"): self.workgroup[0],
                                         layout.spec_id("LOCAL_SIZE_Y"): self.workgroup[1]})
            groups = ((grid[0] + self.workgroup[0] - 1) // self.workgroup[0],
                      (grid[1] + self.workgroup[1] - 1) // self.workgroup[1], 1)
            times = []
            for _ in range(repeat + 1):  # the first run includes the driver's shader compilation
                gpu.run_to_host(self.submitter, pipe, dset, groups, images=[], buffers=[out],
                                timestamps=self.timestamps)
                t = self.timestamps.read_ns()
                times.append((t[1] - t[0]) / 1e9)
            best = min(times[1:])
            total = grid[0] * grid[1] * fetches
            return {"format": fmt, "volume_size": size, "fetches": total, "seconds": best,
                    "fetches_per_second": total / best if best > 0 else float("nan")}
        finally:
            dset.destroy()
            out.destroy()
            ubo.destroy()
            img.destroy()

    # -- facts and teardown ---------------------------------------------------------------------

    def memory_bytes(self, volume: Volume) -> dict[str, int]:
        """Device memory of the volume's resources and of the current outputs, in bytes."""
        out = dict(self.upload(volume).memory_bytes())
        out["tf"] = self.tf_image.memory_bytes
        for name, (img, _) in self._outputs.items():
            out[f"output_{name}"] = img.memory_bytes
        return out

    def precompute_ms(self, volume: Volume) -> dict[str, float]:
        return dict(self.upload(volume).precompute_ms)

    def live_counts(self) -> dict[str, int]:
        return self.ctx.live_counts()

    def close(self) -> None:
        """Destroy every GPU object; the renderer is unusable afterwards. Idempotent."""
        ctx = getattr(self, "ctx", None)
        if ctx is None or ctx.closed:
            return
        ctx.wait_idle()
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
