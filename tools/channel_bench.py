#!/usr/bin/env python3
"""A multi-channel frame at most 1.5x a scalar frame of the same volume (issue 15): time them.

    python tools/channel_bench.py --size 256 --frames 7 --json channel_bench.json

Peers that do the same work: the MRI head as a scalar volume, and the head in both channels of a
two-channel volume (weights 0.5 each: by the channel rule, alpha = min(0.5 a + 0.5 a, 1) = a and
the colour is the TF's, so the frame must equal the scalar one; it is checked to 1e-3 before a
ratio is printed). The scalar frame is timed with empty-space skipping (what a user gets) and
without (the march a multi-channel frame makes: its bricks would need every channel's range).
A one-channel volume (the channel path alone) and the cells phantom (two channels against its
nuclei channel alone, a different image) are timed too. Frames are interleaved peer by peer so
drift on a shared machine hits all alike; the median GPU time (timestamps) of each is printed
with its ratio to the scalar frame, and written as JSON with --json.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from vkvol import Channel, Light, Renderer, TransferFunction, Volume, phantom  # noqa: E402
from vkvol.util.atomic import write_text  # noqa: E402
from vkvol.scene.framing import default_camera  # noqa: E402


def head_peers(lit: bool):
    """name -> (volume, render keywords) of the head: scalar, one channel, two channels."""
    head = phantom("head")
    tf = TransferFunction.preset("default")
    window = head.value_range
    two = Volume(np.stack([head.data, head.data], axis=-1), channel_axis=3, name="head x2")
    one = Volume(head.data[..., None], channel_axis=3, name="head x1")
    common = dict(tf=tf, value_range=window, lights=[Light.headlight(), Light.fill()] if lit else [],
                  gradient="central" if lit else "none")
    ch = Channel(tf, window=window, weight=0.5)
    return default_camera(head, zoom=1.35), {
        "scalar": (head, common),
        "scalar-noskip": (head, dict(common, skip_empty=False)),
        "1 channel": (one, dict(common, channels=[Channel(tf, window=window)])),
        "2 channels": (two, dict(common, channels=[ch, ch])),
    }


def cells_peers(lit: bool):
    cells = phantom("cells", 128)
    nuclei = Volume(np.ascontiguousarray(cells.data[..., 0]), name="cells nuclei")
    common = dict(lights=[Light.headlight()] if lit else [], gradient="central" if lit else "none")
    green = Channel("green", window=cells.channel_ranges[0])
    return default_camera(cells, zoom=1.2), {
        "scalar": (nuclei, dict(common, tf=green.tf, value_range=cells.channel_ranges[0])),
        "scalar-noskip": (nuclei, dict(common, tf=green.tf, value_range=cells.channel_ranges[0], skip_empty=False)),
        "2 channels": (cells, dict(common, channels=[green, Channel("magenta", window=cells.channel_ranges[1])])),
    }


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--size", type=int, default=256)
    ap.add_argument("--frames", type=int, default=7)
    ap.add_argument("--json", help="write the medians here")
    args = ap.parse_args(argv)
    out = {"device": None, "size": args.size, "frames": args.frames, "load": os.getloadavg()[0], "results": {}}
    with Renderer() as r:
        out["device"] = r.ctx.device_name
        for scene, make in (("head", head_peers), ("cells", cells_peers)):
            for lit in (False, True):
                cam, peers = make(lit)
                kw = dict(size=(args.size, args.size), jitter=False)
                images = {name: r.render(v, cam, **kw, **o).rgba for name, (v, o) in peers.items()}  # warm-up
                if scene == "head":  # honest peers: the same picture
                    for name, img in images.items():
                        err = float(np.abs(img - images["scalar"]).max())
                        if err > 1e-3:
                            raise SystemExit(f"channel_bench: {name} differs from the scalar head frame by {err:.2e}")
                times = {name: [] for name in peers}
                for _ in range(args.frames):
                    for name, (v, o) in peers.items():
                        times[name].append(r.render(v, cam, **kw, **o).gpu_ms)
                base = statistics.median(times["scalar"])
                noskip = statistics.median(times["scalar-noskip"])
                rows = {}
                key = f"{scene} {'lit' if lit else 'unlit'}"
                for name, t in times.items():
                    med = statistics.median(t)
                    rows[name] = {"gpu_ms": round(med, 3), "ratio": round(med / base, 3),
                                  "ratio_noskip": round(med / noskip, 3)}
                    print(f"{key:11s} {name:14s} {med:8.2f} ms  x{med / base:.3f} (x{med / noskip:.3f} of no-skip)")
                out["results"][key] = rows
    out["load_after"] = os.getloadavg()[0]
    if args.json:
        write_text(args.json, json.dumps(out, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
