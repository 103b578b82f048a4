"""Peak host RSS and upload + first-frame time of large volumes (issue 16's table), each in a
fresh subprocess so that one volume's pages never count towards the next.

    python tools/scale_bench.py --dir /tmp/vkvol-scale [--source mmap|ram|zarr] [--json out.json]
    python tools/scale_bench.py --brick-ratio [--json out.json]   # bricked / one-image frames
    python tools/scale_bench.py --ab-upload [--source ram]        # upload paths, interleaved

Volumes are written once as .npy files (memory-mappable) in --dir: 768^3 uint16,
1024x1024x512 uint8, 1024x1024x880 uint8 (a smooth blob field with a gradient, so skipping has
work to do), and 6000x512x512 uint8 (beyond lavapipe's 4096 3D image: rendered as bricks). Each child loads one (``mmap``: ``vkvol.load`` maps the .npy; ``ram``: read whole
into memory first, ``zarr``: a zarr copy in --dir), opens a Renderer, uploads and renders one
256x256 frame, then renders a second. Reported per volume: source MiB, device MiB (the
renderer's images: on lavapipe device memory is host memory, so it is in RSS too), peak RSS,
peak RSS less device memory less the baseline RSS before the volume was touched ("host
overhead", the figure the issue bounds), upload s (image filled; from a loaded source: reading
the .npy into memory for ``ram`` is load s, not upload), its CPU time over all threads, first
frame s (load + upload + brick pass + frame), upload GB/s of source voxels, later frame s.
``PYTHONPATH=OTHER_TREE`` runs another tree's vkvol (before/after comparisons).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

VOLUMES = {"768^3_u16": ((768, 768, 768), np.uint16),
           "1024x1024x512_u8": ((512, 1024, 1024), np.uint8),
           "1024x1024x880_u8": ((880, 1024, 1024), np.uint8),
           # beyond a 4096 3D image: rendered as bricks (docs/scaling.md, "Bricked volumes")
           "6000x512x512_u8": ((512, 512, 6000), np.uint8)}


def make(path: Path, shape, dtype) -> None:
    """A smooth field of blobs, written slab by slab into a .npy memmap."""
    if path.exists():
        return
    tmp = path.with_suffix(".tmp.npy")
    out = np.lib.format.open_memmap(tmp, mode="w+", dtype=dtype, shape=shape)
    nz, ny, nx = shape
    top = np.iinfo(dtype).max
    y = np.linspace(-1, 1, ny, dtype=np.float32)[:, None]
    x = np.linspace(-1, 1, nx, dtype=np.float32)[None, :]
    for z0 in range(0, nz, 32):
        z = np.linspace(-1, 1, nz, dtype=np.float32)[z0:z0 + 32, None, None]
        f = np.cos(5 * x) * np.cos(5 * y) * np.cos(5 * z) - (x * x + y * y + z * z) * 0.5
        out[z0:z0 + 32] = (np.clip(f + 0.5, 0, 1) * top).astype(dtype)
    out.flush()
    del out
    tmp.rename(path)


def rss_mib(key: str = "VmRSS:") -> float:
    """This process's RSS (or with ``VmHWM:`` its peak; getrusage's ru_maxrss would include the
    parent's RSS, which Linux carries across fork + exec)."""
    with open("/proc/self/status") as fh:
        for line in fh:
            if line.startswith(key):
                return int(line.split()[1]) / 1024
    return float("nan")


def child(path: str, source: str, size: int) -> dict:
    import vkvol
    r = vkvol.Renderer()
    base = rss_mib()
    t0 = time.perf_counter()
    if source == "ram":
        vol = vkvol.Volume(np.load(path), name=Path(path).name)
    elif source == "zarr":
        import zarr
        vol = vkvol.Volume(zarr.open(str(Path(path).with_suffix(".zarr")), mode="r"), name=Path(path).name)
    else:
        vol = vkvol.load(path)
    t_load = time.perf_counter()
    c_load = time.process_time()  # every thread's CPU time: the driver's queue thread included
    r.upload(vol)
    t_up = time.perf_counter()
    c_up = time.process_time()
    r.render(vol, size=(size, size))
    t_first = time.perf_counter()
    r.render(vol, size=(size, size))
    t_second = time.perf_counter()
    device = sum(r.memory_bytes(vol).values()) / 2**20
    peak = rss_mib("VmHWM:")
    src = vol.data.size * vol.data.dtype.itemsize / 2**20
    out = {"source_mib": round(src), "device_mib": round(device), "base_rss_mib": round(base),
           "peak_rss_mib": round(peak), "host_overhead_mib": round(peak - base - device),
           "load_s": round(t_load - t0, 3), "upload_s": round(t_up - t_load, 3),
           "upload_cpu_s": round(c_up - c_load, 3),
           "upload_gb_s": round(src * 2**20 / 1e9 / max(t_up - t_load, 1e-9), 2),
           "first_frame_s": round(t_first - t0, 3), "later_frame_s": round(t_second - t_first, 3)}
    r.close()
    return out


def warm_upload(path: str, reps: int = 6) -> dict:
    """Upload throughput into an image whose memory was touched once already (no first-touch
    page faults), per slab size: best of ``reps``."""
    import vkvol
    from vkvol import gpu
    from vkvol.sources.upload import Upload
    m = np.load(path, mmap_mode="r")
    u = Upload.choose(m)
    fill, _ = u.slab_filler(m)
    nz, ny, nx = m.shape
    best = {}
    with vkvol.Renderer() as r:
        img = gpu.Image(r.ctx, (nx, ny, nz), u.fmt, gpu.SAMPLED, view="3d")
        try:
            img.upload_slabs(r.submitter, fill, 8)
            for _ in range(reps):
                for mib in (4, 16, 64):
                    depth = max(1, (mib << 20) // (nx * ny * u.texel_dtype.itemsize))
                    t = time.perf_counter()
                    img.upload_slabs(r.submitter, fill, depth)
                    best[mib] = min(best.get(mib, np.inf), time.perf_counter() - t)
        finally:
            img.destroy()
    return {f"{mib}MiB_slabs_gb_s": round(m.nbytes / 1e9 / s, 2) for mib, s in best.items()}


def ab_upload(path: str, source: str, reps: int = 4) -> dict:
    """One upload into a fresh image per path, the paths interleaved in one process (the ratio
    survives a loaded machine): ``one-buffer`` (one staging buffer, no prefault: the upload
    before issue 16's throughput work), ``staged`` (two staging buffers, prefault: what a GPU
    gets), ``in-place`` (a CPU device's LINEAR image written directly: what the renderer uses
    on lavapipe). Medians of wall and CPU seconds (all threads), and GB/s of source voxels."""
    import vkvol
    from vkvol import gpu
    from vkvol.gpu import memory
    from vkvol.sources.upload import Upload
    m = np.load(path, mmap_mode="r") if source == "mmap" else np.load(path)
    u = Upload.choose(m)
    fill, depth = u.slab_filler(m)
    nz, ny, nx = m.shape
    paths = {"one-buffer": (False, 1, False), "staged": (False, 2, True), "in-place": (True, 2, True)}
    times = {k: [] for k in paths}
    chunk = memory.Prefault.CHUNK
    with vkvol.Renderer(validation=False) as r:
        for _ in range(reps):
            for name, (host_fill, buffers, prefault) in paths.items():
                memory.Prefault.CHUNK = chunk if prefault else 1 << 62  # larger than any image: off
                img = gpu.Image(r.ctx, (nx, ny, nz), u.fmt, gpu.SAMPLED, view="3d", host_fill=host_fill)
                try:
                    t, c = time.perf_counter(), time.process_time()
                    img.upload_slabs(r.submitter, fill, depth, buffers=buffers)
                    times[name].append((time.perf_counter() - t, time.process_time() - c))
                finally:
                    img.destroy()
    memory.Prefault.CHUNK = chunk
    out = {}
    for name, ts in times.items():
        wall, cpu = float(np.median([a for a, _ in ts])), float(np.median([b for _, b in ts]))
        out[name] = {"wall_s": round(wall, 3), "cpu_s": round(cpu, 3), "gb_s": round(m.nbytes / 1e9 / wall, 2),
                     "cpu_gb_s": round(m.nbytes / 1e9 / cpu, 2)}
    return out


def brick_ratio(size: int = 192, pairs: int = 5, bricks=(96, 64), image: int = 256) -> dict:
    """Bricked / one-image frame wall time (docs/scaling.md, "Bricked volumes"): Marschner-Lobb
    ``size``^3, DVR, MIP and iso, each brick size against the one image, frames interleaved in one
    process (the ratio survives a loaded machine); medians, and the largest |difference|."""
    import vkvol
    from vkvol import Iso
    from vkvol.scene.framing import default_camera
    vol = vkvol.phantom("marschner-lobb", size)
    cam = default_camera(vol)
    cases = {"dvr": {}, "mip": {"mode": "mip"}, "iso": {"mode": "iso", "iso": (Iso(0.5, opacity=0.6),)}}
    out = {}
    with vkvol.Renderer() as r:
        for name, kw in cases.items():
            ref = r.render(vol, cam, size=(image, image), **kw)
            for b in bricks:
                got = r.render(vol, cam, size=(image, image), brick_size=b, **kw)  # compiles, uploads
                times = {"one": [], "bricked": []}
                for _ in range(pairs):
                    for key, extra in (("one", {}), ("bricked", {"brick_size": b})):
                        t = time.perf_counter()
                        r.render(vol, cam, size=(image, image), **kw, **extra)
                        times[key].append(time.perf_counter() - t)
                one, brk = float(np.median(times["one"])), float(np.median(times["bricked"]))
                out[f"{name}_b{b}"] = {"bricks": int(got.metadata["vkvol:bricks"]), "one_s": round(one, 3),
                                       "bricked_s": round(brk, 3), "ratio": round(brk / one, 2),
                                       "max_abs_diff": float(np.abs(got.rgba - ref.rgba).max())}
                print(name, b, json.dumps(out[f"{name}_b{b}"]), flush=True)
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--dir", default="/tmp/vkvol-scale")
    ap.add_argument("--source", choices=("mmap", "ram", "zarr"), default="mmap")
    ap.add_argument("--only", action="append", choices=tuple(VOLUMES), help="volumes to run (default all)")
    ap.add_argument("--size", type=int, default=256)
    ap.add_argument("--json")
    ap.add_argument("--warm-upload", action="store_true",
                    help="instead: upload throughput into an already-touched image, per slab size")
    ap.add_argument("--brick-ratio", action="store_true",
                    help="instead: bricked / one-image frame time of Marschner-Lobb 192^3, interleaved")
    ap.add_argument("--ab-upload", action="store_true",
                    help="instead: the upload paths (one buffer, two + prefault, in place) interleaved in one process")
    ap.add_argument("--child", help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.brick_ratio:
        out = brick_ratio()
        if args.json:
            Path(args.json).write_text(json.dumps({"brick_ratio": out}, indent=1) + "\n")
        return 0
    if args.child:
        out = (warm_upload(args.child) if args.warm_upload else ab_upload(args.child, args.source)
               if args.ab_upload else child(args.child, args.source, args.size))
        print(json.dumps(out))
        return 0
    d = Path(args.dir)
    d.mkdir(parents=True, exist_ok=True)
    results = {}
    for name in args.only or VOLUMES:
        shape, dtype = VOLUMES[name]
        path = d / f"{name}.npy"
        make(path, shape, dtype)
        if args.source == "zarr" and not path.with_suffix(".zarr").exists():
            import zarr
            src = np.load(path, mmap_mode="r")
            z = zarr.open(str(path.with_suffix(".zarr")), mode="w", shape=src.shape, dtype=src.dtype,
                          chunks=(64,) + src.shape[1:])
            for z0 in range(0, src.shape[0], 64):
                z[z0:z0 + 64] = src[z0:z0 + 64]
        proc = subprocess.run([sys.executable, __file__, "--child", str(path), "--source", args.source,
                               "--size", str(args.size)] + ["--warm-upload"] * args.warm_upload
                              + ["--ab-upload"] * args.ab_upload,
                              capture_output=True, text=True)
        if proc.returncode:
            results[name] = {"error": proc.stderr.strip().splitlines()[-1:]}
        else:
            results[name] = json.loads(proc.stdout.strip().splitlines()[-1])
        print(name, json.dumps(results[name]), flush=True)
    if args.json:
        Path(args.json).write_text(json.dumps({"source": args.source, "volumes": results}, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
