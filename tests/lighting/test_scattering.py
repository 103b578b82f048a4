"""Single scattering (--phase, --scattering-blend) and local ambient occlusion (--ao), against
closed forms.

- Henyey-Greenstein: with an orthographic camera and a directional light the angle between the
  light and the view is the same at every sample, so the image with anisotropy g is the isotropic
  image times 4 pi p(cos t; g) = (1 - g^2) / (1 + g^2 - 2 g cos t)^1.5, pixel by pixel.
- VTK's blend: on the sphere phantom's iso surface the gradient's magnitude is the same
  everywhere (the field is 1 - |q|), so the blended image is (1 - c) S + c V with one c from
  VTK's formula, S the Blinn/Phong image and V the scattering one.
- Ambient occlusion in a homogeneous medium: every direction lets (1 - a)^R through, so the
  image with AO is the one without times that, where the coloured core is at least the AO reach
  from the volume's faces (a black shell of the same opacity surrounds it).
- An opaque floor under an empty sky is not occluded at all: the directions lie in the hemisphere
  of its normal (over the whole sphere, half of them would run into the floor).
"""

from __future__ import annotations

import numpy as np
import pytest

import vkvol
from vkvol import Camera, Iso, Light, RenderSettings, Shading, TransferFunction, Volume
from vkvol.errors import VkvolError

ORTHO = Camera(position=(24, 24, 300), target=(24, 24, 0), up=(0, 1, 0), ortho_height=48)


def _cloud() -> Volume:
    rng = np.random.default_rng(3)
    d = rng.random((48, 48, 48)).astype(np.float32)
    return Volume(d)


CLOUD_TF = TransferFunction([[0, 0.9, 0.6, 0.3], [1, 0.3, 0.6, 0.9]], [[0, 0.02], [1, 0.2]])


@pytest.mark.parametrize("g", [-0.5, 0.3, 0.8])
def test_henyey_greenstein_scales_every_pixel(renderer, g):
    toward = np.array([0.3, -0.4, -0.866])  # toward the light: below the volume, seen from above
    toward /= np.linalg.norm(toward)
    kw = dict(size=(48, 48), tf=CLOUD_TF, value_range=(0, 1), lights=[Light("directional", vector=tuple(toward))],
              shading=Shading(ka=0.0, kd=1.0, ks=0.0), gradient="none", jitter=False)
    iso = renderer.render(_cloud(), ORTHO, phase=0.0, **kw).rgba
    aniso = renderer.render(_cloud(), ORTHO, phase=g, **kw).rgba
    cos_t = float(np.dot(-toward, [0, 0, 1]))  # light propagation . toward the eye (+z)
    factor = (1 - g * g) / (1 + g * g - 2 * g * cos_t) ** 1.5
    np.testing.assert_allclose(aniso[..., :3], iso[..., :3] * factor, rtol=1e-4, atol=1e-6)
    np.testing.assert_array_equal(aniso[..., 3], iso[..., 3])  # scattering changes no opacity
    if g > 0:  # forward scattering: this light shines up toward the eye
        assert aniso[..., :3].mean() > iso[..., :3].mean()


def _blend_coefficient(b, m, a):
    e = np.exp(-2 * b * m * a)
    return 2 * b * e if b < 1 else 2 * (1 - b) * e + 2 * b - 1


@pytest.mark.parametrize("b", [0.0, 0.3, 1.4])
def test_vtk_scattering_blend(renderer, b):
    size = 48
    v = vkvol.phantom("sphere", size)
    cam = vkvol.default_camera(v, azimuth=30, elevation=20)
    kw = dict(size=(64, 64), mode="iso", iso=[Iso(0.5, opacity=1.0)], value_range=(0, 1), jitter=False,
              lights=[Light("directional", vector=(1, 0.5, 0.8))])
    surface = renderer.render(v, cam, **kw).rgba[..., :3]
    scattered = renderer.render(v, cam, phase=0.4, **kw).rgba[..., :3]
    blended = renderer.render(v, cam, phase=0.4, scattering_blend=b, **kw).rgba[..., :3]
    c = _blend_coefficient(b, 2.0 / (size - 1), 1.0)  # |grad u| = 2 / (size - 1) per voxel; iso alpha 1
    expected = np.maximum((1 - c) * surface + c * scattered, 0)
    np.testing.assert_allclose(blended, expected, atol=2e-3)
    if b == 0:
        np.testing.assert_array_equal(blended, surface)


def _shell_and_core(a_value=0.5) -> Volume:
    d = np.full((48, 48, 48), 0.4, np.float32)  # the shell: black
    d[10:38, 10:38, 10:38] = a_value            # the core: white
    return Volume(d)


A = 0.12
SHELL_TF = TransferFunction([[0, 0, 0, 0], [0.4, 0, 0, 0], [0.5, 1, 1, 1], [1, 1, 1, 1]], [[0, A], [1, A]])


def test_ambient_occlusion_in_a_homogeneous_medium(renderer):
    kw = dict(size=(48, 48), tf=SHELL_TF, value_range=(0, 1), lights=[], shading=Shading(ka=1.0, kd=0.0, ks=0.0),
              gradient="none", phase=0.0, jitter=False, step=0.5)
    plain = renderer.render(_shell_and_core(), ORTHO, **kw).rgba
    occluded = renderer.render(_shell_and_core(), ORTHO, ao=True, ao_radius=4.0, **kw).rgba
    lit = plain[..., 0] > 1e-3
    assert lit.mean() > 0.3
    # The core lies 10 voxels inside; the AO rays reach 1 + 4 voxels (the bias and the radius).
    np.testing.assert_allclose(occluded[..., :3][lit], plain[..., :3][lit] * (1 - A) ** 4, rtol=1e-4)
    np.testing.assert_array_equal(occluded[..., 3], plain[..., 3])


def test_open_floor_is_not_occluded(renderer):
    d = np.zeros((32, 32, 32), np.float32)
    d[0:4] = 1.0
    cam = Camera(position=(16, 16, 200), target=(16, 16, 0), up=(0, 1, 0), ortho_height=24)
    step_tf = TransferFunction([[0, 1, 1, 1], [1, 1, 1, 1]], [[0, 0], [0.5, 0], [0.5001, 1], [1, 1]])
    kw = dict(size=(32, 32), tf=step_tf, value_range=(0, 1), jitter=False, step=0.25,
              lights=[Light("directional", vector=(0.3, 0.2, 1))])
    plain = renderer.render(Volume(d), cam, **kw).rgba
    occluded = renderer.render(Volume(d), cam, ao=True, **kw).rgba
    np.testing.assert_allclose(occluded, plain, atol=1e-6)
    # ... while a wall beside it takes ambient light from the floor next to it
    d[:, :, 12:16] = 1.0
    plain = renderer.render(Volume(d), cam, **kw).rgba
    occluded = renderer.render(Volume(d), cam, ao=True, **kw).rgba
    assert (occluded[..., 0] < plain[..., 0] - 1e-4).sum() > 20


@pytest.mark.parametrize("options, words", [
    ({"phase": 1.5}, "phase anisotropy g must be between -1 and 1"),
    ({"scattering_blend": 2.5}, "scattering blend must be between 0 and 2"),
    ({"scattering_blend": 1.0, "gradient": "none"}, "the scattering blend weighs by the gradient's magnitude"),
    ({"ao": True, "ao_radius": 0}, "ambient occlusion radius must be > 0"),
    ({"ao": True, "ao_samples": 0}, "ambient occlusion samples must be an integer from 1 to 32"),
    ({"ao": True, "mode": "mip"}, "scattering and ambient occlusion need a shaded render mode"),
])
def test_bad_scattering_settings(options, words):
    with pytest.raises(VkvolError, match=words):
        RenderSettings.build(**options)


def test_cli_scattering_flags(tmp_path):
    import subprocess
    import sys
    out, scene = tmp_path / "c.png", tmp_path / "c.toml"
    args = ["render", "phantom:sphere:24", "--size", "24x24", "--phase", "-0.3", "--ao", "--ao-samples", "4",
            "--save-scene", scene, "-o", out]
    p = subprocess.run([sys.executable, "-m", "vkvol.cli", *map(str, args)], capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stderr
    text = scene.read_text()
    assert "phase = -0.3" in text and "ao = true" in text and "ao_samples = 4" in text
