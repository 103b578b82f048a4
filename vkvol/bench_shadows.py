"""``vkvol bench --shadows``: what volumetric shadows, single scattering and ambient occlusion
cost, and how far light volumes are from shadow rays, on the default head scene.

Frame times are medians of ``repeat`` frames after a warm-up, with a directional light fixed in
the world (its light volume is swept once and kept) and with a headlight while the camera
orbits (swept every frame, as the light turns with the camera). The light volume's error is measured against shadow rays as
the effective transmittance of each pixel: the diffuse-only image with shadows over the one
without (pixels the unshadowed image lights by at least 2 % of the brightest), so a value is
what the shadows took away, whatever the method.
"""

from __future__ import annotations

import statistics
import sys

import numpy as np

from . import modes
from .scene import Light, Shading

#: A world-fixed light from above and to the side of the default view.
BENCH_LIGHT = Light("directional", vector=(-0.5, -0.6, 0.62))
DIFFUSE = Shading(ka=0.0, kd=1.0, ks=0.0)
RESOLUTIONS = tuple(modes.SHADOW_RESOLUTIONS)


def _frames(r, volume, camera, repeat: int, orbit: bool = False, **kw) -> tuple[float, object]:
    """Median wall time of ``repeat`` frames after a warm-up; ``orbit`` turns the camera 5 degrees
    a frame (a headlight's light volume is then swept every frame)."""
    from .renderer import default_camera
    result = r.render(volume, camera, **kw)  # warm-up: pipelines, bricks, light volumes
    times = []
    for k in range(repeat):
        cam = default_camera(volume, azimuth=65.0 + 5.0 * k) if orbit else camera
        result = r.render(volume, cam, **kw)
        times.append(result.wall_ms / 1e3)
    return statistics.median(times), result


def transmittance(r, volume, camera, size, **kw) -> np.ndarray:
    """Per-pixel effective transmittance (NaN where the unshadowed image is dark)."""
    plain = r.render(volume, camera, size=size, shading=DIFFUSE, **{**kw, "shadows": "none"}).rgba[..., :3].sum(-1)
    shadowed = r.render(volume, camera, size=size, shading=DIFFUSE, **kw).rgba[..., :3].sum(-1)
    lit = plain > 0.02 * plain.max()
    return np.where(lit, shadowed / np.where(lit, plain, 1.0), np.nan)


def error_stats(t, reference) -> dict:
    d = np.abs(t - reference)
    d = d[np.isfinite(d)]
    return {"mean": float(d.mean()), "p95": float(np.percentile(d, 95)), "max": float(d.max()),
            "pixels": int(d.size)}


def run_shadow_bench(size=(512, 512), repeat: int = 5, validation=None, volume=None, progress: bool = True) -> dict:
    from .phantoms import phantom
    from .renderer import Renderer, default_camera
    volume = volume if volume is not None else phantom("head")
    camera = default_camera(volume)
    light = [BENCH_LIGHT]
    out: dict = {"scene": volume.name, "size": list(size), "repeat": repeat, "frames_s": {}, "sweep_ms": {},
                 "headlight_frames_s": {}, "error_vs_rays": {}}
    with Renderer(validation=validation) as r:
        out["device"] = r.ctx.device_name

        def note(what):
            if progress:
                print(f"vkvol bench --shadows: {what}", file=sys.stderr)

        note("no shadows")
        out["frames_s"]["none"], _ = _frames(r, volume, camera, repeat, size=size, lights=light)
        note("shadow rays")
        out["frames_s"]["rays"], _ = _frames(r, volume, camera, max(repeat // 2, 1), size=size, lights=light,
                                             shadows="rays")
        for res in RESOLUTIONS:
            note(f"light volume, {res} resolution")
            out["frames_s"][f"volume-{res}"], _ = _frames(r, volume, camera, repeat, size=size, lights=light,
                                                          shadows="volume", shadow_resolution=res)
            out["sweep_ms"][res] = r.last_light_volume_ms
            out["headlight_frames_s"][res], _ = _frames(r, volume, camera, repeat, orbit=True, size=size,
                                                        shadows="volume", shadow_resolution=res)
        out["headlight_frames_s"]["none"], _ = _frames(r, volume, camera, repeat, orbit=True, size=size)
        for key, extra in (("phase", {"phase": 0.3}), ("blend", {"phase": 0.3, "scattering_blend": 1.0}),
                           ("ao", {"ao": True}), ("volume+ao", {"shadows": "volume", "ao": True})):
            note(key)
            out["frames_s"][key], _ = _frames(r, volume, camera, repeat, size=size, lights=light, **extra)
        note("errors against shadow rays")
        reference = transmittance(r, volume, camera, size, lights=light, shadows="rays")
        for res in RESOLUTIONS:
            t = transmittance(r, volume, camera, size, lights=light, shadows="volume", shadow_resolution=res)
            out["error_vs_rays"][res] = error_stats(t, reference)
        note("path tracer")
        out["pathtrace"] = pathtrace_bench(r, size)
    base = out["frames_s"]["none"]
    out["ratio_to_none"] = {k: v / base for k, v in out["frames_s"].items()}
    return out


def pathtrace_bench(r, size, reference_spp: int = 1024) -> dict:
    """Samples per second of --mode pathtrace on the Marschner-Lobb phantom (64^3, a light and
    4 bounces) at a quarter of ``size`` per side, and the RMSE after 16, 64 and 256 samples per
    pixel against a ``reference_spp`` run, with the seconds each took: the time to an RMSE."""
    from .phantoms import phantom
    from .renderer import default_camera
    from .transfer import TransferFunction
    v = phantom("marschner-lobb", 64)
    cam = default_camera(v)
    small = (max(size[0] // 4, 16), max(size[1] // 4, 16))
    kw = dict(size=small, mode="pathtrace", bounces=4, tf=TransferFunction.preset("iso-like"),
              lights=[BENCH_LIGHT])
    t0 = _clock()
    reference = r.render(v, cam, spp=reference_spp, seed=1, **kw).rgba[..., :3]
    ref_s = _clock() - t0
    runs = {}
    for spp in (16, 64, 256):
        t0 = _clock()
        img = r.render(v, cam, spp=spp, seed=2, **kw).rgba[..., :3]
        runs[str(spp)] = {"seconds": _clock() - t0, "rmse": float(np.sqrt(np.mean((img - reference) ** 2)))}
    return {"size": list(small), "bounces": 4, "reference_spp": reference_spp, "reference_seconds": ref_s,
            "samples_per_s": reference_spp * small[0] * small[1] / ref_s, "runs": runs}


def _clock() -> float:
    import time
    return time.perf_counter()


def format_shadow_table(report: dict) -> str:
    w, h = report["size"]
    lines = [f"shadows on {report['scene']}, {w}x{h}, {report['device']} (median of {report['repeat']} frames)",
             f"{'shadows':<22}{'frame s':>9}{'x none':>8}{'sweep ms':>10}{'headlight s':>13}"
             f"{'|dT| mean':>11}{'p95':>8}"]
    for key, t in report["frames_s"].items():
        res = key.split("-", 1)[1] if key.startswith("volume-") else None
        sweep = f"{report['sweep_ms'][res]:.1f}" if res else "-"
        head = report["headlight_frames_s"].get(res or key)
        err = report["error_vs_rays"].get(res) if res else None
        head_s = f"{head:.3f}" if head is not None else "-"
        mean_s, p95_s = (f"{err['mean']:.4f}", f"{err['p95']:.4f}") if err else ("-", "-")
        lines.append(f"{key:<22}{t:>9.3f}{report['ratio_to_none'][key]:>8.2f}{sweep:>10}{head_s:>13}"
                     f"{mean_s:>11}{p95_s:>8}")
    pt = report.get("pathtrace")
    if pt:
        w, h = pt["size"]
        lines.append(f"pathtrace, Marschner-Lobb 64^3, {w}x{h}, {pt['bounces']} bounces: "
                     f"{pt['samples_per_s'] / 1e6:.2f} M samples/s; RMSE vs {pt['reference_spp']} spp: " +
                     ", ".join(f"{k} spp {v['rmse']:.4f} in {v['seconds']:.2f} s" for k, v in pt["runs"].items()))
    return "\n".join(lines) + "\n"
