"""Multiresolution OME-Zarr volumes (issue 16 part 3, multiresolution; docs/scaling.md).

Contracts: an OME-Zarr image written with the ``ome-zarr`` library reads back level by level
with its NGFF scale and translation as vkvol spacing and origin; ``--level auto`` picks the
level minimising |log2(voxel footprint / pixel footprint)| (checked against footprints worked
out by hand); ``--memory-budget`` moves to the finest level whose images fit; a level renders
the same image as the same voxels given as a plain numpy Volume (the peer); progressive
rendering yields the coarsest level, then the chosen one; ``vkvol info`` lists the levels.
The 2 GiB test (slow) writes an uncompressed, chunked uint16 1024^3 pyramid and renders it
within a 1 GiB budget, checking the uploaded bytes and the process's peak RSS.
"""

from __future__ import annotations

import json
import math
import subprocess
import sys
import warnings

import numpy as np
import pytest

import vkvol
from vkvol.cli import main as cli
from vkvol.errors import VkvolError

pytest.importorskip("ome_zarr", reason="ome-zarr not installed (pip install 'vkvol[scale]')")

from vkvol.sources.formats.omezarr import is_omezarr, read_multiscale  # noqa: E402
from vkvol.rendering.progressive import render_progressive  # noqa: E402
from vkvol.sources.multiscale import Level, Multiscale, parse_size  # noqa: E402

SPACING0 = (0.5, 0.75, 1.0)  # x, y, z
ORIGIN0 = (2.0, -3.0, 1.5)


def _downsample(a: np.ndarray) -> np.ndarray:
    """2x2x2 block means (odd edges dropped), rounded back to the dtype."""
    z, y, x = (n // 2 * 2 for n in a.shape)
    b = a[:z, :y, :x].astype(np.float64).reshape(z // 2, 2, y // 2, 2, x // 2, 2).mean(axis=(1, 3, 5))
    return np.rint(b).astype(a.dtype)


def _transforms(k: int, spacing0=SPACING0, origin0=ORIGIN0):
    """NGFF transforms of level k (axes z, y, x): scale 2^k s0; a block mean's centre sits
    (2^k - 1) / 2 level-0 voxels after level 0's first centre."""
    s = [spacing0[i] * 2**k for i in (2, 1, 0)]
    t = [origin0[i] + (2**k - 1) / 2 * spacing0[i] for i in (2, 1, 0)]
    return [{"type": "scale", "scale": s}, {"type": "translation", "translation": t}]


def write_pyramid(path, pyramid, chunks=(16, 16, 16), spacing0=SPACING0, origin0=ORIGIN0):
    """An OME-Zarr image of ``pyramid`` (numpy or dask arrays, finest first), uncompressed."""
    import dask.array as da
    import zarr
    from ome_zarr.writer import write_multiscale
    group = zarr.open_group(str(path), mode="w")
    arrays = [p if hasattr(p, "compute") else da.from_array(p, chunks=chunks) for p in pyramid]
    with warnings.catch_warnings():  # NGFF translations need the (deprecated) explicit transforms
        warnings.simplefilter("ignore", DeprecationWarning)
        write_multiscale(arrays, group, axes="zyx",
                         coordinate_transformations=[_transforms(k, spacing0, origin0) for k in range(len(pyramid))],
                         storage_options=dict(chunks=chunks, compressors=None))
    return str(path)


@pytest.fixture(scope="module")
def pyramid():
    """A blob field, 64 x 48 x 40 (x, y, z) uint16, and its three coarser levels."""
    z, y, x = np.meshgrid(np.linspace(-1, 1, 40), np.linspace(-1, 1, 48), np.linspace(-1, 1, 64), indexing="ij")
    field = np.exp(-3 * (x**2 + (y - 0.2) ** 2 + z**2)) + 0.5 * np.exp(-20 * ((x - 0.5) ** 2 + y**2 + z**2))
    levels = [np.rint(field / field.max() * 60000).astype(np.uint16)]
    for _ in range(3):
        levels.append(_downsample(levels[-1]))
    return levels


@pytest.fixture(scope="module")
def image(pyramid, tmp_path_factory):
    return write_pyramid(tmp_path_factory.mktemp("omezarr") / "blob.ome.zarr", pyramid)


def test_levels_read_back_with_their_spacing_and_origin(image, pyramid):
    assert is_omezarr(image)
    ms = read_multiscale(image)
    assert len(ms) == 4
    for k, lv in enumerate(ms.levels):
        assert lv.shape == pyramid[k].shape
        assert np.array_equal(np.asarray(lv.data), pyramid[k])
        np.testing.assert_allclose(lv.spacing, np.array(SPACING0) * 2**k, rtol=1e-12)
        np.testing.assert_allclose(lv.origin, np.array(ORIGIN0) + (2**k - 1) / 2 * np.array(SPACING0), rtol=1e-12)
        assert lv.nbytes == pyramid[k].nbytes
    # The format reader gives level 0 as a lazy Volume with the same frame.
    vol = vkvol.load(image)
    assert vol.dims == (64, 48, 40) and vol.spacing == SPACING0 and vol.origin == ORIGIN0
    assert not isinstance(vol.data, np.ndarray)


def test_info_lists_the_levels(image, capsys):
    assert cli.main(["info", image]) == 0
    out = capsys.readouterr().out
    for k, (dims, b) in enumerate([("64 x 48 x 40", "240.0 KiB"), ("32 x 24 x 20", "30.0 KiB"),
                                   ("16 x 12 x 10", "3.8 KiB"), ("8 x 6 x 5", "480 B")]):
        spacing = " x ".join(f"{s * 2**k:g}" for s in SPACING0)
        line = next(l for l in out.splitlines() if l.split()[:1] == [str(k)] and dims in l)
        assert spacing in line and b in line and "uint16" in line


def _synthetic(footprints, shape=(8, 8, 8)) -> Multiscale:
    return Multiscale([Level(k, str(k), np.zeros(shape, np.uint8), (f, f, f), (0.0, 0.0, 0.0))
                       for k, f in enumerate(footprints)])


def test_auto_level_matches_the_pixel_footprint():
    """Ortho: pixel = height / rows. Levels of voxel size 1, 2, 4, 8: a pixel of 2.5 world units
    is nearest (in log2) to 2 (|log2 0.8| = 0.32 vs |log2 1.6| = 0.68); 3 lies nearer 4; 100
    picks the coarsest, 0.01 the finest. Perspective: pixel = 2 d tan(fov/2) / rows."""
    ms = _synthetic([1.0, 2.0, 4.0, 8.0])
    center = np.array([3.5, 3.5, 3.5])  # of level 0's box, voxels 0..7 at spacing 1
    for height, rows, want in ((250.0, 100, 1), (300.0, 100, 2), (1e4, 100, 3), (1.0, 100, 0)):
        cam = vkvol.Camera(position=tuple(center + [0, 50, 0]), target=tuple(center), ortho_height=height)
        assert ms.pixel_footprint(cam, (100, rows)) == pytest.approx(height / rows)
        assert ms.choose(cam, (100, rows)) == want
    d, fov, rows = 40.0, 30.0, 64
    cam = vkvol.Camera(position=tuple(center + [d, 0, 0]), target=tuple(center), fov=fov)
    pixel = 2 * d * math.tan(math.radians(fov / 2)) / rows  # 0.3349
    assert ms.pixel_footprint(cam, (64, rows)) == pytest.approx(pixel)
    assert ms.choose(cam, (64, rows)) == 0
    assert ms.choose(cam, (64, rows), level=2) == 2


def test_budget_moves_to_the_finest_level_that_fits():
    """uint8 is stored as 2-byte texels; precomputed gradients add 4 bytes a voxel (RGBA8)."""
    ms = _synthetic([1.0, 2.0, 4.0], shape=(16, 16, 16))
    ms.levels[1] = Level(1, "1", np.zeros((8, 8, 8), np.uint8), (2.0,) * 3, (0.0,) * 3)
    ms.levels[2] = Level(2, "2", np.zeros((4, 4, 4), np.uint8), (4.0,) * 3, (0.0,) * 3)
    assert [ms.device_bytes(k) for k in range(3)] == [8192, 1024, 128]
    assert ms.device_bytes(0, gradient="precomputed") == 8192 + 4 * 4096
    cam = vkvol.Camera(position=(0, 50, 0), target=(0, 0, 0), ortho_height=1.0)
    assert ms.choose(cam, (64, 64), level=0, memory_budget=8192) == 0
    assert ms.choose(cam, (64, 64), level=0, memory_budget="8KiB") == 0
    assert ms.choose(cam, (64, 64), level=0, memory_budget=8191) == 1
    assert ms.choose(cam, (64, 64), level=0, memory_budget=1024, gradient="precomputed") == 2
    with pytest.raises(VkvolError, match="no level .* fits the memory budget of 100 B"):
        ms.choose(cam, (64, 64), memory_budget=100)
    assert parse_size("1GiB") == 2**30 and parse_size("1.5GB") == 1_500_000_000 and parse_size("512MiB") == 2**29
    for bad in ("lots", "-1GiB", "0", "1 parsecs"):
        with pytest.raises(VkvolError, match="memory budget"):
            parse_size(bad)


def test_a_level_renders_as_the_same_voxels_in_a_numpy_volume(image, pyramid, tmp_path):
    """``vkvol render IMAGE --level 1`` equals rendering level 1's array as a .npy file with the
    level's spacing and origin (bit for bit: the same texels, uploaded from zarr slabs or numpy)."""
    np.save(tmp_path / "l1.npy", pyramid[1])
    spacing = ",".join(f"{s * 2:g}" for s in SPACING0)
    origin = ",".join(f"{o + 0.5 * s:g}" for o, s in zip(ORIGIN0, SPACING0))
    common = ["--size", "40x32", "--azimuth", "30", "--tf", "grayscale"]
    assert cli.main(["render", image, "--level", "1", *common, "-o", str(tmp_path / "a.exr")]) == 0
    assert cli.main(["render", str(tmp_path / "l1.npy"), "--spacing", spacing, "--origin", origin, *common,
                     "-o", str(tmp_path / "b.exr")]) == 0
    from vkvol.util.imageio import read_image
    a, b = read_image(tmp_path / "a.exr"), read_image(tmp_path / "b.exr")
    assert a[..., 3].max() > 0.1
    np.testing.assert_array_equal(a, b)


def test_progressive_yields_the_coarsest_then_the_chosen_level(image):
    ms = read_multiscale(image)
    with vkvol.Renderer() as r:
        results = list(render_progressive(r, ms, size=(32, 24), level=1))
        assert [res.metadata["vkvol:level"] for res in results] == ["3", "1"]
        cam = vkvol.default_camera(ms.volume(3))
        direct = r.render(ms.volume(1), cam, size=(32, 24))
        np.testing.assert_array_equal(results[-1].rgba, direct.rgba)
        assert not np.array_equal(results[0].rgba, results[1].rgba)
        only = list(render_progressive(r, ms, size=(32, 24), level=3))
        assert [res.metadata["vkvol:level"] for res in only] == ["3"]


def test_batch_frames_pick_their_level_by_camera(image, tmp_path):
    """A batch (vkvol.distributed, serial here) picks each frame's level for its own camera: a
    distant orthographic view takes a coarse level, a close one the finest; with --level 1 the
    frame's pixels equal ``vkvol render IMAGE --level 1``'s (the batch's file also records
    ``vkvol:level``)."""
    from vkvol.util.imageio import read_image, read_metadata
    import vkvol.distributed as vd
    far, near = (dict(volume=image, size=[16, 16], ortho=h) for h in (200.0, 5.0))
    results = vd.render_many(None, [far, near, far])
    assert [r.metadata["vkvol:level"] for r in results] == ["3", "0", "3"]
    out = vd.render_many(None, [dict(volume=image, size=[24, 16], level="1")], [tmp_path / "b.png"])
    assert cli.main(["render", image, "--size", "24x16", "--level", "1", "-o", str(tmp_path / "r.png")]) == 0
    assert out == [str(tmp_path / "b.png")]
    np.testing.assert_array_equal(read_image(tmp_path / "b.png"), read_image(tmp_path / "r.png"))
    assert read_metadata(tmp_path / "b.png")["vkvol:level"] == "1"


def test_bad_level_and_budget_are_one_line_exit_2(image, tmp_path, capsys):
    out = str(tmp_path / "x.png")
    for argv, words in ((["render", image, "--level", "7"], "has levels 0 to 3"),
                        (["render", image, "--level", "fine"], "level must be auto or a level number"),
                        (["render", image, "--memory-budget", "10B"], "no level of"),
                        (["render", "phantom:sphere:8", "--level", "1"], "is not one")):
        assert cli.main([*argv, "-o", out]) == 2
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and words in err
    assert not (tmp_path / "x.png").exists()


@pytest.mark.slow
def test_a_2gib_omezarr_renders_within_a_1gib_budget(tmp_path):
    """A uint16 1024^3 level 0 (2 GiB, uncompressed, 64x256x256 chunks) and three coarser levels,
    written chunk by chunk. Asked for level 0 within 1 GiB, the renderer takes level 1 (512^3:
    256 MiB of R16 texels; level 0 would need 2 GiB); a fresh process's device images stay
    within the budget and its peak RSS (lavapipe keeps device memory in host memory) under
    1 GiB, less than level 0's source bytes. ``vkvol info`` lists the four levels."""
    import dask.array as da

    def blob(n, k):
        s0 = 1.0 / 1024
        def block(block_info=None):
            (z0, z1), (y0, y1), (x0, x1) = block_info[None]["array-location"]
            c = lambda a, b: ((np.arange(a, b) + 0.5) * 2**k * s0 - 0.5).astype(np.float32)  # noqa: E731
            z, y, x = c(z0, z1)[:, None, None], c(y0, y1)[None, :, None], c(x0, x1)[None, None, :]
            return (60000 * np.exp(-8 * (x * x + y * y + z * z))).astype(np.uint16)
        ch = (min(64, n), min(256, n), min(256, n))
        return da.map_blocks(block, dtype=np.uint16, chunks=tuple(tuple([c] * (n // c)) for c in ch))

    path = tmp_path / "big.ome.zarr"
    import dask
    with dask.config.set(scheduler="threads", num_workers=2):
        write_pyramid(path, [blob(1024 >> k, k) for k in range(4)], chunks=(64, 256, 256),
                      spacing0=(1.0, 1.0, 1.0), origin0=(0.0, 0.0, 0.0))
    ms = read_multiscale(path)
    assert ms.levels[0].nbytes == 2 * 2**30
    code = f"""
import json, resource, vkvol
from vkvol.sources.formats.omezarr import read_multiscale
from vkvol.rendering.progressive import render_progressive
ms = read_multiscale({str(path)!r})
with vkvol.Renderer() as r:
    results = list(render_progressive(r, ms, size=(64, 64), level=0, memory_budget="1GiB"))
    mem = r.memory_bytes(ms.volume(int(results[-1].metadata["vkvol:level"])))
    alpha = float(results[-1].rgba[..., 3].max())
hwm = [int(l.split()[1]) * 1024 for l in open("/proc/self/status") if l.startswith("VmHWM")][0]
print(json.dumps(dict(levels=[x.metadata["vkvol:level"] for x in results], mem=mem, hwm=hwm, alpha=alpha)))
"""
    run = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=900)
    assert run.returncode == 0, run.stderr[-2000:]
    got = json.loads(run.stdout.strip().splitlines()[-1])
    assert got["levels"] == ["3", "1"]
    assert got["mem"]["value"] == 512**3 * 2
    assert sum(v for k, v in got["mem"].items()) <= 2**30
    assert got["alpha"] > 0.1
    assert got["hwm"] < 2**30, f"peak RSS {got['hwm'] / 2**20:.0f} MiB"
    info = subprocess.run([sys.executable, "-m", "vkvol", "info", str(path)], capture_output=True, text=True,
                          timeout=600)
    assert info.returncode == 0, info.stderr
    for dims, size in (("1024 x 1024 x 1024", "2.0 GiB"), ("512 x 512 x 512", "256.0 MiB"),
                       ("256 x 256 x 256", "32.0 MiB"), ("128 x 128 x 128", "4.0 MiB")):
        assert any(dims in l and size in l for l in info.stdout.splitlines()), info.stdout
