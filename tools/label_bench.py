#!/usr/bin/env python3
"""A label frame must take at most 1.5x a scalar frame of the same volume (issue 15): time them.

    python tools/label_bench.py --size 256 --frames 9 --json label_bench.json

Two volumes, each with its scalar frame and its label frames, all frames interleaved so drift
on a shared machine hits all alike; the median GPU time (timestamps) of each and its ratio to the
volume's scalar frame are printed, and written as JSON with --json.

* ``labels`` (the label phantom, ``--phantom-size`` voxels a side, uint8 labels 0-8 and 20):
  ``scalar`` renders the same uint8 volume as an intensity volume, trilinear, through a TF that
  is clear below 0.5 and opaque above (the labelled voxels as one opaque solid, lit with central
  differences); ``nearest`` the same at the nearest voxel; ``labels auto`` as a label map, every
  label opaque (the same solid); ``labels table`` with the phantom's table (a faint body, so the
  rays march through it to the organs: more samples, more shading), to be compared with ``scalar
  faint``, the scalar frame through a TF that makes value 1 as faint (opacity 0.03) and the rest
  opaque.
* ``head`` (the MRI head, default camera): ``scalar`` alone; ``overlay`` with a segmentation of
  itself (``vkvol.sources.phantoms.head_segmentation``: thresholds of the scan in its left half) at
  opacity 0.5.

Every frame is checked to show something, and the label frames of the same solid (``labels
auto`` against ``scalar``) to cover the same pixels within a few per cent, so the ratio compares
like with like.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from vkvol import LabelTable, Renderer, TransferFunction, phantom  # noqa: E402
from vkvol.util.atomic import write_text  # noqa: E402
from vkvol.bench.harness import interleaved_ratios  # noqa: E402
from vkvol.sources.phantoms import head_segmentation, label_phantom, label_phantom_table  # noqa: E402
from vkvol.scene.framing import default_camera  # noqa: E402

# Clear below data value 0.5, opaque white above, over the window 0..20.
SOLID = TransferFunction.from_points([(0, 1, 1, 1), (1, 1, 1, 1)], [(0, 0), (0.02, 0), (0.03, 1), (1, 1)])
# The same with the label table's faint body: value 1 at opacity 0.03, 2 and above opaque.
FAINT = TransferFunction.from_points([(0, 1, 1, 1), (1, 1, 1, 1)],
                                     [(0, 0), (0.02, 0), (0.03, 0.03), (0.07, 0.03), (0.08, 1), (1, 1)])


def scenes(phantom_size: int):
    """volume name -> (volume, camera, {variant: render keywords}); the first variant is the base."""
    lab = label_phantom(phantom_size)
    head = phantom("head")
    seg = head_segmentation(head)
    return {
        "labels": (lab, default_camera(lab, azimuth=60.0, elevation=20.0), {
            "scalar": dict(tf=SOLID, value_range=(0, 20)),
            "nearest": dict(tf=SOLID, value_range=(0, 20), interpolation="nearest"),
            "labels auto": dict(labels=LabelTable.auto()),
            "scalar faint": dict(tf=FAINT, value_range=(0, 20)),
            "labels table": dict(labels=label_phantom_table()),
        }),
        "head": (head, default_camera(head, azimuth=60.0, elevation=20.0, zoom=1.35), {
            "scalar": {},
            "overlay": dict(overlay=seg, overlay_opacity=0.5),
        }),
    }


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--size", type=int, default=256, help="image side (default 256)")
    ap.add_argument("--frames", type=int, default=9, help="timed frames per variant (default 9)")
    ap.add_argument("--phantom-size", type=int, default=128, help="label phantom voxels per side (default 128)")
    ap.add_argument("--json", help="write the medians here")
    args = ap.parse_args(argv)
    out = {"size": args.size, "frames": args.frames, "phantom_size": args.phantom_size, "results": {}}
    with Renderer() as r:
        out["device"] = r.ctx.device_name
        for name, (vol, cam, variants) in scenes(args.phantom_size).items():
            kw = dict(size=(args.size, args.size))
            images = {v: r.render(vol, cam, **kw, **opts).rgba for v, opts in variants.items()}  # warm-up
            for v, img in images.items():
                if img[..., 3].max() < 0.5:
                    raise SystemExit(f"label_bench: {name} {v} shows nothing")
            if name == "labels":
                a, b = images["scalar"][..., 3] > 0.5, images["labels auto"][..., 3] > 0.5
                if abs(int(a.sum()) - int(b.sum())) > 0.05 * a.sum():
                    raise SystemExit("label_bench: the label frame and the scalar frame cover different pixels")
            else:
                if np.abs(images["overlay"] - images["scalar"]).max() < 1e-3:
                    raise SystemExit("label_bench: the overlay changed nothing")
            rows = interleaved_ratios(lambda opts: r.render(vol, cam, **kw, **opts), variants, args.frames, "scalar")
            for v, row in rows.items():
                print(f"{name:6s} {v:13s} {row['gpu_ms']:8.2f} ms  x{row['ratio']:.3f}")
            out["results"][name] = rows
    if args.json:
        write_text(args.json, json.dumps(out, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
