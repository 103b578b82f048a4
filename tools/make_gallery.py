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
from vkvol.classify.channels import color_tf  # noqa: E402
from vkvol.lighting.envload import load_environment  # noqa: E402
from vkvol.contract.modes import GRADIENTS  # noqa: E402
from vkvol.scene.framing import default_camera  # noqa: E402
from vkvol.scene.settings import Environment  # noqa: E402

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


def _hot_spot(n: int = 24, centre=(0.15, -0.05, 0.2), sigma: float = 0.18):
    """A PET-like uptake: a Gaussian blob on an n^3 grid spanning [-1, 1]^3."""
    import numpy as np
    z, y, x = np.meshgrid(*(np.linspace(-1, 1, n),) * 3, indexing="ij")
    d2 = (x - centre[0]) ** 2 + (y - centre[1]) ** 2 + (z - centre[2]) ** 2
    return np.exp(-d2 / (2 * sigma ** 2)).astype(np.float32)


def _pet_over_head(head):
    """The head with a translucent skin TF and a PET-like hot spot on its own grid: 24^3 voxels of
    4 mm, turned 15 degrees about z, centred in the head's box (docs/multivolume.md)."""
    import numpy as np
    from vkvol.util.math3d import rotation_about
    from vkvol.scene.volumes import placement
    m = placement(spacing=(4.0, 4.0, 4.0), direction=rotation_about((0, 0, 1), 15.0))
    m[:3, 3] = head.center - m[:3, :3] @ np.full(3, 11.5)
    skin = vkvol.TransferFunction.from_points([(0, 0.9, 0.8, 0.7), (1, 0.9, 0.8, 0.7)],
                                              [(0, 0), (0.15, 0), (0.3, 0.03), (1, 0.05)])
    hot = vkvol.TransferFunction.preset("hot")
    uptake = vkvol.TransferFunction(hot.color_points, [(0, 0), (0.2, 0.02), (1, 0.7)], hot.domain, hot.color_space)
    return vkvol.Scene([vkvol.SceneVolume(head, tf=skin),
                        vkvol.SceneVolume(vkvol.Volume(_hot_spot(), name="pet"), tf=uptake, value_range=(0.1, 1.0),
                                          index_to_world=m, lit=False)])


def _segmentation_over_head(head):
    """The head (translucent skin TF) with a segmentation-like label on a grid of 2 mm voxels
    whose centres sit between the head's: an ellipsoid, box-blurred once so that trilinear
    sampling gives a smooth, shaded boundary at 0.5 (docs/multivolume.md)."""
    import numpy as np
    nx, ny, nz = (d // 2 for d in head.dims)
    z, y, x = np.meshgrid(np.arange(nz), np.arange(ny), np.arange(nx), indexing="ij")
    r = ((x - 0.58 * nx) / 9.0) ** 2 + ((y - 0.45 * ny) / 6.0) ** 2 + ((z - 0.62 * nz) / 5.0) ** 2
    mask = (r <= 1.0).astype(np.float32)
    for axis in range(3):
        mask = (np.roll(mask, 1, axis) + mask + np.roll(mask, -1, axis)) / 3
    red = vkvol.TransferFunction.from_points([(0, 0.9, 0.15, 0.1), (1, 0.9, 0.15, 0.1)],
                                             [(0, 0), (0.4, 0), (0.6, 0.9), (1, 0.9)])
    label = vkvol.Volume(mask, spacing=2.0, origin=(0.5, 0.5, 0.5), name="lesion")
    return vkvol.Scene([_pet_over_head(head).volumes[0], vkvol.SceneVolume(label, tf=red, value_range=(0, 1))])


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
        jobs["head-pet.png"] = lambda: r.render_scene(_pet_over_head(head), head_cam, size=(256, 256), lights=lights)
        jobs["head-segmentation.png"] = lambda: r.render_scene(_segmentation_over_head(head), head_cam,
                                                               size=(256, 256), lights=lights)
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
        # label maps (docs/labels.md): the label phantom through a 3D Slicer colour table, and a
        # segmentation of the head (thresholds of the scan in its left half) over the head
        import tempfile
        from vkvol.classify.colortable import write_slicer
        from vkvol.sources.phantoms import LABEL_PHANTOM, head_segmentation, label_phantom, label_phantom_table
        frog = label_phantom(128)
        with tempfile.TemporaryDirectory() as tmp:
            write_slicer(Path(tmp) / "frog.txt", label_phantom_table(), sorted({0} | {e[0] for e in LABEL_PHANTOM}))
            frog_table = vkvol.LabelTable.read(Path(tmp) / "frog.txt")
        frog_cam = default_camera(frog, azimuth=35, elevation=30, zoom=1.3)
        jobs["labels-phantom.png"] = lambda: r.render(frog, frog_cam, size=(256, 256), labels=frog_table, lights=lights)
        jobs["labels-phantom-organs.png"] = lambda: r.render(frog, frog_cam, size=(256, 256),
                                                             labels=frog_table.hide(1), lights=lights)
        seg = head_segmentation(head)
        jobs["head-overlay.png"] = lambda: r.render(head, head_cam, tf("default"), (256, 256), lights=lights,
                                                    overlay=seg, overlay_opacity=0.6)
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
