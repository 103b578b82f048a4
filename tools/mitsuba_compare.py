"""vkvol's path tracer (--mode pathtrace) against Mitsuba 3's volpath on the same media.

    .venv/bin/python tools/mitsuba_compare.py [--voxels 40] [--size 48] [--spp 65536]
        [--mitsuba-spp 65536] [--slope] [--json out.json] [--images docs/images]

Both renderers see one medium: extinction linear in the value, sigma_t = k u per voxel length
(vkvol: a TF with opacity a(u) = 1 - exp(-k u), which its path tracer turns back into
-ln(1 - a) = k u after interpolating u; Mitsuba: a `gridvolume` of k u / spacing per world
unit, interpolated trilinearly, so the two media are the same function of position), a constant
albedo, a Henyey-Greenstein phase function, one directional light and an orthographic camera.

Geometry: vkvol's medium fills the box of voxel centres, origin + spacing * [0, n - 1]. Mitsuba's
grid spans its own to_world box with voxel centres at (i + 0.5) / n of it, so the grid's box is
the vkvol box grown by half a voxel on every side; the medium lives inside a `cube` shape (null
BSDF) that is exactly the vkvol box, so neither renderer sees the extra half voxel.

Depth: vkvol's `bounces` B counts scattering events after the first (B + 1 collisions, each
with next-event estimation); Mitsuba's max_depth counts path vertices, 1 being the emitter seen
directly, 2 single scattering: max_depth = B + 2.

Prints the mean relative error of vkvol against Mitsuba per scene (over pixels above
MASK_FRACTION of Mitsuba's maximum), vkvol's RMSE against its own long run at four spp counts
with the log-log slope, and writes side-by-side PNGs (vkvol left, Mitsuba right).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

#: Pixels whose Mitsuba radiance is below this fraction of the image's maximum are left out of
#: the relative error: there relative noise, not the renderers, dominates.
MASK_FRACTION = 0.05


@dataclass(frozen=True)
class Scene:
    """A medium and how it is lit and seen; spacing is isotropic (world units per voxel)."""

    name: str
    values: np.ndarray            # u in [0, 1], [z, y, x]
    k: float                      # sigma_t = k u per voxel length
    albedo: float = 0.8
    g: float = 0.3
    bounces: int = 3
    spacing: float = 0.05
    origin: tuple = (0.0, 0.0, 0.0)
    toward_light: tuple = (-0.4, 0.6, 0.7)
    irradiance: float = 8.0
    view_from: tuple = (0.5, -0.7, 0.5)   # camera direction from the box centre
    up: tuple = (0.0, 0.0, 1.0)
    extra: dict = field(default_factory=dict)

    @property
    def n(self) -> np.ndarray:
        return np.array(self.values.shape[::-1])  # x, y, z

    @property
    def box(self) -> tuple[np.ndarray, np.ndarray]:
        lo = np.asarray(self.origin, float)
        return lo, lo + self.spacing * (self.n - 1)

    def camera(self):
        """(eye, target, up, ortho height): the box's bounding sphere fills the frame."""
        lo, hi = self.box
        centre = (lo + hi) / 2
        radius = np.linalg.norm(hi - lo) / 2
        d = np.asarray(self.view_from, float)
        d /= np.linalg.norm(d)
        return centre + 4 * radius * d, centre, np.asarray(self.up, float), 2.05 * radius


def _smooth(noise: np.ndarray, sigma: float) -> np.ndarray:
    """Gaussian blur by FFT (periodic; the envelope hides the wrap-around)."""
    freqs = [np.fft.fftfreq(s) for s in noise.shape]
    fz, fy, fx = np.meshgrid(*freqs, indexing="ij")
    kernel = np.exp(-2 * (np.pi * sigma) ** 2 * (fx ** 2 + fy ** 2 + fz ** 2))
    return np.real(np.fft.ifftn(np.fft.fftn(noise) * kernel))


def smoke_cloud(n: int = 40, seed: int = 3) -> np.ndarray:
    """A smoke-like cloud in [0, 1]: smooth noise under a round envelope, zero within 2 voxels
    of every face (so Mitsuba's half voxel outside the voxel centres is empty either way)."""
    rng = np.random.default_rng(seed)
    noise = _smooth(rng.standard_normal((n, n, n)), n / 14)
    noise += 0.5 * _smooth(rng.standard_normal((n, n, n)), n / 25)
    noise /= noise.std()
    i = (np.arange(n) - (n - 1) / 2) / ((n - 1) / 2)
    z, y, x = np.meshgrid(i, i, i, indexing="ij")
    r = np.sqrt(x * x + y * y + z * z)
    envelope = np.clip((0.95 - r) / 0.3, 0, 1)
    u = np.clip(0.6 * noise - 0.1, 0, 1) * envelope
    face = np.minimum.reduce(np.meshgrid(*[np.minimum(np.arange(n), n - 1 - np.arange(n))] * 3, indexing="ij"))
    u[face < 2] = 0
    return u.astype(np.float32)


def scenes(size: int = 40) -> list[Scene]:
    import vkvol
    ml = vkvol.phantom("marschner-lobb", size).data.astype(np.float32)
    return [Scene("cloud", smoke_cloud(size), k=0.8),
            Scene("marschner-lobb", np.clip(ml, 0, 1), k=0.3, g=-0.3, bounces=2,
                  toward_light=(0.6, 0.3, 0.75), view_from=(-0.3, -0.8, 0.45))]


def vkvol_tf(k: float, points: int = 256):
    """Opacity 1 - exp(-k u) on a fine grid of u (vkvol's TF table is 256 wide and linear in
    between), white colour (the albedo comes from --albedo)."""
    from vkvol import TransferFunction
    u = np.linspace(0, 1, points)
    return TransferFunction([[0, 1, 1, 1], [1, 1, 1, 1]], np.stack([u, 1 - np.exp(-k * u)], axis=1))


def render_vkvol(renderer, sc: Scene, size: int, spp: int, seed: int = 1) -> np.ndarray:
    from vkvol import Camera, Light, Volume
    eye, target, up, height = sc.camera()
    cam = Camera(position=tuple(eye), target=tuple(target), up=tuple(up), ortho_height=height)
    vol = Volume(sc.values, spacing=(sc.spacing,) * 3, origin=sc.origin, name=sc.name)
    r = renderer.render(vol, cam, size=(size, size), mode="pathtrace", spp=spp, bounces=sc.bounces,
                        albedo=(sc.albedo,) * 3, phase=sc.g, tf=vkvol_tf(sc.k), value_range=(0, 1),
                        lights=[Light("directional", vector=sc.toward_light, intensity=sc.irradiance)],
                        seed=seed)
    return np.asarray(r.rgba[..., :3], np.float64)


def mitsuba_scene(sc: Scene, size: int, spp: int, seed: int = 0):
    import mitsuba as mi
    if mi.variant() is None:
        mi.set_variant("scalar_rgb")
    T = mi.ScalarTransform4f
    eye, target, up, height = sc.camera()
    lo, hi = sc.box
    half = 0.5 * sc.spacing
    grid_lo, grid_hi = lo - half, hi + half  # voxel centres at (i + 0.5) / n of this box
    sigma = (sc.k * sc.values / sc.spacing).astype(np.float32)[..., None]  # per world unit
    toward = np.asarray(sc.toward_light, float)
    toward /= np.linalg.norm(toward)
    return mi.load_dict({
        "type": "scene",
        "integrator": {"type": "volpath", "max_depth": sc.bounces + 2},
        "sensor": {
            "type": "orthographic",
            "to_world": T().look_at(origin=list(eye), target=list(target), up=list(up))
                        @ T().scale([height / 2, height / 2, 1]),
            "film": {"type": "hdrfilm", "width": size, "height": size, "rfilter": {"type": "box"},
                     "pixel_format": "rgb"},
            "sampler": {"type": "independent", "sample_count": spp, "seed": seed},
        },
        "light": {"type": "directional", "direction": list(-toward),
                  "irradiance": {"type": "rgb", "value": [sc.irradiance] * 3}},
        "medium": {
            "type": "heterogeneous", "id": "medium",
            "sigma_t": {"type": "gridvolume", "grid": mi.VolumeGrid(sigma), "filter_type": "trilinear",
                        "to_world": T().translate(list(grid_lo)) @ T().scale(list(grid_hi - grid_lo))},
            "albedo": sc.albedo,
            "phase": {"type": "hg", "g": sc.g},
        },
        "box": {"type": "cube", "bsdf": {"type": "null"}, "interior": {"type": "ref", "id": "medium"},
                "to_world": T().translate(list((lo + hi) / 2)) @ T().scale(list((hi - lo) / 2))},
    })


def render_mitsuba(sc: Scene, size: int, spp: int, seed: int = 0) -> np.ndarray:
    import mitsuba as mi
    scene = mitsuba_scene(sc, size, spp, seed)
    return np.asarray(mi.render(scene, spp=spp, seed=seed), np.float64)[..., :3]


def mean_relative_error(img: np.ndarray, ref: np.ndarray, fraction: float = MASK_FRACTION) -> float:
    """Mean over pixels of |img - ref| / ref (luminance-free: channel mean), where ref exceeds
    ``fraction`` of its maximum."""
    a, b = img.mean(axis=-1), ref.mean(axis=-1)
    mask = b > fraction * b.max()
    return float(np.mean(np.abs(a[mask] - b[mask]) / b[mask]))


def rmse_slope(renderer, sc: Scene, size: int, counts=(16, 64, 256, 1024), reference_spp: int = 8192):
    """vkvol's RMSE against its own long run at each count, and the log-log slope."""
    ref = render_vkvol(renderer, sc, size, reference_spp, seed=99)
    errors = [float(np.sqrt(np.mean((render_vkvol(renderer, sc, size, n, seed=1000 + n) - ref) ** 2)))
              for n in counts]
    return errors, float(np.polyfit(np.log(counts), np.log(errors), 1)[0])


def side_by_side(left: np.ndarray, right: np.ndarray, scale: int = 4, gap: int = 2) -> np.ndarray:
    """Both images tone-mapped alike (x / (1 + x), then gamma 2.2), enlarged, as one RGBA
    float image in [0, 1] with a white gap between them."""
    def tone(x):
        return np.clip(x / (1 + x), 0, 1) ** (1 / 2.2)
    h, w, _ = left.shape
    out = np.ones((h, 2 * w + gap, 4), np.float32)
    out[:, :w, :3], out[:, w + gap:, :3] = tone(left), tone(right)
    return np.repeat(np.repeat(out, scale, axis=0), scale, axis=1)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--voxels", type=int, default=40, help="voxels per axis of both volumes")
    ap.add_argument("--size", type=int, default=48, help="image pixels per side")
    ap.add_argument("--spp", type=int, default=65536, help="vkvol samples per pixel")
    ap.add_argument("--mitsuba-spp", type=int, default=65536)
    ap.add_argument("--slope", action="store_true", help="also measure vkvol's RMSE slope (cloud)")
    ap.add_argument("--images", type=Path, help="folder for mitsuba-<scene>.png")
    ap.add_argument("--json", type=Path)
    args = ap.parse_args(argv)
    try:
        import mitsuba  # noqa: F401
    except ImportError:
        print("mitsuba_compare: the mitsuba package is not installed (pip install mitsuba)", file=sys.stderr)
        return 2
    import vkvol
    from vkvol.util.imageio import write_image
    report = {"voxels": args.voxels, "size": args.size, "spp": args.spp, "mitsuba_spp": args.mitsuba_spp, "scenes": {}}
    with vkvol.Renderer() as renderer:
        for sc in scenes(args.voxels):
            t0 = time.perf_counter()
            ours = render_vkvol(renderer, sc, args.size, args.spp)
            t1 = time.perf_counter()
            theirs = render_mitsuba(sc, args.size, args.mitsuba_spp)
            t2 = time.perf_counter()
            mre = mean_relative_error(ours, theirs)
            row = {"mean_relative_error": mre, "vkvol_s": t1 - t0, "mitsuba_s": t2 - t1,
                   "mean_ratio": float(ours.mean() / theirs.mean())}
            if args.slope and sc.name == "cloud":
                row["rmse"], row["rmse_slope"] = rmse_slope(renderer, sc, args.size)
            report["scenes"][sc.name] = row
            print(f"{sc.name}: mean relative error {100 * mre:.2f} %, mean ratio {row['mean_ratio']:.4f}, "
                  f"vkvol {t1 - t0:.1f} s, mitsuba {t2 - t1:.1f} s"
                  + (f", rmse {row['rmse']} slope {row['rmse_slope']:.3f}" if "rmse" in row else ""))
            if args.images:
                args.images.mkdir(parents=True, exist_ok=True)
                write_image(args.images / f"mitsuba-{sc.name}.png", side_by_side(ours, theirs))
    if args.json:
        args.json.write_text(json.dumps(report, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
