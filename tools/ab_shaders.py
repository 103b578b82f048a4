#!/usr/bin/env python3
"""Time two builds of the shaders against each other, frames interleaved in one process.

    # a second tree at the commit to compare with, compiled into its own spv/
    git worktree add /tmp/base HEAD~1 && (cd /tmp/base && python tools/compile_shaders.py)
    python tools/ab_shaders.py /tmp/base/spv spv --scenes head,reference --modes central,none

Each build gets its own Renderer (``VKVOL_SPV_DIR`` points it at that folder); every scene and
mode renders alternately with A and B, and the medians are printed with B/A. The host code is
this tree's for both, so the builds must share layout.py's contract. Interleaving in one process
is what makes a few per cent visible on a shared machine: separate runs vary by 10-20 %.
Scenes: the bench's (head, sphere, marschner-lobb[:dvr|:iso]) and ``reference``,
``reference-iso`` (tools/peers.py's scene).

A new mode against an old one in the same build: ``--b-gradient`` makes B render with that
gradient mode where A renders each of ``--modes``
(``python tools/ab_shaders.py spv spv --modes central --b-gradient trilinear``).
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))
sys.path.insert(0, str(Path(__file__).resolve().parent))

from vkvol import Iso, Renderer, phantom  # noqa: E402
from vkvol.bench import harness as bench  # noqa: E402
from vkvol.config.bench_flags import DEFAULT_STEP  # noqa: E402


def scene(name: str, volume_size: int):
    """(volume, Renderer.render keyword arguments without size, step and gradient)."""
    if name.startswith("reference"):
        from peers import reference_scene
        sc = reference_scene()
        kw = {k: v for k, v in sc.render_kwargs.items() if k not in ("size", "step", "gradient")}
        kw["camera"] = sc.camera(0)
        if name == "reference-iso":
            kw.update(mode="iso", iso=[Iso(0.5)])
        return sc.volume, kw
    return bench._scene_setup(bench.parse_scenes(name)[0], volume_size)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("a", help="folder of build A's .spv files")
    ap.add_argument("b", help="folder of build B's .spv files")
    ap.add_argument("--scenes", default="head,reference,reference-iso")
    ap.add_argument("--modes", default="central")
    ap.add_argument("--frames", type=int, default=6)
    ap.add_argument("--size", default="512x512")
    ap.add_argument("--volume-size", type=int, default=256)
    ap.add_argument("--no-skip", action="store_true", help="also time without empty-space skipping")
    ap.add_argument("--b-gradient", default=None, help="B renders with this gradient mode (A: each of --modes)")
    args = ap.parse_args(argv)
    size = bench.parse_size(args.size)
    renderers = {}
    for key in ("a", "b"):
        folder = getattr(args, key)
        if not (Path(folder) / "raycast.spv").is_file():
            ap.error(f"{folder}: no raycast.spv there")
        # Read when a Renderer builds a program: the ray caster at once, the brick and gradient
        # passes on first use, which a tiny render triggers while the folder is set.
        os.environ["VKVOL_SPV_DIR"] = folder
        r = renderers[key] = Renderer()
        tiny = phantom("sphere", 8)
        for gradient in ("precomputed", "precomputed16"):
            r.render(tiny, size=(4, 4), gradient=gradient)
        r.release(tiny)
    del os.environ["VKVOL_SPV_DIR"]
    skips = (True, False) if args.no_skip else (True,)
    print(f"{'scene':16s} {'mode':22s} {'skip':5s} {'A ms':>8s} {'B ms':>8s}  B/A")
    try:
        for name in args.scenes.split(","):
            volume, kw = scene(name, args.volume_size)
            for mode in args.modes.split(","):
                for skip in skips:
                    call = dict(kw, size=size, step=DEFAULT_STEP, gradient=mode, skip_empty=skip)
                    calls = {"a": call, "b": dict(call, gradient=args.b_gradient or mode)}
                    times = {k: [] for k in renderers}
                    for k, r in renderers.items():  # warm-up: pipelines, brick pass
                        r.render(volume, **calls[k])
                    for _ in range(args.frames):
                        for k, r in renderers.items():
                            times[k].append(r.render(volume, **calls[k]).gpu_ms)
                    a, b = statistics.median(times["a"]), statistics.median(times["b"])
                    label = f"{mode}/{args.b_gradient}" if args.b_gradient else mode
                    print(f"{name:16s} {label:22s} {'on' if skip else 'off':5s} {a:8.1f} {b:8.1f}  {b / a:.3f}",
                          flush=True)
            for r in renderers.values():
                r.release(volume)
    finally:
        for r in renderers.values():
            r.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
