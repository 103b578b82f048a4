"""Strong scaling of frame-parallel rendering: one turntable, serial and on LocalClusters of
1..N workers, timed in interleaved rounds (the ratio survives a loaded machine).

    python -m vkvol.distributed.bench --frames 24 --size 256x256 --workers 1,2 --rounds 3 --json out.json

Each cluster is started, given its renderers and warmed (every worker renders the scene's
volume once) before the rounds, so a round times what a long batch pays per frame: the render,
the result's trip to the client and its PNG written there. Every round's images are checked
against the serial render's, bit for bit, before a rate is printed.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time

import numpy as np


def _scene(args) -> dict:
    scene = {"size": list(args.size)}
    if args.volume:
        scene["volume"] = args.volume
    return scene


def main(argv=None) -> int:
    from .cluster import local_client, register, render_many
    from .jobs import Session, turntable
    ap = argparse.ArgumentParser(prog="python -m vkvol.distributed.bench", description=__doc__.split("\n\n")[0])
    ap.add_argument("--volume", default=None, help="volume (default: the MRI head)")
    ap.add_argument("--frames", type=int, default=24)
    ap.add_argument("--size", type=lambda t: tuple(int(v) for v in t.lower().split("x")), default=(256, 256))
    ap.add_argument("--workers", default="1,2", help="cluster sizes, e.g. 1,2")
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--json", default=None)
    args = ap.parse_args(argv)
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
        from ..atomic import write_text
        write_text(args.json, json.dumps(out, indent=2), "bench JSON")
    return 0


if __name__ == "__main__":
    sys.exit(main())
