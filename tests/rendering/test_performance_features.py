"""Speed features must not change a pixel: empty-space skipping, the screen rectangle, the
workgroup-row permutation and the workgroup shape give the image a plain march gives; the host
tables they rest on (brick ranges, empty radius, event intervals) are checked against brute
force; the pipeline cache persists where VKVOL_PIPELINE_CACHE says."""

from __future__ import annotations

import numpy as np
import pytest

import vkvol
from vkvol import Camera, Iso, TransferFunction
from vkvol.contract import layout
from vkvol.frame import pack as passes
from vkvol.rendering.programs import pipeline_cache_dir
from vkvol.scene.framing import default_camera
from vkvol.classify.skipping import empty_radius, event_intervals
from vkvol.scene.screen import screen_rect

ISO_LIKE = TransferFunction.preset("iso-like")


def _blob(n=48, radius=5.0):
    """A zero volume with one small ball of value 1 off-centre: almost every brick is empty."""
    z, y, x = np.mgrid[:n, :n, :n].astype(np.float32)
    r = np.sqrt((x - 0.6 * n) ** 2 + (y - 0.4 * n) ** 2 + (z - 0.5 * n) ** 2)
    return vkvol.Volume(np.clip(radius + 1.0 - r, 0.0, 1.0).astype(np.float32), name="blob")


def _pair(renderer, vol, **kw):
    """The same frame with and without empty-space skipping, counted."""
    on = renderer.render(vol, count=True, skip_empty=True, **kw)
    off = renderer.render(vol, count=True, skip_empty=False, **kw)
    return on, off


SKIP_CASES = {
    "dvr": dict(tf=ISO_LIKE),
    "iso": dict(mode="iso", iso=[Iso(0.5), Iso(0.62, (1.0, 0.2, 0.2), 0.5)]),
    "dvr+iso": dict(tf=ISO_LIKE, iso=[Iso(0.5, opacity=0.4), Iso(0.7)]),
    "dvr-precomputed": dict(tf=ISO_LIKE, gradient="precomputed", iso=[Iso(0.55, opacity=0.5)]),
    "iso-precomputed16": dict(mode="iso", iso=[Iso(0.45)], gradient="precomputed16"),
    "dvr-aov": dict(tf=ISO_LIKE, aov=True),
}


@pytest.mark.parametrize("case", sorted(SKIP_CASES))
def test_skipping_gives_the_identical_image(renderer, case):
    """With skipping on, the image (and AOVs) equal the plain march bit for bit, jitter on with
    the same seed, on the Marschner-Lobb phantom (empty above its rippled surface) and on a
    uint8 volume; skipping must also have skipped something (fewer samples counted)."""
    for vol, scale in ((vkvol.phantom("marschner-lobb", 40), 1.0),
                       (vkvol.Volume((vkvol.phantom("marschner-lobb", 24).data * 255).astype(np.uint8)), 255.0)):
        kw = dict(SKIP_CASES[case], size=(44, 36), jitter=True, seed=11, value_range=(0.0, scale),
                  camera=default_camera(vol, azimuth=-50, elevation=30))
        if "iso" in kw:
            kw["iso"] = [Iso(i.value * scale, i.color, i.opacity) for i in kw["iso"]]
        on, off = _pair(renderer, vol, **kw)
        assert off.rgba[..., 3].max() > 0.3, "the scene must show something"
        np.testing.assert_array_equal(on.rgba, off.rgba)
        for k in off.aov:
            np.testing.assert_array_equal(on.aov[k], off.aov[k])
        assert on.counters["samples"] < off.counters["samples"]


def test_skipping_cuts_samples_on_a_mostly_empty_volume(renderer):
    """A ball filling ~0.5 % of a 48^3 volume: skipping takes under a fifth of the samples of the
    plain march, for the same image."""
    vol = _blob()
    for kw in (dict(tf=ISO_LIKE), dict(mode="iso", iso=[Iso(0.5)])):
        on, off = _pair(renderer, vol, size=(48, 48), value_range=(0.0, 1.0), **kw)
        np.testing.assert_array_equal(on.rgba, off.rgba)
        assert off.rgba[..., 3].max() > 0.5
        assert on.counters["samples"] < 0.2 * off.counters["samples"], (on.counters, off.counters)


@pytest.mark.parametrize("mode", ["mip", "minip", "average"])
def test_projection_modes_do_not_skip(renderer, mode):
    """MIP, MinIP and average need every sample: skip_empty changes neither image nor count."""
    vol = _blob(24, 3.0)
    on, off = _pair(renderer, vol, size=(24, 24), mode=mode, tf=ISO_LIKE, value_range=(0.0, 1.0))
    np.testing.assert_array_equal(on.rgba, off.rgba)
    assert on.counters["samples"] == off.counters["samples"]


def test_brick_ranges_match_numpy_with_apron(renderer):
    """The GPU brick pass gives, per BRICK_SIZE^3 brick b, the min and max of the voxels
    [b*B - 1, b*B + B + 1] per axis (clamped to the volume), exactly, on dims that are not
    multiples of the brick size."""
    rng = np.random.default_rng(3)
    data = rng.normal(size=(13, 17, 21)).astype(np.float32)  # z, y, x
    vol = vkvol.Volume(data)
    gv = renderer.upload(vol)
    renderer.render(vol, size=(4, 4))  # the frame's brick_ranges pass fills them
    got = gv.brick_ranges
    b = layout.BRICK_SIZE
    grid = [-(-n // b) for n in data.shape]
    assert got.shape == (*grid, 2)
    for idx in np.ndindex(*grid):
        sl = tuple(slice(max(i * b - 1, 0), min(i * b + b + 2, n)) for i, n in zip(idx, data.shape))
        assert got[idx][0] == data[sl].min() and got[idx][1] == data[sl].max()


def test_empty_radius_is_the_chebyshev_distance_to_occupied_bricks():
    """radius = (distance in the max norm to the nearest occupied brick) - 1, brute force on a
    random 9x7x11 grid; -1 on occupied bricks; a grid with nothing occupied gets at least its
    size (bricks outside the grid count as empty)."""
    rng = np.random.default_rng(5)
    empty = rng.random((9, 7, 11)) > 0.04
    got = empty_radius(empty)
    occ = np.argwhere(~empty)
    for idx in np.ndindex(*empty.shape):
        want = -1 if not empty[idx] else int(np.abs(occ - np.array(idx)).max(axis=1).min()) - 1
        assert got[idx] == want, idx
    assert empty_radius(np.ones((3, 4, 5), bool)).min() >= 5


def test_event_intervals_cover_every_visible_u():
    """Every u where the linearly interpolated table opacity reaches ALPHA_EPS lies in one of
    the (at most 4) intervals, for random sparse tables; an all-zero table has none; iso-like
    starts just below row 115 and runs to +infinity (the GPU clamps u > 1 to the last row)."""
    rng = np.random.default_rng(8)
    u = np.linspace(-0.1, 1.1, 20001)
    for _ in range(20):
        alpha = np.where(rng.random(256) < 0.03, rng.random(256), 0.0)
        lo, hi = event_intervals(alpha)
        x = np.clip(u, 0, 1) * 255
        i = np.minimum(x.astype(int), 254)
        a = alpha[i] + (x - i) * (alpha[i + 1] - alpha[i])
        inside = ((u[:, None] >= lo) & (u[:, None] <= hi)).any(axis=1)
        assert inside[a >= layout.ALPHA_EPS].all()
        assert len(lo) == 4
    lo, hi = event_intervals(np.zeros(256))
    assert (lo > hi).all()
    lo, hi = event_intervals(ISO_LIKE.table(256)[:, 3])
    assert 114 / 255 - 1e-4 < lo[0] < 115 / 255 and hi[0] > 1e30 and (lo[1:] > hi[1:]).all()


def test_screen_rect_holds_every_pixel_whose_ray_meets_the_box():
    """Brute force: each pixel centre's ray (perspective and orthographic) is intersected with
    the box in numpy; every hit lies inside screen_rect, and the rect is not much larger than
    the hits' bounding box (3 pixels a side)."""
    lo, hi = np.array([0.0, -5.0, 2.0]), np.array([30.0, 10.0, 22.0])
    w, h = 64, 48
    cams = [Camera(position=(70, -40, 50), target=(15, 2, 12), fov=35),
            Camera(position=(15, 2, 90), target=(15, 2, 12), up=(0, 1, 0), fov=20),
            Camera(position=(-60, 30, 20), target=(15, 2, 12), ortho_height=40)]
    for cam in cams:
        eye, right, up, fwd = cam.rays_basis(w / h)
        px, py = np.meshgrid((np.arange(w) + 0.5) / w * 2 - 1, 1 - (np.arange(h) + 0.5) / h * 2)
        if cam.orthographic:
            o = eye + px[..., None] * right + py[..., None] * up
            d = np.broadcast_to(fwd, o.shape)
        else:
            d = fwd + px[..., None] * right + py[..., None] * up
            o = np.broadcast_to(eye, d.shape)
        with np.errstate(divide="ignore", invalid="ignore"):
            t0, t1 = (lo - o) / d, (hi - o) / d
        tn = np.minimum(t0, t1).max(axis=-1)
        tf = np.maximum(t0, t1).min(axis=-1)
        hit = (tn <= tf) & (tf >= 0)
        ys, xs = np.nonzero(hit)
        x0, y0, x1, y1 = screen_rect(cam, lo, hi, (w, h))
        assert xs.size and x0 <= xs.min() and xs.max() < x1 and y0 <= ys.min() and ys.max() < y1
        assert x0 >= xs.min() - 3 and x1 <= xs.max() + 4 and y0 >= ys.min() - 3 and y1 <= ys.max() + 4
    inside = Camera(position=(15, 2, 12), target=(40, 2, 12))
    assert screen_rect(inside, lo, hi, (w, h)) == (0, 0, w, h)


def test_rect_and_row_permutation_change_no_pixel(renderer, monkeypatch):
    """Dispatching only the box's screen rectangle (the rest cleared) with permuted workgroup
    rows gives the image of a dispatch over every pixel, for perspective and orthographic
    cameras and an odd image size."""
    vol = vkvol.phantom("marschner-lobb", 24)
    cams = [default_camera(vol, azimuth=20, zoom=0.6), default_camera(vol, ortho=True, zoom=0.8)]
    for cam in cams:
        kw = dict(camera=cam, tf=ISO_LIKE, size=(61, 43), mode="dvr")
        part = renderer.render(vol, **kw).rgba
        monkeypatch.setattr(passes, "screen_rect", lambda c, lo, hi, size: (0, 0, size[0], size[1]))
        monkeypatch.setattr(passes, "row_stride", lambda rows, cpu: 1)
        whole = renderer.render(vol, **kw).rgba
        monkeypatch.undo()
        np.testing.assert_array_equal(part, whole)
        assert part[..., 3].max() > 0.3


@pytest.mark.parametrize("rows", [1, 2, 3, 7, 64, 100, 2048])
def test_row_stride_permutes_the_rows(renderer, rows):
    """The row map r -> r * stride % rows is a bijection for every row count."""
    stride = passes.row_stride(rows, cpu_device=True)
    assert sorted((r * stride) % rows for r in range(rows)) == list(range(rows))


@pytest.mark.parametrize("workgroup", [(16, 4), (5, 3), (64, 1)])
def test_workgroup_shape_changes_no_pixel(renderer, workgroup):
    """Any workgroup shape renders the image of the default 8x8, bit for bit (odd sizes leave
    partial workgroups at the edges)."""
    vol = vkvol.phantom("marschner-lobb", 20)
    kw = dict(tf=ISO_LIKE, size=(37, 29), jitter=True, seed=4, iso=[Iso(0.6, opacity=0.5)])
    want = renderer.render(vol, **kw).rgba
    with vkvol.Renderer(validation=True, workgroup=workgroup) as r:
        got = r.render(vol, **kw).rgba
    np.testing.assert_array_equal(got, want)


def test_pipeline_cache_persists_in_the_named_folder(tmp_path, monkeypatch):
    """VKVOL_PIPELINE_CACHE=<folder>: closing a renderer writes one pipelines-*.bin there (named
    after the device and driver), which the next renderer reads back; =0 writes nothing; unset,
    the folder is $XDG_CACHE_HOME/vkvol."""
    vol = vkvol.phantom("sphere", 8)
    monkeypatch.setenv("VKVOL_PIPELINE_CACHE", str(tmp_path / "c"))
    with vkvol.Renderer(validation=True) as r:
        r.render(vol, size=(8, 8))
        path = r.pipeline_cache.path
    files = list((tmp_path / "c").glob("pipelines-*.bin"))
    assert files == [path] and path.stat().st_size > 0
    with vkvol.Renderer(validation=True) as r:
        assert r.pipeline_cache.saved == path.read_bytes()
    monkeypatch.setenv("VKVOL_PIPELINE_CACHE", "0")
    with vkvol.Renderer(validation=True) as r:
        r.render(vol, size=(8, 8))
        assert r.pipeline_cache.path is None
    monkeypatch.delenv("VKVOL_PIPELINE_CACHE")
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    assert pipeline_cache_dir() == tmp_path / "xdg" / "vkvol"


def test_pipeline_cache_ignores_a_corrupt_file(tmp_path, monkeypatch):
    """A cache file of garbage neither fails the renderer nor changes the image."""
    vol = vkvol.phantom("sphere", 8)
    monkeypatch.setenv("VKVOL_PIPELINE_CACHE", str(tmp_path))
    with vkvol.Renderer(validation=True) as r:
        want = r.render(vol, size=(8, 8)).rgba
        path = r.pipeline_cache.path
    path.write_bytes(b"\x07" * 100)
    with vkvol.Renderer(validation=True) as r:
        np.testing.assert_array_equal(r.render(vol, size=(8, 8)).rgba, want)


def test_spv_dir_override_loads_that_folder(tmp_path, monkeypatch):
    """VKVOL_SPV_DIR=<folder> (tools/ab_shaders.py): a renderer built while it is set takes its
    ray caster from that folder. A copy of the shipped spv/ renders the same image; a folder
    without raycast.spv fails at renderer creation with an error naming the variable and the file."""
    import shutil
    from vkvol.errors import VkvolError
    from vkvol.gpu.shader import SOURCE_SPV, load_spirv
    vol = vkvol.phantom("sphere", 8)
    kw = dict(size=(8, 8), jitter=False)
    good = tmp_path / "good"
    shutil.copytree(SOURCE_SPV, good, ignore=shutil.ignore_patterns("*.py", "__pycache__"))
    monkeypatch.setenv("VKVOL_SPV_DIR", str(good))
    assert load_spirv("raycast.spv") == (good / "raycast.spv").read_bytes()
    with vkvol.Renderer(validation=True) as r:
        got = r.render(vol, **kw).rgba
    monkeypatch.delenv("VKVOL_SPV_DIR")
    with vkvol.Renderer(validation=True) as r:
        np.testing.assert_array_equal(got, r.render(vol, **kw).rgba)
    empty = tmp_path / "empty"
    empty.mkdir()
    monkeypatch.setenv("VKVOL_SPV_DIR", str(empty))
    with pytest.raises(VkvolError, match="VKVOL_SPV_DIR.*no raycast.spv"):
        vkvol.Renderer(validation=True)
