"""``vkvol bench``: gradient modes compared on speed, memory and accuracy.

For every scene and gradient mode the harness renders one warm-up frame and ``repeat`` timed
frames (no counters, no AOVs), then one frame with the shader's counters on and, where the mode
estimates a normal and the scene has analytic normals, one with AOVs. Every figure is measured
on the device; the JSON schema, the defaults and how to read the numbers are in
docs/benchmarks.md. Nothing here imports ``vulkan``: the GPU is driven through
:class:`vkvol.Renderer`.
"""

from __future__ import annotations

import datetime
import json
import os
import subprocess
import sys
import uuid
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from . import __version__
from .errors import VkvolError
from .layout import GradientMode
from .phantoms import ANALYTIC, MAX_PHANTOM_SIZE
from .renderer import DIRECTIONAL_MODES, GRADIENT_MODES, MAX_IMAGE_SIDE, PRECOMPUTED_FORMAT, PROBE_FORMATS, Upload
from .scene import Iso, Light, Shading

SCHEMA = "vkvol-bench/1"
DEFAULT_SCENES = ("marschner-lobb", "sphere", "head")
# march_repeat: timed frames of the plain march (empty-space skipping off) behind the march efficiency.
DEFAULTS = {"size": (512, 512), "volume_size": 256, "repeat": 10, "march_repeat": 3}
QUICK = {"size": (96, 96), "volume_size": 48, "repeat": 2, "march_repeat": 1}
DEFAULT_STEP = 0.5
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
        return list(GRADIENT_MODES)
    modes = [m.strip().lower() for m in str(text).split(",") if m.strip()]
    if not modes:
        raise VkvolError("--modes is empty; give a comma-separated list such as central,forward")
    for m in modes:
        if m not in GRADIENT_MODES:
            raise VkvolError(f"--modes: unknown gradient mode {m!r}; choose from {', '.join(GRADIENT_MODES)}")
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
    """``--size WxH`` as positive integers up to the renderer's limit."""
    if isinstance(text, (tuple, list)):
        w, h = text
    else:
        try:
            w, h = (int(v) for v in str(text).lower().split("x"))
        except ValueError:
            raise VkvolError(f"--size must be WxH, e.g. 512x512, got {text!r}") from None
    if not (0 < w <= MAX_IMAGE_SIDE and 0 < h <= MAX_IMAGE_SIDE):
        raise VkvolError(f"--size must be between 1 and {MAX_IMAGE_SIDE} pixels per side, got {w}x{h}")
    return int(w), int(h)


def theoretical_fetches(mode: str, n_lights: int = 1) -> int | None:
    """Texture fetches per shaded sample the mode's formula needs, the sample's own included.

    Directional derivatives take one extra fetch along each light vector and each Blinn half
    vector (two each for the central form). ``none`` shades nothing: None.
    """
    m = GRADIENT_MODES[mode]
    return {GradientMode.NONE: None, GradientMode.CENTRAL: 7, GradientMode.FORWARD: 4,
            GradientMode.BACKWARD: 4, GradientMode.CENTRAL4: 13, GradientMode.PRECOMPUTED: 1,
            GradientMode.PRECOMPUTED16: 1, GradientMode.DIRECTIONAL_FORWARD: 1 + 2 * n_lights,
            GradientMode.DIRECTIONAL_BACKWARD: 1 + 2 * n_lights,
            GradientMode.DIRECTIONAL_CENTRAL: 1 + 4 * n_lights}[m]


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


def _display(rgba: np.ndarray) -> np.ndarray:
    """Premultiplied linear RGB over black, clipped to the displayable [0, 1]."""
    return np.clip(np.nan_to_num(rgba[..., :3], nan=0.0), 0.0, 1.0)


def image_error(rgba, reference) -> tuple[float, float | None]:
    """(RMSE, PSNR in dB) of linear RGB over black, both clipped to [0, 1]; peak 1.
    PSNR is None for identical images."""
    d = _display(np.asarray(rgba, np.float64)) - _display(np.asarray(reference, np.float64))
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


def _git(*args) -> str | None:
    try:
        out = subprocess.run(["git", *args], cwd=Path(__file__).resolve().parent, capture_output=True,
                             text=True, timeout=10)
    except (OSError, subprocess.SubprocessError):
        return None
    return out.stdout if out.returncode == 0 else None


def git_commit() -> tuple[str | None, bool | None]:
    """(commit, dirty) of the checkout vkvol runs from: dirty when tracked files differ from the
    commit; (None, None) when it is not a git checkout or git is missing."""
    sha = (_git("rev-parse", "HEAD") or "").strip()
    if len(sha) != 40:
        return None, None
    status = _git("status", "--porcelain", "--untracked-files=no")
    return sha, (bool(status.strip()) if status is not None else None)


# --------------------------------------------------------------------------------------------
# Measuring
# --------------------------------------------------------------------------------------------

def _scene_setup(spec: SceneSpec, volume_size: int):
    from .phantoms import phantom
    from .renderer import default_camera
    from .transfer import TransferFunction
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
    gm = GRADIENT_MODES[mode]
    if gm == GradientMode.NONE:
        return "gradient mode none estimates no gradient"
    if gm in DIRECTIONAL_MODES:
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
    gm = GRADIENT_MODES[mode]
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
    fmt = PRECOMPUTED_FORMAT.get(gm)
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
    probe = probes.get(fmt or value_format)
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


def run_benchmark(modes, scenes, *, size=DEFAULTS["size"], volume_size=DEFAULTS["volume_size"],
                  repeat=DEFAULTS["repeat"], step=DEFAULT_STEP, probe_params=None, validation=None,
                  progress=True, keep_frames=False, march_repeat=DEFAULTS["march_repeat"]):
    """Measure every gradient mode on every scene.

    Parameters
    ----------
    modes : list of str
        Gradient-mode names (keys of ``vkvol.renderer.GRADIENT_MODES``).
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

    Returns
    -------
    (dict, dict)
        The report (schema in docs/benchmarks.md) and ``{scene: {"reference": rgba, mode: rgba}}``
        (empty unless ``keep_frames``).
    """
    from tqdm import tqdm

    from .renderer import Renderer
    probe_params = dict(PROBE if probe_params is None else probe_params)
    frames: dict = {}
    results, scene_info = [], {}
    with Renderer(validation=validation) as r, \
            tqdm(total=len(PROBE_FORMATS) + len(scenes) * (1 + len(modes)), file=sys.stderr,
                 unit="run", desc="vkvol bench", disable=not progress) as bar:
        validation_on = bool(r.ctx.validation)
        probes = {}
        for fmt in PROBE_FORMATS:
            bar.set_postfix_str(f"probe {fmt}")
            probes[fmt] = {k: (float(v) if isinstance(v, (float, np.floating)) else v)
                           for k, v in r.fetch_probe(fmt, size=probe_params["size"], grid=tuple(probe_params["grid"]),
                                                     fetches=probe_params["fetches"],
                                                     repeat=probe_params["repeat"]).items()}
            bar.update()
        for spec in scenes:
            bar.set_postfix_str(f"{spec.name} reference")
            volume, kwargs = _scene_setup(spec, volume_size)
            ref_step = step / REFERENCE_STEP_DIVISOR
            ref = r.render(volume, size=size, step=ref_step, gradient=REFERENCE_GRADIENT,
                           aov=volume.analytic is not None, **kwargs)
            bar.update()
            fmt = Upload.choose(volume.data, r.precision).fmt
            scene_info[spec.name] = {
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
            if keep_frames:
                frames[spec.name] = {"reference": ref.rgba}
            for mode in modes:
                bar.set_postfix_str(f"{spec.name} {mode}")
                row, rgba = _bench_mode(r, volume, kwargs, mode, size, step, repeat, ref.rgba, probes, fmt,
                                        march_repeat)
                results.append({"scene": spec.name, **row})
                if keep_frames:
                    frames[spec.name][mode] = rgba
                bar.update()
            r.release(volume)
        device = {"name": r.ctx.device_name, "driver_version": str(r.ctx.driver_version),
                  "api_version": str(r.ctx.api_version)}
    commit, dirty = git_commit()
    report = {
        "schema": SCHEMA,
        "created": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
        "vkvol_version": __version__,
        "git_commit": commit,
        "git_dirty": dirty,
        "device": device,
        "settings": {
            "modes": list(modes), "scenes": [s.name for s in scenes], "size": list(size),
            "volume_size": volume_size, "repeat": repeat, "march_repeat": march_repeat, "warmup": WARMUP,
            "step": step, "jitter": False,
            "lights": ["headlight"], "shading": {k: getattr(Shading(), k) for k in
                                                 ("ka", "kd", "ks", "shininess", "specular", "gradient_step",
                                                  "gradient_threshold")},
            "reference": {"gradient": REFERENCE_GRADIENT, "step_divisor": REFERENCE_STEP_DIVISOR},
            "probe": {"formats": list(PROBE_FORMATS), **probe_params, "grid": list(probe_params["grid"])},
            "validation": validation_on,
        },
        "probe": probes,
        "scenes": scene_info,
        "results": results,
    }
    return _clean(report), frames


def _clean(obj):
    """JSON-safe copy: numpy scalars to Python, NaN and infinities to None."""
    if isinstance(obj, dict):
        return {str(k): _clean(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_clean(v) for v in obj]
    if isinstance(obj, (bool, np.bool_)):
        return bool(obj)
    if isinstance(obj, (int, np.integer)):
        return int(obj)
    if isinstance(obj, (float, np.floating)):
        return float(obj) if np.isfinite(obj) else None
    return obj


# --------------------------------------------------------------------------------------------
# Reporting
# --------------------------------------------------------------------------------------------

def _f(value, spec: str, scale: float | None = None) -> str:
    if value is None:
        return "-"
    return format(value if scale is None else value * scale, spec)


def _row_cells(row: dict) -> list[str]:
    g, acc, fps = row["gpu_ms"], row["accuracy"], row["fetches_per_shaded_sample"]
    march = row["efficiency"]["march"]
    ang = acc["angular_error_deg"] or {}
    return [
        row["mode"],
        f"{_f(g['median'], '.1f')} [{_f(g['min'], '.1f')}-{_f(g['max'], '.1f')}]",
        _f(row["wall_ms"]["median"], ".1f"),
        _f(row["samples_per_second"], ".3g", 1e-6),
        _f(row["shaded_samples_per_second"], ".3g", 1e-6),
        f"{_f(fps['measured'], '.2f')} ({_f(fps['theoretical'], 'd')})",
        f"{row['memory']['volume_bytes_per_voxel']:.3g}",
        _f(row["precompute_ms"], ".1f"),
        "/".join(_f(ang.get(k), ".2f") for k in ("mean", "p95", "max")),
        _f(acc["image_rmse"], ".4f"),
        _f(acc["image_psnr_db"], ".1f"),
        _f(row["efficiency"]["ratio"], ".0%"),
        f"{_f(march['ratio'], '.0%')} ({_f(march['gpu_ms']['median'], '.0f')} ms)",
    ]


HEADERS = ["mode", "GPU ms med [min-max]", "wall ms", "Msamples/s", "Mshaded/s", "fetch/shaded (theory)",
           "B/voxel", "precompute ms", "angle deg mean/p95/max", "RMSE", "PSNR dB", "efficiency",
           "march eff. (ms)"]


def _scene_title(report: dict, name: str) -> str:
    s = report["scenes"][name]
    what = f"iso {s['iso']:g}" if s["iso"] is not None else f"DVR, TF {s['tf']}"
    return f"{name} ({what}, {'x'.join(map(str, s['dims']))} {s['format']})"


def format_table(report: dict) -> str:
    """The terminal table: one block per scene, a row per mode."""
    lines = [f"device: {report['device']['name']} (driver {report['device']['driver_version']}), "
             f"{report['settings']['size'][0]}x{report['settings']['size'][1]}, "
             f"{report['settings']['repeat']} timed frames"]
    lines.append("probe (raw trilinear fetches/s): " + ", ".join(
        f"{fmt} {_f(p['fetches_per_second'], '.3g')}" for fmt, p in report["probe"].items()))
    for name in report["scenes"]:
        rows = [_row_cells(r) for r in report["results"] if r["scene"] == name]
        widths = [max(len(h), *(len(c[i]) for c in rows)) for i, h in enumerate(HEADERS)]
        lines += ["", _scene_title(report, name)]
        lines.append("  ".join(h.ljust(w) for h, w in zip(HEADERS, widths)))
        lines += ["  ".join(c.ljust(w) for c, w in zip(cells, widths)) for cells in rows]
    return "\n".join(lines) + "\n"


def format_markdown(report: dict) -> str:
    """A Markdown report: device, settings, probe and one table per scene."""
    st, dev = report["settings"], report["device"]
    out = ["# vkvol bench", "",
           f"- device: {dev['name']}, driver {dev['driver_version']}, Vulkan {dev['api_version']}",
           f"- vkvol {report['vkvol_version']}, commit {report['git_commit'] or 'unknown'}"
           f"{' with local changes' if report.get('git_dirty') else ''}, {report['created']}",
           f"- image {st['size'][0]}x{st['size'][1]}, phantoms {st['volume_size']}^3, step {st['step']} voxels, "
           f"{st['warmup']} warm-up + {st['repeat']} timed frames, validation {'on' if st['validation'] else 'off'}",
           f"- reference: {st['reference']['gradient']} at step / {st['reference']['step_divisor']}", "",
           "| probe format | fetches/s |", "|---|---|"]
    out += [f"| {fmt} | {_f(p['fetches_per_second'], '.3g')} |" for fmt, p in report["probe"].items()]
    for name in report["scenes"]:
        out += ["", f"## {_scene_title(report, name)}", "",
                "| " + " | ".join(HEADERS) + " |", "|" + "---|" * len(HEADERS)]
        out += ["| " + " | ".join(_row_cells(r)) + " |" for r in report["results"] if r["scene"] == name]
    return "\n".join(out) + "\n"


def _atomic_write(path: Path, write) -> None:
    """``write(tmp_path)`` then rename into place; the temporary never outlives a failure."""
    tmp = path.parent / f".{path.name}.{uuid.uuid4().hex[:12]}.tmp{path.suffix}"
    try:
        write(tmp)
        os.replace(tmp, path)
    except OSError as exc:
        raise VkvolError(f"cannot write {path}: {exc.strerror or exc}") from None
    finally:
        tmp.unlink(missing_ok=True)


def write_text(path, text: str) -> None:
    """Write ``text`` to ``path`` atomically."""
    path = Path(path)
    _atomic_write(path, lambda tmp: tmp.write_text(text, encoding="utf-8"))


def write_json(path, report: dict) -> None:
    write_text(path, json.dumps(report, indent=2, allow_nan=False) + "\n")


PLOT_FORMATS = (".png", ".pdf", ".svg")


def _require_matplotlib():
    try:
        import matplotlib
    except ImportError:
        raise VkvolError("--plot needs matplotlib: pip install 'vkvol[plot]'") from None
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    return plt


def write_plot(path, report: dict) -> None:
    """GPU time per frame against mean angular error (left) and image RMSE (right), per mode
    and scene; modes without a normal appear on the right only."""
    plt = _require_matplotlib()
    fig, axes = plt.subplots(1, 2, figsize=(12, 5), constrained_layout=True)
    for name in report["scenes"]:
        rows = [r for r in report["results"] if r["scene"] == name and r["gpu_ms"]["median"] is not None]
        for ax, key in zip(axes, ("angle", "rmse")):
            pts = []
            for r in rows:
                acc = r["accuracy"]
                y = (acc["angular_error_deg"] or {}).get("mean") if key == "angle" else acc["image_rmse"]
                if y is not None:
                    pts.append((r["gpu_ms"]["median"], y, r["mode"]))
            if not pts:
                continue
            ax.scatter([p[0] for p in pts], [p[1] for p in pts], label=name)
            for x, y, mode in pts:
                ax.annotate(mode, (x, y), fontsize=7, xytext=(3, 3), textcoords="offset points")
    axes[0].set_ylabel("mean angular error of the normal (deg)")
    axes[1].set_ylabel(f"image RMSE vs {REFERENCE_GRADIENT} at step/{REFERENCE_STEP_DIVISOR}")
    for ax in axes:
        # Errors span decades (RGBA8 vs central4, sphere vs Marschner-Lobb): log where possible.
        ys = [y for c in ax.collections for y in c.get_offsets()[:, 1]]
        if ys and min(ys) > 0:
            ax.set_yscale("log")
        ax.set_xlabel("GPU time per frame (ms, median)")
        ax.grid(alpha=0.3)
        if ax.get_legend_handles_labels()[0]:
            ax.legend()
    fig.suptitle(f"vkvol bench on {report['device']['name']}")
    path = Path(path)
    try:
        _atomic_write(path, lambda tmp: fig.savefig(tmp, dpi=120, format=path.suffix.lstrip(".") or "png"))
    finally:
        plt.close(fig)


# --------------------------------------------------------------------------------------------
# Contact sheet
# --------------------------------------------------------------------------------------------

# A 5x7 bitmap font (rows top to bottom, '#' = ink): labels need no font files or FreeType.
_GLYPHS = {
    "A": ".###. #...# #...# ##### #...# #...# #...#", "B": "####. #...# #...# ####. #...# #...# ####.",
    "C": ".###. #...# #.... #.... #.... #...# .###.", "D": "####. #...# #...# #...# #...# #...# ####.",
    "E": "##### #.... #.... ####. #.... #.... #####", "F": "##### #.... #.... ####. #.... #.... #....",
    "G": ".###. #...# #.... #.### #...# #...# .####", "H": "#...# #...# #...# ##### #...# #...# #...#",
    "I": ".###. ..#.. ..#.. ..#.. ..#.. ..#.. .###.", "J": "..### ...#. ...#. ...#. ...#. #..#. .##..",
    "K": "#...# #..#. #.#.. ##... #.#.. #..#. #...#", "L": "#.... #.... #.... #.... #.... #.... #####",
    "M": "#...# ##.## #.#.# #.#.# #...# #...# #...#", "N": "#...# #...# ##..# #.#.# #..## #...# #...#",
    "O": ".###. #...# #...# #...# #...# #...# .###.", "P": "####. #...# #...# ####. #.... #.... #....",
    "Q": ".###. #...# #...# #...# #.#.# #..#. .##.#", "R": "####. #...# #...# ####. #.#.. #..#. #...#",
    "S": ".#### #.... #.... .###. ....# ....# ####.", "T": "##### ..#.. ..#.. ..#.. ..#.. ..#.. ..#..",
    "U": "#...# #...# #...# #...# #...# #...# .###.", "V": "#...# #...# #...# #...# #...# .#.#. ..#..",
    "W": "#...# #...# #...# #.#.# #.#.# #.#.# .#.#.", "X": "#...# #...# .#.#. ..#.. .#.#. #...# #...#",
    "Y": "#...# #...# .#.#. ..#.. ..#.. ..#.. ..#..", "Z": "##### ....# ...#. ..#.. .#... #.... #####",
    "0": ".###. #...# #..## #.#.# ##..# #...# .###.", "1": "..#.. .##.. ..#.. ..#.. ..#.. ..#.. .###.",
    "2": ".###. #...# ....# ...#. ..#.. .#... #####", "3": "##### ...#. ..#.. ...#. ....# #...# .###.",
    "4": "...#. ..##. .#.#. #..#. ##### ...#. ...#.", "5": "##### #.... ####. ....# ....# #...# .###.",
    "6": "..##. .#... #.... ####. #...# #...# .###.", "7": "##### ....# ...#. ..#.. .#... .#... .#...",
    "8": ".###. #...# #...# .###. #...# #...# .###.", "9": ".###. #...# #...# .#### ....# ...#. .##..",
    " ": "..... ..... ..... ..... ..... ..... .....", "-": "..... ..... ..... ##### ..... ..... .....",
    ".": "..... ..... ..... ..... ..... .##.. .##..", ":": "..... .##.. .##.. ..... .##.. .##.. .....",
    "/": "....# ....# ...#. ..#.. .#... #.... #....", "%": "##..# ##..# ...#. ..#.. .#... #..## #..##",
    "(": "...#. ..#.. .#... .#... .#... ..#.. ...#.", ")": ".#... ..#.. ...#. ...#. ...#. ..#.. .#...",
    "=": "..... ..... ##### ..... ##### ..... .....", "+": "..... ..#.. ..#.. ##### ..#.. ..#.. .....",
    ",": "..... ..... ..... ..... .##.. ..#.. .#...", "_": "..... ..... ..... ..... ..... ..... #####",
    "?": ".###. #...# ....# ...#. ..#.. ..... ..#..",
}
GLYPH_W, GLYPH_H = 5, 7
LABEL_LINES = 3
SHEET_GAP = 2
_BG = 0.02  # linear grey of gaps and label bands
_INK = 1.0


def _glyph(ch: str) -> np.ndarray:
    rows = _GLYPHS.get(ch, _GLYPHS["?"]).split()
    return np.array([[c == "#" for c in row] for row in rows], dtype=bool)


def _scale(width: int) -> int:
    return max(1, width // 160)


def label_height(width: int) -> int:
    """Height of the label band above a tile ``width`` pixels wide."""
    s = _scale(width)
    return LABEL_LINES * (GLYPH_H + 2) * s + 2 * s


def _wrap(text: str, max_chars: int) -> list[str]:
    """Greedy wrap at spaces and after hyphens; overlong words are cut."""
    words, cur, out = [], "", []
    for ch in text:
        cur += ch
        if ch in " -":
            words.append(cur)
            cur = ""
    words.append(cur)
    line = ""
    for w in words:
        while len(w) > max_chars:
            if line:
                out.append(line.rstrip())
                line = ""
            out.append(w[:max_chars])
            w = w[max_chars:]
        if len(line) + len(w.rstrip()) > max_chars and line:
            out.append(line.rstrip())
            line = ""
        line += w
    if line.strip():
        out.append(line.rstrip())
    return out


def draw_label(width: int, text: str) -> np.ndarray:
    """A (label_height(width), width) float mask with ``text`` (upper-cased) drawn in the
    built-in 5x7 font, wrapped onto up to LABEL_LINES lines."""
    s = _scale(width)
    mask = np.zeros((label_height(width), width), np.float32)
    per_line = max(1, (width - 2 * s) // ((GLYPH_W + 1) * s))
    for li, line in enumerate(_wrap(text.upper(), per_line)[:LABEL_LINES]):
        y0 = s + li * (GLYPH_H + 2) * s + s
        for ci, ch in enumerate(line):
            x0 = s + ci * (GLYPH_W + 1) * s
            g = np.kron(_glyph(ch), np.ones((s, s), bool))
            mask[y0:y0 + g.shape[0], x0:x0 + g.shape[1]][g] = 1.0
    return mask


def sheet_size(n_modes: int, n_scenes: int, size) -> tuple[int, int]:
    """(width, height) of the contact sheet: a reference column plus one per mode; per scene a
    row of images and a row of error heat maps, each tile under a label band."""
    w, h = size
    cols, rows = n_modes + 1, 2 * n_scenes
    return cols * w + (cols + 1) * SHEET_GAP, rows * (h + label_height(w)) + (rows + 1) * SHEET_GAP


def _heat(err: np.ndarray, vmax: float) -> np.ndarray:
    """black -> red -> yellow -> white as display values in [0, 1]."""
    t = np.clip(err / vmax, 0.0, 1.0) if vmax > 0 else np.zeros_like(err)
    return np.stack([np.clip(3 * t, 0, 1), np.clip(3 * t - 1, 0, 1), np.clip(3 * t - 2, 0, 1)], axis=-1)


def contact_sheet(report: dict, frames: dict) -> np.ndarray:
    """All modes side by side, per scene: the shaded images (reference first), and below each
    the per-pixel RGB RMS error against the reference on a common scale per scene (saturating
    above it; the scale is the largest 99th percentile over the lit modes). Returns linear
    opaque RGBA for :func:`vkvol.imageio.write_image`."""
    from .imageio import srgb_decode
    modes = report["settings"]["modes"]
    w, h = report["settings"]["size"]
    lh = label_height(w)
    W, H = sheet_size(len(modes), len(report["scenes"]), (w, h))
    sheet = np.full((H, W, 3), _BG, np.float32)

    def place(row, col, rgb, label):
        x = SHEET_GAP + col * (w + SHEET_GAP)
        y = SHEET_GAP + row * (lh + h + SHEET_GAP)
        band = draw_label(w, label)[..., None]
        sheet[y:y + lh, x:x + w] = _BG * (1 - band) + _INK * band
        sheet[y + lh:y + lh + h, x:x + w] = rgb

    for si, name in enumerate(report["scenes"]):
        ref = _display(frames[name]["reference"])
        errs = {m: np.sqrt(np.mean((_display(frames[name][m]) - ref) ** 2, axis=-1)) for m in modes}
        lit = [m for m in modes if m != "none"] or modes
        vmax = max(float(np.percentile(errs[m], 99)) for m in lit) or 1e-6
        rows = {r["mode"]: r for r in report["results"] if r["scene"] == name}
        place(2 * si, 0, ref, f"{name} reference {REFERENCE_GRADIENT} step/{REFERENCE_STEP_DIVISOR}")
        bar = np.broadcast_to(np.linspace(0, vmax, w, dtype=np.float32), (h, w))
        place(2 * si + 1, 0, srgb_decode(_heat(bar, vmax)), f"error scale 0 to {vmax:.3g}")
        for mi, m in enumerate(modes, start=1):
            acc = rows[m]["accuracy"]
            ang = acc["angular_error_deg"]
            place(2 * si, mi, _display(frames[name][m]), m)
            place(2 * si + 1, mi, srgb_decode(_heat(errs[m], vmax)),
                  f"rmse {acc['image_rmse']:.4f} " + (f"angle {ang['mean']:.2f} deg" if ang else "angle n/a"))
    return np.concatenate([sheet, np.ones((H, W, 1), np.float32)], axis=-1)


# --------------------------------------------------------------------------------------------
# Command line
# --------------------------------------------------------------------------------------------

def add_arguments(p) -> None:
    """Add the ``vkvol bench`` flags to an argparse parser."""
    p.add_argument("--modes", metavar="LIST",
                   help=f"comma-separated gradient modes (default: all: {', '.join(GRADIENT_MODES)})")
    p.add_argument("--scenes", metavar="LIST",
                   help=f"comma-separated NAME[:iso|:dvr] from head, {', '.join(ANALYTIC)} "
                        f"(default {','.join(DEFAULT_SCENES)})")
    p.add_argument("--size", metavar="WxH", help="image WxH (default 512x512; --quick 96x96)")
    p.add_argument("--volume-size", metavar="N",
                   help="voxels per axis of the analytic phantoms (default 256; --quick 48)")
    p.add_argument("--repeat", metavar="K", help="timed frames after one warm-up (default 10; --quick 2)")
    p.add_argument("--step", metavar="S", default=str(DEFAULT_STEP),
                   help=f"ray step in voxels (default {DEFAULT_STEP})")
    p.add_argument("--quick", action="store_true", help="small sizes for a smoke test (96x96, 48^3, 2 frames)")
    p.add_argument("--json", metavar="OUT.json", help="write all figures as JSON (schema in docs/benchmarks.md)")
    p.add_argument("--markdown", metavar="OUT.md", help="write the tables as Markdown")
    p.add_argument("--plot", metavar="OUT.png",
                   help="chart of GPU time vs error per mode: .png, .pdf or .svg (needs vkvol[plot])")
    p.add_argument("--sheet", metavar="OUT.png", help="contact sheet of all modes with error heat maps")
    p.add_argument("--no-progress", action="store_true", help="no progress bar on stderr")
    p.add_argument("--validate", action="store_true", help="run with the Vulkan validation layer")


def _positive_int(text, flag: str, lo: int = 1, hi: int | None = None) -> int:
    try:
        v = int(text)
    except (TypeError, ValueError):
        raise VkvolError(f"{flag} must be an integer, got {text!r}") from None
    if v < lo or (hi is not None and v > hi):
        raise VkvolError(f"{flag} must be between {lo} and {hi}, got {v}" if hi else
                         f"{flag} must be at least {lo}, got {v}")
    return v


def _check_writable(path, flag: str) -> None:
    p = Path(path)
    if p.is_dir():
        raise VkvolError(f"{flag} {path}: it is a directory; give a file name")
    if not p.parent.is_dir():
        raise VkvolError(f"{flag} {path}: directory {p.parent} does not exist; create it first")
    if not os.access(p.parent, os.W_OK):
        raise VkvolError(f"{flag} {path}: directory {p.parent} is not writable")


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
    for flag in ("json", "markdown", "plot"):
        if getattr(args, flag):
            _check_writable(getattr(args, flag), f"--{flag}")
    if args.plot and Path(args.plot).suffix.lower() not in PLOT_FORMATS:
        raise VkvolError(f"--plot {args.plot}: unknown extension; use {', '.join(PLOT_FORMATS)}")
    if args.sheet:
        from .imageio import check_output_path
        check_output_path(args.sheet)
    if args.plot:
        _require_matplotlib()  # fail before minutes of rendering, not after

    report, frames = run_benchmark(modes, scenes, size=size, volume_size=volume_size, repeat=repeat, step=step,
                                   probe_params=QUICK_PROBE if args.quick else PROBE,
                                   validation=True if args.validate else None,
                                   progress=not args.no_progress, keep_frames=bool(args.sheet),
                                   march_repeat=base["march_repeat"])
    report["settings"]["quick"] = bool(args.quick)
    sys.stdout.write(format_table(report))
    if args.json:
        write_json(args.json, report)
    if args.markdown:
        write_text(args.markdown, format_markdown(report))
    if args.plot:
        write_plot(args.plot, report)
    if args.sheet:
        from .imageio import write_image
        write_image(args.sheet, contact_sheet(report, frames))
    return 0
