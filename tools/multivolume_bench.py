#!/usr/bin/env python3
"""Frame time of multi-volume scenes (docs/multivolume.md): the head alone through raycast.comp,
the head alone as a one-volume scene, and the head with a second volume over it (the gallery's
PET-like hot spot, or a copy of the head), timed interleaved in one process so that the ratios
survive a loaded machine.

    .venv/bin/python tools/multivolume_bench.py                  # 256x256, 5 rounds
    .venv/bin/python tools/multivolume_bench.py --size 128 --rounds 3 --json mv.json

Each peer renders once per round; every peer's image is checked to show the head (alpha) before
a ratio is printed. GPU times are the dispatch's timestamps (median over the rounds).
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "tools"))

import vkvol  # noqa: E402
from make_gallery import _pet_over_head  # noqa: E402


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--size", type=int, default=256)
    ap.add_argument("--rounds", type=int, default=5)
    ap.add_argument("--json", default=None, help="write the figures here")
    args = ap.parse_args(argv)
    head = vkvol.phantom("head")
    cam = vkvol.default_camera(head, zoom=1.35)
    pet = _pet_over_head(head)
    skin = pet.volumes[0]
    twin = vkvol.Volume(head.data, spacing=head.spacing, origin=head.origin, name="head-copy")
    lights = [vkvol.Light.headlight(), vkvol.Light.fill()]
    size = (args.size, args.size)
    with vkvol.Renderer() as r:
        peers = {
            "raycast: head": lambda: r.render(head, cam, skin.tf, size, lights=lights),
            "scene: head": lambda: r.render_scene(vkvol.Scene([skin]), cam, size=size, lights=lights),
            "scene: head + pet": lambda: r.render_scene(pet, cam, size=size, lights=lights),
            "scene: head + head copy": lambda: r.render_scene(
                vkvol.Scene([skin, vkvol.SceneVolume(twin, tf=skin.tf)]), cam, size=size, lights=lights),
        }
        for run in peers.values():  # pipelines compiled, volumes resident
            run()
        times = {name: [] for name in peers}
        for _ in range(args.rounds):
            for name, run in peers.items():
                res = run()
                if not res.rgba[..., 3].max() > 0.1:
                    sys.exit(f"multivolume_bench: {name} rendered nothing")
                times[name].append(res.gpu_ms)
    med = {name: statistics.median(t) for name, t in times.items()}
    base = med["scene: head"]
    rows = [{"peer": name, "gpu_ms": round(ms, 2), "vs_scene_head": round(ms / base, 3),
             "vs_raycast_head": round(ms / med["raycast: head"], 3)} for name, ms in med.items()]
    for row in rows:
        print(f"{row['peer']:<26} {row['gpu_ms']:9.1f} ms   x{row['vs_scene_head']:.2f} of the one-volume scene   "
              f"x{row['vs_raycast_head']:.2f} of raycast.comp")
    if args.json:
        Path(args.json).write_text(json.dumps({"size": size, "rounds": args.rounds, "device": res.metadata.get(
            "vkvol:device", ""), "peers": rows}, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
