"""The volumetric path tracer (--mode pathtrace) against closed forms.

- A pure absorber (albedo 0) in front of a white environment: a camera ray gets through with
  probability T = (1 - a)^L, so the mean pixel is T.
- Single scattering (bounces 0) in a homogeneous slab lit from straight above, seen from straight
  above: L = albedo E p(cos = -1) (1 - exp(-2 sigma D)) / 2, the integral over depth t of
  sigma exp(-sigma t) (to the collision) times exp(-sigma t) (back up to the light).
- A white furnace: albedo 1 inside a uniform white environment, no lights: every path ends in the
  environment with its throughput unchanged, so every pixel is exactly 1 whatever the medium.
- The error against a long run falls as spp^-1/2.
Statistical tests compare means over many pixels, with bounds of 4 standard errors or more.
"""

from __future__ import annotations

import numpy as np
import pytest

import vkvol
from vkvol import Camera, Light, RenderSettings, TransferFunction, Volume
from vkvol.lighting.envload import load_environment
from vkvol.errors import VkvolError
from vkvol.scene.settings import Environment

CAMERA = Camera(position=(16, 16, 300), target=(16, 16, 0), up=(0, 1, 0), ortho_height=20)


def _slab(depth: int = 17) -> Volume:
    return Volume(np.full((depth, 33, 33), 0.5, np.float32))  # index thickness depth - 1


def _flat_tf(a: float) -> TransferFunction:
    return TransferFunction([[0, 1, 1, 1], [1, 1, 1, 1]], [[0, a], [1, a]])


def _white(background=True) -> Environment:
    return Environment(load_environment("white", 16), background=background)


def test_absorber_transmittance(renderer):
    a, depth = 0.05, 17
    r = renderer.render(_slab(depth), CAMERA, size=(32, 32), mode="pathtrace", spp=64, bounces=0,
                        albedo=(0, 0, 0), tf=_flat_tf(a), value_range=(0, 1), lights=[], env=_white())
    expected = (1 - a) ** (depth - 1)
    got = r.rgba[..., 0]
    stderr = np.sqrt(expected * (1 - expected) / got.size / 64)
    assert abs(got.mean() - expected) < 5 * stderr
    assert (r.rgba[..., 3] == 1).all()  # the environment behind makes every pixel opaque
    # without the environment behind, alpha is the fraction of camera rays that collided
    r = renderer.render(_slab(depth), CAMERA, size=(32, 32), mode="pathtrace", spp=64, bounces=0,
                        albedo=(0, 0, 0), tf=_flat_tf(a), value_range=(0, 1), lights=[], env=_white(False))
    assert abs(r.rgba[..., 3].mean() - (1 - expected)) < 5 * stderr
    assert (r.rgba[..., :3] == 0).all()


@pytest.mark.parametrize("g", [0.0, -0.4, 0.6])
def test_single_scattering_of_a_slab(renderer, g):
    a, depth, albedo = 0.08, 17, 0.7
    sigma = -np.log(1 - a)
    r = renderer.render(_slab(depth), CAMERA, size=(32, 32), mode="pathtrace", spp=128, bounces=0,
                        albedo=(albedo,) * 3, tf=_flat_tf(a), value_range=(0, 1), phase=g,
                        lights=[Light("directional", vector=(0, 0, 1))])
    phase = (1 - g * g) / (4 * np.pi * (1 + g * g + 2 * g) ** 1.5)  # cos t = -1: straight back
    expected = albedo * phase * (1 - np.exp(-2 * sigma * (depth - 1))) / 2
    got = r.rgba[..., 0].mean()
    # per sample: a collision (probability 1 - T) scores albedo E p T(t) <= albedo E p
    bound = 5 * albedo * phase / np.sqrt(r.rgba[..., 0].size * 128)
    assert abs(got - expected) < bound, (got, expected)


def _furnace(renderer, spp: int, **kw) -> np.ndarray:
    rng = np.random.default_rng(1)
    cloud = Volume(rng.random((24, 24, 24)).astype(np.float32))
    return renderer.render(cloud, vkvol.default_camera(cloud), size=(24, 24), mode="pathtrace", spp=spp,
                           bounces=1000, albedo=(1, 1, 1), value_range=(0, 1), lights=[], env=_white(),
                           tf=TransferFunction([[0, 1, 1, 1], [1, 1, 1, 1]], [[0, 0], [1, 0.6]]), **kw).rgba


def test_white_furnace(renderer):
    """Phase-sampled escapes only: every path ends in the environment with its throughput
    unchanged, so every pixel is exactly 1."""
    np.testing.assert_allclose(_furnace(renderer, 8, env_sampling="phase")[..., :3], 1.0, rtol=1e-5)


@pytest.mark.parametrize("g", [0.0, 0.7])
def test_white_furnace_with_environment_sampling(renderer, g):
    """With environment next-event estimation the furnace is 1 in expectation only (each
    collision scores a ratio-tracked transmittance): the MIS weights of the two strategies must
    add up to 1 for every direction, or the mean leaves 1. Mean over the pixels within 5
    standard errors, and the noise is there (so the test would see a path that skips NEE)."""
    img = _furnace(renderer, 16, phase=g)[..., 0]
    stderr = img.std() / np.sqrt(img.size)
    assert 0 < stderr < 0.01
    assert abs(img.mean() - 1.0) < 5 * stderr, (img.mean(), stderr)


def test_error_falls_as_inverse_square_root(renderer):
    v = vkvol.phantom("marschner-lobb", 32)
    kw = dict(size=(32, 32), mode="pathtrace", bounces=4, tf=_flat_tf(0.0).preset("iso-like"),
              lights=[Light("directional", vector=(1, 0.5, 1))], seed=7)
    reference = renderer.render(v, spp=2048, **kw).rgba[..., :3]
    errors = []
    counts = (8, 32, 128)
    for spp in counts:
        img = renderer.render(v, spp=spp, **{**kw, "seed": 100 + spp}).rgba[..., :3]
        errors.append(np.sqrt(np.mean((img - reference) ** 2)))
    slope = np.polyfit(np.log(counts), np.log(errors), 1)[0]
    assert -0.65 < slope < -0.4, (errors, slope)


def test_progressive_batches_add_up_to_the_whole(renderer):
    v = vkvol.phantom("sphere", 24)
    kw = dict(size=(24, 24), spp=12, lights=[Light("directional", vector=(1, 0, 1))])
    whole = renderer.render(v, mode="pathtrace", **kw).rgba
    steps = list(renderer.render_progressive(v, every=5, **kw))
    assert [s.metadata["vkvol:spp"] for s in steps] == ["5", "10", "12"]
    np.testing.assert_allclose(steps[-1].rgba, whole, rtol=1e-5, atol=1e-7)
    assert not np.allclose(steps[0].rgba, whole)


@pytest.mark.parametrize("options, words", [
    ({"mode": "pathtrace", "spp": 0}, "spp must be an integer from 1 to"),
    ({"mode": "pathtrace", "bounces": -1}, "bounces must be an integer from 0 to"),
    ({"mode": "pathtrace", "albedo": (2, 0, 0)}, "albedo must be three numbers from 0 to 1"),
    ({"mode": "pathtrace", "aov": True}, "the path tracer writes no AOVs"),
    ({"mode": "pathtrace", "shadows": "rays"}, "shadows need a shaded render mode"),
])
def test_bad_path_settings(options, words):
    with pytest.raises(VkvolError, match=words):
        RenderSettings.build(**options)


def _hg_up_fraction(g: float) -> float:
    """P(cos t < 0) for a Henyey-Greenstein direction about the propagation: its CDF at 0."""
    if g == 0:
        return 0.5
    return (1 - g * g) / (2 * g) * (1 / np.sqrt(1 + g * g) - 1 / (1 + g))


def test_scattered_directions_follow_the_phase_function(renderer):
    """A thin medium seen from above in an environment white above the horizon, black below: a
    path that scatters once and leaves shows white when the phase function sent it back up, which
    it does with the HG probability P(cos t < 0). g > 0 scatters forward (down, into the black)."""
    from vkvol.lighting.envmap import CubeMap, face_directions
    sky = CubeMap(np.repeat((face_directions(16)[..., 1:2] > 0).astype(np.float32), 3, axis=-1))
    env = Environment(sky, up=(0, 0, 1))
    kw = dict(size=(32, 32), mode="pathtrace", spp=64, bounces=1, albedo=(1, 1, 1), tf=_flat_tf(0.01),
              value_range=(0, 1), lights=[], env=env)
    iso = renderer.render(_slab(), CAMERA, phase=0.0, **kw).rgba[..., 0].mean()
    for g in (0.6, -0.6):
        ratio = renderer.render(_slab(), CAMERA, phase=g, **kw).rgba[..., 0].mean() / iso
        # thin: the way out lets ~0.9 through whichever way it goes up, so the ratio is ~P_up / 0.5
        assert abs(ratio / (_hg_up_fraction(g) / 0.5) - 1) < 0.15, (g, ratio)


# --- the environment as a light: a small bright patch ----------------------------------------

PATCH_N = 32                       # cube face size
PATCH_ROWS, PATCH_COLS = slice(15, 17), slice(24, 26)   # 2x2 texels of the +Y face, ~35 degrees off its centre
PATCH_RADIANCE = 400.0
PATCH_CAMERA = Camera(position=(32, 32, 300), target=(32, 32, 0), up=(0, 1, 0), ortho_height=16)


def _patch_env() -> Environment:
    from vkvol.lighting.envmap import CubeMap
    faces = np.zeros((6, PATCH_N, PATCH_N, 3), np.float32)
    faces[2, PATCH_ROWS, PATCH_COLS] = PATCH_RADIANCE
    return Environment(CubeMap(faces), up=(0, 0, 1))  # environment +y is world +z: the patch is overhead


def _patch_single_scattering(albedo: float, sigma: float, depth: float, g: float, sub: int = 16) -> float:
    """Single scattering toward a camera looking straight down onto a slab of thickness depth,
    lit by the patch: the integral over directions w (toward the patch, mu = w.z) of
    albedo L(w) p(-mu) mu / (1 + mu) (1 - exp(-sigma depth (1 + mu) / mu)), the depth integral of
    sigma exp(-sigma t) (to the collision) exp(-sigma t / mu) (out toward w) done in closed form.
    L is the cube's bilinear radiance (CubeMap.sample; the patch is far from the face's edges),
    integrated on a grid of sub x sub points per texel over the patch and a texel around it,
    each point's solid angle dA / r^3 on the face plane."""
    from vkvol.lighting.envmap import CubeMap
    from vkvol.util.math3d import world_to_env
    env = _patch_env()
    cube: CubeMap = env.cube
    n = PATCH_N
    cols = np.arange((PATCH_COLS.start - 1) * sub, (PATCH_COLS.stop + 1) * sub) + 0.5
    rows = np.arange((PATCH_ROWS.start - 1) * sub, (PATCH_ROWS.stop + 1) * sub) + 0.5
    sc = -1 + 2 * cols / (n * sub)
    tc = -1 + 2 * rows / (n * sub)
    sc, tc = np.meshgrid(sc, tc)
    d_env = np.stack([sc, np.ones_like(sc), tc], axis=-1)  # +Y face: sc = +x, tc = +z
    r = np.linalg.norm(d_env, axis=-1)
    d_env /= r[..., None]
    d_omega = (2.0 / (n * sub)) ** 2 / r ** 3
    radiance = cube.sample(d_env)[..., 0].astype(np.float64)
    mu = (d_env @ world_to_env(env.up, env.rotate))[..., 2]  # world z of each direction
    phase = (1 - g * g) / (4 * np.pi * (1 + g * g + 2 * g * mu) ** 1.5)  # cos t = -mu
    depth_term = mu / (1 + mu) * (1 - np.exp(-sigma * depth * (1 + mu) / mu))
    return float(np.sum(albedo * radiance * phase * depth_term * d_omega))


@pytest.mark.parametrize("g", [0.0, 0.5])
def test_single_scattering_from_a_small_environment_lamp(renderer, g):
    """A thin slab under an environment that is black but for a small bright patch overhead,
    single scattering only (bounces 0), seen from straight above: the mean pixel is the closed
    form of _patch_single_scattering, within 5 standard errors (of the pixels' means), with
    environment sampling and with phase-sampled directions alone; environment sampling has far
    less noise at the same samples per pixel (2.4-4.2x less spread of the pixels here)."""
    a, depth, albedo = 0.15, 9, 0.8
    sigma = -np.log(1 - a)
    expected = _patch_single_scattering(albedo, sigma, depth - 1, g)
    vol = Volume(np.full((depth, 65, 65), 0.5, np.float32))
    kw = dict(size=(32, 32), mode="pathtrace", spp=64, bounces=0, albedo=(albedo,) * 3, tf=_flat_tf(a),
              value_range=(0, 1), phase=g, lights=[], env=_patch_env())
    spread = {}
    for sampling in ("mis", "phase"):
        img = renderer.render(vol, PATCH_CAMERA, env_sampling=sampling, **kw).rgba[..., 0]
        stderr = img.std() / np.sqrt(img.size)
        assert abs(img.mean() - expected) < 5 * stderr, (sampling, img.mean(), expected, stderr)
        spread[sampling] = img.std()
    # measured: 4.2x (g 0) and 2.4x (g 0.5) less; the collision itself stays random
    assert 0 < spread["mis"] < spread["phase"] / 2, spread


def test_environment_sampling_table_is_a_density():
    """vkvol.lighting.envsample's table (what the shader reads): its density integrates to 1 over the
    sphere (a grid of 4x4 points per texel, each point's solid angle dA / r^3: the density is
    P(texel) r^3 / A inside a texel, so the sum is exact up to rounding), and the directions it
    draws fall on each face as often as the face's share of luminance x solid angle (5 standard
    errors)."""
    from vkvol.lighting import envsample
    from vkvol.lighting.envmap import FACE_AXES, direction_to_face_st
    cube = load_environment("sky", 16)
    n, sub = cube.size, 4
    table = envsample.sampling_table(cube)
    c = -1 + 2 * (np.arange(n * sub) + 0.5) / (n * sub)
    sc, tc = np.meshgrid(c, c)
    total = 0.0
    for face in range(6):
        d = FACE_AXES[face, 0] + sc[..., None] * FACE_AXES[face, 1] + tc[..., None] * FACE_AXES[face, 2]
        r = np.linalg.norm(d, axis=-1)
        total += np.sum(envsample.pdf(table, n, d / r[..., None]) * (2 / (n * sub)) ** 2 / r ** 3)
    assert abs(total - 1) < 1e-5, total
    u = np.random.default_rng(3).random((20000, 4))
    face = direction_to_face_st(envsample.sample(table, n, u))[0]
    share = envsample.texel_weights(cube).sum(axis=(1, 2)) / envsample.texel_weights(cube).sum()
    got = np.bincount(face, minlength=6) / len(u)
    assert np.all(np.abs(got - share) < 5 * np.sqrt(share * (1 - share) / len(u)) + 1e-9), (got, share)


# --- a majorant per brick ----------------------------------------------------------------------

def test_brick_majorants_bound_the_extinction():
    """vkvol.lighting.majorants: each brick's majorant is at least the extinction of the TF (linear
    between its rows) anywhere in the brick's u range (a dense numpy check), and no more than
    the largest row the range touches allows; an empty range of the TF gives 0."""
    from vkvol.lighting.majorants import brick_majorants
    rng = np.random.default_rng(0)
    alpha = np.where(np.arange(256) < 100, 0.0, rng.random(256) * 0.9)
    ranges = np.sort(rng.random((64, 2)) * 1.2 - 0.1, axis=1)
    maj = brick_majorants(ranges, 1.0, 0.0, alpha, 0.999)
    for (lo, hi), m in zip(ranges, maj):
        u = np.clip(np.linspace(lo, hi, 2001), 0, 1)
        sigma = -np.log1p(-np.interp(u * 255, np.arange(256), alpha))
        assert sigma.max() <= m * (1 + 1e-6)
        j0, j1 = int(np.floor(np.clip(lo, 0, 1) * 255)), int(np.ceil(np.clip(hi, 0, 1) * 255))
        assert m <= -np.log1p(-alpha[max(j0 - 1, 0):j1 + 2].max()) * 1.001 + 1e-9
    assert brick_majorants(np.array([[0.0, 0.3]]), 1.0, 0.0, alpha, 0.999)[0] == 0.0


def test_brick_majorants_keep_the_mean_image(renderer):
    """Delta and ratio tracking brick by brick (skip_empty, the default) and against the TF's one
    majorant (skip_empty=False) are two unbiased estimators of the same image: on the
    Marschner-Lobb field with a sparse TF, a light and the sky, every 8x8 block's mean of the
    difference is within 5 standard errors of 0 (the standard error from the pixels'
    differences)."""
    v = vkvol.phantom("marschner-lobb", 32)
    kw = dict(size=(32, 32), mode="pathtrace", bounces=3, spp=64, tf=TransferFunction.preset("iso-like"),
              lights=[Light("directional", vector=(1, 0.5, 1))], env=Environment(load_environment("sky", 16)))
    bricks = renderer.render(v, seed=1, **kw).rgba[..., :3].sum(-1)
    one = renderer.render(v, seed=2, skip_empty=False, **kw).rgba[..., :3].sum(-1)
    diff = (bricks - one).reshape(4, 8, 4, 8).transpose(0, 2, 1, 3).reshape(16, 64)
    stderr = diff.std(axis=1) / np.sqrt(64)
    assert np.all(np.abs(diff.mean(axis=1)) <= 5 * stderr + 1e-7), (diff.mean(axis=1), stderr)
    assert bricks.mean() > 0.05
