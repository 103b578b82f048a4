"""Environment lighting on the GPU: cube-map orientation through the shader's samplerCube,
irradiance normalization (kd means the same as for lights), and the mirror direction
reflect(-v, n). Validation layer on."""

from __future__ import annotations

import numpy as np
import pytest

import vkvol
import vkvol.lighting.envload
from vkvol.lighting.envmap import CubeMap, face_directions, latlong_directions, latlong_to_cube
from vkvol.scene.settings import Environment
from vkvol.classify.transfer import TransferFunction
from vkvol.scene.objects import Camera, Iso, Shading

EMPTY = vkvol.TransferFunction.from_points([(0, 0, 0, 0), (1, 0, 0, 0)], [(0, 0), (1, 0)])


def _cube_from(fn, n=16) -> CubeMap:
    d = face_directions(n)
    return CubeMap(np.asarray(fn(d), np.float32))


def _env_background(renderer, env, direction, up):
    """The colour the shader's reflection samplerCube returns along a world direction: an empty
    volume, the environment as background, the centre pixel looking along ``direction``."""
    vol = vkvol.Volume(np.zeros((4, 4, 4), np.float32))
    c = vol.center
    cam = Camera(position=tuple(c), target=tuple(c + np.asarray(direction)), up=up, fov=10.0)
    res = renderer.render(vol, cam, EMPTY, size=(3, 3), gradient="central", env=env, value_range=(0, 1),
                          lights=[])
    return res.rgba[1, 1, :3]


@pytest.mark.parametrize("axis,expected", [((1, 0, 0), "red"), ((-1, 0, 0), "none"), ((0, 1, 0), "green"),
                                           ((0, 0, -1), "blue"), ((0, 0, 1), "none"), ((0, -1, 0), "none")])
def test_latlong_colour_reaches_the_shader_along_its_axis(renderer, axis, expected):
    """A lat-long image red near +x, green near +y and blue near -z (env space, +y up), converted
    to a cube map and looked up by the shader along each world axis (environment up = world +y,
    so world and environment axes coincide): each colour comes back along its own axis only,
    whatever the camera's own up vector."""
    w, h = 256, 128
    d = latlong_directions(w, h)
    img = np.zeros((h, w, 3), np.float32)
    img[..., 0] = d[..., 0] > 0.9
    img[..., 1] = d[..., 1] > 0.9
    img[..., 2] = d[..., 2] < -0.9
    env = Environment(latlong_to_cube(img, 32), background=True, up=(0.0, 1.0, 0.0))
    cam_up = (0.0, 1.0, 0.0) if axis[1] == 0 else (0.0, 0.0, 1.0)
    rgb = _env_background(renderer, env, axis, cam_up)
    names = {"red": 0, "green": 1, "blue": 2}
    if expected == "none":
        assert rgb.max() < 0.05, rgb
    else:
        k = names[expected]
        assert rgb[k] > 0.9 and np.delete(rgb, k).max() < 0.05, rgb


def _plane(renderer, normal, camera_dir, env, shading, color=(0.6, 0.4, 0.2)):
    """An iso plane through the centre of a ramp volume whose renderer normal (-grad) is
    ``normal``, seen orthographically from ``camera_dir`` (unit, from the plane toward the eye),
    lit by ``env`` alone. Returns the centre pixel's RGB."""
    n = np.asarray(normal, float) / np.linalg.norm(normal)
    z, y, x = np.mgrid[0:24, 0:24, 0:24].astype(np.float64)
    data = -(n[0] * x + n[1] * y + n[2] * z)
    vol = vkvol.Volume(data.astype(np.float32))
    c = vol.center
    iso = float(-(n @ c))
    v = np.asarray(camera_dir, float) / np.linalg.norm(camera_dir)
    up = (0.0, 1.0, 0.0) if abs(v[1]) < 0.9 else (1.0, 0.0, 0.0)
    cam = Camera(position=tuple(c + 60 * v), target=tuple(c), up=up, ortho_height=3.0)
    res = renderer.render(vol, cam, TransferFunction.preset("grayscale"), size=(5, 5), mode="iso", iso=[Iso(iso, color=color)],
                          gradient="central", lights=[], env=env, shading=shading, jitter=False)
    return res.rgba[2, 2, :3], cam


def test_constant_environment_lights_like_kd_plus_ks(renderer):
    """A constant environment L = 1 has irradiance pi everywhere; shaded as kd*Md*E/pi +
    ks*Ms*L(r) with lights off, a surface of colour Md shows kd*Md + ks, to 1e-3, whatever its
    orientation."""
    env = Environment(_cube_from(lambda d: np.ones(d.shape)), up=(0.0, 1.0, 0.0))
    sh = Shading(kd=0.7, ks=0.2)
    m = np.array([0.6, 0.4, 0.2])
    for normal in ((1, 0, 0), (0, 1, 0), (0.3, -0.5, 0.8)):
        rgb, _ = _plane(renderer, normal, normal, env, sh)
        np.testing.assert_allclose(rgb, 0.7 * m + 0.2, atol=1e-3)


def test_upper_hemisphere_irradiance(renderer):
    """L = 1 over the upper hemisphere (+y) only: E(+y) = pi, E(-y) = 0 and E(horizontal) = pi/2,
    for the default exact irradiance (within 6e-4, tests/lighting/test_envirr.py) and exactly for the
    order-2 SH approximation too (the hemisphere has no l = 2 part), so with kd = 1, ks = 0 and a
    white surface the shader returns 1, 0 and 0.5, to 1e-2 (32^2 irradiance map)."""
    env = Environment(_cube_from(lambda d: (d[..., 1:2] > 0) * np.ones(d.shape)), up=(0.0, 1.0, 0.0))
    sh = Shading(kd=1.0, ks=0.0)
    white = (1.0, 1.0, 1.0)
    up, _ = _plane(renderer, (0, 1, 0), (0, 1, 0), env, sh, white)
    down, _ = _plane(renderer, (0, -1, 0), (0, -1, 0), env, sh, white)
    side, _ = _plane(renderer, (1, 0, 0), (1, 0, 0), env, sh, white)
    np.testing.assert_allclose(up, 1.0, atol=1e-2)
    np.testing.assert_allclose(down, 0.0, atol=1e-2)
    np.testing.assert_allclose(side, 0.5, atol=1e-2)


@pytest.mark.parametrize("elevation,expected", [(+0.3, 0.0), (-0.3, 1.0)])
def test_mirror_reflects_reflect_minus_v(renderer, elevation, expected):
    """A mirror-like vertical plane (kd = 0, ks = 1) facing +x, seen from slightly above
    (v.y > 0) or below, in an environment bright (L = 1) over the upper hemisphere only. The mirror
    direction reflect(-v, n) = 2(n.v)n - v points down when the eye is above, so the mirror shows
    the dark lower half (0), and up when the eye is below (1). Passing v instead of -v would give
    the opposite of both."""
    env = Environment(_cube_from(lambda d: (d[..., 1:2] > 0) * np.ones(d.shape)), up=(0.0, 1.0, 0.0))
    v = np.array([1.0, elevation, 0.0])
    rgb, _ = _plane(renderer, (1, 0, 0), v, env, Shading(kd=0.0, ks=1.0))
    np.testing.assert_allclose(rgb, expected, atol=1e-2)


def test_env_and_lights_add_up(renderer):
    """Lights and the environment use the same material: the image with both equals the sum of
    the image with lights only (ambient excluded) and the image with the environment only."""
    vol = vkvol.phantom("sphere", 24)
    env = Environment(vkvol.lighting.envload.load_environment("sky", 32))
    kw = dict(size=(24, 24), mode="iso", iso=[Iso(0.5)], gradient="central", jitter=False,
              shading=Shading(ka=0.0))
    both = renderer.render(vol, None, TransferFunction.preset("iso-like"), env=env, **kw).rgba
    lights = renderer.render(vol, None, TransferFunction.preset("iso-like"), **kw).rgba
    envonly = renderer.render(vol, None, TransferFunction.preset("iso-like"), env=env, lights=[], **kw).rgba
    np.testing.assert_allclose(both[..., :3], lights[..., :3] + envonly[..., :3], atol=1e-4)


@pytest.mark.parametrize("name", ["sky", "studio", "white"])
def test_builtin_environments_render(renderer, name):
    """Each built-in environment lights the sphere's isosurface: finite, non-black image."""
    env = Environment(vkvol.lighting.envload.load_environment(name, 32))
    res = renderer.render(vkvol.phantom("sphere", 24), None, TransferFunction.preset("iso-like"), size=(16, 16), mode="iso",
                          iso=[Iso(0.5)], env=env, lights=[])
    assert np.all(np.isfinite(res.rgba)) and res.rgba[..., :3].max() > 0.05


def test_real_hdr_environment_from_disk(renderer, shared_data):
    """courtyard.exr (lat-long HDR) loads as a cube and lights a render."""
    env = Environment(vkvol.lighting.envload.load_environment(str(shared_data / "courtyard.exr"), 64))
    res = renderer.render(vkvol.phantom("sphere", 24), None, TransferFunction.preset("iso-like"), size=(16, 16), mode="iso",
                          iso=[Iso(0.5)], env=env, lights=[])
    assert np.all(np.isfinite(res.rgba)) and res.rgba[..., :3].max() > 0.05
