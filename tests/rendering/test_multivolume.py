"""Several volumes in one scene (issue 15 part 5, docs/multivolume.md): volumes intermixed per
sample against one volume holding both, against the normal ray caster, against the analytic
composite of two homogeneous slabs, and placed by their own spacings and affines where numpy
projects them. Validation layer on for every render."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import numpy as np
import pytest

import vkvol
from vkvol import Camera, Scene, SceneVolume, Volume
from vkvol.contract import layout
from vkvol.errors import VkvolError
from vkvol.util.math3d import rotation_about
from vkvol.frame.scene import pack_scene
from vkvol.scene.volumes import placement
from vkvol.frame.facts import VolumeFacts
from vkvol.scene.settings import RenderSettings
from vkvol.classify.transfer import TransferFunction
from vkvol.sources.upload import Upload

# Extinction linear in u: a(u) = 1 - exp(-K u) per voxel, so that the optical depth of two
# volumes' samples at one point is that of one volume holding their sum. The 256-entry table
# interpolates a(u) linearly: at most (1/255)^2 / 8 * K^2 = 3e-7 per sample off the curve.
K = 0.4
_U = np.linspace(0.0, 1.0, 256)
EXP_TF = TransferFunction.from_points([(0, 0.9, 0.5, 0.2), (1, 0.9, 0.5, 0.2)],
                                      np.stack([_U, 1.0 - np.exp(-K * _U)], axis=1))


def _profile(x, lo, hi):
    """A smooth bump from 0 (outside [lo, hi]) to 1 in the middle: trilinear sampling is not trivial."""
    s = np.clip((x - lo) / (hi - lo), 0.0, 1.0)
    return np.sin(np.pi * s) ** 2


def _slabs(shape=(28, 20, 24)):
    """Two translucent slabs on one grid ([z, y, x]): one across x, one across z, overlapping."""
    z, y, x = np.meshgrid(*(np.arange(n, dtype=np.float64) for n in shape), indexing="ij")
    a = (0.6 * _profile(x, 3.0, 15.0) * _profile(y, -2.0, 21.0)).astype(np.float32)
    b = (0.4 * _profile(z, 8.0, 24.0) * _profile(x, 1.0, 22.0)).astype(np.float32)
    return a, b


def test_two_slabs_composite_as_one_volume_holding_both(renderer):
    """Two overlapping translucent slabs given as two volumes render, in either order, the image of
    one volume holding their sum (to 1e-4): the TF's extinction is linear in the value and the
    window is the same, so the two renders differ only by the table's interpolation (3e-7 per
    sample). The sum volume through the normal ray caster gives that image too (same sample
    positions: one grid, isotropic voxels). Early termination off (ert 1): a ray stopping one
    sample earlier on a 1e-6 difference near the threshold is not what is tested."""
    a, b = _slabs()
    va, vb, vsum = Volume(a, spacing=0.8), Volume(b, spacing=0.8), Volume(a + b, spacing=0.8)
    cam = vkvol.default_camera(vsum, azimuth=-30, elevation=25, zoom=1.5)
    opts = dict(size=(40, 32), tf=EXP_TF, ert=1.0, lights=[])
    kw = dict(value_range=(0.0, 1.0))
    ab = renderer.render_scene(Scene([SceneVolume(va, **kw), SceneVolume(vb, **kw)]), cam, **opts).rgba
    ba = renderer.render_scene(Scene([SceneVolume(vb, **kw), SceneVolume(va, **kw)]), cam, **opts).rgba
    one = renderer.render_scene(Scene([SceneVolume(vsum, **kw)]), cam, **opts).rgba
    plain = renderer.render(vsum, cam, value_range=(0.0, 1.0), **opts).rgba
    assert one[..., 3].max() > 0.5 and (one[..., 3] > 0.05).mean() > 0.3  # the slabs fill the view
    assert np.abs(ab - ba).max() < 1e-6
    assert np.abs(ab - one).max() < 1e-4
    assert np.abs(one - plain).max() < 1e-4


@pytest.mark.parametrize("options", [{}, {"mode": "mip"}, {"lights": [], "jitter": False},
                                     {"gradient": "central4", "shading": vkvol.Shading(shininess=10.0, ks=0.5)}])
def test_one_volume_through_the_scene_path_is_the_normal_render(renderer, options):
    """A one-volume scene is raycast.comp's frame to 1e-4 (measured: 2e-6, float rounding of the
    world-space ray): the same samples (isotropic voxels of any size: the world step is the step
    factor times the voxel), the same opacity correction, shading and MIP classification."""
    vol = vkvol.phantom("head", 40)
    vol = Volume(vol.data, spacing=0.7, origin=(3.0, -2.0, 1.0), name="head")
    cam = vkvol.default_camera(vol, azimuth=40, elevation=25)
    want = renderer.render(vol, cam, size=(36, 30), **options).rgba
    got = renderer.render_scene(Scene([vol]), cam, size=(36, 30), **options).rgba
    assert want[..., 3].max() > 0.3
    assert np.abs(got - want).max() < 1e-4


def _slab_block(z0, a):
    """A homogeneous block (value 1) of 8 x 8 x 21 voxels of 0.5, from world z0 to z0 + 10."""
    return Volume(np.ones((21, 8, 8), np.float32), spacing=0.5, origin=(0.0, 0.0, z0))


def test_interpenetrating_colours_mix_by_extinction():
    """Two homogeneous blocks of different colour overlapping over half their depth, seen straight
    down: front to back, 5 units of B alone, 5 of both, 5 of A alone. Per world unit the
    extinctions are s = -ln(1 - a) / voxel; the overlap's colour is the extinction-weighted mean
    and its alpha 1 - exp(-(s_A + s_B) 5): the analytic composite to 1e-5, in either order. MIP
    mixes the two projections by the same rule: alpha 1 - (1 - a_A)(1 - a_B), colour weighted by
    -ln(1 - a)."""
    ca, cb, a_a, a_b = np.array([1.0, 0.1, 0.0]), np.array([0.0, 0.3, 1.0]), 0.2, 0.35
    tf_a = TransferFunction.from_points([(0, *ca), (1, *ca)], [(0, a_a), (1, a_a)])
    tf_b = TransferFunction.from_points([(0, *cb), (1, *cb)], [(0, a_b), (1, a_b)])
    va, vb = SceneVolume(_slab_block(0.0, a_a), tf=tf_a, value_range=(0, 1)), \
        SceneVolume(_slab_block(5.0, a_b), tf=tf_b, value_range=(0, 1))
    s_a, s_b = -np.log(1 - a_a) / 0.5, -np.log(1 - a_b) / 0.5
    al1, al2, al3 = 1 - np.exp(-s_b * 5), 1 - np.exp(-(s_a + s_b) * 5), 1 - np.exp(-s_a * 5)
    mix = (s_a * ca + s_b * cb) / (s_a + s_b)
    rgb = cb * al1 + (1 - al1) * mix * al2 + (1 - al1) * (1 - al2) * ca * al3
    alpha = 1 - (1 - al1) * (1 - al2) * (1 - al3)
    cam = Camera(position=(1.75, 1.75, 100.0), target=(1.75, 1.75, 0.0), up=(0, 1, 0), ortho_height=2.0)
    # MIP: each volume's projection (u = 1, so its TF's colour and opacity) mixed by the same rule
    w_a, w_b = -np.log(1 - a_a), -np.log(1 - a_b)
    mip_alpha = 1 - (1 - a_a) * (1 - a_b)
    mip_rgb = (w_a * ca + w_b * cb) / (w_a + w_b) * mip_alpha
    with vkvol.Renderer(validation=True) as r:
        for order in ((va, vb), (vb, va)):
            img = r.render_scene(Scene(order), cam, size=(4, 4), jitter=False, ert=1.0, lights=[]).rgba
            np.testing.assert_allclose(img[1:3, 1:3].reshape(-1, 4), np.tile([*rgb, alpha], (4, 1)), atol=1e-5)
            img = r.render_scene(Scene(order), cam, size=(4, 4), mode="mip").rgba
            np.testing.assert_allclose(img[1:3, 1:3].reshape(-1, 4), np.tile([*mip_rgb, mip_alpha], (4, 1)), atol=1e-5)


def _ball(shape, centre, radius):
    z, y, x = np.meshgrid(*(np.arange(n, dtype=np.float64) for n in shape), indexing="ij")
    r = np.sqrt((x - centre[0]) ** 2 + (y - centre[1]) ** 2 + (z - centre[2]) ** 2)
    return np.clip(radius + 0.5 - r, 0.0, 1.0).astype(np.float32)


def test_volumes_with_their_own_spacing_and_affine_land_where_numpy_projects_them(renderer):
    """A ball in each of two volumes: one on an anisotropic axis-aligned grid, one on a grid
    turned 35 degrees about z and tilted 20 about x (an affine) with another voxel size. Seen by
    an orthographic camera looking down -z, each ball's colour-weighted centroid lies where the
    camera projects its world centre, world = M @ index, to 0.2 pixel (the blobs are symmetric)."""
    red = TransferFunction.from_points([(0, 1, 0, 0), (1, 1, 0, 0)], [(0, 0), (1, 0.6)])
    green = TransferFunction.from_points([(0, 0, 1, 0), (1, 0, 1, 0)], [(0, 0), (1, 0.6)])
    ca, cb = (6.0, 8.0, 5.0), (5.0, 4.0, 6.0)
    va = Volume(_ball((11, 16, 13), ca, 3.0), spacing=(0.5, 0.7, 0.6), origin=(-6.0, 1.0, 0.0))
    m = placement(origin=(4.0, -3.0, 1.0), spacing=(0.9, 0.9, 0.9),
                  direction=rotation_about((0, 0, 1), 35.0) @ rotation_about((1, 0, 0), 20.0))
    vb = Volume(_ball((12, 10, 11), cb, 2.5), spacing=1.0)
    scene = Scene([SceneVolume(va, tf=red, value_range=(0, 1)), SceneVolume(vb, tf=green, value_range=(0, 1),
                                                                              index_to_world=m)])
    size, height, cx, cy = (64, 48), 18.0, 0.0, 2.0
    cam = Camera(position=(cx, cy, 50.0), target=(cx, cy, 0.0), up=(0, 1, 0), ortho_height=height)
    img = renderer.render_scene(scene, cam, size=size, mode="mip").rgba
    px = height / size[1]
    ys, xs = np.mgrid[0:size[1], 0:size[0]]
    for channel, world in ((0, va.index_to_world(ca)), (1, (m @ [*cb, 1.0])[:3])):
        w = img[..., channel]
        assert w.sum() > 5.0
        got = np.array([(w * xs).sum() / w.sum(), (w * ys).sum() / w.sum()])
        want = np.array([(world[0] - cx) / px + size[0] / 2 - 0.5, (cy - world[1]) / px + size[1] / 2 - 0.5])
        assert np.abs(got - want).max() < 0.2, (channel, got, want)


def test_pack_scene_places_each_volume_by_its_affine():
    """The packed world -> index matrix of each volume inverts its placement (numpy, no device),
    the world step is the smallest voxel times the step factor, and the constants say how many
    volumes and which are lit."""
    va = Volume(np.zeros((4, 5, 6), np.float32), spacing=(0.5, 2.0, 1.0), origin=(1.0, 2.0, 3.0))
    vb = Volume(np.zeros((3, 3, 3), np.uint8), spacing=1.0)
    m = placement(origin=(0.0, 1.0, -1.0), spacing=(0.3, 0.4, 0.5), direction=rotation_about((0, 0, 1), 60.0))
    scene = Scene([va, SceneVolume(vb, index_to_world=m, lit=False)])
    facts = [VolumeFacts.of(v, Upload.choose(v.data, "auto", v.value_range)) for v in (va, vb)]
    frame = pack_scene(scene, RenderSettings(size=(16, 16), step=0.5), facts, Camera(up=(0, 1, 0)))
    rng = np.random.default_rng(3)
    for k, (vol, mat) in enumerate(((va, placement(va.origin, va.spacing)), (vb, m))):
        idx = rng.uniform(0, 3, size=3)
        world = (mat @ [*idx, 1.0])[:3]
        w2i = np.asarray(frame.params["volumes"][k]["world_to_index"], np.float64).T
        np.testing.assert_allclose((w2i @ [*world, 1.0])[:3], idx, atol=1e-5)
        assert tuple(frame.params["volumes"][k]["box_hi"]) == tuple(float(d - 1) for d in vol.dims)
    assert float(frame.params["step"]) == pytest.approx(0.5 * 0.3)
    assert frame.constants[layout.spec_id("MV_COUNT")] == 2 and frame.constants[layout.spec_id("MV_LIT")] == 0b01


@pytest.mark.parametrize("make,words", [
    (lambda v: Scene([v] * 5), "at most 4"),
    (lambda v: Scene([]), "at least one"),
    (lambda v: Scene([SceneVolume(v, opacity=1.5)]), "opacity"),
    (lambda v: Scene([SceneVolume(v, index_to_world=np.zeros((4, 4)))]), "last row"),
    (lambda v: Scene([SceneVolume(v, index_to_world=np.diag([1.0, 0.0, 1.0, 1.0]))]), "singular"),
])
def test_bad_scenes_say_what_is_wrong(make, words):
    with pytest.raises(VkvolError, match=words):
        make(Volume(np.zeros((3, 3, 3), np.float32)))


@pytest.mark.parametrize("options,words", [
    ({"mode": "iso", "iso": [vkvol.Iso(0.5)]}, "mode dvr or mip"),
    ({"shadows": "rays"}, "shadows"),
    ({"gradient": "precomputed"}, "gradient mode"),
    ({"aov": True}, "AOVs"),
])
def test_options_a_scene_does_not_take_are_refused(renderer, options, words):
    vol = vkvol.phantom("sphere", 8)
    with pytest.raises(VkvolError, match=words):
        renderer.render_scene(Scene([vol, vol]), size=(8, 8), **options)


def _cli(*args, cwd, command="render"):
    return subprocess.run([sys.executable, "-m", "vkvol", command, *map(str, args)], capture_output=True, text=True,
                          cwd=cwd, timeout=300, env=dict(os.environ))


TWO = {"volumes": [
    {"file": "phantom:sphere:16", "tf": "default", "range": [0, 1], "name": "ball"},
    {"file": "slab.npy", "spacing": [0.5, 0.5, 0.5], "origin": [4, 2, 3], "cmap": "viridis",
     "opacity": "0:0,1:0.5", "direction": [[0.8, -0.6, 0], [0.6, 0.8, 0], [0, 0, 1]], "shade": False},
], "size": [24, 20], "no_jitter": True}


def test_scene_file_round_trip(tmp_path):
    """A JSON scene's volumes list (a file relative to the scene, placement overrides, a colour map
    with opacity points, a per-volume window) renders; --save-scene writes it as TOML [[volumes]]
    tables that render the same image again, and so does the image's own scene metadata; the
    API render of the same Scene gives that image too; --add-volume makes a two-volume scene."""
    from vkvol.util.imageio import read_image
    from vkvol.config.entries import check_entries, scene_volume_of
    a, b = _slabs((12, 10, 14))
    np.save(tmp_path / "slab.npy", a + b)
    (tmp_path / "two.json").write_text(json.dumps(TWO))
    p = _cli("--scene", "two.json", "-o", "a.exr", "--save-scene", "a.toml", cwd=tmp_path)
    assert p.returncode == 0, p.stderr
    text = (tmp_path / "a.toml").read_text()
    assert text.count("[[volumes]]") == 2 and 'cmap = "viridis"' in text and "shade = false" in text
    for scene in ("a.toml", "a.exr"):
        p = _cli("--scene", scene, "-o", "b.exr", cwd=tmp_path)
        assert p.returncode == 0, p.stderr
        np.testing.assert_array_equal(read_image(tmp_path / "a.exr"), read_image(tmp_path / "b.exr"))
    img = read_image(tmp_path / "a.exr")
    entries = check_entries(TWO["volumes"], "test", tmp_path)
    scene = Scene([scene_volume_of(e) for e in entries])
    cam = vkvol.default_camera(scene, azimuth=60, elevation=20)
    with vkvol.Renderer(validation=True) as r:
        want = r.render_scene(scene, cam, size=(24, 20), jitter=False).rgba
        one = r.render_scene(scene.volumes[:1], cam, size=(24, 20), jitter=False).rgba
    assert np.abs(img[..., :4] - want).max() < 1e-6 and np.abs(want - one).max() > 0.05
    p = _cli("phantom:sphere:12", "--add-volume", "slab.npy", "--size", "12x12", "-o", "c.png", "--save-scene",
             "c.json", cwd=tmp_path)
    assert p.returncode == 0, p.stderr
    assert [e["file"] for e in json.loads((tmp_path / "c.json").read_text())["volumes"]] == [
        "phantom:sphere:12", str(tmp_path / "slab.npy")]


def test_info_on_a_scene_lists_its_volumes(tmp_path):
    np.save(tmp_path / "slab.npy", np.zeros((4, 5, 6), np.float32))
    (tmp_path / "two.json").write_text(json.dumps(TWO))
    p = _cli("two.json", cwd=tmp_path, command="info")
    assert p.returncode == 0, p.stderr
    out = p.stdout[p.stdout.index("scene volumes:"):]
    assert "scene volumes:     2" in out and "1: ball (phantom:sphere:16)" in out
    assert "dims 6x5x4 float32, voxel 0.5, 0.5, 0.5" in out and "(affine)" in out and "tf viridis" in out


@pytest.mark.parametrize("scene,words", [
    ({"volumes": [{"file": "phantom:sphere:8"}] * 5}, "at most 4 volumes"),
    ({"volumes": [{"file": "missing.nrrd"}]}, "missing.nrrd"),
    ({"volumes": [{"file": "phantom:sphere:8", "spacin": [1, 1, 1]}]}, "did you mean 'spacing'"),
    ({"volumes": [{"file": "phantom:sphere:8", "opacity": 2}]}, "opacity"),
    ({"volumes": [{"file": "phantom:sphere:8"}], "volume": "phantom:sphere:8"}, "either 'volume'"),
    ({"volumes": [{"file": "phantom:sphere:8"}], "shadows": "rays"}, "shadows"),
])
def test_bad_scene_files_are_one_line_and_exit_2(tmp_path, scene, words):
    (tmp_path / "bad.json").write_text(json.dumps(scene))
    for command, args in (("render", ("--scene", "bad.json", "-o", "x.png")), ("info", ("bad.json",))):
        if command == "info" and words == "shadows":
            continue  # info lists volumes; it renders nothing
        p = _cli(*args, cwd=tmp_path, command=command)
        assert p.returncode == 2, (command, p.returncode, p.stderr)
        lines = [line for line in p.stderr.splitlines() if line.strip()]
        assert len(lines) == 1 and "Traceback" not in p.stderr, p.stderr
        assert words.lower() in lines[0].lower(), lines[0]
    assert not (tmp_path / "x.png").exists()


def test_a_turned_and_flipped_placement_is_the_permuted_array(renderer):
    """A volume placed by an affine that turns it 90 degrees about z and mirrors z renders, lit
    (normals through the transpose of world -> index), as the array permuted and flipped to the
    same world positions rendered by raycast.comp with the plain placement: to 1e-4 (the same
    world samples; trilinear filtering and central differences commute with axis permutations)."""
    vol = vkvol.phantom("head", 32)
    a = np.ascontiguousarray(vol.data)
    nz, ny, nx = a.shape
    # world = (ny - 1 - j, i, nz - 1 - k) for voxel (i, j, k) of the array as stored
    m = np.array([[0.0, -1, 0, ny - 1], [1, 0, 0, 0], [0, 0, -1, nz - 1], [0, 0, 0, 1]])
    b = np.ascontiguousarray(a[::-1, ::-1, :].transpose(0, 2, 1))  # b[z, y, x] = a[nz-1-z, ny-1-x, y]
    rng = np.random.default_rng(7)
    for _ in range(5):  # the permutation puts every voxel where the affine does
        i, j, k = (int(rng.integers(n)) for n in (nx, ny, nz))
        x, y, z = (m @ [i, j, k, 1])[:3].astype(int)
        assert b[z, y, x] == a[k, j, i]
    turned = Volume(b, name="turned")
    cam = vkvol.default_camera(turned, azimuth=35, elevation=30)
    want = renderer.render(turned, cam, size=(32, 28)).rgba
    got = renderer.render_scene(Scene([SceneVolume(Volume(a), index_to_world=m)]), cam, size=(32, 28)).rgba
    assert want[..., 3].max() > 0.3
    assert np.abs(got - want).max() < 1e-4


def test_empty_space_skipping_changes_no_pixel(renderer):
    """With skipping (the default for DVR), samples in a volume's empty bricks (no TF opacity of
    ALPHA_EPS where their trilinear reads reach) are not fetched; those samples would have been
    invisible, so the image is the one without skipping: a ball with a TF clear below u = 0.3
    (most of its bricks empty) and a block beside it with an opacity scale, lit. To 1e-5, not bit
    for bit: the two pipeline variants round a few pixels differently (2.5e-6, measured on the
    block alone, none of whose bricks is empty; the ball alone is bit-identical)."""
    ball = Volume(_ball((40, 40, 40), (20.0, 19.0, 21.0), 12.0) * 0.5 + _ball((40, 40, 40), (20.0, 19.0, 21.0), 6.0) * 0.5)
    tf = TransferFunction.from_points([(0, 1, 0.8, 0.6), (1, 0.3, 0.5, 1)], [(0, 0), (0.3, 0), (0.6, 0.4), (1, 0.9)])
    block = Volume(np.pad(np.ones((8, 8, 8), np.float32), 4), spacing=0.7, origin=(30.0, 10.0, 12.0))
    scene = Scene([SceneVolume(ball, tf=tf, value_range=(0, 1)), SceneVolume(block, tf=tf, value_range=(0, 1), opacity=0.5)])
    cam = vkvol.default_camera(scene, azimuth=50, elevation=25, zoom=1.5)
    on = renderer.render_scene(scene, cam, size=(40, 30)).rgba
    off = renderer.render_scene(scene, cam, size=(40, 30), skip_empty=False).rgba
    assert on[..., 3].max() > 0.3 and (on[..., 3] > 0.01).mean() > 0.08
    assert np.abs(on - off).max() < 1e-5
    bricks = np.frombuffer(renderer._multivolume._bricks_bytes, np.float32).reshape(-1, 2)  # what the frame skipped by
    assert len(bricks) == 5 ** 3 + 2 ** 3 and (bricks[:, 0] < layout.BRICK_OCCUPIED).mean() > 0.4
