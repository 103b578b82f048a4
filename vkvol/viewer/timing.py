"""Frame times of the viewer on the default head scene: ``python -m vkvol.viewer.timing``.

Measures, on the offscreen canvas (the render and the bitmap conversion, no window):
interaction frames (1/4 size, twice the step) while a drag turns the head, and the full-quality
frame the view refines to after each drag. Prints a table, and writes JSON with ``--json``.
The speed target of issue 17 (interaction frames <= 40 ms on two CPU cores) is read off here,
never asserted in a test.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import time


def measure(frames: int = 20, refines: int = 3, size=(512, 512), volume=None) -> dict:
    from .. import Renderer
    from .interactive import Viewer
    with Renderer() as r, Viewer(volume, canvas="offscreen", renderer=r, size=size) as v:
        v.draw()  # pipelines compiled, volume resident
        w, h = size
        interaction, full = [], []
        for k in range(refines):
            v.drag((0, h / 2), (w / 8, h / 2), steps=1, release=False)
            v.draw()  # the first frame at the new size (its output image is made here)
            for i in range(frames):
                v.drag((w / 8 + i * 4, h / 2), (w / 8 + (i + 1) * 4, h / 2), steps=1, release=False)
                t0 = time.perf_counter()
                v.draw()
                interaction.append((time.perf_counter() - t0) * 1e3)
            v.drag((0, 0), (0, 0))  # release: idle
            t0 = time.perf_counter()
            v.draw()
            full.append((time.perf_counter() - t0) * 1e3)
        return {
            "scene": "default head" if volume is None else str(volume),
            "size": list(size),
            "interaction_size": list(v._frame_settings("interaction").size),
            "interaction_step": v._frame_settings("interaction").step,
            "device": v.frame.metadata.get("vkvol:device", ""),
            "interaction_ms_median": statistics.median(interaction),
            "interaction_ms_max": max(interaction),
            "interaction_fps": 1e3 / statistics.median(interaction),
            "full_ms_median": statistics.median(full),
            "frames": len(interaction),
        }


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m vkvol.viewer.timing", description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=20, help="interaction frames per drag (default 20)")
    ap.add_argument("--refines", type=int, default=3, help="drags, each ending in a refined frame (default 3)")
    ap.add_argument("--size", default="512x512", help="canvas size WxH (default 512x512)")
    ap.add_argument("--json", metavar="OUT", help="also write the figures as JSON")
    args = ap.parse_args(argv)
    w, h = (int(v) for v in args.size.lower().split("x"))
    out = measure(args.frames, args.refines, (w, h))
    for key, value in out.items():
        print(f"{key:<24}{value:.1f}" if isinstance(value, float) else f"{key:<24}{value}")
    if args.json:
        with open(args.json, "w") as f:
            json.dump(out, f, indent=2)
    return 0


if __name__ == "__main__":
    sys.exit(main())
