#!/usr/bin/env python3
"""Render the README's gallery into docs/images/ (small PNGs, committed).

    .venv/bin/python tools/make_gallery.py                  # every image
    .venv/bin/python tools/make_gallery.py head-shadows      # those whose names start so

Every image comes from the public API with the settings written next to it here, so the
gallery can be regenerated after any renderer change.
"""

from __future__ import annotations

import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

import vkvol  # noqa: E402
from vkvol.channels import color_tf  # noqa: E402
from vkvol.envmap import load_environment  # noqa: E402
from vkvol.modes import GRADIENTS  # noqa: E402
from vkvol.renderer import default_camera  # noqa: E402
from vkvol.settings import Environment  # noqa: E402

OUT = ROOT / "docs" / "images"
SHARED = ROOT.parent / "shared" / "data"


def _cloud(n: int):
    """A smoke-like cloud: smoothed noise inside a ball, fading to zero toward its edge."""
    import numpy as np
    rng = np.random.default_rng(5)
    noise = rng.random((n, n, n))
    for axis in range(3):  # a few box blurs along each axis make it smooth
        for _ in range(3):
            noise = (np.roll(noise, 1, axis) + noise + np.roll(noise, -1, axis)) / 3
    z, y, x = np.meshgrid(*(np.linspace(-1, 1, n),) * 3, indexing="ij")
    ball = np.clip(1.2 - 1.5 * np.sqrt(x * x + y * y + z * z), 0, 1)
    d = (noise - noise.min()) / (noise.max() - noise.min()) * ball
    return (d / d.max()).astype(np.float32)


def main() -> int:
    OUT.mkdir(parents=True, exist_ok=True)
    tf = vkvol.TransferFunction.preset
    head = vkvol.phantom("head")
    head_cam = default_camera(head, zoom=1.35)
    lights = [vkvol.Light.headlight(), vkvol.Light.fill()]
    ml = vkvol.phantom("marschner-lobb", 96)
    ml_cam = default_camera(ml, azimuth=60, elevation=35, zoom=1.25)
    with vkvol.Renderer() as r:
        jobs = {
            "head.png": lambda: r.render(head, head_cam, tf("default"), (384, 384), lights=lights),
            "head-mip.png": lambda: r.render(head, head_cam, tf("grayscale"), (256, 256), mode="mip", gradient="none"),
            "head-sky.png": lambda: r.render(head, head_cam, tf("default"), (256, 256), lights=[],
                                             env=Environment(load_environment("sky", 128))),
            "ml-studio.png": lambda: r.render(ml, ml_cam, tf("iso-like"), (256, 256), mode="iso", iso=[vkvol.Iso(0.5)],
                                              lights=[], env=Environment(load_environment("studio", 128))),
        }
        if (SHARED / "courtyard.exr").exists():
            court = Environment(load_environment(str(SHARED / "courtyard.exr"), 128))
            jobs["ml-courtyard.png"] = lambda: r.render(ml, ml_cam, tf("iso-like"), (256, 256), mode="iso",
                                                        iso=[vkvol.Iso(0.5)], lights=[vkvol.Light.headlight(0.3)],
                                                        env=court, shading=vkvol.Shading(ks=0.5))
        # shadows: a light fixed in the world, from above and the side of the view
        side = [vkvol.Light("directional", vector=(-0.5, -0.6, 0.62))]
        for shadows in ("none", "rays", "volume"):
            jobs[f"head-shadows-{shadows}.png"] = (lambda s=shadows: r.render(
                head, head_cam, tf("default"), (256, 256), lights=side, shadows=s))
        jobs["ml-shadows.png"] = lambda: r.render(ml, ml_cam, tf("iso-like"), (256, 256), mode="iso",
                                                  iso=[vkvol.Iso(0.5)], lights=side, shadows="volume")
        jobs["head-shadows-ao.png"] = lambda: r.render(head, head_cam, tf("default"), (256, 256), lights=side,
                                                       shadows="volume", ao=True, shading=vkvol.Shading(ka=0.3))
        if (SHARED / "courtyard.exr").exists():
            court_bg = Environment(load_environment(str(SHARED / "courtyard.exr"), 128), background=True)
            jobs["ml-pathtrace-courtyard.png"] = lambda: r.render(
                ml, ml_cam, tf("iso-like"), (256, 256), mode="pathtrace", spp=256, bounces=8, lights=[],
                env=court_bg, albedo=(0.9, 0.9, 0.9))
            cloud = vkvol.Volume(_cloud(64))
            jobs["cloud-pathtrace-courtyard.png"] = lambda: r.render(
                cloud, default_camera(cloud, zoom=1.2), vkvol.TransferFunction([[0, 1, 1, 1], [1, 1, 1, 1]],
                                                                               [[0, 0], [0.3, 0], [1, 0.25]]),
                (256, 256), mode="pathtrace", spp=256, bounces=16, lights=[vkvol.Light("directional", vector=(0.3, -0.5, 0.8))],
                env=court_bg, albedo=(0.95, 0.95, 0.95), phase=0.5, value_range=(0, 1))
        # two channels (docs/channels.md): nuclei in green, translucent membranes in magenta
        cells = vkvol.phantom("cells", 64)
        cells_cam = default_camera(cells, zoom=1.2)
        cells_channels = [vkvol.Channel(color_tf("green", "0:0,0.15:0,1:0.9")),
                          vkvol.Channel(color_tf("magenta", "0:0,0.15:0,1:0.25"))]
        jobs["cells.png"] = lambda: r.render(cells, cells_cam, size=(256, 256), channels=cells_channels, lights=lights)
        jobs["cells-additive.png"] = lambda: r.render(cells, cells_cam, size=(256, 256), channels=cells_channels,
                                                      mode="additive", gradient="none")
        for mode in GRADIENTS:
            jobs[f"gradient-{mode}.png"] = (lambda m=mode: r.render(
                ml, ml_cam, tf("iso-like"), (160, 160), mode="iso", iso=[vkvol.Iso(0.5)], gradient=m, jitter=False))
        wanted = sys.argv[1:]
        for name, job in jobs.items():
            if wanted and not any(name.startswith(w) for w in wanted):
                continue
            res = job()
            vkvol.save(OUT / name, res)
            print(f"docs/images/{name}: {res.wall_ms / 1e3:.2f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
