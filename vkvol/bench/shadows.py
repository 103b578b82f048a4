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
import time
from pathlib import Path

import numpy as np

from ..classify.transfer import TransferFunction
from ..contract import modes
from ..lighting.envload import load_environment
from ..rendering.renderer import Renderer
from ..scene.framing import default_camera
from ..scene.objects import Light, Shading
from ..scene.settings import Environment
from ..sources.phantoms import phantom
from ..sources.volume import Volume

#: A world-fixed light from above and to the side of the default view.
BENCH_LIGHT = Light("directional", vector=(-0.5, -0.6, 0.62))
DIFFUSE = Shading(ka=0.0, kd=1.0, ks=0.0)
RESOLUTIONS = tuple(modes.SHADOW_RESOLUTIONS)


def _frames(r, volume, camera, repeat: int, orbit: bool = False, **kw) -> tuple[float, object]:
    """Median wall time of ``repeat`` frames after a warm-up; ``orbit`` turns the camera 5 degrees
    a frame (a headlight's light volume is then swept every frame)."""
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
        note("path tracer: environment sampling")
        out["env_sampling"] = env_sampling_bench(r, size)
        note("path tracer: majorants per brick")
        out["majorants"] = majorant_bench(r, size, volume)
    base = out["frames_s"]["none"]
    out["ratio_to_none"] = {k: v / base for k, v in out["frames_s"].items()}
    return out


def _rmse(img, reference) -> float:
    return float(np.sqrt(np.mean((img - reference) ** 2)))


#: RMSEs whose time the path tracer's bench reports (against its reference, linear radiance).
RMSE_TARGETS = (0.004, 0.002, 0.001)


def pathtrace_bench(r, size, reference_spp: int = 4096, max_spp: int = 1024, every: int = 16) -> dict:
    """Samples per second of --mode pathtrace on the Marschner-Lobb phantom (64^3, a light and
    4 bounces) at a quarter of ``size`` per side, and the time to an RMSE: a progressive run of
    ``max_spp`` samples per pixel read every ``every``, each read's RMSE against a
    ``reference_spp`` run (another seed) with the seconds so far, and the first time each of
    RMSE_TARGETS is reached."""
    v = phantom("marschner-lobb", 64)
    cam = default_camera(v)
    small = (max(size[0] // 4, 16), max(size[1] // 4, 16))
    kw = dict(size=small, mode="pathtrace", bounces=4, tf=TransferFunction.preset("iso-like"),
              lights=[BENCH_LIGHT])
    r.render(v, cam, spp=1, seed=0, **kw)  # warm-up: the pipeline
    t0 = _clock()
    reference = r.render(v, cam, spp=reference_spp, seed=1, **kw).rgba[..., :3]
    ref_s = _clock() - t0
    curve = []
    t0 = _clock()
    for step in r.render_progressive(v, cam, every=every, spp=max_spp, seed=2, **kw):
        curve.append({"spp": int(step.metadata["vkvol:spp"]), "seconds": _clock() - t0,
                      "rmse": _rmse(step.rgba[..., :3], reference)})
    runs = {str(c["spp"]): c for c in curve if c["spp"] in (16, 64, 256, 1024)}
    to_rmse = {}
    for target in RMSE_TARGETS:
        first = next((c for c in curve if c["rmse"] <= target), None)
        to_rmse[repr(target)] = None if first is None else {"spp": first["spp"], "seconds": first["seconds"]}
    return {"size": list(small), "bounces": 4, "reference_spp": reference_spp, "reference_seconds": ref_s,
            "samples_per_s": reference_spp * small[0] * small[1] / ref_s, "runs": runs, "curve": curve,
            "time_to_rmse": to_rmse}


def env_sampling_bench(r, size, data=None, spp: int = 64, reference_spp: int = 2048) -> dict:
    """The importance-sampled environment against phase-sampled escapes alone: a 48^3 cloud
    (albedo 0.9, g 0.3, 4 bounces, no lights) under each HDR of the shared data folder (the
    courtyard, the sunset), RMSE at ``spp`` samples per pixel against a ``reference_spp`` run with
    environment sampling (another seed), for each method, and the ratio phase / mis at equal
    samples and at equal time (RMSE^2 x seconds)."""
    folder = Path(data) if data is not None else Path(__file__).resolve().parents[3] / "shared" / "data"
    cloud = _cloud(48)
    cam = default_camera(cloud)
    small = (max(size[0] // 8, 16), max(size[1] // 8, 16))
    tf = TransferFunction([[0, 1, 1, 1], [1, 1, 1, 1]], [[0, 0], [0.3, 0], [1, 0.5]])
    out = {"size": list(small), "spp": spp, "reference_spp": reference_spp, "scenes": {}}
    for name in ("courtyard", "sunset"):
        path = folder / f"{name}.exr"
        if not path.is_file():
            out["scenes"][name] = None
            continue
        env = Environment(load_environment(str(path), 64))
        kw = dict(size=small, mode="pathtrace", bounces=4, albedo=(0.9,) * 3, phase=0.3, tf=tf, value_range=(0, 1),
                  lights=[], env=env)
        reference = r.render(cloud, cam, spp=reference_spp, seed=1, env_sampling="mis", **kw).rgba[..., :3]
        r.render(cloud, cam, spp=1, seed=0, env_sampling="phase", **kw)  # warm-up: the other pipeline
        row = {}
        for method in ("mis", "phase"):
            t0 = _clock()
            img = r.render(cloud, cam, spp=spp, seed=2, env_sampling=method, **kw).rgba[..., :3]
            row[method] = {"rmse": _rmse(img, reference), "seconds": _clock() - t0}
        row["rmse_ratio"] = row["phase"]["rmse"] / row["mis"]["rmse"]
        row["efficiency_ratio"] = (row["phase"]["rmse"] ** 2 * row["phase"]["seconds"]) / \
            (row["mis"]["rmse"] ** 2 * row["mis"]["seconds"])
        out["scenes"][name] = row
    return out


def _cloud(n: int):
    """A smooth-noise cloud, zero within 2 voxels of the faces (deterministic)."""
    rng = np.random.default_rng(5)
    noise = rng.random((n // 4 + 2,) * 3)
    idx = np.linspace(0, n // 4 + 1 - 1e-6, n)
    i = np.floor(idx).astype(int)
    f = idx - i
    # trilinear upsampling of a coarse noise, axis by axis
    for axis in range(3):
        a = np.take(noise, i, axis=axis)
        b = np.take(noise, i + 1, axis=axis)
        shape = [1, 1, 1]
        shape[axis] = n
        noise = a * (1 - f.reshape(shape)) + b * f.reshape(shape)
    d = np.clip(noise * 1.6 - 0.5, 0, 1).astype(np.float32)
    d[:2], d[-2:], d[:, :2], d[:, -2:], d[:, :, :2], d[:, :, -2:] = 0, 0, 0, 0, 0, 0
    return Volume(d)


def majorant_bench(r, size, volume=None, spp: int = 16) -> dict:
    """Path-tracer samples per second on the head with a majorant per brick and with the TF's
    one majorant, for a dense TF (the default preset: most of the head classifies) and a sparse
    one (only the densest tenth of the values), the two interleaved, the fastest of 4 each after
    a warm-up (the fastest: on a shared machine the slow runs are other load)."""
    head = volume if volume is not None else phantom("head")
    cam = default_camera(head)
    small = (max(size[0] // 4, 16), max(size[1] // 4, 16))
    tfs = {"dense": TransferFunction.preset("default"),
           "sparse": TransferFunction([[0, 1, 1, 1], [1, 1, 1, 1]], [[0, 0], [0.88, 0], [0.9, 0.9], [1, 0.9]])}
    out = {"size": list(small), "spp": spp, "bounces": 4, "samples_per_s": {}}
    for name, tf in tfs.items():
        kw = dict(size=small, mode="pathtrace", bounces=4, spp=spp, tf=tf, lights=[BENCH_LIGHT])
        times = {"bricks": [], "one": []}
        for rep in range(5):
            for key, skip in (("bricks", True), ("one", False)):
                t0 = _clock()
                r.render(head, cam, skip_empty=skip, seed=rep, **kw)
                times[key].append(_clock() - t0)
        samples = small[0] * small[1] * spp
        best = {k: samples / min(v[1:]) for k, v in times.items()}  # the first: warm-up
        out["samples_per_s"][name] = {**best, "speedup": best["bricks"] / best["one"]}
    return out


def _clock() -> float:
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
        lines.append("  time to RMSE: " + ", ".join(
            f"{k}: " + (f"{v['seconds']:.2f} s ({v['spp']} spp)" if v else "not reached")
            for k, v in pt.get("time_to_rmse", {}).items()))
    es = report.get("env_sampling")
    if es:
        for name, row in es["scenes"].items():
            if row is None:
                lines.append(f"environment sampling, {name}: no {name}.exr in the shared data folder")
                continue
            lines.append(f"environment sampling, cloud under {name}, {es['spp']} spp vs {es['reference_spp']}: RMSE "
                         f"mis {row['mis']['rmse']:.4f} ({row['mis']['seconds']:.2f} s), phase "
                         f"{row['phase']['rmse']:.4f} ({row['phase']['seconds']:.2f} s): {row['rmse_ratio']:.2f}x at "
                         f"equal spp, {row['efficiency_ratio']:.2f}x at equal time")
    mj = report.get("majorants")
    if mj:
        for name, v in mj["samples_per_s"].items():
            lines.append(f"majorants, head, {name} TF: per brick {v['bricks'] / 1e6:.3f} M samples/s, one "
                         f"{v['one'] / 1e6:.3f} M samples/s ({v['speedup']:.2f}x)")
    return "\n".join(lines) + "\n"
