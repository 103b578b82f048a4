"""Bricked volumes and the segment API (issue 16 part 2; docs/scaling.md, "Bricked volumes").

The peer of a bricked render is the same volume rendered as one image: forcing a small brick
size must give that image to 1e-5 (every gradient mode, the projections, iso, AOVs, clipping,
cameras inside and outside the brick grid). Independent segments (the segment API) composited
in numpy must give the whole render without early ray termination to 1e-4. The visibility
order is checked against the bricks numpy finds along random rays. Validation layer on."""

from __future__ import annotations

import os
import resource
import subprocess
import sys
import time

import numpy as np
import pytest

import vkvol
from vkvol.rendering import bricked, compositing
from vkvol.contract import modes
from vkvol.errors import VkvolError
from vkvol.scene.framing import default_camera
from vkvol.scene.objects import Camera, Iso, Plane
from vkvol.scene.settings import RenderSettings
from vkvol.classify.transfer import TransferFunction

SIZE = (40, 34)
# Semi-transparent everywhere it is visible, with a ramp: many samples per ray composite.
SOFT_TF = TransferFunction.from_points([(0, 0.2, 0.6, 1.0), (0.5, 1.0, 0.8, 0.3), (1, 1, 1, 1)],
                                       [(0, 0), (0.3, 0.0), (0.6, 0.35), (1, 0.9)])


@pytest.fixture(scope="module")
def volume():
    """A Marschner-Lobb field, not a cube, anisotropic: 37 x 29 x 33 voxels."""
    ml = vkvol.phantom("marschner-lobb", 40)
    return vkvol.Volume(np.ascontiguousarray(ml.data[:33, 5:34, 2:39]), spacing=(1.0, 1.3, 0.8), origin=(2.0, -1.0, 0.5))


def _pair(renderer, volume, camera=None, brick=11, **kw):
    camera = camera or default_camera(volume)
    a = renderer.render(volume, camera, size=SIZE, **kw)
    b = renderer.render(volume, camera, size=SIZE, brick_size=brick, **kw)
    assert b.metadata["vkvol:bricks"] == str(len(bricked.plan(volume.dims, brick, 1)))
    return a, b


def _float_noise(renderer, volume, camera, shift, **kw):
    """How much the one-image render changes when the volume moves by ``shift`` voxels along
    (1, 1, 1): a brick's sample positions and texture coordinates are rounded as floats of
    other magnitudes than the whole image's, by up to an ulp of the position (4e-6 voxel at 32)."""
    moved = vkvol.Volume(volume.data, spacing=volume.spacing,
                         origin=tuple(np.asarray(volume.origin) + shift * np.asarray(volume.spacing)))
    a = renderer.render(volume, camera, size=SIZE, **kw).rgba
    b = renderer.render(moved, camera, size=SIZE, **kw).rgba
    return float(np.abs(a - b).max())


@pytest.mark.parametrize("gradient", list(modes.GRADIENTS))
def test_forced_bricks_equal_one_image_in_every_gradient_mode(renderer, volume, gradient):
    """DVR with lighting, gradient opacity off, skipping on: 4 x 3 x 3 bricks of 11 voxels give
    the one-image render to 1e-5 in every gradient mode (the ghosts hold every stencil: a
    missing ghost voxel shows as errors of 1e-3 and more). The one-sided directional modes
    divide a difference of two fetches by the volume's small 99th-percentile gradient, so on
    this field a move of the volume by one float ulp (2^-18 voxel) changes even the one-image
    render by 2-4e-5: there the bound is that move's change."""
    camera = default_camera(volume)
    a, b = _pair(renderer, volume, camera, tf=SOFT_TF, gradient=gradient)
    assert a.rgba[..., 3].max() > 0.5
    tol = 1e-5
    if gradient in ("directional-forward", "directional-backward"):
        tol = max(tol, _float_noise(renderer, volume, camera, 2.0 ** -18, tf=SOFT_TF, gradient=gradient))
        assert tol < 1e-3
    np.testing.assert_allclose(b.rgba, a.rgba, atol=tol, rtol=0)


def test_wide_stencil_and_large_step(renderer, volume):
    """central4 with h = 2.5 voxels and a 1.5-voxel step: ghosts grow with the settings (to 7)."""
    from vkvol.scene.objects import Shading
    assert bricked.ghost_voxels(RenderSettings(shading=Shading(gradient_step=2.5), step=1.5)) == 7
    assert bricked.ghost_voxels(RenderSettings()) == 4
    a, b = _pair(renderer, volume, tf=SOFT_TF, gradient="central4", shading=Shading(gradient_step=2.5), step=1.5)
    np.testing.assert_allclose(b.rgba, a.rgba, atol=1e-5, rtol=0)


@pytest.mark.parametrize("mode", ["mip", "minip", "average"])
def test_forced_bricks_equal_one_image_in_projections(renderer, volume, mode):
    a, b = _pair(renderer, volume, tf=SOFT_TF, mode=mode)
    assert a.rgba[..., 3].max() > 0.05
    np.testing.assert_allclose(b.rgba, a.rgba, atol=1e-5, rtol=0)


@pytest.mark.parametrize("gradient", ["central", "precomputed"])
def test_forced_bricks_equal_one_image_iso(renderer, volume, gradient):
    """Two semi-transparent iso values: the hits of each value carry from brick to brick (a
    value is composited at its first crossing only), and crossings between the last sample of
    one brick and the first of the next are found. Skipping off: with it, a skipped sample's
    stand-in value enters the crossing's refinement, and bricks skip in their own grids."""
    iso = (Iso(0.35, color=(1, 0.5, 0.2), opacity=0.5), Iso(0.6, color=(0.3, 0.6, 1), opacity=0.7))
    renderer.render(volume, size=SIZE, brick_size=11, tf=SOFT_TF)
    images = renderer.live_counts()["image"]
    a, b = _pair(renderer, volume, mode="iso", iso=iso, gradient=gradient, skip_empty=False)
    if gradient == "central":  # the DVR render's bricks serve iso too (their ghosts are wide enough)
        assert renderer.live_counts()["image"] == images
    assert a.rgba[..., 3].max() > 0.7
    np.testing.assert_allclose(b.rgba, a.rgba, atol=1e-5, rtol=0)
    a, b = _pair(renderer, volume, mode="iso", iso=iso, gradient=gradient, skip_empty=True)
    np.testing.assert_allclose(b.rgba, a.rgba, atol=2e-3, rtol=0)


def test_forced_bricks_aovs_clipping_and_cameras(renderer, volume):
    """AOVs (the first surface, in visibility order), a capped clipping plane, an inverted crop
    box, an orthographic camera along a diagonal, and a perspective camera inside the brick grid
    (visibility order from the eye's own brick outward)."""
    a, b = _pair(renderer, volume, tf=SOFT_TF, aov=True)
    np.testing.assert_allclose(b.rgba, a.rgba, atol=1e-5, rtol=0)
    for k in ("N", "P", "Z"):
        assert np.array_equal(np.isnan(a.aov[k]), np.isnan(b.aov[k]))
        np.testing.assert_allclose(np.nan_to_num(b.aov[k], posinf=0), np.nan_to_num(a.aov[k], posinf=0), atol=1e-4)
    a, b = _pair(renderer, volume, tf=SOFT_TF, clip=(Plane((1, 0.3, 0.2), -20.0),), clip_cap=True)
    np.testing.assert_allclose(b.rgba, a.rgba, atol=1e-5, rtol=0)
    a, b = _pair(renderer, volume, tf=SOFT_TF, crop=((6, 30), (4, 20), (9, 25)), crop_invert=True)
    np.testing.assert_allclose(b.rgba, a.rgba, atol=1e-5, rtol=0)
    c = volume.center
    ortho = Camera(position=c + np.array([-40.0, 25.0, 30.0]), target=c, up=(0, 0, 1), ortho_height=50.0)
    a, b = _pair(renderer, volume, ortho, tf=SOFT_TF)
    np.testing.assert_allclose(b.rgba, a.rgba, atol=1e-5, rtol=0)
    inside = Camera(position=c + np.array([3.0, -2.0, 1.0]), target=c + np.array([20.0, 10.0, -5.0]), up=(0, 0, 1), fov=90)
    a, b = _pair(renderer, volume, inside, tf=SOFT_TF)
    assert a.rgba[..., 3].max() > 0.3
    np.testing.assert_allclose(b.rgba, a.rgba, atol=1e-5, rtol=0)


def _segments(renderer, volume, camera, settings, brick):
    whole = bricked.WholeVolume.of(volume)
    placements = bricked.plan(volume.dims, brick, bricked.ghost_voxels(settings))
    segs = [renderer.render_segment(np.ascontiguousarray(volume.data[p.slices]), p, whole, camera, settings)
            for p in placements]
    order = bricked.visibility_order(placements, camera, whole, settings.size[0] / settings.size[1])
    return [segs[i] for i in order]


@pytest.mark.parametrize("mode", ["dvr", "iso", "mip", "average"])
def test_composited_segments_equal_the_whole_render(renderer, volume, mode):
    """Each brick rendered alone from a copy of its array (as a Dask worker would), composited
    front to back in numpy: the whole render with ert = 1 to 1e-4."""
    camera = default_camera(volume, azimuth=200, elevation=-35)
    kw = {"iso": (Iso(0.5, opacity=1.0),)} if mode == "iso" else {"tf": SOFT_TF}
    s = RenderSettings.build(None, size=SIZE, mode=mode, ert=1.0, **kw)
    whole = renderer.render(volume, camera, s).rgba
    got = compositing.composite_segments(_segments(renderer, volume, camera, s, 13))
    assert whole[..., 3].max() > 0.05
    np.testing.assert_allclose(got, whole, atol=1e-4, rtol=0)


def test_visibility_order_against_rays():
    """Along 1000 random rays (perspective eyes inside and outside the grid, and orthographic),
    the bricks met in ray order appear in that order in visibility_order (numpy: the brick of each
    of many points along the ray)."""
    rng = np.random.default_rng(3)
    whole = bricked.WholeVolume((50, 30, 41), (1.0, 2.0, 0.5), (0.0, 0.0, 0.0), (0.0, 1.0), np.uint8)
    placements = bricked.plan(whole.dims, 9, 2)
    cuts = [np.array(sorted({p.lo[a] for p in placements})[1:]) - 0.5 for a in range(3)]
    index = {tuple(np.searchsorted(cuts[a], p.lo[a] - 0.5, side="right") for a in range(3)): k
             for k, p in enumerate(placements)}
    extent = (np.array(whole.dims) - 1) * np.array(whole.spacing)
    for trial in range(20):
        ortho = trial % 4 == 3
        eye = rng.uniform(-0.5, 1.5, 3) * extent if trial % 2 else rng.uniform(0.1, 0.9, 3) * extent
        target = rng.uniform(0.2, 0.8, 3) * extent
        camera = Camera(position=eye, target=target, up=(0, 0, 1), fov=60, ortho_height=40.0 if ortho else None)
        rank = np.empty(len(placements), int)
        rank[bricked.visibility_order(placements, camera, whole)] = np.arange(len(placements))
        e, right, up, fwd = camera.rays_basis(1.0)
        for _ in range(50):
            x, y = rng.uniform(-1, 1, 2)
            o, d = (e + x * right + y * up, fwd) if ortho else (e, fwd + x * right + y * up)
            t = np.linspace(0 if not ortho else -200, 200, 2500)
            q = (o + t[:, None] * (d / np.linalg.norm(d))) / np.array(whole.spacing)
            inside = np.all((q >= 0) & (q <= np.array(whole.dims) - 1), axis=1)
            cells = [tuple(np.searchsorted(cuts[a], v[a], side="right") for a in range(3)) for v in q[inside]]
            seq = [index[c] for c in cells]
            ranks = [rank[k] for k in seq]
            assert ranks == sorted(ranks)


def test_bad_brick_sizes_and_refused_settings(tmp_path):
    """Brick sizes outside 8..4096 or not integers, and shadows / the path tracer with bricks, are
    refused with one line; on the command line, exit 2 and no traceback."""
    for bad in (4, 0, -3, 5000, 12.5, "16", True):
        with pytest.raises(VkvolError, match="brick size must be an integer"):
            RenderSettings(brick_size=bad)
    with pytest.raises(VkvolError, match="bricked volumes render"):
        RenderSettings(brick_size=16, shadows="rays")
    with pytest.raises(VkvolError, match="bricked volumes render"):
        RenderSettings(brick_size=16, mode="pathtrace")
    for args in (("--brick-size", "3"), ("--brick-size", "abc"), ("--brick-size", "16", "--shadows", "rays")):
        p = subprocess.run([sys.executable, "-m", "vkvol", "render", "phantom:sphere:16", "--size", "16x16",
                            "-o", "x.png", *args], capture_output=True, text=True, cwd=tmp_path, timeout=300)
        assert p.returncode == 2, p.stderr
        assert len(p.stderr.strip().splitlines()) == 1 and "Traceback" not in p.stderr
        assert not (tmp_path / "x.png").exists()


def test_cli_brick_size_renders_the_same_image(tmp_path):
    """``--brick-size`` reaches the render and gives the one-image picture."""
    from vkvol.util.imageio import read_image
    common = ("phantom:marschner-lobb:24", "--size", "24x20")
    for name, extra in (("a.exr", ()), ("b.exr", ("--brick-size", "8"))):
        p = subprocess.run([sys.executable, "-m", "vkvol", "render", *common, *extra, "-o", name],
                           capture_output=True, text=True, cwd=tmp_path, timeout=300)
        assert p.returncode == 0, p.stderr
    np.testing.assert_allclose(read_image(tmp_path / "b.exr"), read_image(tmp_path / "a.exr"), atol=1e-5)


def test_segment_api_refuses_mismatched_input(renderer, volume):
    whole = bricked.WholeVolume.of(volume)
    p = bricked.plan(volume.dims, 16, 5)[0]
    with pytest.raises(VkvolError, match="shape"):
        renderer.render_segment(np.zeros((3, 3, 3), volume.data.dtype), p, whole, size=SIZE)
    with pytest.raises(VkvolError, match="placement axis"):
        bricked.Placement((10, 10, 10), (0, 0, 0), (11, 5, 5), (0, 0, 0), (11, 5, 5))
    with pytest.raises(VkvolError, match="gradient scale"):
        renderer.render_segment(volume.data[p.slices], p, whole, size=SIZE, gradient="directional-central")
    high = renderer.ctx.max_image_dimension_2d // 2 + 8
    with pytest.raises(VkvolError, match="twice the height"):
        renderer.render(volume, size=(4, high), brick_size=16)


def test_volume_longer_than_one_image_is_bricked(renderer):
    """4200 x 6 x 5 voxels (lavapipe's 3D limit is 4096): rendered bricked without being asked,
    and, seen from above orthographically, the pixels over x < 4000 equal the one-image render of
    the volume's first 4010 columns (the same rays: they enter through the top face)."""
    rng = np.random.default_rng(5)
    data = rng.random((5, 6, 4200)).astype(np.float32)
    big = vkvol.Volume(data)
    small = vkvol.Volume(np.ascontiguousarray(data[:, :, :4010]))
    limit = renderer.ctx.max_image_dimension_3d
    if limit >= 4200:
        pytest.skip(f"this device's 3D images hold {limit} voxels per axis")
    cam = Camera(position=(2099.5, 2.5, 50.0), target=(2099.5, 2.5, 0.0), up=(0, 1, 0), ortho_height=6.0)
    s = RenderSettings.build(None, size=(1400, 2), tf=SOFT_TF, value_range=(0.0, 1.0), jitter=False)
    a = renderer.render(big, cam, s)
    assert int(a.metadata["vkvol:bricks"]) >= 9
    b = renderer.render(small, cam, s)
    cols = np.arange(1400)
    x = (cols + 0.5) / 1400 * 4200 - 0.5 + (2099.5 - 2099.5)  # pixel centres in x (ortho width 4200)
    keep = x < 4000
    assert a.rgba[:, keep, 3].max() > 0.1
    # Positions near x = 4000 are floats with an ulp of 2^-10 voxel in the one image; in a brick
    # they are small numbers. The bound: how much the one-image render moves with half that ulp.
    moved = vkvol.Volume(small.data, origin=(2.0 ** -11, 0.0, 0.0))
    noise = float(np.abs(renderer.render(moved, cam, s).rgba - b.rgba)[:, keep].max())
    assert 1e-6 < noise < 1e-2
    np.testing.assert_allclose(a.rgba[:, keep], b.rgba[:, keep], atol=max(noise, 1e-5), rtol=0)
    # upload() and memory_bytes() see the bricks: the value texels (R32F) with the ghosts, and
    # the allocations' padding
    ghost = bricked.default_ghost()
    bricks = bricked.plan(big.dims, bricked.auto_brick_size(big.dims, limit, ghost), ghost)
    texels = sum(4 * int(np.prod(p.shape)) for p in bricks)
    assert texels > 4 * 4200 * 30
    assert texels <= renderer.memory_bytes(big)["value"] < 2 * texels
    for call in (lambda: renderer.render(big, cam, size=(8, 8), mode="pathtrace"),
                 lambda: list(renderer.render_progressive(big, cam, size=(8, 8), spp=1, every=1)),
                 lambda: renderer.render(big, cam, size=(8, 8), shadows="rays")):
        with pytest.raises(VkvolError, match="bricked volumes render"):
            call()
    live = renderer.live_counts()
    renderer.release(big)
    assert renderer.live_counts() != live


@pytest.mark.slow
def test_6000x512x512_uint8_renders(renderer):
    """A 6000 x 512 x 512 uint8 volume (1.5 GiB; over lavapipe's 4096 3D limit) renders bricked:
    a MIP looking down z of bright bars at known places shows them there and nothing else."""
    data = np.zeros((512, 512, 6000), np.uint8)
    bars = [(300, 40, 60), (2500, 200, 220), (5800, 400, 470)]  # x, y0, y1
    for x, y0, y1 in bars:
        data[100:400, y0:y1, x - 8:x + 8] = 255
    vol = vkvol.Volume(data)
    cam = Camera(position=(2999.5, 255.5, 2000.0), target=(2999.5, 255.5, 0.0), up=(0, 1, 0), ortho_height=512.0)
    t0 = time.perf_counter()
    res = renderer.render(vol, cam, size=(600, 52), mode="mip", tf=TransferFunction.from_points(
        [(0, 1, 1, 1), (1, 1, 1, 1)], [(0, 0), (1, 1)]), step=1.0)
    seconds = time.perf_counter() - t0
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    print(f"6000x512x512 uint8: {res.metadata['vkvol:bricks']} bricks, upload + first frame {seconds:.1f} s, "
          f"frame gpu {res.gpu_ms:.0f} ms, peak RSS {peak:.0f} MiB")
    a = res.rgba[..., 3]
    xs = (np.arange(600) + 0.5) / 600 * (512 * 600 / 52) + 2999.5 - 0.5 * 512 * 600 / 52
    ys = 255.5 + 256 - (np.arange(52) + 0.5) / 52 * 512
    expect = np.zeros_like(a, bool)
    for x, y0, y1 in bars:
        expect |= (np.abs(ys[:, None] - (y0 + y1 - 1) / 2) < (y1 - y0) / 2 - 3) & (np.abs(xs[None, :] - x + 0.5) < 5)
    near = np.zeros_like(a, bool)
    for x, y0, y1 in bars:
        near |= (np.abs(ys[:, None] - (y0 + y1 - 1) / 2) < (y1 - y0) / 2 + 12) & (np.abs(xs[None, :] - x + 0.5) < 20)
    assert expect.any() and np.all(a[expect] > 0.99)
    assert np.all(a[~near] < 1e-6)


def test_every_sample_belongs_to_exactly_one_brick(renderer, volume):
    """The bricks' sample counts add up to the one image's, for DVR (skipping off, ert = 1: every
    sample is fetched) and MIP, with and without jitter: no sample is lost or taken twice where a
    ray crosses a shared brick face, edge or corner (an orthographic view along a face diagonal
    puts many rays in brick planes)."""
    c = volume.center
    views = [default_camera(volume),
             Camera(position=c + np.array([0.0, 0.0, 60.0]), target=c, up=(0, 1, 0), ortho_height=40.0),
             Camera(position=c + np.array([40.0, 40.0, 0.0]), target=c, up=(0, 0, 1), ortho_height=45.0)]
    for camera in views:
        for kw in ({"skip_empty": False, "ert": 1.0, "tf": SOFT_TF}, {"mode": "mip", "jitter": False}):
            a = renderer.render(volume, camera, size=SIZE, count=True, **kw)
            b = renderer.render(volume, camera, size=SIZE, count=True, brick_size=11, **kw)
            assert a.counters["samples"] > 10000
            assert b.counters["samples"] == a.counters["samples"]
    # Unit spacing, rays straight down z from an integer height, step 1, no jitter: samples sit
    # at z = 31.5, 30.5, ... and the planes between bricks of 11 at z = 10.5 and 21.5, so some
    # samples' t equal a brick's t_in bit for bit: each must go to exactly one brick.
    unit = vkvol.Volume(volume.data)
    down = Camera(position=(18.0, 14.0, 60.0), target=(18.0, 14.0, 0.0), up=(0, 1, 0), ortho_height=34.0)
    a = renderer.render(unit, down, size=SIZE, count=True, mode="mip", jitter=False, step=1.0)
    b = renderer.render(unit, down, size=SIZE, count=True, mode="mip", jitter=False, step=1.0, brick_size=11)
    assert b.counters["samples"] == a.counters["samples"] > 10000
    np.testing.assert_allclose(b.rgba, a.rgba, atol=1e-6, rtol=0)


class _CountingSource:
    """A lazy array (not numpy: read piecewise, as a zarr or dask array) that records the largest
    single read."""

    def __init__(self, data):
        self._data, self.shape, self.dtype, self.ndim = data, data.shape, data.dtype, data.ndim
        self.largest = 0

    def __getitem__(self, key):
        out = np.array(self._data[key])
        self.largest = max(self.largest, out.size)
        return out


def test_lazy_sources_stay_lazy_when_bricked(renderer, volume, monkeypatch):
    """A lazy source is bricked without reading a brick whole: with slabs of 4 z-slices of the
    volume, every read is one slab (of the volume, or of a brick's upload) at most, and the
    image is the in-memory bricked image bit for bit."""
    from vkvol.util import slabs
    from vkvol.sources import upload
    slab = 4 * 29 * 37 * 2
    monkeypatch.setattr(slabs, "SLAB_BYTES", slab)
    monkeypatch.setattr(upload, "UPLOAD_SLAB_BYTES", slab)
    orig = slabs.slab_depth
    monkeypatch.setattr(slabs, "slab_depth", lambda shape, itemsize, max_bytes=None:
                        orig(shape, itemsize, max_bytes or slabs.SLAB_BYTES))
    data = (np.asarray(volume.data) * 60000).astype(np.uint16)
    source = _CountingSource(data)
    want = renderer.render(vkvol.Volume(data), size=SIZE, brick_size=16, tf=SOFT_TF).rgba
    got = renderer.render(vkvol.Volume(source), size=SIZE, brick_size=16, tf=SOFT_TF).rgba
    np.testing.assert_array_equal(got, want)
    brick = bricked.plan(volume.dims, 16, bricked.default_ghost())[0]
    assert 0 < source.largest * 2 <= slab
    assert source.largest < int(np.prod(brick.shape))
