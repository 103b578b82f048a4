#!/usr/bin/env python3
"""A clip or crop must never make a frame slower than the unclipped one (issue 15): time them.

    python tools/clip_bench.py --size 256 --frames 9 --json clip_bench.json

The MRI head (DVR and MIP, the default camera) renders unclipped and with each clipping variant
below, frames interleaved variant by variant so drift on a shared machine hits all alike; the
median GPU time (timestamps) of each and its ratio to the unclipped frame are printed, and
written as JSON with --json. Each clipped frame is also checked to differ from the unclipped
one (the variant did cut something), so a ratio never compares two identical frames, except
``plane-keeps-all`` and ``crop-invert-8``, which measure the cost of clipping alone (the first
must equal the unclipped frame; the second may hide nothing visible).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from vkvol import Plane, Renderer, phantom  # noqa: E402
from vkvol.util.atomic import write_text  # noqa: E402
from vkvol.bench.harness import interleaved_ratios  # noqa: E402
from vkvol.scene.framing import default_camera  # noqa: E402


def variants(volume):
    """name -> render keywords: the cuts a user makes first."""
    c = np.asarray(volume.center, float)
    lo = np.asarray(volume.origin, float)
    hi = lo + np.asarray(volume.spacing) * (np.asarray(volume.dims) - 1)
    d = np.asarray(volume.dims)
    return {
        "none": {},
        "plane": {"clip": [Plane((1, 0, 0), point=tuple(c))]},
        "plane+cap": {"clip": [Plane((1, 0, 0), point=tuple(c))], "clip_cap": True},
        "6 planes": {"clip": [Plane((1, 0, 0), point=tuple(lo + 0.1 * (hi - lo))),
                              Plane((-1, 0, 0), point=tuple(hi - 0.1 * (hi - lo))),
                              Plane((0, 1, 0), point=tuple(lo + 0.1 * (hi - lo))),
                              Plane((0, -1, 0), point=tuple(hi - 0.1 * (hi - lo))),
                              Plane((0, 0, 1), point=tuple(lo + 0.1 * (hi - lo))),
                              Plane((0, 0, -1), point=tuple(c))]},
        "crop": {"crop": ((0, int(d[0])), (0, int(d[1]) // 2), (0, int(d[2])))},
        # the overheads alone: a plane that keeps everything, an inverted crop of an 8^3 box inside
        "plane-keeps-all": {"clip": [Plane((1, 0, 0), point=tuple(lo - 1.0))]},
        "crop-invert-8": {"crop": tuple((int(m) - 4, int(m) + 4) for m in (d - 1) / 2), "crop_invert": True},
        "crop-invert": {"crop": ((0, int(d[0]) // 2), (0, int(d[1]) // 2), (int(d[2]) // 2, int(d[2]))),
                        "crop_invert": True},
    }


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--size", type=int, default=256)
    ap.add_argument("--frames", type=int, default=9)
    ap.add_argument("--modes", default="dvr,mip")
    ap.add_argument("--json", help="write the medians here")
    args = ap.parse_args(argv)
    vol = phantom("head")
    cam = default_camera(vol, azimuth=60.0, elevation=20.0, zoom=1.35)
    out = {"device": None, "size": args.size, "frames": args.frames, "volume": "head", "results": {}}
    with Renderer() as r:
        out["device"] = r.ctx.device_name if hasattr(r.ctx, "device_name") else str(r.ctx)
        for mode in args.modes.split(","):
            vs = variants(vol)
            if mode != "dvr":
                vs = {k: v for k, v in vs.items() if "cap" not in k}
            kw = dict(size=(args.size, args.size), mode=mode)
            images = {name: r.render(vol, cam, **kw, **v).rgba for name, v in vs.items()}  # warm-up
            for name in vs:
                if name not in ("none", "plane-keeps-all", "crop-invert-8") and np.abs(images[name] - images["none"]).max() < 1e-3:
                    raise SystemExit(f"clip_bench: variant {name} cut nothing from the {mode} frame")
            if np.abs(images["plane-keeps-all"] - images["none"]).max() > 1e-6:
                raise SystemExit("clip_bench: a plane that keeps the whole volume changed the frame")
            rows = interleaved_ratios(lambda v: r.render(vol, cam, **kw, **v), vs, args.frames, "none")
            for name, row in rows.items():
                print(f"{mode:4s} {name:12s} {row['gpu_ms']:8.2f} ms  x{row['ratio']:.3f}")
            out["results"][mode] = rows
    if args.json:
        write_text(args.json, json.dumps(out, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
