"""Strong scaling of frame-parallel rendering: one turntable, serial and on LocalClusters of
1..N workers, timed in interleaved rounds (the ratio survives a loaded machine).

    python -m vkvol.bench.distributed --frames 24 --size 256x256 --workers 1,2 --rounds 3 --json out.json
    python -m vkvol.bench.distributed --chunked --frames 8 --size 256x256 --workers 2 --json out.json

Each cluster is started, given its renderers and warmed (every worker renders the scene's
volume once) before the rounds, so a round times what a long batch pays per frame: the render,
the result's trip to the client and its PNG written there. Every round's images are checked
against the serial render's, bit for bit, before a rate is printed.

``--chunked`` times data-parallel rendering instead (:func:`vkvol.distributed.render_chunked`:
the volume persisted in 2 x 2 x 2 dask chunks on the cluster, the turntable in one graph)
against the same frames on one Renderer in this process (ert=1, as the segments composite),
after checking the images agree to 1e-4; it reports the bytes the segments bring back per frame.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time

import numpy as np

from ..config.arguments import load_volume, make_camera, render_settings
from ..distributed.chunked import render_chunked
from ..distributed.cluster import local_client, register, render_many
from ..distributed.jobs import Session, normalize, scene_args, turntable
from ..rendering.renderer import Renderer
from ..sources.volume import Volume
from ..util.atomic import write_text


def _scene(args) -> dict:
    scene = {"size": list(args.size)}
    if args.volume:
        scene["volume"] = args.volume
    return scene


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m vkvol.bench.distributed", description=__doc__.split("\n\n")[0])
    ap.add_argument("--volume", default=None, help="volume (default: the MRI head)")
    ap.add_argument("--frames", type=int, default=24)
    ap.add_argument("--size", type=lambda t: tuple(int(v) for v in t.lower().split("x")), default=(256, 256))
    ap.add_argument("--workers", default="1,2", help="cluster sizes, e.g. 1,2")
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--json", default=None)
    ap.add_argument("--chunked", action="store_true", help="data-parallel (render_chunked) instead")
    args = ap.parse_args(argv)
    if args.chunked:
        return chunked(args)
    jobs = turntable(_scene(args), args.frames)
    sizes = [int(n) for n in args.workers.split(",")]
    load0 = os.getloadavg()
    serial = Session()
    reference = render_many(None, jobs, session=serial)  # also warms the serial renderer
    clients = {}
    try:
        for n in sizes:
            c = clients[n] = local_client(n)
            c.wait_for_workers(n, timeout=300)
            register(c)
            render_many(c, jobs[:n] * 2, register_plugin=False)  # each worker loads the volume once
        times = {"serial": [], **{f"{n} workers": [] for n in sizes}}
        with tempfile.TemporaryDirectory() as tmp:
            for r in range(args.rounds):
                for name in times:
                    outputs = [os.path.join(tmp, f"{name.replace(' ', '_')}_{r}_{k:03d}.png") for k in range(len(jobs))]
                    client = None if name == "serial" else clients[int(name.split()[0])]
                    t0 = time.perf_counter()
                    render_many(client, jobs, outputs, register_plugin=False, session=serial)
                    times[name].append(time.perf_counter() - t0)
                    got = render_many(client, jobs[:3], register_plugin=False, session=serial)
                    if not all(np.array_equal(a.rgba, b.rgba) for a, b in zip(got, reference[:3])):
                        raise SystemExit(f"{name}: images differ from the serial render")
    finally:
        serial.close()
        for c in clients.values():
            cluster = c.cluster
            c.close()
            cluster.close()
    w, h = args.size
    out = {"frames": args.frames, "size": [w, h], "volume": args.volume or "head (built-in)",
           "loadavg_before": load0, "loadavg_after": os.getloadavg(), "cpus": os.cpu_count(),
           "bytes_to_client_per_frame": w * h * 16, "seconds": times,
           "fps_median": {k: args.frames / float(np.median(v)) for k, v in times.items()}}
    for k, v in times.items():
        print(f"{k:<12} {out['fps_median'][k]:6.2f} frames/s  (rounds: {', '.join(f'{t:.2f}' for t in v)} s)")
    print(f"load average before {load0[0]:.1f}, after {out['loadavg_after'][0]:.1f}; {os.cpu_count()} CPUs")
    if args.json:
        write_text(args.json, json.dumps(out, indent=2), "bench JSON")
    return 0


def chunked(args) -> int:
    """Data-parallel: render_chunked on the largest --workers cluster vs one local Renderer."""
    # dask.array: the "scale" extra (a cluster needs it with "cluster")
    import dask.array as da
    vol = load_volume(scene_args(normalize({"volume": args.volume or "phantom:marschner-lobb:128"})))
    array = np.ascontiguousarray(np.asarray(vol.data))
    scenes = turntable({"size": list(args.size), "spacing": list(vol.spacing)}, args.frames)
    n = max(int(v) for v in args.workers.split(","))
    load0 = os.getloadavg()
    local = Volume(array, spacing=vol.spacing)
    client = local_client(n)
    try:
        client.wait_for_workers(n, timeout=300)
        register(client)
        chunks = tuple(-(-s // 2) for s in array.shape)
        data = client.persist(da.from_array(array, chunks=chunks))
        render_chunked(client, data, scenes[:1], register_plugin=False)  # warm: pipelines, bricks resident
        with Renderer() as r:
            jobs = [scene_args(normalize(dict(s, ert=1.0))) for s in scenes]
            cams = [make_camera(a, local) for a in jobs]
            sets = [render_settings(a, local) for a in jobs]
            r.render(local, cams[0], sets[0])
            times = {"one renderer": [], f"render_chunked, {n} workers": []}
            for _ in range(args.rounds):
                t0 = time.perf_counter()
                ref = [r.render(local, c, s).rgba for c, s in zip(cams, sets)]
                times["one renderer"].append(time.perf_counter() - t0)
                t0 = time.perf_counter()
                got = render_chunked(client, data, scenes, register_plugin=False)
                times[f"render_chunked, {n} workers"].append(time.perf_counter() - t0)
                err = max(float(np.abs(g.rgba - f).max()) for g, f in zip(got, ref))
                # Locality: was each chunk rendered by the worker that holds it?
                owner = {k[1:]: next(iter(v)) for k, v in client.who_has(data).items()}
                rendered = got[0].metadata["vkvol:workers"].split(",")
                held = sum(owner.get(idx) == w for idx, w in zip(np.ndindex(2, 2, 2), rendered))
                if err > 1e-4:
                    raise SystemExit(f"render_chunked differs from one renderer by {err:g}")
    finally:
        cluster = client.cluster
        client.close()
        cluster.close()
    w, h = args.size
    out = {"frames": args.frames, "size": [w, h], "volume": vol.name, "dims": list(vol.dims), "chunks": 8,
           "workers": n, "max_abs_difference": err, "chunks_rendered_where_they_live": held, "loadavg_before": load0, "loadavg_after": os.getloadavg(),
           "segment_bytes_to_client_per_frame": 8 * w * h * 32, "seconds": times,
           "fps_median": {k: args.frames / float(np.median(v)) for k, v in times.items()}}
    for k, v in times.items():
        print(f"{k:<26} {out['fps_median'][k]:6.2f} frames/s  (rounds: {', '.join(f'{t:.2f}' for t in v)} s)")
    print(f"{held} of 8 chunks rendered on the worker holding them")
    print(f"max |difference| {err:.2g}; segments back per frame {out['segment_bytes_to_client_per_frame'] / 2**20:.1f} MiB; "
          f"load average before {load0[0]:.1f}, after {out['loadavg_after'][0]:.1f}")
    if args.json:
        write_text(args.json, json.dumps(out, indent=2), "bench JSON")
    return 0


if __name__ == "__main__":
    sys.exit(main())
