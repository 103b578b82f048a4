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
from vkvol.envmap import load_environment
from vkvol.errors import VkvolError
from vkvol.settings import Environment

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


def test_white_furnace(renderer):
    rng = np.random.default_rng(1)
    cloud = Volume(rng.random((24, 24, 24)).astype(np.float32))
    r = renderer.render(cloud, vkvol.default_camera(cloud), size=(24, 24), mode="pathtrace", spp=8, bounces=1000,
                        albedo=(1, 1, 1), tf=TransferFunction([[0, 1, 1, 1], [1, 1, 1, 1]], [[0, 0], [1, 0.6]]),
                        value_range=(0, 1), lights=[], env=_white())
    np.testing.assert_allclose(r.rgba[..., :3], 1.0, rtol=1e-5)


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
    from vkvol.envmap import CubeMap, face_directions
    sky = CubeMap(np.repeat((face_directions(16)[..., 1:2] > 0).astype(np.float32), 3, axis=-1))
    env = Environment(sky, up=(0, 0, 1))
    kw = dict(size=(32, 32), mode="pathtrace", spp=64, bounces=1, albedo=(1, 1, 1), tf=_flat_tf(0.01),
              value_range=(0, 1), lights=[], env=env)
    iso = renderer.render(_slab(), CAMERA, phase=0.0, **kw).rgba[..., 0].mean()
    for g in (0.6, -0.6):
        ratio = renderer.render(_slab(), CAMERA, phase=g, **kw).rgba[..., 0].mean() / iso
        # thin: the way out lets ~0.9 through whichever way it goes up, so the ratio is ~P_up / 0.5
        assert abs(ratio / (_hg_up_fraction(g) / 0.5) - 1) < 0.15, (g, ratio)
