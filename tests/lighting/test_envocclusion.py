"""Environment occlusion (--shadows rays|volume with --env) against a closed form.

An infinite slab of vertical optical depth tau above an opaque floor under a uniform white
environment: every direction w of the floor's upper hemisphere crosses the slab over a path of
optical depth tau / cos(w), so the floor's irradiance is

    E = integral over the hemisphere of exp(-tau / mu) mu dw = 2 pi E3(tau)

(E3 the exponential integral), against pi without the slab: the floor's diffuse environment
term is the unoccluded one times 2 E3(tau). The shading is diffuse environment light only
(ka = ks = 0, no lights), so a floor pixel's ratio to the render without shadows is that factor.

The scene: a floor (data -1, an opaque iso surface at -0.5, below the TF's window so the view
rays see only the iso surface) and a slab of u = 0.5 six voxels thick, 128 voxels wide; the TF's
extinction is K u per voxel, so the slab's optical depth is K * 0.5 * 6 (trilinear
interpolation keeps the value's integral). The camera looks down from inside the one-voxel gap
between them, so its rays never cross the slab. At 128 voxels wide a direction leaves through
the top of the slab, not a side, down to cos = 0.13, below every direction the shader takes.
"""

from __future__ import annotations

import numpy as np
import pytest

from vkvol import Camera, Iso, RenderSettings, Shading, TransferFunction, Volume
from vkvol.lighting.envload import load_environment
from vkvol.frame.facts import VolumeFacts
from vkvol.frame.pack import pack_frame
from vkvol.scene.settings import Environment
from vkvol.sources.upload import Upload
from vkvol.contract import layout

DIFFUSE = Shading(ka=0.0, kd=1.0, ks=0.0, two_sided=True)
CAMERA = Camera(position=(64, 64, 4.5), target=(64, 64, 0), up=(0, 1, 0), ortho_height=16)
WHITE = Environment(load_environment("white", 16))


def e3(tau: float) -> float:
    """E3(tau) = integral over mu in (0, 1] of mu exp(-tau / mu) d mu (Gauss-Legendre, 400 points;
    the integrand is smooth and vanishes with all its derivatives at 0)."""
    x, w = np.polynomial.legendre.leggauss(400)
    mu = (x + 1) / 2
    return float(np.sum(w / 2 * mu * np.exp(-tau / mu)))


def _tf(k: float) -> TransferFunction:
    u = np.linspace(0, 1, 101)
    return TransferFunction([[0, 1, 1, 1], [1, 1, 1, 1]], np.c_[u, 1 - np.exp(-k * u)])


def _scene(slab: bool) -> Volume:
    d = np.zeros((13, 128, 128), np.float32)
    d[0:4] = -1.0           # the floor, z 0..3; its iso surface (-0.5) at z = 3.5
    if slab:
        d[6:12] = 0.5       # 6 voxels: z 6..11, ramps to 0 at 5 and 12
    return Volume(d)


def _render(renderer, slab: bool, shadows: str, k: float) -> np.ndarray:
    return renderer.render(_scene(slab), CAMERA, size=(16, 16), tf=_tf(k), value_range=(0, 1), lights=[],
                           iso=[Iso(-0.5, color=(1, 1, 1), opacity=1.0)], shading=DIFFUSE, env=WHITE,
                           shadows=shadows, jitter=False).rgba[..., 0]


def test_e3_quadrature():
    """The reference itself: E3(0) = 1/2, and E3 by a crude Riemann sum agrees."""
    assert abs(e3(0.0) - 0.5) < 1e-12
    mu = (np.arange(200000) + 0.5) / 200000
    assert abs(e3(0.7) - np.mean(mu * np.exp(-0.7 / mu))) < 1e-8


@pytest.mark.parametrize("k", [0.085, 0.17, 0.34])
def test_slab_over_a_floor_rays(renderer, k):
    """--shadows rays: 16 cosine-weighted shadow rays per shaded sample. The floor's environment
    light over the render without shadows is 2 E3(tau) within 1 % (measured: 0.3 % and less, the
    16 directions' quadrature error)."""
    tau = k * 0.5 * 6
    ratio = _render(renderer, True, "rays", k) / _render(renderer, True, "none", k)
    assert np.abs(ratio / (2 * e3(tau)) - 1).max() < 1e-2, (ratio.mean(), 2 * e3(tau))


def test_nothing_to_occlude(renderer):
    """Without the slab the floor's light is the unoccluded one (a ratio of 1 to 1e-6), and
    without shadows environment occlusion is off (the ENV_OCCLUSION constant is 0)."""
    ratio = _render(renderer, False, "rays", 0.17) / _render(renderer, False, "none", 0.17)
    np.testing.assert_allclose(ratio, 1.0, atol=1e-6)
    vol = _scene(True)
    facts = VolumeFacts.of(vol, Upload.choose(vol.data, "auto", vol.value_range))
    for shadows, rays, volumes in (("none", 0, 0), ("rays", 16, 0), ("volume", 0, layout.MAX_ENV_VOLUMES)):
        s = RenderSettings.build(size=(8, 8), env=WHITE, shadows=shadows, lights=[])
        frame = pack_frame(s, facts, CAMERA)
        assert frame.constants[layout.spec_id("ENV_OCCLUSION")] == rays
        assert frame.constants[layout.spec_id("ENV_OCCLUSION_VOLUMES")] == volumes
        assert any(q.name == "env_light_volumes" for q in frame.passes) == (volumes > 0)
    s = RenderSettings.build(size=(8, 8), shadows="rays")  # no environment: nothing to occlude
    assert pack_frame(s, facts, CAMERA).constants[layout.spec_id("ENV_OCCLUSION")] == 0


@pytest.mark.parametrize("k", [0.085, 0.17, 0.34])
def test_slab_over_a_floor_light_volumes(renderer, k):
    """--shadows volume: 16 light volumes along a Fibonacci sphere about the environment's up,
    each weighted by the environment's light from its cell and the cosine to the normal. The
    floor's environment light over the render without shadows is 2 E3(tau) within 3 % (measured
    0.5-1.2 % high on average, 1.5 % at most; the 8
    directions over the floor's hemisphere are a midpoint rule in cos: 0.2-0.5 % low; the
    sweep's reads add the rest)."""
    tau = k * 0.5 * 6
    ratio = _render(renderer, True, "volume", k) / _render(renderer, True, "none", k)
    assert np.abs(ratio / (2 * e3(tau)) - 1).max() < 3e-2, (ratio.mean(), 2 * e3(tau))


def test_light_volumes_unoccluded_and_kept(renderer):
    """Without the slab the light volumes' floor is within 1 % of unoccluded (measured 0.994: a
    lookup toward a grazing direction still blends light voxels under the floor's own surface),
    and a second render of the same volume and TF sweeps nothing again."""
    vol = _scene(False)
    kw = dict(size=(16, 16), tf=_tf(0.17), value_range=(0, 1), lights=[], iso=[Iso(-0.5, color=(1, 1, 1), opacity=1.0)],
              shading=DIFFUSE, env=WHITE, jitter=False)
    ratio = renderer.render(vol, CAMERA, shadows="volume", **kw).rgba[..., 0] / \
        renderer.render(vol, CAMERA, shadows="none", **kw).rgba[..., 0]
    assert np.abs(ratio - 1).max() < 1e-2, ratio.mean()
    sweeps = renderer.light_volume_sweeps
    renderer.render(vol, CAMERA, shadows="volume", **kw)
    assert renderer.light_volume_sweeps == sweeps


def test_environment_volume_directions_weigh_the_light():
    """Each direction's weight is the environment's light from its cell: they add up to the
    integral of the luminance over the sphere (4 pi for the white environment), and under a sky
    that is black below the horizon the directions well below it weigh nothing."""
    from vkvol.lighting.envmap import CubeMap, face_directions
    from vkvol.frame.lights import env_volume_directions
    d = env_volume_directions(WHITE)
    assert d.shape == (layout.MAX_ENV_VOLUMES, 4)
    np.testing.assert_allclose(np.linalg.norm(d[:, :3], axis=1), 1.0, atol=1e-12)
    assert abs(d[:, 3].sum() - 4 * np.pi) < 1e-3
    sky = CubeMap(np.repeat((face_directions(16)[..., 1:2] > 0).astype(np.float32), 3, axis=-1))
    d = env_volume_directions(Environment(sky, up=(0, 0, 1)))
    below = d[:, 2] < -0.6  # cells are about 30 degrees across: those nearer the horizon straddle it
    assert below.any() and np.all(d[below, 3] == 0) and np.all(d[d[:, 2] > 0.0, 3] > 0)
