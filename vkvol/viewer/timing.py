"""Frame times of the viewer on the default head scene: ``python -m vkvol.viewer.timing``.

Measures, on the offscreen canvas (the render and the bitmap conversion, no window):
interaction frames (1/4 size, twice the step) while a drag turns the head, and the full-quality
frame the view refines to after each drag. ``--shadows volume --light directional:X,Y,Z`` times
them with light volumes; ``--pathtrace`` times the path tracer: its interaction frames (1 sample
per pixel) and, while idle, the batches it accumulates (samples per pixel per second). Prints a
table, and writes JSON with ``--json``. The speed target of issue 17 (interaction frames
<= 40 ms on two CPU cores) is read off here, never asserted in a test.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import time

from ..rendering.renderer import Renderer
from .interactive import Viewer


def measure(frames: int = 20, refines: int = 3, size=(512, 512), volume=None, **options) -> dict:
    """Interaction and refined frame times; ``options`` are scene keys (``shadows="volume"``)."""
    with Renderer() as r, Viewer(volume, canvas="offscreen", renderer=r, size=size, **options) as v:
        v.draw()  # pipelines compiled, volume resident (and a world-fixed light's volume swept)
        w, h = size
        interaction, full = [], []
        sweeps0 = r.light_volume_sweeps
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
            "options": {k: v for k, v in options.items()},
            "size": list(size),
            "interaction_size": list(v.frame_settings("interaction").size),
            "interaction_step": v.frame_settings("interaction").step,
            "device": v.frame.metadata.get("vkvol:device", ""),
            "interaction_ms_median": statistics.median(interaction),
            "interaction_ms_max": max(interaction),
            "interaction_fps": 1e3 / statistics.median(interaction),
            "full_ms_median": statistics.median(full),
            "frames": len(interaction),
            "light_volume_sweeps": r.light_volume_sweeps - sweeps0,
        }


def measure_pathtrace(frames: int = 20, size=(512, 512), spp: int = 16, volume=None, **options) -> dict:
    """The path tracer in the viewer: interaction frames while a drag turns the view, then the
    idle accumulation to ``spp`` (batch sizes chosen by the viewer), timed draw by draw."""
    with Renderer() as r, Viewer(volume, canvas="offscreen", renderer=r, size=size, mode="pathtrace",
                                 spp=spp, **options) as v:
        w, h = size
        v.drag((0, h / 2), (w / 8, h / 2), steps=1, release=False)
        v.draw()  # pipelines compiled, volume resident
        interaction = []
        for i in range(frames):
            v.drag((w / 8 + i * 4, h / 2), (w / 8 + (i + 1) * 4, h / 2), steps=1, release=False)
            t0 = time.perf_counter()
            v.draw()
            interaction.append((time.perf_counter() - t0) * 1e3)
        v.drag((0, 0), (0, 0))  # release: idle, accumulation starts
        batches = []  # (samples per pixel the draw traced, ms of the draw)
        t_start = time.perf_counter()
        while v.stats.get("spp") != spp or v.stats["quality"] != "full":
            traced = v.samples_traced
            t0 = time.perf_counter()
            v.draw()
            batches.append((v.samples_traced - traced, (time.perf_counter() - t0) * 1e3))
        total = time.perf_counter() - t_start
        steady = batches[1:] or batches  # after the sample that measures the cost
        return {
            "scene": "default head" if volume is None else str(volume),
            "size": list(size),
            "spp": spp,
            "interaction_size": list(v.frame_settings("interaction").size),
            "interaction_spp": v.interaction_spp,
            "device": v.frame.metadata.get("vkvol:device", ""),
            "interaction_ms_median": statistics.median(interaction),
            "interaction_fps": 1e3 / statistics.median(interaction),
            "batches": [n for n, _ in batches],
            "batch_ms": [round(ms, 1) for _, ms in batches],
            "samples_per_s": sum(n for n, _ in steady) / (sum(ms for _, ms in steady) / 1e3),
            "viewer_samples_per_s": v.stats.get("samples_per_s"),
            "seconds_to_spp": total,
        }


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m vkvol.viewer.timing", description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=20, help="interaction frames per drag (default 20)")
    ap.add_argument("--refines", type=int, default=3, help="drags, each ending in a refined frame (default 3)")
    ap.add_argument("--size", default="512x512", help="canvas size WxH (default 512x512)")
    ap.add_argument("--shadows", choices=("none", "volume", "rays"), help="the scene's shadows")
    ap.add_argument("--light", action="append", help="a light, as vkvol render takes it (repeatable)")
    ap.add_argument("--pathtrace", action="store_true", help="time the path tracer instead")
    ap.add_argument("--spp", type=int, default=16, help="--pathtrace: samples per pixel (default 16)")
    ap.add_argument("--json", metavar="OUT", help="also write the figures as JSON")
    args = ap.parse_args(argv)
    w, h = (int(v) for v in args.size.lower().split("x"))
    options = {k: v for k, v in (("shadows", args.shadows), ("light", args.light)) if v is not None}
    if args.pathtrace:
        out = measure_pathtrace(args.frames, (w, h), args.spp, **options)
    else:
        out = measure(args.frames, args.refines, (w, h), **options)
    for key, value in out.items():
        print(f"{key:<24}{value:.1f}" if isinstance(value, float) else f"{key:<24}{value}")
    if args.json:
        with open(args.json, "w") as f:
            json.dump(out, f, indent=2)
    return 0


if __name__ == "__main__":
    sys.exit(main())
