"""``vkvol bench``: gradient modes compared on speed, memory and accuracy.

For every scene and gradient mode the harness renders one warm-up frame and ``repeat`` timed
frames (no counters, no AOVs), then one frame with the shader's counters on and, where the mode
estimates a normal and the scene has analytic normals, one with AOVs. Every figure is measured
on the device; the JSON schema, the defaults and how to read the numbers are in
docs/benchmarks.md. Nothing here imports ``vulkan``: the GPU is driven through
:class:`vkvol.Renderer`. This module measures and holds the command line; the tables, Markdown
and JSON are :mod:`vkvol.bench.report`'s, the plot and contact sheet :mod:`vkvol.bench.plot`'s.
"""

from __future__ import annotations

import datetime
import sys
import time
from dataclasses import dataclass

import numpy as np
from tqdm import tqdm

from ..classify.transfer import TransferFunction
from ..config.bench_flags import DEFAULT_SCENES, DEFAULT_STEP
from ..contract.modes import GRADIENTS
from ..contract.modes import gradient as gradient_info
from ..errors import VkvolError
from ..lighting.envmap import CubeMap, builtin_environment
from ..lighting.irradiance import irradiance_cube
from ..rendering.probes import PROBE_FORMATS
from ..rendering.renderer import Renderer
from ..scene.framing import default_camera
from ..scene.objects import Iso, Light, Shading
from ..scene.settings import Environment
from ..scene.settings import parse_size as _image_size
from ..sources.phantoms import ANALYTIC, MAX_PHANTOM_SIZE, phantom
from ..sources.upload import Upload
from ..util.atomic import check_writable
from ..util.imageio import check_output_path, write_image
from ..version import __version__
from .plot import PLOT_FORMATS, contact_sheet, display_rgb, require_matplotlib, write_plot
from .report import format_table, git_commit, json_safe, write_json, write_markdown
from .shadows import format_shadow_table, run_shadow_bench
from .ttfp import format_ttfp, run_ttfp

SCHEMA = "vkvol-bench/1"
# march_repeat: timed frames of the plain march (empty-space skipping off) behind the march efficiency.
DEFAULTS = {"size": (512, 512), "volume_size": 256, "repeat": 10, "march_repeat": 3}
QUICK = {"size": (96, 96), "volume_size": 48, "repeat": 2, "march_repeat": 1}
WARMUP = 1
REFERENCE_GRADIENT = "central4"
REFERENCE_STEP_DIVISOR = 4
PROBE = {"size": 128, "grid": (256, 256), "fetches": 256, "repeat": 3}
QUICK_PROBE = {"size": 32, "grid": (64, 64), "fetches": 64, "repeat": 2}
# The head is framed a little closer than its bounding sphere, as `vkvol render` does.
HEAD_ZOOM = 1.35
# Analytic phantoms are windowed to [0, 1] so the TF coordinate u equals the value: the
# "iso-like" TF then peaks in opacity at the phantoms' iso value 0.5 in DVR too.
PHANTOM_WINDOW = (0.0, 1.0)
# Environment irradiance: the face sizes whose cube-map precompute each method is timed on (host
# numpy, best of ENV_REPEAT), and the irradiance cube's own face size (the renderer's).
ENV_SIZES = (128, 512)
QUICK_ENV_SIZES = (128,)
ENV_REPEAT = 3
ENV_IRRADIANCE_SIZE = 32
# The shading settings a report records (every bench frame uses the defaults).
_SHADING_KEYS = ("ka", "kd", "ks", "shininess", "specular", "gradient_step", "gradient_threshold")


@dataclass(frozen=True)
class SceneSpec:
    """One benchmark scene: a built-in volume, a render mode and its classification."""

    volume: str
    mode: str          # "iso" or "dvr"
    tf: str

    @property
    def name(self) -> str:
        default = "dvr" if self.volume == "head" else "iso"
        return self.volume if self.mode == default else f"{self.volume}:{self.mode}"


def parse_modes(text: str | None) -> list[str]:
    """``--modes``: comma-separated gradient-mode names (default: all of them)."""
    if text is None:
        return list(GRADIENTS)
    modes = [m.strip().lower() for m in str(text).split(",") if m.strip()]
    if not modes:
        raise VkvolError("--modes is empty; give a comma-separated list such as central,forward")
    for m in modes:
        if m not in GRADIENTS:
            raise VkvolError(f"--modes: unknown gradient mode {m!r}; choose from {', '.join(GRADIENTS)}")
    return list(dict.fromkeys(modes))


def parse_scenes(text: str | None) -> list[SceneSpec]:
    """``--scenes``: comma-separated ``NAME[:iso|:dvr]``; NAME is ``head`` or an analytic phantom
    (iso by default), the head is DVR only."""
    names = list(DEFAULT_SCENES) if text is None else [s.strip().lower() for s in str(text).split(",") if s.strip()]
    if not names:
        raise VkvolError("--scenes is empty; give a comma-separated list such as sphere,head")
    choices = ", ".join(["head"] + list(ANALYTIC))
    out = []
    for item in names:
        volume, _, mode = item.partition(":")
        if volume == "head":
            if mode not in ("", "dvr"):
                raise VkvolError(f"--scenes {item!r}: the head has no analytic iso value; use head (DVR)")
            out.append(SceneSpec("head", "dvr", "default"))
        elif volume in ANALYTIC:
            if mode not in ("", "iso", "dvr"):
                raise VkvolError(f"--scenes {item!r}: the mode after ':' must be iso or dvr")
            out.append(SceneSpec(volume, mode or "iso", "iso-like"))
        else:
            raise VkvolError(f"--scenes: unknown scene {item!r}; choose from {choices} (optionally :iso or :dvr)")
    return list(dict.fromkeys(out))


def parse_size(text) -> tuple[int, int]:
    """``--size WxH`` as positive integers up to the renderer's limit (settings.parse_size)."""
    if isinstance(text, (tuple, list)):
        w, h = text
    else:
        try:
            w, h = (int(v) for v in str(text).lower().split("x"))
        except ValueError:
            raise VkvolError(f"--size must be WxH, e.g. 512x512, got {text!r}") from None
    try:
        return _image_size((w, h))
    except VkvolError as exc:
        raise VkvolError(f"--size: {exc}") from None


def theoretical_fetches(mode: str, n_lights: int = 1) -> int | None:
    """Texture fetches per shaded sample the mode's formula needs, the sample's own included
    (from the mode table, :data:`vkvol.contract.modes.GRADIENTS`). Directional derivatives take one extra
    fetch along each light vector and each Blinn half vector (two each for the central form).
    ``none`` shades nothing: None.
    """
    return gradient_info(mode).fetches_per_shaded_sample(n_lights)


def angular_error_deg(normals, reference) -> np.ndarray:
    """Angle in degrees between unit vectors (..., 3), via atan2(|a x b|, a . b) (exact near 0)."""
    a = np.asarray(normals, dtype=np.float64)
    b = np.asarray(reference, dtype=np.float64)
    return np.degrees(np.arctan2(np.linalg.norm(np.cross(a, b), axis=-1), np.sum(a * b, axis=-1)))


def normal_error_stats(aov: dict, field) -> dict | None:
    """Mean, 95th percentile and max angular error of the AOV normals against ``field.normal``
    at the AOV hit positions, over pixels with a hit and a non-zero estimated and analytic
    normal; None when no pixel qualifies."""
    n = aov["N"].reshape(-1, 3).astype(np.float64)
    p = aov["P"].reshape(-1, 3).astype(np.float64)
    ok = np.all(np.isfinite(n), axis=1) & np.all(np.isfinite(p), axis=1) & (np.linalg.norm(n, axis=1) > 0.5)
    if not ok.any():
        return None
    with np.errstate(invalid="ignore", divide="ignore"):
        truth = field.normal(p[ok])
    good = np.all(np.isfinite(truth), axis=1)
    if not good.any():
        return None
    err = angular_error_deg(n[ok][good], truth[good])
    return {"mean": float(err.mean()), "p95": float(np.percentile(err, 95)), "max": float(err.max()),
            "pixels": int(err.size)}


def image_error(rgba, reference) -> tuple[float, float | None]:
    """(RMSE, PSNR in dB) of linear RGB over black, both clipped to [0, 1]; peak 1.
    PSNR is None for identical images."""
    d = display_rgb(np.asarray(rgba, np.float64)) - display_rgb(np.asarray(reference, np.float64))
    rmse = float(np.sqrt(np.mean(d * d)))
    return rmse, (float(20.0 * np.log10(1.0 / rmse)) if rmse > 0 else None)


def _stats(values) -> dict:
    v = np.asarray([x for x in values if np.isfinite(x)], dtype=np.float64)
    if v.size == 0:
        return {"median": None, "min": None, "max": None, "samples": []}
    return {"median": float(np.median(v)), "min": float(v.min()), "max": float(v.max()),
            "samples": [float(x) for x in v]}


def _per_second(count, ms) -> float | None:
    return count / (ms / 1e3) if count is not None and ms else None


def interleaved_ratios(render, variants: dict, frames: int, base: str) -> dict:
    """The tools' A/B timing: ``frames`` rounds, each rendering every variant once in turn
    (``render(options) -> RenderResult``), so a change of load hits all alike; each variant's
    median GPU time and its ratio to variant ``base``'s: ``{name: {"gpu_ms", "ratio"}}``."""
    times = {name: [] for name in variants}
    for _ in range(frames):
        for name, options in variants.items():
            times[name].append(render(options).gpu_ms)
    ref = float(np.median(times[base]))
    return {name: {"gpu_ms": round(float(np.median(t)), 3), "ratio": round(float(np.median(t)) / ref, 3)}
            for name, t in times.items()}


# --------------------------------------------------------------------------------------------
# Measuring
# --------------------------------------------------------------------------------------------

def _scene_setup(spec: SceneSpec, volume_size: int):
    if spec.volume == "head":
        volume = phantom("head")
        camera = default_camera(volume, zoom=HEAD_ZOOM)
        kwargs = {}
    else:
        volume = phantom(spec.volume, volume_size)
        camera = default_camera(volume)
        kwargs = {"value_range": PHANTOM_WINDOW}
        if spec.mode == "iso":
            kwargs["iso"] = [Iso(volume.analytic.iso)]
    kwargs.update(camera=camera, tf=TransferFunction.preset(spec.tf), mode=spec.mode, jitter=False,
                  lights=[Light.headlight()], shading=Shading())
    return volume, kwargs


def _no_normal_reason(mode: str, volume) -> str | None:
    g = gradient_info(mode)
    if g.fetches is None:
        return "gradient mode none estimates no gradient"
    if g.directional:
        return ("directional modes estimate no normal: they difference along each light and half "
                "vector only (the AOV normal would be a central-difference fallback)")
    if volume.analytic is None:
        return f"scene volume {volume.name!r} has no analytic normals"
    return None


def _efficiency(fetches: int, gpu_ms: float, probe: dict | None) -> dict:
    achieved = _per_second(fetches, gpu_ms)
    probe_fps = probe.get("fetches_per_second") if probe else None
    return {"fetches": int(fetches), "achieved_fetches_per_second": achieved,
            "probe_format": probe["format"] if probe else None, "probe_fetches_per_second": probe_fps,
            "ratio": achieved / probe_fps if achieved and probe_fps else None}


def _bench_mode(r, volume, kwargs, mode, size, step, repeat, reference, probes, value_format, march_repeat):
    frames = [r.render(volume, size=size, step=step, gradient=mode, **kwargs) for _ in range(WARMUP + repeat)]
    timed = frames[WARMUP:]
    counters = r.render(volume, size=size, step=step, gradient=mode, count=True, **kwargs).counters
    # The same frame without empty-space skipping: every sample a plain march takes, so its fetch
    # rate measures the sampling loop against the probe (skipping removes fetches, not time per fetch).
    plain = dict(kwargs, skip_empty=False)
    march = [r.render(volume, size=size, step=step, gradient=mode, **plain) for _ in range(WARMUP + march_repeat)]
    march_gpu = _stats([f.gpu_ms for f in march[WARMUP:]])
    march_fetches = r.render(volume, size=size, step=step, gradient=mode, count=True, **plain).counters["fetches"]
    gpu = _stats([f.gpu_ms for f in timed])
    wall = _stats([f.wall_ms for f in timed])
    reason = _no_normal_reason(mode, volume)
    angular = None
    if reason is None:
        aov = r.render(volume, size=size, step=step, gradient=mode, aov=True, **kwargs).aov
        angular = normal_error_stats(aov, volume.analytic)
        if angular is None:
            reason = "no pixel hit the surface"
    rgba = timed[-1].rgba
    rmse, psnr = image_error(rgba, reference)

    mem = r.memory_bytes(volume)
    voxels = int(volume.data.size)
    fmt = gradient_info(mode).precomputed_format
    gradient_bytes = int(mem.get(f"gradient_{fmt}", 0)) if fmt else 0
    memory = {"value_bytes": int(mem["value"]), "gradient_bytes": gradient_bytes, "tf_bytes": int(mem["tf"]),
              "output_bytes": int(mem.get("output_rgba", 0))}
    memory["volume_bytes"] = memory["value_bytes"] + gradient_bytes
    memory["total_bytes"] = memory["volume_bytes"] + memory["tf_bytes"] + memory["output_bytes"]
    memory["value_bytes_per_voxel"] = memory["value_bytes"] / voxels
    memory["gradient_bytes_per_voxel"] = gradient_bytes / voxels
    memory["volume_bytes_per_voxel"] = memory["volume_bytes"] / voxels

    shaded = counters["shaded"]
    measured = counters["shaded_fetches"] / shaded if shaded else None
    # Precomputed modes fetch only their gradient texture: compare with that format's probe.
    probe = probes.get(value_format if gradient_info(mode).encoded else fmt or value_format)
    return {
        "mode": mode,
        "gpu_ms": gpu,
        "wall_ms": wall,
        "counters": {k: int(v) for k, v in counters.items()},
        "samples_per_second": _per_second(counters["samples"], gpu["median"]),
        "shaded_samples_per_second": _per_second(shaded, gpu["median"]),
        "fetches_per_shaded_sample": {"measured": measured,
                                      "theoretical": theoretical_fetches(mode, len(kwargs["lights"]))},
        "memory": memory,
        "precompute_ms": r.precompute_ms(volume).get(fmt) if fmt else None,
        "accuracy": {"angular_error_deg": angular, "angular_error_null_reason": reason if angular is None else None,
                     "image_rmse": rmse, "image_psnr_db": psnr},
        "efficiency": {**_efficiency(counters["fetches"], gpu["median"], probe),
                       "march": {"gpu_ms": march_gpu, **_efficiency(march_fetches, march_gpu["median"], probe)}},
    }, rgba


def _run_probes(r, bar, probe_params: dict) -> dict:
    """The fetch probe of every format: the rate a frame's fetches are measured against."""
    probes = {}
    for fmt in PROBE_FORMATS:
        bar.set_postfix_str(f"probe {fmt}")
        probes[fmt] = {k: (float(v) if isinstance(v, (float, np.floating)) else v)
                       for k, v in r.fetch_probe(fmt, size=probe_params["size"], grid=tuple(probe_params["grid"]),
                                                 fetches=probe_params["fetches"],
                                                 repeat=probe_params["repeat"]).items()}
        bar.update()
    return probes


def _scene_info(spec: SceneSpec, volume, kwargs: dict, fmt: str, ref, ref_step: float) -> dict:
    """The report's description of one scene and of its reference frame."""
    return {
        "volume": spec.volume, "render_mode": spec.mode, "tf": spec.tf,
        "iso": float(volume.analytic.iso) if spec.mode == "iso" else None,
        "value_range": list(kwargs.get("value_range", volume.value_range)),
        "dims": list(volume.dims), "voxels": int(volume.data.size), "dtype": str(volume.data.dtype),
        "format": fmt, "analytic_normals": volume.analytic is not None,
        "camera": {"position": list(kwargs["camera"].position), "target": list(kwargs["camera"].target),
                   "fov": kwargs["camera"].fov},
        "reference": {"gradient": REFERENCE_GRADIENT, "step": ref_step, "gpu_ms": ref.gpu_ms,
                      "angular_error_deg": normal_error_stats(ref.aov, volume.analytic)
                      if volume.analytic is not None else None},
    }


def env_irradiance_times(sizes=ENV_SIZES, repeat: int = ENV_REPEAT) -> dict:
    """Host time to make the irradiance cube (32^2 per face) by each method of
    :data:`vkvol.scene.settings.Environment.IRRADIANCE`, for environments of each face size.

    The environment is the built-in ``sky`` at 128, its texels repeated to reach larger sizes (the
    cost depends on the size, not the content). Best of ``repeat`` after one untimed call.

    Returns
    -------
    dict
        ``{"default": name, "irradiance_size": 32, "repeat": repeat, "methods": {name:
        {"precompute_ms": {str(size): ms}}}}``.
    """
    base = builtin_environment("sky", 128).faces
    methods = {m: {"precompute_ms": {}} for m in Environment.IRRADIANCE}
    for size in sizes:
        k = max(1, size // 128)
        cube = CubeMap(base.repeat(k, axis=1).repeat(k, axis=2)) if size >= 128 else builtin_environment("sky", size)
        for m in Environment.IRRADIANCE:
            irradiance_cube(cube, ENV_IRRADIANCE_SIZE, method=m)
            best = float("inf")
            for _ in range(repeat):
                t0 = time.perf_counter()
                irradiance_cube(cube, ENV_IRRADIANCE_SIZE, method=m)
                best = min(best, time.perf_counter() - t0)
            methods[m]["precompute_ms"][str(cube.size)] = best * 1e3
    return {"default": Environment.irradiance, "irradiance_size": ENV_IRRADIANCE_SIZE, "repeat": repeat,
            "methods": methods}


def format_env_irradiance(report: dict) -> str:
    """One terminal line: each irradiance method's precompute time per environment size."""
    env = report.get("env_irradiance")
    if not env:
        return ""
    parts = [f"{m}{' (default)' if m == env['default'] else ''} "
             + ", ".join(f"{ms:.0f} ms at {n}" for n, ms in t["precompute_ms"].items())
             for m, t in env["methods"].items()]
    return f"env irradiance precompute (host, best of {env['repeat']}): " + "; ".join(parts) + "\n"


def run_benchmark(modes, scenes, *, size=DEFAULTS["size"], volume_size=DEFAULTS["volume_size"],
                  repeat=DEFAULTS["repeat"], step=DEFAULT_STEP, probe_params=None, validation=None,
                  progress=True, keep_frames=False, march_repeat=DEFAULTS["march_repeat"], env_sizes=ENV_SIZES):
    """Measure every gradient mode on every scene.

    Parameters
    ----------
    modes : list of str
        Gradient-mode names (keys of ``vkvol.contract.modes.GRADIENTS``).
    scenes : list of SceneSpec
    size : (width, height)
    volume_size : int
        Voxels per axis of the analytic phantoms (the head keeps its own size).
    repeat : int
        Timed frames per mode and scene, after one warm-up frame.
    step : float
        Ray step in voxels; the reference renders at ``step / 4`` with central4 gradients.
    probe_params : dict, optional
        ``fetch_probe`` arguments (default :data:`PROBE`).
    validation : bool or None
        Renderer validation layer (None: ``VKVOL_VALIDATION``).
    progress : bool
        Show a tqdm bar on stderr.
    keep_frames : bool
        Also return the images (for :func:`contact_sheet`).
    march_repeat : int
        Timed frames (after one warm-up) of the same scene without empty-space skipping, whose
        fetch rate against the probe is the march efficiency.
    env_sizes : sequence of int
        Environment face sizes :func:`env_irradiance_times` times each irradiance method on
        (empty: not measured).

    Returns
    -------
    (dict, dict)
        The report (schema in docs/benchmarks.md) and ``{scene: {"reference": rgba, mode: rgba}}``
        (empty unless ``keep_frames``).
    """
    probe_params = dict(PROBE if probe_params is None else probe_params)
    frames: dict = {}
    results, scene_info = [], {}
    with Renderer(validation=validation) as r, \
            tqdm(total=len(PROBE_FORMATS) + len(scenes) * (1 + len(modes)), file=sys.stderr,
                 unit="run", desc="vkvol bench", disable=not progress) as bar:
        validation_on = bool(r.ctx.validation)
        probes = _run_probes(r, bar, probe_params)
        for spec in scenes:
            scene_info[spec.name], rows, images = _bench_scene(r, bar, spec, modes, volume_size, size, step,
                                                               repeat, probes, march_repeat)
            results.extend(rows)
            if keep_frames:
                frames[spec.name] = images
        device = {"name": r.ctx.device_name, "driver_version": str(r.ctx.driver_version),
                  "driver": r.ctx.driver_info,
                  "api_version": str(r.ctx.api_version)}
    settings = {
        "modes": list(modes), "scenes": [s.name for s in scenes], "size": list(size),
        "volume_size": volume_size, "repeat": repeat, "march_repeat": march_repeat, "warmup": WARMUP,
        "step": step, "jitter": False,
        "lights": ["headlight"], "shading": {k: getattr(Shading(), k) for k in _SHADING_KEYS},
        "reference": {"gradient": REFERENCE_GRADIENT, "step_divisor": REFERENCE_STEP_DIVISOR},
        "probe": {"formats": list(PROBE_FORMATS), **probe_params, "grid": list(probe_params["grid"])},
        "validation": validation_on,
    }
    report = _report(device, settings, probes, scene_info, results)
    report["env_irradiance"] = json_safe(env_irradiance_times(env_sizes)) if env_sizes else None
    return report, frames


def _bench_scene(r, bar, spec: SceneSpec, modes, volume_size: int, size, step: float, repeat: int, probes: dict,
                 march_repeat: int):
    """One scene of :func:`run_benchmark`: its reference, then every mode against it. Returns the
    scene's info, its result rows and its images by name ("reference" and each mode)."""
    bar.set_postfix_str(f"{spec.name} reference")
    volume, kwargs = _scene_setup(spec, volume_size)
    ref_step = step / REFERENCE_STEP_DIVISOR
    ref = r.render(volume, size=size, step=ref_step, gradient=REFERENCE_GRADIENT,
                   aov=volume.analytic is not None, **kwargs)
    bar.update()
    fmt = Upload.choose(volume.data, r.precision).fmt
    info = _scene_info(spec, volume, kwargs, fmt, ref, ref_step)
    rows, images = [], {"reference": ref.rgba}
    for mode in modes:
        bar.set_postfix_str(f"{spec.name} {mode}")
        row, images[mode] = _bench_mode(r, volume, kwargs, mode, size, step, repeat, ref.rgba, probes, fmt,
                                        march_repeat)
        rows.append({"scene": spec.name, **row})
        bar.update()
    r.release(volume)
    return info, rows, images


def _report(device: dict, settings: dict, probes: dict, scene_info: dict, results: list) -> dict:
    """The JSON-safe report (schema in docs/benchmarks.md) with its provenance."""
    commit, dirty = git_commit()
    report = {
        "schema": SCHEMA,
        "created": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
        "vkvol_version": __version__,
        "git_commit": commit,
        "git_dirty": dirty,
        "device": device,
        "settings": settings,
        "probe": probes,
        "scenes": scene_info,
        "results": results,
    }
    return json_safe(report)


# --------------------------------------------------------------------------------------------
# Command line
# --------------------------------------------------------------------------------------------

def _positive_int(text, flag: str, lo: int = 1, hi: int | None = None) -> int:
    try:
        v = int(text)
    except (TypeError, ValueError):
        raise VkvolError(f"{flag} must be an integer, got {text!r}") from None
    if v < lo or (hi is not None and v > hi):
        raise VkvolError(f"{flag} must be between {lo} and {hi}, got {v}" if hi else
                         f"{flag} must be at least {lo}, got {v}")
    return v


def bench_command(args) -> int:
    """Run ``vkvol bench`` from parsed arguments; prints the table, writes the requested files."""
    base = QUICK if args.quick else DEFAULTS
    modes = parse_modes(args.modes)
    scenes = parse_scenes(args.scenes)
    size = parse_size(args.size) if args.size is not None else base["size"]
    volume_size = (_positive_int(args.volume_size, "--volume-size", 2, MAX_PHANTOM_SIZE)
                   if args.volume_size is not None else base["volume_size"])
    repeat = _positive_int(args.repeat, "--repeat") if args.repeat is not None else base["repeat"]
    try:
        step = float(args.step)
    except ValueError:
        raise VkvolError(f"--step must be a number, got {args.step!r}") from None
    min_step = 0.01 * REFERENCE_STEP_DIVISOR  # the reference's step must stay in the renderer's range
    if not (np.isfinite(step) and min_step <= step <= 64):
        raise VkvolError(f"--step must be between {min_step:g} and 64 voxels, got {args.step}")
    # Fail before minutes of rendering, not after; the messages name the flag.
    for flag in ("json", "markdown"):
        if getattr(args, flag):
            check_writable(getattr(args, flag), f"--{flag}")
    if args.plot:
        check_writable(args.plot, "--plot", extensions=PLOT_FORMATS, hint=", ".join(PLOT_FORMATS))
    if args.sheet:
        check_output_path(args.sheet, "--sheet")
    if args.plot:
        require_matplotlib()
    if args.ttfp:
        report = run_ttfp(runs=_positive_int(args.repeat, "--repeat") if args.repeat is not None else 5)
        sys.stdout.write(format_ttfp(report))
        if args.json:
            write_json(args.json, {"ttfp": report})
        return 0
    if args.shadows:
        report = run_shadow_bench(size=size, repeat=repeat, validation=True if args.validate else None,
                                  progress=not args.no_progress)
        sys.stdout.write(format_shadow_table(report))
        if args.json:
            write_json(args.json, {"shadows": report})
        return 0

    report, frames = run_benchmark(modes, scenes, size=size, volume_size=volume_size, repeat=repeat, step=step,
                                   probe_params=QUICK_PROBE if args.quick else PROBE,
                                   validation=True if args.validate else None,
                                   progress=not args.no_progress, keep_frames=bool(args.sheet),
                                   march_repeat=base["march_repeat"],
                                   env_sizes=QUICK_ENV_SIZES if args.quick else ENV_SIZES)
    report["settings"]["quick"] = bool(args.quick)
    sys.stdout.write(format_table(report))
    sys.stdout.write(format_env_irradiance(report))
    if args.json:
        write_json(args.json, report)
    if args.markdown:
        write_markdown(args.markdown, report)
    if args.plot:
        write_plot(args.plot, report)
    if args.sheet:
        write_image(args.sheet, contact_sheet(report, frames))
    return 0
