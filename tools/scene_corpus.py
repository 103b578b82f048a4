#!/usr/bin/env python3
"""Render a fixed corpus of scenes (the gallery's, the bench's and one per feature) into an
.npz, or compare two such files bit for bit: the check that a refactor changed no pixel.

    python tools/scene_corpus.py render before.npz          # in the old tree
    python tools/scene_corpus.py render after.npz           # in the new tree
    python tools/scene_corpus.py compare before.npz after.npz

Only the public keyword API is used, so the same script runs on old and new trees. Every
image is rendered without jitter noise differences (the jitter is a hash, so it is
deterministic anyway) at the gallery's own sizes; bench scenes at 128x128.
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

import vkvol  # noqa: E402
try:
    from vkvol.lighting.envload import load_environment  # noqa: E402
except ImportError:  # a tree from before the wings
    from vkvol.envmap import load_environment  # noqa: E402

Environment = vkvol.Environment
# Older trees keep the 2D TF in vkvol/classify/transfer.py or vkvol/classify/classification.py (before the wings):
# look beside the vkvol imported, so an editable install never pulls a module from the other tree.
_PKG = Path(vkvol.__file__).parent
if (_PKG / "classify").is_dir():
    from vkvol.classify.classification import TransferFunction2D
elif (_PKG / "classification.py").exists():
    from vkvol.classification import TransferFunction2D
else:
    from vkvol.transfer import TransferFunction2D

GRADIENTS = ("none", "central", "forward", "backward", "central4", "precomputed", "precomputed16",
             "directional-forward", "directional-backward", "directional-central")
SHARED = Path(os.environ.get("VKVOL_SHARED_DATA", ROOT.parent / "shared" / "data"))


def _tf(name):
    return vkvol.TransferFunction.preset(name)


def _gallery(jobs, r):
    head = vkvol.phantom("head")
    head_cam = vkvol.default_camera(head, zoom=1.35)
    lights = [vkvol.Light.headlight(), vkvol.Light.fill()]
    ml = vkvol.phantom("marschner-lobb", 96)
    ml_cam = vkvol.default_camera(ml, azimuth=60, elevation=35, zoom=1.25)
    sky = Environment(load_environment("sky", 128))
    studio = Environment(load_environment("studio", 128))
    iso = [vkvol.Iso(0.5)]
    jobs["gallery/head"] = lambda: r.render(head, head_cam, _tf("default"), (384, 384), lights=lights)
    jobs["gallery/head-mip"] = lambda: r.render(head, head_cam, _tf("grayscale"), (256, 256), mode="mip",
                                                gradient="none")
    jobs["gallery/head-sky"] = lambda: r.render(head, head_cam, _tf("default"), (256, 256), lights=[], env=sky)
    jobs["gallery/ml-studio"] = lambda: r.render(ml, ml_cam, _tf("iso-like"), (256, 256), mode="iso", iso=iso,
                                                 lights=[], env=studio)
    if (SHARED / "courtyard.exr").exists():
        court = Environment(load_environment(str(SHARED / "courtyard.exr"), 128))
        jobs["gallery/ml-courtyard"] = lambda: r.render(
            ml, ml_cam, _tf("iso-like"), (256, 256), mode="iso", iso=iso, lights=[vkvol.Light.headlight(0.3)],
            env=court, shading=vkvol.Shading(ks=0.5))
    for g in GRADIENTS:
        jobs[f"gallery/gradient-{g}"] = (lambda g=g: r.render(ml, ml_cam, _tf("iso-like"), (160, 160), mode="iso",
                                                              iso=iso, gradient=g, jitter=False))


def _bench(jobs, r):
    size = (128, 128)
    head = vkvol.phantom("head")
    scenes = {"head": (head, vkvol.default_camera(head, zoom=1.35), {})}
    for name in ("marschner-lobb", "sphere"):
        vol = vkvol.phantom(name, 64)
        scenes[name] = (vol, vkvol.default_camera(vol), {"value_range": (0.0, 1.0)})
    for name, (vol, cam, extra) in scenes.items():
        for mode in (("dvr", "iso") if vol.analytic is not None else ("dvr",)):
            kw = dict(extra, mode=mode, jitter=False, lights=[vkvol.Light.headlight()], shading=vkvol.Shading())
            if mode == "iso":
                kw["iso"] = [vkvol.Iso(vol.analytic.iso)]
            tf = "iso-like" if mode == "iso" else "default"
            for g in GRADIENTS:
                jobs[f"bench/{name}-{mode}-{g}"] = (lambda vol=vol, cam=cam, tf=tf, kw=kw, g=g: r.render(
                    vol, cam, _tf(tf), size, step=0.5, gradient=g, **kw))
                jobs[f"bench/{name}-{mode}-{g}-noskip"] = (lambda vol=vol, cam=cam, tf=tf, kw=kw, g=g: r.render(
                    vol, cam, _tf(tf), size, step=0.5, gradient=g, skip_empty=False, **kw))


def _features(jobs, r):
    size = (96, 80)
    head = vkvol.phantom("head")
    cam = vkvol.default_camera(head, azimuth=30, zoom=1.2)
    ml = vkvol.phantom("marschner-lobb", 48)
    ml_cam = vkvol.default_camera(ml, azimuth=100, elevation=-10)
    sphere = vkvol.phantom("sphere", 40)
    sky = Environment(load_environment("sky", 32), intensity=0.7, rotate=40.0, blur=0.5, background=True)
    emit = Environment(load_environment("studio", 32), emission=True, up=(0.0, 1.0, 0.0))
    ortho = vkvol.Camera(position=(20.0, -90.0, 30.0), target=(20.0, 20.0, 20.0), ortho_height=50.0)
    tf2d = TransferFunction2D.from_boxes([(0.2, 1.0, 0.0, 0.5, (1.0, 0.8, 0.6, 0.4)),
                                          (0.4, 1.0, 0.05, 2.0, (0.3, 0.5, 1.0, 0.9))])
    point = vkvol.Light.parse("point:60,-80,40:2:att=1,0.01,0")
    d = dict(size=size)
    jobs["feat/ortho-sphere-iso-aov"] = lambda: r.render(sphere, ortho, _tf("iso-like"), mode="iso", aov=True,
                                                         iso=[vkvol.Iso(0.5), vkvol.Iso(0.3, (1, 0, 0), 0.4)], **d)
    jobs["feat/head-aov"] = lambda: r.render(head, cam, _tf("default"), aov=True, **d)
    jobs["feat/head-step-0.3"] = lambda: r.render(head, cam, _tf("default"), step=0.3, **d)
    jobs["feat/head-step-1"] = lambda: r.render(head, cam, _tf("default"), step=1.0, ert=0.9, seed=7, **d)
    jobs["feat/head-phong-point"] = lambda: r.render(head, cam, _tf("default"), lights=[point, vkvol.Light.fill()],
                                                     shading=vkvol.Shading(specular="phong", shininess=12.5), **d)
    jobs["feat/head-env-bg"] = lambda: r.render(head, cam, _tf("default"), env=sky, **d)
    jobs["feat/ml-env-emission"] = lambda: r.render(ml, ml_cam, _tf("iso-like"), mode="iso", iso=[vkvol.Iso(0.5)],
                                                    env=emit, gradient="central4", **d)
    jobs["feat/head-tf2d"] = lambda: r.render(head, cam, _tf("default"), tf2d=tf2d, **d)
    jobs["feat/head-grad-opacity"] = lambda: r.render(head, cam, _tf("default"),
                                                      gradient_opacity=[(0, 0), (0.05, 1)], **d)
    jobs["feat/head-grad-of-opacity"] = lambda: r.render(head, cam, _tf("default"), gradient_of="opacity", **d)
    jobs["feat/head-minip"] = lambda: r.render(head, cam, _tf("grayscale"), mode="minip", **d)
    jobs["feat/head-average"] = lambda: r.render(head, cam, _tf("grayscale"), mode="average", **d)
    jobs["feat/head-range"] = lambda: r.render(head, cam, _tf("hot"), value_range=(20, 180), **d)
    jobs["feat/head-dvr-iso"] = lambda: r.render(head, cam, _tf("default"), iso=[vkvol.Iso(90)], **d)
    jobs["feat/ml-count"] = lambda: r.render(ml, ml_cam, _tf("default"), count=True, **d)
    jobs["feat/ml-lights-none"] = lambda: r.render(ml, ml_cam, _tf("default"), lights=[], **d)


def render(path: str) -> int:
    out = {}
    with vkvol.Renderer() as r:
        jobs = {}
        _gallery(jobs, r)
        _bench(jobs, r)
        _features(jobs, r)
        for name, job in jobs.items():
            res = job()
            out[name + "/rgba"] = res.rgba
            for k, v in (res.aov or {}).items():
                out[f"{name}/aov-{k}"] = v
            if res.counters:
                out[name + "/counters"] = np.array(sorted(res.counters.items()), dtype=object).astype(str)
    np.savez_compressed(path, **out)
    print(f"{path}: {len(jobs)} scenes, {len(out)} arrays")
    return 0


def compare(a_path: str, b_path: str) -> int:
    a, b = np.load(a_path, allow_pickle=False), np.load(b_path, allow_pickle=False)
    names = sorted(set(a.files) | set(b.files))
    bad = 0
    for n in names:
        if n not in a.files or n not in b.files:
            print(f"only in one file: {n}")
            bad += 1
            continue
        x, y = a[n], b[n]
        same = x.shape == y.shape and x.tobytes() == y.tobytes()
        if not same:
            bad += 1
            diff = (np.nanmax(np.abs(x.astype(float) - y.astype(float))) if x.dtype.kind == "f" and x.shape == y.shape
                    else "n/a")
            print(f"DIFFERENT {n}: max |diff| {diff}")
    print(f"{len(names) - bad} of {len(names)} arrays bit-identical")
    return 1 if bad else 0


if __name__ == "__main__":
    if len(sys.argv) == 3 and sys.argv[1] == "render":
        sys.exit(render(sys.argv[2]))
    if len(sys.argv) == 4 and sys.argv[1] == "compare":
        sys.exit(compare(sys.argv[2], sys.argv[3]))
    print(__doc__)
    sys.exit(2)
