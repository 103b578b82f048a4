"""Volumetric shadows (--shadows rays|volume) against analytic references.

- A slab of known per-voxel opacity between a directional light and a floor: the floor's
  radiance with the slab is its radiance without it times the slab's transmittance, computed in
  closed form (the TF's extinction is linear in the value, so the optical depth is the value's
  integral along the light path, which trilinear interpolation keeps exactly).
- An opaque ball over a floor, on a grid with anisotropic spacing: its shadow is the ball's
  projection along the light onto the floor, an ellipse of area pi R^2 / cos(theta) centred where
  the light ray through the ball's centre meets the floor.
- A semi-transparent iso-surface ball: a shadow ray crosses its surface twice, so the umbra's
  light is (1 - alpha)^2.
The shading is diffuse only (ka = ks = 0), so a pixel's ratio to the unshadowed (or
unoccluded) render is the transmittance toward the light.
"""

from __future__ import annotations

import numpy as np
import pytest

import vkvol
from vkvol import Camera, Iso, Light, RenderSettings, Shading, TransferFunction, Volume
from vkvol.errors import VkvolError
from vkvol.frame.facts import VolumeFacts
from vkvol.frame.pack import pack_frame
from vkvol.sources.upload import Upload
from vkvol.contract import layout

DIFFUSE = Shading(ka=0.0, kd=1.0, ks=0.0)
LIGHT = Light("directional", vector=(-1.0, 0.0, 1.0))  # toward the light: up and toward -x

# --- the slab ----------------------------------------------------------------------------------

K = 0.17  # extinction per voxel per unit of u: a(u) = 1 - exp(-K u) for u <= 0.6


def _slab_tf() -> TransferFunction:
    u = np.linspace(0, 0.6, 61)
    opacity = np.r_[np.c_[u, 1 - np.exp(-K * u)], [[0.7, 1.0], [1.0, 1.0]]]  # the floor (u = 1) opaque
    return TransferFunction([[0, 1, 1, 1], [1, 1, 1, 1]], opacity)


def _slab_scene(with_slab: bool) -> Volume:
    d = np.zeros((40, 48, 64), np.float32)
    d[0:4] = 1.0                       # the floor: z 0..3
    if with_slab:
        d[20:30, :, 0:32] = 0.5        # 10 voxels thick over x 0..31, u = 0.5
    return Volume(d)


SLAB_CAMERA = Camera(position=(40, 24, 200), target=(40, 24, 0), up=(0, 1, 0), ortho_height=48)


def _slab_ratio(renderer, shadows: str, **kw) -> np.ndarray:
    """Floor pixels lit through the slab's full thickness, with the slab over without it."""
    images = []
    for slab in (True, False):
        r = renderer.render(_slab_scene(slab), SLAB_CAMERA, size=(128, 96), tf=_slab_tf(), value_range=(0, 1),
                            lights=[LIGHT], shading=DIFFUSE, shadows=shadows, jitter=False, step=0.25, ert=1.0, **kw)
        images.append(r.rgba[..., 0])
    # 2 pixels per voxel, the image's left edge at x = 8. Floor points x in [35, 44] see the sky
    # straight up past the slab's edge (x < 32) while their light (45 degrees, toward -x) enters
    # its bottom (z 19.5) at x < 29 and leaves its top (z 29.5) at x > 5.
    band = (slice(20, 76), slice(2 * (35 - 8), 2 * (44 - 8)))
    return images[0][band] / images[1][band]


SLAB_EXPECTED = np.exp(-K * 0.5 * 10 * np.sqrt(2))  # optical depth: K * u * thickness / cos 45


def test_slab_transmittance_rays_is_analytic(renderer):
    ratio = _slab_ratio(renderer, "rays", shadow_step=0.25)
    assert np.abs(ratio / SLAB_EXPECTED - 1).max() < 1e-3


def test_slab_transmittance_light_volume(renderer):
    # The sweep's light path through the slab is the same straight line, sampled at the slices.
    ratio = _slab_ratio(renderer, "volume", shadow_step=0.25)
    assert np.abs(ratio / SLAB_EXPECTED - 1).max() < 5e-3
    half = _slab_ratio(renderer, "volume", shadow_step=0.25, shadow_resolution="half")
    assert np.abs(half / SLAB_EXPECTED - 1).max() < 2e-2


@pytest.mark.parametrize("mode, shadows, atol", [
    ("dvr", "rays", 2e-3), ("iso", "rays", 1e-6), ("iso", "volume", 1e-6),
    # a DVR sample's lookup blends light voxels inside the floor's own ramp (docs/shadows.md)
    ("dvr", "volume", 0.04)])
def test_no_occluder_no_shadow(renderer, mode, shadows, atol):
    """Without the slab the floor's light reaches it unattenuated (bias aside): shadows change nothing."""
    kw = dict(size=(64, 48), tf=_slab_tf(), value_range=(0, 1), lights=[LIGHT], shading=DIFFUSE,
              jitter=False, step=0.5, mode=mode, iso=[Iso(0.5)] if mode == "iso" else None)
    plain = renderer.render(_slab_scene(False), SLAB_CAMERA, **kw).rgba
    shadowed = renderer.render(_slab_scene(False), SLAB_CAMERA, shadows=shadows, **kw).rgba
    np.testing.assert_allclose(shadowed, plain, atol=atol)


# --- an opaque ball over a floor, anisotropic voxels ------------------------------------------

R = 6.0
BALL = np.array([24.0, 32.0, 20.0])
FLOOR_Z = 1.75  # world: voxels z 0..3 (spacing 0.5) are floor, 4 is not: u = 0.5 halfway


def _ball_field(ball_max=1.0, ball_surface=0.5, ramp=0.5, floor=True) -> Volume:
    """64 x 64 x 64 voxels, spacing (1, 1, 0.5): a floor and a ball whose value is a linear ramp
    in the distance from its centre, crossing ball_surface at radius R."""
    z, y, x = np.meshgrid(np.arange(64) * 0.5, np.arange(64.0), np.arange(64.0), indexing="ij")
    r = np.sqrt((x - BALL[0]) ** 2 + (y - BALL[1]) ** 2 + (z - BALL[2]) ** 2)
    d = np.clip(ball_surface + ramp * (R - r), 0, ball_max).astype(np.float32)
    if floor:
        d[0:4] = 1.0
    return Volume(d, spacing=(1.0, 1.0, 0.5))


BALL_CAMERA = Camera(position=(32, 32, 300), target=(32, 32, 0), up=(0, 1, 0), ortho_height=64)
STEP_TF = TransferFunction([[0, 1, 1, 1], [1, 1, 1, 1]], [[0, 0], [0.5, 0], [0.5001, 1], [1, 1]])


def _pixels_to_world(shape):
    h, w = shape
    xs = 32 + (np.arange(w) + 0.5 - w / 2) * 64 / h
    ys = 32 - (np.arange(h) + 0.5 - h / 2) * 64 / h
    return np.meshgrid(xs, ys)


def _shadow_of_ball(renderer, **kw):
    size = (128, 128)
    common = dict(size=size, lights=[LIGHT], shading=DIFFUSE, jitter=False, step=0.25, **kw)
    lit = renderer.render(_ball_field(), BALL_CAMERA, **common).rgba[..., 0]
    floor_only = renderer.render(_ball_field(ball_max=0.0), BALL_CAMERA, **{**common, "shadows": "none"}).rgba[..., 0]
    return lit, floor_only


@pytest.mark.parametrize("shadows, area_tol", [("rays", 0.03), ("volume", 0.05)])
def test_ball_shadow_is_its_projection(renderer, shadows, area_tol):
    lit, floor_only = _shadow_of_ball(renderer, tf=STEP_TF, value_range=(0, 1), shadows=shadows, ert=1.0)
    xw, yw = _pixels_to_world(lit.shape)
    # the shadow of the ball's centre: 45 degrees down and away from the light, toward +x
    cx, cy = BALL[0] + (BALL[2] - FLOOR_Z), BALL[1]
    floor_px = (xw - BALL[0]) ** 2 + (yw - BALL[1]) ** 2 > (R + 1.5) ** 2  # the ball hides none of it
    shadow = (lit < 0.5 * floor_only) & floor_px
    px_area = (64 / lit.shape[0]) ** 2
    expected = np.pi * R * R * np.sqrt(2)  # R^2 pi / cos 45
    assert abs(shadow.sum() * px_area / expected - 1) < area_tol
    assert abs(xw[shadow].mean() - cx) < 0.5 and abs(yw[shadow].mean() - cy) < 0.5
    # the ellipse's extent: R along y, R / cos 45 along x
    assert abs((yw[shadow].max() - yw[shadow].min()) / 2 - R) < 1.0
    assert abs((xw[shadow].max() - xw[shadow].min()) / 2 - R * np.sqrt(2)) < 1.0


def _iso_umbra(renderer, shadows, **kw):
    iso = [Iso(0.3, opacity=0.5), Iso(0.8, opacity=1.0)]
    kw = dict(size=(128, 128), lights=[LIGHT], shading=DIFFUSE, jitter=False, step=0.25, mode="iso",
              value_range=(0, 1), iso=iso, shadows=shadows, **kw)
    lit = renderer.render(_ball_field(ball_max=0.6, ball_surface=0.3, ramp=0.15), BALL_CAMERA, **kw).rgba[..., 0]
    unoccluded = renderer.render(_ball_field(ball_max=0.0), BALL_CAMERA, **kw).rgba[..., 0]
    xw, yw = _pixels_to_world(lit.shape)
    cx, cy = BALL[0] + (BALL[2] - FLOOR_Z), BALL[1]
    core = ((xw - cx) / np.sqrt(2)) ** 2 + (yw - cy) ** 2 < (0.5 * R) ** 2
    assert core.sum() > 50
    return lit[core] / unoccluded[core]


def test_translucent_iso_ball_umbra_rays(renderer):
    """Iso mode: the ball's surface (u = 0.3, alpha 0.5) is crossed twice on the way to the light."""
    ratio = _iso_umbra(renderer, "rays")
    assert np.abs(ratio - 0.25).max() < 2e-3


def test_translucent_iso_ball_umbra_light_volume(renderer):
    """The sweep resamples a slice bilinearly every LIGHT_LOOKBACK slices, which blurs a hard
    shadow the further it travels (here 36 slices at half a light voxel sideways each:
    docs/shadows.md); reading back four slices at a time keeps the umbra's centre at
    (1 - alpha)^2 (reading every slice left it at 0.29 to 0.46)."""
    ratio = _iso_umbra(renderer, "volume")
    assert np.abs(ratio - 0.25).max() < 0.01


# --- what runs, and what is refused ---------------------------------------------------------


def _facts(volume):
    return VolumeFacts.of(volume, Upload.choose(volume.data))


def test_volume_mode_gives_point_lights_inside_the_box_rays():
    v = vkvol.phantom("sphere", 16)  # the box of voxel centres is [0, 15]^3
    lights = (Light("directional", vector=(0, 0, 1)), Light("point", vector=(30, 0, 0)),
              Light("point", vector=(5, 6, 7)), Light("headlight"))
    s = RenderSettings(size=(8, 8), shadows="volume", lights=lights)
    frame = pack_frame(s, _facts(v), vkvol.default_camera(v))
    assert frame.constants[layout.spec_id("SHADOW_VOLUMES")] == 0b1011
    assert frame.constants[layout.spec_id("SHADOW_RAYS")] == 0b0100
    assert [p.writes for p in frame.passes if p.name == "light_volume"] == [
        ("light_volume0",), ("light_volume1",), ("light_volume3",)]
    rays = pack_frame(s.replace(shadows="rays"), _facts(v), vkvol.default_camera(v))
    assert rays.constants[layout.spec_id("SHADOW_RAYS")] == 0b1111
    assert not [p for p in rays.passes if p.name == "light_volume"]


def test_point_light_volume_matches_shadow_rays(renderer):
    """A point light above and beside the ball: its light volume follows each voxel's own direction
    toward the light, and casts the shadow rays' shadow (the same pixels, to a penumbra's width)."""
    light = Light("point", vector=(-20.0, 32.0, 70.0))
    masks = {}
    for shadows in ("rays", "volume"):
        lit = renderer.render(_ball_field(), BALL_CAMERA, size=(128, 128), lights=[light], shading=DIFFUSE,
                              tf=STEP_TF, value_range=(0, 1), jitter=False, step=0.25, ert=1.0,
                              shadows=shadows).rgba[..., 0]
        floor_only = renderer.render(_ball_field(ball_max=0.0), BALL_CAMERA, size=(128, 128), lights=[light],
                                     shading=DIFFUSE, tf=STEP_TF, value_range=(0, 1), jitter=False, step=0.25,
                                     ert=1.0).rgba[..., 0]
        xw, yw = _pixels_to_world(lit.shape)
        floor_px = (xw - BALL[0]) ** 2 + (yw - BALL[1]) ** 2 > (R + 1.5) ** 2
        masks[shadows] = (lit < 0.5 * floor_only) & floor_px
    a, b = masks["rays"], masks["volume"]
    assert a.sum() > 300
    assert (a & b).sum() / (a | b).sum() > 0.93
    # the shadow lies where the light's ray through the ball's centre meets the floor, or near it
    t = (light.vector[2] - FLOOR_Z) / (light.vector[2] - BALL[2])
    cx = light.vector[0] + t * (BALL[0] - light.vector[0])
    assert abs(xw[a].mean() - cx) < 2.0


def test_light_volume_is_kept_until_its_inputs_change(renderer):
    v = vkvol.phantom("sphere", 24)
    cam = vkvol.default_camera(v)
    kw = dict(size=(16, 16), shadows="volume", lights=[Light("directional", vector=(1, 0, 0))])
    renderer.render(v, cam, **kw)
    before = renderer.light_volume_sweeps
    renderer.render(v, vkvol.default_camera(v, azimuth=30), **kw)
    assert renderer.light_volume_sweeps == before  # a world-fixed light: the camera moved, nothing else
    renderer.render(v, cam, **{**kw, "lights": [Light("directional", vector=(0, 1, 0))]})
    assert renderer.light_volume_sweeps == before + 1
    renderer.render(v, cam, **{**kw, "lights": [Light("directional", vector=(0, 1, 0))], "tf": vkvol.TransferFunction(
        [[0, 1, 1, 1], [1, 1, 1, 1]], [[0, 0], [1, 0.5]])})
    assert renderer.light_volume_sweeps == before + 2
    renderer.render(v, cam, size=(16, 16), shadows="volume")  # a headlight follows the camera
    renderer.render(v, vkvol.default_camera(v, azimuth=100), size=(16, 16), shadows="volume")
    assert renderer.light_volume_sweeps == before + 4


@pytest.mark.parametrize("options, words", [
    ({"shadows": "soft"}, "shadows must be one of none, rays, volume"),
    ({"shadows": "rays", "mode": "mip"}, "shadows need a shaded render mode"),
    ({"shadow_reach": 0}, "shadow reach must be in (0, 1]"),
    ({"shadow_reach": 1.5}, "shadow reach must be in (0, 1]"),
    ({"shadow_step": 0}, "shadow step must be between"),
    ({"shadow_resolution": "eighth"}, "shadow resolution must be one of full, half, quarter"),
    ({"shadows": "volume", "gradient_opacity": [[0, 0], [1, 1]]}, "shadows and ambient occlusion work with a 1D transfer"),
])
def test_bad_shadow_settings(options, words):
    with pytest.raises(VkvolError, match=words.replace("(", r"\(").replace(")", r"\)")):
        RenderSettings.build(**options)


def test_shadow_reach_shortens_rays(renderer):
    """A reach shorter than the floor-to-slab distance lets the slab's shadow go."""
    kw = dict(size=(64, 48), tf=_slab_tf(), value_range=(0, 1), lights=[LIGHT], shading=DIFFUSE,
              jitter=False, step=0.5, shadows="rays")
    near = renderer.render(_slab_scene(True), SLAB_CAMERA, shadow_reach=0.1, **kw).rgba
    none = renderer.render(_slab_scene(True), SLAB_CAMERA, **{**kw, "shadows": "none"}).rgba
    far = renderer.render(_slab_scene(True), SLAB_CAMERA, **kw).rgba
    band = (slice(10, 38), slice(27, 36))  # the floor band of the slab tests at half the size
    np.testing.assert_allclose(near[band], none[band], atol=1e-3)  # 0.1 * diagonal 86 = 8.6 < 16 voxels
    assert (far[band][..., 0] < 0.5 * none[band][..., 0]).all()


def _cli(*args, cwd=None):
    import subprocess
    import sys
    return subprocess.run([sys.executable, "-m", "vkvol.cli", *map(str, args)], capture_output=True, text=True,
                          timeout=300, cwd=cwd)


def test_cli_shadows_and_scene_round_trip(tmp_path):
    out, scene = tmp_path / "s.png", tmp_path / "s.toml"
    p = _cli("render", "phantom:sphere:24", "--size", "32x32", "--shadows", "volume", "--shadow-resolution", "half",
             "--light", "directional:1,0,1", "--save-scene", scene, "-o", out)
    assert p.returncode == 0, p.stderr
    text = scene.read_text()
    assert 'shadows = "volume"' in text and 'shadow_resolution = "half"' in text
    again = tmp_path / "again.png"
    p = _cli("render", "--scene", scene, "-o", again)
    assert p.returncode == 0, p.stderr
    assert out.read_bytes() == again.read_bytes()


@pytest.mark.parametrize("args, words", [
    (["--shadows", "soft"], "argument --shadows: must be one of none, rays, volume"),
    (["--shadows", "rays", "--mode", "mip"], "shadows need a shaded render mode"),
    (["--shadow-reach", "0"], "--shadow-reach"),
])
def test_cli_bad_shadow_flags(tmp_path, args, words):
    out = tmp_path / "x.png"
    p = _cli("render", "phantom:sphere:16", "--size", "16x16", *args, "-o", out)
    assert p.returncode == 2 and len(p.stderr.strip().splitlines()) == 1 and words in p.stderr, p.stderr
    assert not out.exists()
