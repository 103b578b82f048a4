"""The ray caster against independent answers: the numpy reference (vkvol.rendering.reference) on tiny
scenes, and closed forms (slab opacity, MIP = column max). All renders run with validation on."""

from __future__ import annotations

import numpy as np
import pytest

import vkvol
from vkvol.rendering import reference
from vkvol.scene.framing import default_camera
from vkvol.scene.objects import Camera
from vkvol.classify.transfer import TransferFunction

GREY = TransferFunction.from_points([(0, 0, 0, 0), (1, 1, 1, 1)], [(0, 0), (1, 1)])


def _ml(size=20):
    return vkvol.phantom("marschner-lobb", size)


@pytest.mark.parametrize("mode", ["dvr", "mip", "minip", "average"])
@pytest.mark.parametrize("jitter", [False, True])
def test_matches_numpy_reference(renderer, mode, jitter):
    """Unshaded renders equal the reference ray caster: mean |diff| < 2e-3 and max < 2e-2 per
    channel (the max allows a ray that crosses the early-termination threshold one sample
    apart; with ert = 1 DVR agrees to 1e-4, see below)."""
    vol = _ml()
    tf = TransferFunction.preset("iso-like")
    cam = default_camera(vol, azimuth=35, elevation=25)
    res = renderer.render(vol, cam, tf, size=(40, 32), mode=mode, gradient="none", jitter=jitter, seed=7)
    ref = reference.render(vol, cam, tf.table(256), (40, 32), vol.value_range, mode=mode, jitter=jitter, seed=7)
    diff = np.abs(res.rgba - ref)
    assert res.rgba.shape == (32, 40, 4) and res.rgba.dtype == np.float32
    assert ref[..., 3].max() > 0.5, "scene must not be empty"
    assert diff.mean() < 2e-3 and diff.max() < 2e-2


def test_dvr_matches_reference_tightly_without_early_termination(renderer):
    """With ert = 1 (no early termination) GPU and reference agree to 1e-4 everywhere."""
    vol = _ml()
    tf = TransferFunction.preset("iso-like")
    cam = default_camera(vol)
    res = renderer.render(vol, cam, tf, size=(40, 32), gradient="none", jitter=False, ert=1.0)
    ref = reference.render(vol, cam, tf.table(256), (40, 32), vol.value_range, jitter=False, ert=1.0)
    assert np.abs(res.rgba - ref).max() < 1e-4


def test_orthographic_anisotropic_offset_volume_matches_reference(renderer):
    """Spacing (0.5, 1, 2) and an origin are honoured: an orthographic render of such a volume
    equals the reference (which works from the same conventions) within 1e-4 at ert = 1."""
    data = _ml(16).data
    vol = vkvol.Volume(data, spacing=(0.5, 1.0, 2.0), origin=(10.0, -5.0, 3.0))
    cam = Camera(position=tuple(vol.center + np.array([40.0, -25.0, 30.0])), target=tuple(vol.center),
                 up=(0, 0, 1), ortho_height=40.0)
    tf = TransferFunction.preset("iso-like")
    res = renderer.render(vol, cam, tf, size=(32, 32), gradient="none", jitter=False, ert=1.0)
    ref = reference.render(vol, cam, tf.table(256), (32, 32), vol.value_range, jitter=False, ert=1.0)
    assert ref[..., 3].max() > 0.3
    assert np.abs(res.rgba - ref).max() < 1e-4


def test_world_box_is_the_hull_of_voxel_centres(renderer):
    """The world box is [origin, origin + spacing * (dims - 1)]: an orthographic view along -z of
    an 8^3 volume (box [0, 7]^3) with 1-unit pixels whose centres sit a quarter voxel off the
    voxel centres sees the volume exactly in the pixels whose centres lie inside the box."""
    vol = vkvol.Volume(np.ones((8, 8, 8), np.float32) * 0.5)
    cam = Camera(position=(3.75, 3.75, 50.0), target=(3.75, 3.75, 0.0), up=(0, 1, 0), ortho_height=12.0)
    tf = TransferFunction.from_points([(0, 1, 1, 1), (1, 1, 1, 1)], [(0, 0.5), (1, 0.5)])
    res = renderer.render(vol, cam, tf, size=(12, 12), gradient="none", jitter=False, value_range=(0, 1))
    a = res.rgba[..., 3]
    # pixel centres: x = col - 1.75, y = 9.25 - row; inside [0, 7]: cols 2..8, rows 3..9
    inside = np.zeros((12, 12), bool)
    inside[3:10, 2:9] = True
    assert np.all(a[inside] > 0.9) and np.all(a[~inside] == 0)


@pytest.mark.parametrize("a,length,step", [(0.1, 15, 0.5), (0.3, 7, 0.25), (0.05, 31, 1.0)])
def test_uniform_slab_alpha_is_one_minus_one_minus_a_to_the_L(renderer, a, length, step):
    """A uniform slab seen head-on in orthographic projection: opacity a per voxel length over a
    path of L voxels gives alpha 1 - (1 - a)^L, whatever the step (no jitter: midpoint samples),
    to 1e-5."""
    vol = vkvol.Volume(np.full((length + 1, 6, 6), 0.5, np.float32))
    c = vol.center
    cam = Camera(position=(c[0], c[1], 100.0), target=(c[0], c[1], 0.0), up=(0, 1, 0), ortho_height=2.0)
    tf = TransferFunction.from_points([(0, 1, 1, 1), (1, 1, 1, 1)], [(0, a), (1, a)])
    res = renderer.render(vol, cam, tf, size=(4, 4), step=step, gradient="none", jitter=False, ert=1.0,
                          value_range=(0, 1))
    expected = 1 - (1 - a) ** length
    np.testing.assert_allclose(res.rgba[..., 3], expected, atol=1e-5)
    np.testing.assert_allclose(res.rgba[..., :3], expected, atol=1e-5)  # white, premultiplied


def test_mip_equals_column_max(renderer):
    """MIP along z with pixels on voxel columns equals data.max(axis=0) (each column's maximum
    spans two neighbouring voxels, so some sample between them hits it exactly), mapped through
    a linear grey TF: alpha = u_max, rgb = u_max^2 (premultiplied), to 1e-5."""
    rng = np.random.default_rng(3)
    data = rng.random((12, 10, 9)).astype(np.float32) * 0.9
    zmax = np.argmax(data, axis=0).clip(0, 10)
    col = data.max(axis=0)
    yy, xx = np.mgrid[0:10, 0:9]
    data[zmax, yy, xx] = col
    data[zmax + 1, yy, xx] = col
    vol = vkvol.Volume(data)
    # ortho height 10 over 10 rows: pixel centres land on y = 9..0, x = 0..8
    cam = Camera(position=(4.0, 4.5, 100.0), target=(4.0, 4.5, 0.0), up=(0, 1, 0), ortho_height=10.0)
    res = renderer.render(vol, cam, GREY, size=(9, 10), mode="mip", step=0.5, gradient="none",
                          jitter=False, value_range=(0, 1))
    expected = col[::-1]  # row 0 is the top of the image: y = 9
    np.testing.assert_allclose(res.rgba[..., 3], expected, atol=1e-5)
    np.testing.assert_allclose(res.rgba[..., 0], expected ** 2, atol=1e-5)


@pytest.mark.parametrize("dtype", [np.uint8, np.uint16, np.int16, np.float64])
def test_integer_and_double_volumes_keep_their_range(renderer, dtype):
    """uint8 / uint16 / int16 (shifted into R16 UNORM) / float64 volumes render like the same
    values in float32: MIP over the data range agrees within 1e-4 (8-bit data is stored as
    R16 UNORM, exactly)."""
    rng = np.random.default_rng(5)
    base = rng.integers(0, 200, (10, 12, 14))
    if dtype == np.int16:
        base = base * 40 - 3000  # HU-like, negative values
    vol_ref = vkvol.Volume(base.astype(np.float32))
    vol = vkvol.Volume(base.astype(dtype))
    cam = default_camera(vol_ref)
    kw = dict(size=(24, 24), mode="mip", gradient="none", jitter=False)
    a = renderer.render(vol_ref, cam, GREY, **kw).rgba
    b = renderer.render(vol, cam, GREY, **kw).rgba
    assert np.abs(a - b).max() < 1e-4


def test_default_scene_renders_the_head(renderer):
    """The built-in default (the MRI head) gives a non-empty, finite, premultiplied image."""
    vol = vkvol.phantom("head")
    res = renderer.render(vol, size=(48, 48))
    rgba = res.rgba
    assert np.all(np.isfinite(rgba))
    assert 0.05 < rgba[..., 3].mean() < 0.9
    assert np.all(rgba[..., :3] <= rgba[..., 3:] + 1e-5), "premultiplied colour never exceeds alpha"


def test_volume_stays_resident_across_cameras(renderer):
    """Rendering one volume from many cameras uploads it once and creates no new pipelines or
    images."""
    vol = _ml(12)
    renderer.render(vol, size=(16, 16), gradient="none")
    before = renderer.live_counts()
    gv = renderer.upload(vol)
    for az in range(0, 360, 60):
        renderer.render(vol, default_camera(vol, azimuth=az), size=(16, 16), gradient="none")
    assert renderer.upload(vol) is gv
    assert renderer.live_counts() == before


def test_jitter_is_deterministic_per_seed(renderer):
    """The same seed gives the same image; another seed changes it."""
    vol = _ml(16)
    kw = dict(size=(24, 24), gradient="none", jitter=True)
    a = renderer.render(vol, seed=1, **kw).rgba
    b = renderer.render(vol, seed=1, **kw).rgba
    c = renderer.render(vol, seed=2, **kw).rgba
    assert np.array_equal(a, b) and not np.array_equal(a, c)
