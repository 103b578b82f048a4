"""Clipping planes, crop boxes and attenuated MIP (issue 15 parts 1, 2 and 6): against the analytic
sphere, a numpy-masked volume rendered unclipped, and numpy references along orthographic rays.
Validation layer on for every render."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import numpy as np
import pytest

import vkvol
from vkvol.contract import layout
from vkvol.errors import VkvolError
from vkvol.frame.facts import VolumeFacts
from vkvol.frame.pack import pack_frame
from vkvol.scene.objects import Camera, Iso, Plane, parse_crop
from vkvol.scene.settings import RenderSettings
from vkvol.classify.transfer import TransferFunction
from vkvol.sources.upload import Upload

GREY = TransferFunction.from_points([(0, 0, 0, 0), (1, 1, 1, 1)], [(0, 0), (1, 1)])
# Opaque (a = 1 per voxel) above u = 0.5, clear below: the sphere's iso-0.5 ball as DVR.
STEP_TF = TransferFunction.from_points([(0, 1, 1, 1), (1, 1, 1, 1)], [(0, 0), (0.49, 0), (0.51, 1), (1, 1)])

N = 64
CENTRE = (N - 1) / 2.0
RADIUS = 0.5 * (N - 1) / 2.0  # iso 0.5 of the sphere phantom: radius 0.5 in q


def _top_view(n=N, height=None, x=None, y=None):
    """Orthographic, looking down -z, image up +y; ortho height `height` centred on (x, y)."""
    x = (n - 1) / 2.0 if x is None else x
    y = (n - 1) / 2.0 if y is None else y
    return Camera(position=(x, y, 100.0), target=(x, y, 0.0), up=(0, 1, 0), ortho_height=height or float(n))


def _pixel_centres(size, height, cx, cy):
    """World x (columns) and y (rows, row 0 at the top) of the pixel centres of _top_view."""
    w, h = size
    px = height / h
    xs = cx + (np.arange(w) + 0.5 - w / 2) * px
    ys = cy - (np.arange(h) + 0.5 - h / 2) * px
    return np.meshgrid(xs, ys)


@pytest.mark.parametrize("mode", ["iso", "dvr"])
def test_plane_through_the_centre_leaves_the_half_disk(renderer, mode):
    """A plane x >= centre through the sphere's centre, seen head-on along -z, leaves the half-disk:
    no pixel on the clipped side (x < centre) is hit, the kept side is exactly the unclipped
    image's, and (iso) its pixel area is pi r^2 / 2 to 1 %. (DVR's disk is 2 % larger than the
    iso surface's: rays grazing the ball gather alpha 0.5 in the TF's ramp before u = 0.5.)
    Pixel centres are 0.5 voxel apart and never on the plane."""
    vol = vkvol.phantom("sphere", N)
    size = (128, 128)
    cam = _top_view()
    kw = dict(size=size, gradient="none", jitter=False, lights=[])
    kw.update(mode="iso", iso=[Iso(0.5)]) if mode == "iso" else kw.update(tf=STEP_TF, value_range=(0, 1))
    res = renderer.render(vol, cam, clip=[Plane((1, 0, 0), point=(CENTRE, 0, 0))], **kw)
    hit = res.rgba[..., 3] > 0.5
    x, _ = _pixel_centres(size, float(N), CENTRE, CENTRE)
    pixel_area = (N / size[1]) ** 2
    assert not hit[x < CENTRE].any()
    if mode == "iso":
        assert abs(hit.sum() * pixel_area / (np.pi * RADIUS ** 2 / 2) - 1) < 0.01
    full = renderer.render(vol, cam, **kw).rgba[..., 3] > 0.5
    np.testing.assert_array_equal(hit, full & (x > CENTRE))


@pytest.mark.parametrize("mode", ["iso", "dvr"])
def test_capped_face_normal_is_the_plane_normal(renderer, mode):
    """An oblique plane through the centre of a sphere with anisotropic spacing, capped: where the
    plane lies inside the ball (1 voxel margin), the AOV normal is the cut face's outward normal,
    -n / |n| in world space (the planes are transformed to index space as covectors), to 1e-3;
    the face is opaque there; and an unclipped render shows no such normal."""
    base = vkvol.phantom("sphere", 32)
    spacing = np.array([1.0, 1.5, 0.75])
    vol = vkvol.Volume(base.data, spacing=tuple(spacing), origin=(2.0, -1.0, 3.0))
    origin = np.asarray(vol.origin)
    n = np.array([0.3, -0.2, -0.9])
    centre_w = origin + spacing * 15.5
    plane = Plane(tuple(n), point=tuple(centre_w))
    size = (48, 48)
    height = 40.0
    cam = _top_view(x=centre_w[0], y=centre_w[1], height=height)
    kw = dict(size=size, aov=True, jitter=False)
    kw.update(mode="iso", iso=[Iso(0.5)]) if mode == "iso" else kw.update(tf=STEP_TF, value_range=(0, 1))
    res = renderer.render(vol, cam, clip=[plane], clip_cap=True, **kw)
    x, y = _pixel_centres(size, height, centre_w[0], centre_w[1])
    # the plane's point under each pixel, and its distance from the centre in voxels
    z = centre_w[2] - (n[0] * (x - centre_w[0]) + n[1] * (y - centre_w[1])) / n[2]
    q = (np.stack([x, y, z], -1) - origin) / spacing
    inside = np.linalg.norm(q - 15.5, axis=-1) < 0.5 * 31 / 2 - 1.0
    assert inside.sum() > 200
    want = -n / np.linalg.norm(n)
    got = res.aov["N"][inside]
    assert np.abs(got - want).max() < 1e-3
    np.testing.assert_allclose(res.aov["P"][inside][:, 2], z[inside], atol=1e-3)
    assert res.rgba[..., 3][inside].min() > 0.99
    free = renderer.render(vol, cam, clip=[plane], **kw)
    assert np.abs(free.aov["N"][inside] - want).max(axis=-1).min() > 1e-2


def _column_volume(seed=11, shape=(16, 14, 12)):
    rng = np.random.default_rng(seed)
    return vkvol.Volume((rng.random(shape) * 0.9 + 0.05).astype(np.float32))


def _column_view(vol):
    """Orthographic along -z with one pixel per voxel column (pixel centres on x = 0..nx-1, y = ny-1..0)."""
    nx, ny = vol.dims[0], vol.dims[1]
    cam = Camera(position=((nx - 1) / 2, (ny - 1) / 2, 100.0), target=((nx - 1) / 2, (ny - 1) / 2, 0.0),
                 up=(0, 1, 0), ortho_height=float(ny))
    return cam, (nx, ny)


@pytest.mark.parametrize("mode", ["mip", "dvr", "average"])
def test_crop_box_equals_the_masked_volume(renderer, mode):
    """A crop in x and y (all of z) renders exactly as the volume with zero outside the box,
    rendered unclipped, to 1e-6: rays lie on voxel columns, so no sample interpolates across a
    side face (the box's faces sit half a voxel outside its voxels). Inverted, it equals the
    volume with zero inside the box. Average divides by the kept samples, so it is compared
    only inside the box (outside the box the masked mean is 0 and the cropped ray is empty)."""
    vol = _column_volume()
    cam, size = _column_view(vol)
    box = ((3, 10), (2, 9), (0, vol.dims[2]))
    mask = np.zeros(vol.data.shape, bool)
    mask[:, 2:9, 3:10] = True
    kw = dict(size=size, mode=mode, tf=GREY, value_range=(0, 1), gradient="none", jitter=False, step=0.5)
    for invert, keep in ((False, mask), (True, ~mask)):
        cropped = renderer.render(vol, cam, crop=box, crop_invert=invert, **kw).rgba
        masked = renderer.render(vkvol.Volume(np.where(keep, vol.data, 0).astype(np.float32)), cam, **kw).rgba
        cols = keep[0][::-1]  # image row 0 is the top: y = ny - 1
        if mode == "average":
            np.testing.assert_allclose(cropped[cols], masked[cols], atol=1e-6)
            assert not cropped[~cols].any()
        else:
            np.testing.assert_allclose(cropped, masked, atol=1e-6)


def _column_samples(z_start, z_stop, step):
    """z of the samples of an interval entered at z_start going down to z_stop (no jitter)."""
    k = np.arange(int(np.ceil((z_start - z_stop) / step)) + 2)
    z = z_start - (k + 0.5) * step
    return z[z >= z_stop - 1e-9]


def test_crop_along_the_ray_matches_numpy(renderer):
    """Crop faces across the ray cut each column's samples to the voxels' cells
    [z0 - 0.5, z1 - 0.5]; inverted, the ray keeps two intervals (above and below the box), each
    sampled from its own entry. MIP against numpy's linear interpolation of the column, to 1e-5;
    and the masked volume differs from the crop only through interpolation within a voxel of the
    faces: by at most the largest value step across them."""
    vol = _column_volume(seed=4)
    cam, size = _column_view(vol)
    nz = vol.dims[2]
    z0, z1 = 4, 11
    box = ((0, vol.dims[0]), (0, vol.dims[1]), (z0, z1))
    kw = dict(size=size, mode="mip", tf=GREY, value_range=(0, 1), gradient="none", jitter=False, step=0.5)
    data = vol.data  # [z, y, x]
    col = lambda zs: np.stack([np.interp(zs, np.arange(nz), data[:, j, i]) for j in range(size[1]) for i in range(size[0])])
    for invert in (False, True):
        if invert:
            zs = np.concatenate([_column_samples(nz - 1, z1 - 0.5, 0.5), _column_samples(z0 - 0.5, 0, 0.5)])
        else:
            zs = _column_samples(z1 - 0.5, z0 - 0.5, 0.5)
        want = col(zs).max(axis=1).reshape(size[1], size[0])[::-1]
        got = renderer.render(vol, cam, crop=box, crop_invert=invert, **kw).rgba[..., 3]
        np.testing.assert_allclose(got, want, atol=1e-5)
    got = renderer.render(vol, cam, crop=box, **kw).rgba[..., 3]
    mask = np.zeros(data.shape, bool)
    mask[z0:z1] = True
    masked = renderer.render(vkvol.Volume(np.where(mask, data, 0).astype(np.float32)), cam, **kw).rgba[..., 3]
    jump = np.abs(np.diff(data, axis=0)).max()
    assert np.abs(got - masked).max() <= jump + 1e-6


def test_world_crop_is_the_index_crop_moved(renderer):
    """With spacing and an origin, a world crop box equals the index crop of the same voxels'
    cells: world = origin + spacing * (index -+ 0.5)."""
    base = _column_volume(seed=2)
    spacing, origin = np.array([0.5, 1.0, 2.0]), np.array([1.0, -2.0, 0.5])
    vol = vkvol.Volume(base.data, spacing=tuple(spacing), origin=tuple(origin))
    index_box = np.array([(2, 9), (1, 8), (3, 12)], float)
    world_box = tuple(zip(origin + spacing * (index_box[:, 0] - 0.5), origin + spacing * (index_box[:, 1] - 0.5)))
    cam = vkvol.default_camera(vol, azimuth=30, elevation=25)
    kw = dict(size=(40, 40), tf=GREY, value_range=(0, 1), jitter=False)
    a = renderer.render(vol, cam, crop=tuple(map(tuple, index_box)), **kw).rgba
    b = renderer.render(vol, cam, crop=world_box, crop_world=True, **kw).rgba
    assert a[..., 3].max() > 0.1
    np.testing.assert_allclose(a, b, atol=2e-5)


def test_a_plane_or_camera_change_reuses_the_volume_and_the_pipeline(renderer):
    """Moving a clipping plane or the camera re-packs parameters only: the same resident volume and
    no new pipeline (only the plane count is a specialization constant)."""
    vol = vkvol.phantom("sphere", 24)
    kw = dict(size=(16, 16), tf=STEP_TF, value_range=(0, 1), clip_cap=True)
    first = renderer.render(vol, clip=[Plane((1, 0, 0), -10.0)], **kw).rgba
    resident = renderer.upload(vol)
    count = renderer.program.pipeline_count()
    a = renderer.render(vol, clip=[Plane((1, 0.5, 0), -12.0)], **kw).rgba
    b = renderer.render(vol, vkvol.default_camera(vol, azimuth=120), clip=[Plane((0, 0, 1), -8.0)], **kw).rgba
    assert renderer.program.pipeline_count() == count
    assert renderer.upload(vol) is resident
    assert np.abs(a - first).max() > 0.05 and np.abs(a - b).max() > 0.01


def _attenuated_reference(column, zs, lo, hi, k, step):
    """napari's attenuated MIP along one column: u of each sample, the running sum of u clamped to
    [0, 1], the data value scaled by exp(-k (sum - 1) / step), then windowed; the max."""
    v = np.interp(zs, np.arange(len(column)), column)
    u = (v - lo) / (hi - lo)
    total = np.cumsum(np.clip(u, 0, 1))
    scaled = v * np.exp(-k * (total - 1) / step)
    best = int(np.argmax(scaled))
    return (scaled[best] - lo) / (hi - lo), zs[best]


@pytest.mark.parametrize("k", [0.0, 0.3, 2.0])
def test_attenuated_mip_matches_numpy_and_reports_its_depth(renderer, k):
    """Attenuated MIP along orthographic columns against numpy (napari's formula, a window that
    does not start at 0), to 1e-5 in alpha; k = 0 is plain MIP; the depth AOV Z is the distance
    from the image plane to the chosen sample, to 1e-3."""
    vol = _column_volume(seed=8)
    cam, size = _column_view(vol)
    nz = vol.dims[2]
    lo, hi, step = 0.1, 0.9, 0.5
    zs = _column_samples(nz - 1, 0, step)
    ref = [_attenuated_reference(vol.data[:, j, i], zs, lo, hi, k, step) for j in range(size[1]) for i in range(size[0])]
    want_u = np.clip(np.array([r[0] for r in ref]), 0, 1).reshape(size[1], size[0])[::-1]
    want_z = (100.0 - np.array([r[1] for r in ref])).reshape(size[1], size[0])[::-1]
    res = renderer.render(vol, cam, size=size, mode="mip", attenuation=k, tf=GREY, value_range=(lo, hi),
                          gradient="none", jitter=False, step=step, aov=True)
    np.testing.assert_allclose(res.rgba[..., 3], want_u, atol=1e-5)
    np.testing.assert_allclose(res.aov["Z"], want_z, atol=1e-3)
    if k == 0:
        plain = renderer.render(vol, cam, size=size, mode="mip", tf=GREY, value_range=(lo, hi), gradient="none",
                                jitter=False, step=step)
        np.testing.assert_allclose(res.rgba, plain.rgba, atol=1e-6)


def test_index_space_planes_keep_the_world_side():
    """pack_frame's index-space planes and crop box (no device): for random points of a volume with
    spacing and an origin, the sign of the index-space plane equals the world plane's, and the
    index box is the voxels' cells."""
    vol = vkvol.Volume(np.zeros((5, 6, 7), np.float32), spacing=(0.5, 2.0, 1.5), origin=(3.0, -1.0, 2.0))
    facts = VolumeFacts.of(vol, Upload.choose(vol.data))
    planes = [Plane((1.0, -2.0, 0.5), 0.7), Plane((0.1, 0.3, -1.0), point=(4.0, 2.0, 5.0))]
    s = RenderSettings(clip=planes, crop=((1, 4), (0, 6), (2, 3)))
    frame = pack_frame(s, facts, vkvol.default_camera(vol))
    assert frame.constants[layout.spec_id("CLIP_COUNT")] == 2
    assert frame.constants[layout.spec_id("CROP")] == int(layout.Crop.BOX)
    q = np.random.default_rng(0).uniform(-1, 8, (500, 3))
    world = np.asarray(vol.origin) + np.asarray(vol.spacing) * q
    for k, plane in enumerate(planes):
        rec = frame.params["clip"]["planes"][k]
        assert abs(np.linalg.norm(rec[:3]) - 1) < 1e-6
        np.testing.assert_array_equal(q @ rec[:3] + rec[3] >= 0, world @ np.asarray(plane.normal) + plane.d >= 0)
    np.testing.assert_allclose(frame.params["clip"]["crop_lo"], [0.5, -0.5, 1.5])
    np.testing.assert_allclose(frame.params["clip"]["crop_hi"], [3.5, 5.5, 2.5])
    plain = pack_frame(RenderSettings(), facts, vkvol.default_camera(vol))
    assert plain.constants[layout.spec_id("CLIP_COUNT")] == 0
    assert plain.constants[layout.spec_id("CROP")] == int(layout.Crop.NONE)


@pytest.mark.parametrize("options,words", [
    (dict(clip=[Plane((1, 0, 0))] * 7), "at most 6"),
    (dict(clip=["1,0,0,0"]), "vkvol.Plane"),
    (dict(clip_cap=True), "capping"),
    (dict(crop=((0, 1), (2, 2), (0, 1))), "lo < hi"),
    (dict(crop=((0, 1), (0, 1))), "three"),
    (dict(crop_invert=True), "crop box"),
    (dict(attenuation=1.0), "mip"),
    (dict(mode="mip", attenuation=-1.0), ">= 0"),
    (dict(mode="pathtrace", clip=[Plane((0, 0, 1))]), "path tracer"),
])
def test_bad_settings_say_what_is_wrong(options, words):
    with pytest.raises(VkvolError, match=words):
        RenderSettings(**options)


def test_plane_forms_and_parsing():
    """Plane(normal, d) and Plane(normal=..., point=...) are the same plane; the text form round-trips."""
    a = Plane((0, 2, 0), point=(1, 3, 5))
    assert a.d == -6.0 and Plane.parse(a.text()) == a
    with pytest.raises(VkvolError, match="zero"):
        Plane((0, 0, 0), 1.0)
    with pytest.raises(VkvolError, match="not both"):
        Plane((0, 0, 1), 1.0, point=(0, 0, 0))
    with pytest.raises(VkvolError, match="four numbers"):
        Plane.parse("1,0,0")
    assert parse_crop("0:4,1.5:3,2:9") == ((0, 4), (1.5, 3), (2, 9))


def _cli(*args, cwd):
    return subprocess.run([sys.executable, "-m", "vkvol", "render", *map(str, args)], capture_output=True, text=True,
                          cwd=cwd, timeout=300, env=dict(os.environ))


def test_cli_scene_round_trip(tmp_path):
    """--clip (repeated), --clip-cap, --crop, --crop-invert and --attenuation reach the render, go into
    the saved scene, and the scene renders the same image again; a negative --crop-world box
    parses; JSON scenes take the same keys."""
    from vkvol.util.imageio import read_image
    common = ("phantom:sphere:24", "--size", "24x24", "--no-jitter")
    flags = ("--clip", "1,0,0,-11.5", "--clip", "0,0.5,-1,8", "--clip-cap", "--crop", "2:22,0:24,3:20",
             "--crop-invert")
    p = _cli(*common, *flags, "-o", "a.exr", "--save-scene", "a.toml", cwd=tmp_path)
    assert p.returncode == 0, p.stderr
    text = (tmp_path / "a.toml").read_text()
    assert 'clip = ["1,0,0,-11.5", "0,0.5,-1,8"]' in text and "clip_cap = true" in text
    assert 'crop = "2:22,0:24,3:20"' in text and "crop_invert = true" in text
    p = _cli("--scene", "a.toml", "-o", "b.exr", cwd=tmp_path)
    assert p.returncode == 0, p.stderr
    a, b = read_image(tmp_path / "a.exr"), read_image(tmp_path / "b.exr")
    np.testing.assert_array_equal(a, b)
    plain = _cli(*common, "-o", "c.exr", cwd=tmp_path)
    assert plain.returncode == 0 and np.abs(read_image(tmp_path / "c.exr") - a).max() > 0.05
    # a world box may start below zero: the value is not taken for a flag
    p = _cli("phantom:sphere:16", "--origin", "-8,-8,-8", "--crop", "-8:0,-8:7,-8:7", "--crop-world", "--size", "8x8",
             "-o", "w.png", cwd=tmp_path)
    assert p.returncode == 0, p.stderr
    (tmp_path / "m.json").write_text(json.dumps({"volume": "phantom:sphere:24", "mode": "mip", "attenuation": 0.5,
                                                 "size": [16, 16]}))
    p = _cli("--scene", "m.json", "-o", "m.png", "--save-scene", "m2.toml", cwd=tmp_path)
    assert p.returncode == 0, p.stderr
    assert "attenuation = 0.5" in (tmp_path / "m2.toml").read_text()


@pytest.mark.parametrize("args,words", [
    (("--clip", "1,0,0"), "four numbers"),
    (("--clip", "0,0,0,1"), "zero"),
    (("--clip", "1,0,0,nan"), "finite"),
    (("--crop", "1:2,3"), "x0:x1"),
    (("--crop", "5:2,0:3,0:3"), "lo < hi"),
    (("--crop-world",), "crop box"),
    (("--attenuation", "1"), "mip"),
    (("--clip-cap",), "capping"),
    (("--mode", "mip", "--attenuation", "-1"), ">= 0"),
    (tuple(a for _ in range(7) for a in ("--clip", "1,0,0,0")), "at most 6"),
])
def test_cli_bad_input_is_one_line_and_exit_2(tmp_path, args, words):
    p = _cli("phantom:sphere:8", "--size", "8x8", *args, "-o", "x.png", cwd=tmp_path)
    assert p.returncode == 2, (p.returncode, p.stderr)
    lines = [line for line in p.stderr.splitlines() if line.strip()]
    assert len(lines) == 1 and "Traceback" not in p.stderr, p.stderr
    assert words.lower() in lines[0].lower(), lines[0]
    assert not (tmp_path / "x.png").exists()


@pytest.mark.parametrize("cut", ["plane", "crop"])
def test_clipped_material_casts_no_shadow_ray_shadow(renderer, cut):
    """Two opaque slabs, a receiver (z 8..11) and above it an occluder (z 20..23), lit from above:
    cutting the occluder away (a plane keeping z <= 15, or a crop box of z 0..16) renders the
    receiver as the volume without the occluder does, with shadow rays (the shadow ray ends where
    it leaves the kept set), to 1e-5 (where the shadow ray went on, the occluder darkened the
    receiver to its ambient term)."""
    data = np.zeros((32, 16, 16), np.float32)
    data[8:12] = 1.0
    occluded = data.copy()
    occluded[20:24] = 1.0
    cam = Camera(position=(7.5, 7.5, 100.0), target=(7.5, 7.5, 0.0), up=(0, 1, 0), ortho_height=12.0)
    kw = dict(size=(12, 12), tf=STEP_TF, value_range=(0, 1), jitter=False, shadows="rays",
              lights=[vkvol.Light("directional", vector=(0.0, 0.0, 1.0))])
    cut_kw = {"plane": dict(clip=[Plane((0, 0, -1), 15.0)]), "crop": dict(crop=((0, 16), (0, 16), (0, 16)))}[cut]
    want = renderer.render(vkvol.Volume(data), cam, **kw).rgba
    got = renderer.render(vkvol.Volume(occluded), cam, **kw, **cut_kw).rgba
    assert want[..., 0].mean() > 0.3
    np.testing.assert_allclose(got, want, atol=1e-5)


def test_a_clip_or_crop_that_removes_nothing_is_the_unclipped_frame(renderer):
    """Issue 15: a clip or crop must never make a frame slower than the unclipped one. A plane that
    keeps every cell of the volume, and a crop box around every cell, are left out of the frame:
    the unclipped pipeline (same constants) and the same pixels. A plane grazing a corner cell is
    kept, and does clip."""
    vol = vkvol.phantom("sphere", N)
    cam = vkvol.default_camera(vol, azimuth=30, elevation=20)
    plain = renderer.render(vol, cam, GREY, (48, 48), skip_empty=False)
    facts = VolumeFacts.of(vol, Upload.choose(vol.data))
    lo = np.asarray(vol.origin) - 0.5 * np.asarray(vol.spacing)  # world corners of the cells' box
    hi = lo + np.asarray(vol.spacing) * np.asarray(vol.dims)
    outside = [Plane((1.0, 0.0, 0.0), point=lo - 0.01), Plane((-1.0, -1.0, -1.0), point=hi + 0.01)]
    boxed = ((-1.0, N + 1.0),) * 3
    for options in ({"clip": outside}, {"clip": outside, "clip_cap": True}, {"crop": boxed}):
        frame = pack_frame(RenderSettings(**options), facts, cam)
        assert frame.constants[layout.spec_id("CLIP_COUNT")] == 0, options
        assert frame.constants[layout.spec_id("CROP")] == int(layout.Crop.NONE), options
        got = renderer.render(vol, cam, GREY, (48, 48), skip_empty=False, **options)
        np.testing.assert_array_equal(got.rgba, plain.rgba)
    # a plane through the corner cell (inside the cells' box by 0.25 voxel) is a real cut
    grazing = Plane((1.0, 1.0, 1.0), point=lo + 0.25)
    frame = pack_frame(RenderSettings(clip=[grazing]), facts, cam)
    assert frame.constants[layout.spec_id("CLIP_COUNT")] == 1
    inverted = pack_frame(RenderSettings(crop=boxed, crop_invert=True), facts, cam)
    assert inverted.constants[layout.spec_id("CROP")] == int(layout.Crop.INVERT)
