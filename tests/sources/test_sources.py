"""Volumes that are not loaded whole (issue 16): numpy memmaps, zarr arrays and dask arrays
render bit for bit what the same voxels in memory render, and are only ever read slab by slab."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

import vkvol
from vkvol.util import slabs
from vkvol.sources import upload
from vkvol.classify.classification import auto_window
from vkvol.errors import VkvolError
from vkvol.util.imageio import read_image


def _data(dtype="uint16", shape=(21, 18, 26)):
    """A blob with noise: non-trivial bricks, gradients and histogram."""
    base = vkvol.phantom("sphere", 24).data
    z, y, x = (np.linspace(0, s - 1, n).astype(int) for s, n in zip(base.shape, shape))
    b = base[np.ix_(z, y, x)].astype(np.float64)
    b = (b - b.min()) / (b.max() - b.min())
    rng = np.random.default_rng(7)
    b = np.clip(b + rng.normal(scale=0.02, size=b.shape), 0, 1)
    if np.dtype(dtype).kind == "f":
        return (b * 1000 - 300).astype(dtype)
    return (b * np.iinfo(dtype).max).astype(dtype)


class _Recorder:
    """A lazy array-like over numpy that records every read (the largest one must be a slab),
    and has no __array__, so anything that converts the whole volume fails loudly."""

    def __init__(self, data):
        self._data, self.shape, self.dtype, self.ndim = data, data.shape, data.dtype, data.ndim
        self.reads = []

    def __getitem__(self, key):
        out = self._data[key]
        self.reads.append(out.nbytes)
        return out


@pytest.fixture
def small_slabs(monkeypatch):
    """Slabs of ~4 z-slices, so small test volumes go through many slabs."""
    monkeypatch.setattr(slabs, "SLAB_BYTES", 4 * 18 * 26 * 2)
    monkeypatch.setattr(upload, "UPLOAD_SLAB_BYTES", 4 * 18 * 26 * 2)
    orig = slabs.slab_depth
    monkeypatch.setattr(slabs, "slab_depth", lambda shape, itemsize, max_bytes=None:
                        orig(shape, itemsize, max_bytes or slabs.SLAB_BYTES))
    return 4 * 18 * 26 * 4


def _renders(renderer, vol, **kw):
    out = [renderer.render(vol, size=(36, 28), **kw).rgba]
    out.append(renderer.render(vol, size=(36, 28), gradient="directional-central", tf=vkvol.TransferFunction.preset("ct-bone"), **kw).rgba)
    out.append(renderer.render(vol, size=(36, 28), mode="iso", iso=[vkvol.Iso(float(np.mean(vol.value_range)))]).rgba)
    renderer.release(vol)
    return out


def _assert_same(got, want):
    for i, (g, w) in enumerate(zip(got, want)):
        np.testing.assert_array_equal(g, w, err_msg=f"render {i}")


@pytest.mark.parametrize("dtype", ["uint16", "uint8", "float32"])
def test_a_lazy_source_is_read_by_slabs_and_renders_the_in_memory_image(renderer, small_slabs, dtype):
    """A Volume over an array-like that only supports slicing (no np.asarray) renders DVR,
    a directional gradient mode (its gradient scale is sampled slab by slab) and iso bit for
    bit as the numpy array does; every read is at most one slab; value range and auto window
    equal the in-memory ones."""
    data = _data(dtype)
    want = _renders(renderer, vkvol.Volume(data))
    rec = _Recorder(data)
    vol = vkvol.Volume(rec, name="lazy")
    assert vol.data is rec
    assert vol.value_range == (float(data.min()), float(data.max()))
    assert auto_window(rec) == auto_window(data)
    _assert_same(_renders(renderer, vol), want)
    assert rec.reads and max(rec.reads) <= small_slabs


def test_zarr_and_dask_sources_render_the_in_memory_image(renderer, tmp_path, small_slabs):
    """A zarr array (chunked unlike the slabs) and a dask array over it render bit for bit what
    the in-memory array renders."""
    zarr = pytest.importorskip("zarr", reason="zarr is not installed (pip install 'vkvol[scale]')")
    da = pytest.importorskip("dask.array", reason="dask is not installed (pip install 'vkvol[scale]')")
    data = _data("uint16")
    want = _renders(renderer, vkvol.Volume(data))
    z = zarr.open(str(tmp_path / "v.zarr"), mode="w", shape=data.shape, dtype=data.dtype, chunks=(5, 7, 9))
    z[:] = data
    _assert_same(_renders(renderer, vkvol.Volume(z)), want)
    _assert_same(_renders(renderer, vkvol.Volume(da.from_zarr(z))), want)
    # a dask graph that is not a stored array: computed slab by slab
    lazy = (da.from_array(data.astype(np.float32), chunks=(3, 18, 26)) + 0.25).astype(np.uint16)
    _assert_same(_renders(renderer, vkvol.Volume(lazy)), want)


def test_a_memmap_renders_the_in_memory_image_and_lets_its_pages_go(renderer, tmp_path, small_slabs):
    """A .npy read with mmap (vkvol.load) renders what np.load renders; the slab reader finds
    the mapping behind views of it (flipped axes too) and never behind a copy-on-write map."""
    data = _data("int16")
    np.save(tmp_path / "v.npy", data)
    vol = vkvol.load(tmp_path / "v.npy")
    assert slabs.shared_mapping(vol.data) is not None
    assert slabs.shared_mapping(np.flip(vol.data, 1)) is not None
    assert slabs.shared_mapping(np.load(tmp_path / "v.npy", mmap_mode="c")) is None
    assert slabs.shared_mapping(data) is None
    _assert_same(_renders(renderer, vol), _renders(renderer, vkvol.Volume(np.load(tmp_path / "v.npy"))))


def test_lazy_sources_are_checked_like_arrays(tmp_path, small_slabs):
    """NaN anywhere in a lazy float source is refused in words; a lazy bool dask array becomes
    uint8 lazily; a 2D array-like is refused."""
    da = pytest.importorskip("dask.array", reason="dask is not installed (pip install 'vkvol[scale]')")
    data = _data("float32")
    data[-1, 3, 4] = np.nan
    with pytest.raises(VkvolError, match="NaN or Inf"):
        vkvol.Volume(_Recorder(data))
    b = vkvol.Volume(da.from_array(_data("uint8") > 128, chunks=(4, 18, 26)))
    assert b.data.dtype == np.uint8 and b.value_range == (0.0, 1.0)
    with pytest.raises(VkvolError, match="3D"):
        vkvol.Volume(_Recorder(np.zeros((4, 5), np.uint8)))


def _cli(*args, env=None):
    return subprocess.run([sys.executable, "-m", "vkvol.cli", *map(str, args)], capture_output=True, text=True,
                          timeout=300, env=env)


def test_cli_renders_a_zarr_folder_and_a_memmapped_npy_alike(tmp_path):
    """`vkvol render` of a .zarr folder, of a .npy (read with mmap) and `vkvol info` of the
    folder: the two PNGs are identical pixel for pixel, and info reads dims and values."""
    zarr = pytest.importorskip("zarr", reason="zarr is not installed (pip install 'vkvol[scale]')")
    data = _data("uint8", (30, 20, 25))
    np.save(tmp_path / "v.npy", data)
    z = zarr.open(str(tmp_path / "v.zarr"), mode="w", shape=data.shape, dtype=data.dtype, chunks=(8, 20, 25))
    z[:] = data
    for name in ("v.npy", "v.zarr"):
        proc = _cli("render", tmp_path / name, "-o", tmp_path / f"{name}.png", "--size", "48x40", "--auto")
        assert proc.returncode == 0, proc.stderr
    np.testing.assert_array_equal(read_image(tmp_path / "v.npy.png"), read_image(tmp_path / "v.zarr.png"))
    info = _cli("info", tmp_path / "v.zarr")
    assert info.returncode == 0, info.stderr
    assert "25 x 20 x 30 voxels" in info.stdout and f"uint8, {data.min()} .. {data.max()}" in info.stdout


def test_a_zarr_group_without_a_volume_is_refused_in_one_line(tmp_path):
    """A group with several arrays, none named volume/data/0: exit 2, one line naming them."""
    zarr = pytest.importorskip("zarr", reason="zarr is not installed (pip install 'vkvol[scale]')")
    g = zarr.open_group(str(tmp_path / "g.zarr"), mode="w")
    g.create_array("a", shape=(4, 4, 4), dtype="uint8")
    g.create_array("b", shape=(4, 4, 4), dtype="uint8")
    proc = _cli("render", tmp_path / "g.zarr", "-o", tmp_path / "g.png")
    assert proc.returncode == 2 and len(proc.stderr.strip().splitlines()) == 1, proc.stderr
    assert "'a', 'b'" in proc.stderr and not (tmp_path / "g.png").exists()


@pytest.mark.parametrize("dtype", ["uint8", "int16"])
def test_an_upload_reads_an_8_or_16_bit_source_once(renderer, small_slabs, dtype):
    """Uploading a fresh 8- or 16-bit volume reads each voxel once: the value range is taken
    from each slab while the upload converts it, not in a pass of its own; it equals numpy's."""
    data = _data(dtype)
    rec = _Recorder(data)
    vol = vkvol.Volume(rec)
    renderer.upload(vol)
    assert sum(rec.reads) == data.nbytes and len(rec.reads) > 3
    assert vol.value_range == (float(data.min()), float(data.max()))
    got = renderer.render(vol, size=(36, 28)).rgba
    renderer.release(vol)
    want = renderer.render(vkvol.Volume(data.copy()), size=(36, 28)).rgba
    np.testing.assert_array_equal(got, want)
