"""Streamed upload (issue 16): texels made slab by slab, the one-read brick pass, and the host
memory a large upload takes."""

from __future__ import annotations

import json
import subprocess
import sys
import textwrap

import numpy as np
import pytest

import vkvol
from vkvol.contract import layout
from vkvol.rendering import reference
from vkvol.util import slabs
from vkvol.sources import upload
from vkvol.classify.skipping import decode_ordered
from vkvol.sources.upload import Upload


def _reference_texels(data: np.ndarray, u: Upload) -> np.ndarray:
    """The texel contract in float64: R16 holds t = (v - offset) * 65535 / scale (an integer
    for every integer dtype), float formats hold v rounded to the format."""
    if u.fmt == "r16":
        t = (data.astype(np.float64) - u.offset) * 65535.0 / u.scale
        assert np.all(t == np.round(t)) and t.min() >= 0 and t.max() <= 65535
        return t.astype(np.uint16)
    return data.astype(np.float16 if u.fmt == "r16f" else np.float32)


@pytest.mark.parametrize("dtype", ["uint8", "int8", "uint16", "int16", "int32", "uint32", "float32",
                                   "float64"])
def test_texels_into_writes_the_texel_contract_in_place(dtype):
    """Upload.texels_into fills a given array (as mapped staging memory is) with exactly the
    texels of the contract, for every dtype, including each dtype's extremes; a slab of a
    non-contiguous view (a flipped axis) too."""
    rng = np.random.default_rng(0)
    dt = np.dtype(dtype)
    if dt.kind in "iu":
        info = np.iinfo(dt)
        lo, hi = (info.min, info.max) if dt.itemsize <= 2 else (info.min + 5, info.min + 65540)
        data = rng.integers(lo, hi, (6, 5, 7), endpoint=True).astype(dt)
        data.flat[:2] = lo, hi
    else:
        data = (rng.normal(size=(6, 5, 7)) * 1e3).astype(dt)
    for precision in ("auto", "half") if dt.kind == "f" else ("auto",):
        u = Upload.choose(data, precision)
        want = _reference_texels(data, u)
        out = np.full(data.shape, 7, u.texel_dtype)
        u.texels_into(data, out)
        np.testing.assert_array_equal(out, want)
        flipped = data[:, ::-1]
        out2 = np.empty(data.shape, u.texel_dtype)
        u.texels_into(flipped, out2)
        np.testing.assert_array_equal(out2, want[:, ::-1])


def test_32bit_integer_storage_uses_the_given_or_streamed_range():
    """Upload.choose of 32-bit integers reads only the range: the one given, else one computed
    slab by slab, which equals numpy's."""
    data = np.arange(2 * 3 * 4, dtype=np.int32).reshape(2, 3, 4) * 1000 - 7
    assert Upload.choose(data) == Upload("r16", 65535.0, -7.0)
    assert Upload.choose(data, value_range=(-7.0, 1e6)) == Upload("r32f", 1.0, 0.0)
    assert slabs.data_range(np.lib.stride_tricks.as_strided(data)) == (-7.0, 22993.0)


def _ordered(v: np.ndarray) -> np.ndarray:
    """brick_minmax.comp's ordered(), written out in numpy: the reference for the decode."""
    u = np.asarray(v, np.float32).view(np.uint32)
    return np.where(u & 0x80000000, ~u, u | 0x80000000).astype(np.uint32)


def test_ordered_float_images_sort_like_the_floats_and_decode_exactly():
    """The shader's order-preserving integer image of a float (atomicMin/Max on it pick the
    float min/max) decodes back to the same float bits for negatives, zero, tiny and huge."""
    v = np.array([-3.0e38, -1.5, -1e-40, 0.0, 1e-40, 2.0 ** -20, 1.0, 65535.0, 3.0e38], np.float32)
    bits = _ordered(v)
    assert np.all(np.diff(bits.astype(np.int64)) > 0)
    np.testing.assert_array_equal(decode_ordered(bits).view(np.uint32), v.view(np.uint32))


@pytest.mark.parametrize("shape", [(9, 10, 17), (8, 16, 24), (3, 25, 2 * layout.BRICK_SIZE + 2)])
def test_one_read_brick_pass_equals_the_apron_ranges(renderer, shape):
    """The brick pass reads each voxel once and merges each brick's apron from its neighbours'
    classes; the ranges equal numpy's apron min/max exactly, on grids whose last brick holds
    1, 2 or a full brick of voxels, with negative, zero and positive values."""
    rng = np.random.default_rng(sum(shape))
    data = rng.normal(size=shape).astype(np.float32)
    data.flat[::11] = 0.0
    vol = vkvol.Volume(data)
    gv = renderer.upload(vol)
    renderer.render(vol, size=(4, 4))
    np.testing.assert_array_equal(gv.brick_ranges, reference.brick_ranges(data))
    renderer.release(vol)


@pytest.mark.parametrize("dtype", ["uint8", "int16", "float32"])
def test_upload_in_many_slabs_renders_what_one_slab_renders(renderer, monkeypatch, dtype):
    """An upload in slabs of one or three z-slices (the last one short) gives bit for bit the
    image and brick ranges of an upload in a single slab."""
    rng = np.random.default_rng(4)
    base = vkvol.phantom("sphere", 20).data
    lo, hi = float(base.min()), float(base.max())
    scaled = (base - lo) / (hi - lo)
    data = (scaled * 200 - (100 if dtype == "int16" else 0)).astype(dtype)
    data += rng.integers(0, 3, data.shape).astype(dtype)

    def render(slab_bytes):
        monkeypatch.setattr(upload, "UPLOAD_SLAB_BYTES", slab_bytes)
        vol = vkvol.Volume(data.copy())
        result = renderer.render(vol, size=(40, 32), gradient="central")
        ranges = renderer.upload(vol).brick_ranges.copy()
        renderer.release(vol)
        return result.rgba, ranges

    slice_bytes = data.shape[1] * data.shape[2] * 4
    whole = render(1 << 30)
    for slab_bytes in (slice_bytes, 3 * slice_bytes):
        got = render(slab_bytes)
        np.testing.assert_array_equal(got[0], whole[0])
        np.testing.assert_array_equal(got[1], whole[1])
    assert whole[0][..., 3].max() > 0.1  # the scene shows something


_RSS_CHILD = textwrap.dedent("""
    import json, sys
    import numpy as np
    import vkvol
    path, mode = sys.argv[1], sys.argv[2]
    # VmHWM, not getrusage's ru_maxrss: Linux carries ru_maxrss across fork + exec, so the
    # child would report the (large) test process's peak.
    def rss(key="VmRSS:"):
        with open("/proc/self/status") as fh:
            return next(int(l.split()[1]) * 1024 for l in fh if l.startswith(key))
    with vkvol.Renderer(validation=False) as r:
        # The same pipeline variant compiled first: LLVM's compile (lavapipe) is not the upload.
        r.render(vkvol.Volume(np.load(path, mmap_mode="r")[:16, :16, :16].copy()), size=(64, 64))
        base = rss()
        vol = vkvol.load(path) if mode == "mmap" else vkvol.Volume(np.load(path))
        r.render(vol, size=(64, 64))
        device = sum(r.memory_bytes(vol).values())
        peak = rss("VmHWM:")
        print(json.dumps({"base": base, "peak": peak, "device": device, "source": vol.nbytes}))
""")


def _peak_host_bytes(path, mode) -> dict:
    proc = subprocess.run([sys.executable, "-c", _RSS_CHILD, str(path), mode], capture_output=True,
                          text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr[-2000:]
    return json.loads(proc.stdout.strip().splitlines()[-1])


def _write_npy(path, shape, dtype=np.uint8):
    """A memmapped .npy of smooth non-trivial values, written slab by slab."""
    out = np.lib.format.open_memmap(path, mode="w+", dtype=dtype, shape=shape)
    x = np.arange(shape[2], dtype=np.uint32)[None, :]
    y = np.arange(shape[1], dtype=np.uint32)[:, None]
    for z in range(0, shape[0], 16):
        zz = np.arange(z, min(z + 16, shape[0]), dtype=np.uint32)[:, None, None]
        out[z:z + 16] = ((x * 3 + y * 5 + zz * 7) // 16 % 251).astype(dtype)
    out.flush()
    del out


@pytest.mark.slow
def test_memmapped_upload_stays_within_512_mib_of_host_memory(tmp_path):
    """Rendering a 600 MiB uint8 .npy read with mmap adds at most 512 MiB of host memory (peak
    RSS of the process less its RSS before, less the renderer's device images, which lavapipe
    keeps in host memory). Whole-volume temporaries (the old int32 texel pass: 2.4 GiB) or
    keeping the mapped file's pages resident (600 MiB) would exceed it."""
    path = tmp_path / "big.npy"
    _write_npy(path, (600, 1024, 1024))
    got = _peak_host_bytes(path, "mmap")
    assert got["source"] == 600 << 20
    overhead = got["peak"] - got["base"] - got["device"]
    assert overhead <= 512 << 20, {k: v / 2**20 for k, v in got.items()}


@pytest.mark.slow
def test_in_memory_upload_stays_within_source_plus_256_mib(tmp_path):
    """Rendering a 384 MiB uint8 volume held in memory adds at most its own bytes + 256 MiB of
    host memory besides the device images (the old texel pass alone made 1.5 GiB of int32)."""
    path = tmp_path / "ram.npy"
    _write_npy(path, (384, 1024, 1024))
    got = _peak_host_bytes(path, "ram")
    overhead = got["peak"] - got["base"] - got["device"]
    assert overhead <= got["source"] + (256 << 20), {k: v / 2**20 for k, v in got.items()}


def _upload_and_read_back(renderer, data, depth, buffers, host_fill=False):
    """Upload ``data`` slab by slab (``depth`` z-slices, ``buffers`` staging buffers) into a fresh
    image (``host_fill``: written in place where the device allows it) and read its texels back."""
    from vkvol import gpu
    from vkvol.gpu.image import READBACK
    u = Upload.choose(data)
    fill, _ = u.slab_filler(data)
    nz, ny, nx = data.shape
    img = gpu.Image(renderer.ctx, (nx, ny, nz), u.fmt, gpu.SAMPLED | READBACK, view="3d", host_fill=host_fill)
    try:
        img.upload_slabs(renderer.submitter, fill, depth, buffers=buffers)
        assert img.linear == (host_fill and renderer.ctx.device_type == "cpu")
        return img.download(renderer.submitter), u
    finally:
        img.destroy()


@pytest.mark.parametrize("dtype", ["uint8", "uint16"])
def test_double_buffered_upload_writes_exactly_the_texels(renderer, tmp_path, monkeypatch, dtype):
    """Two (or three) staging buffers in flight, slabs that do not divide the depth (1, 3, 4 of
    11 slices, and one slab larger than the volume), from memory and from a memmap, with the
    background prefault of the image's pages on (tiny chunks, so it runs on a small image), and
    the in-place fill of a LINEAR image on a CPU device (rows of 53 texels: padded pitches):
    the image read back holds exactly the texel contract's values (R16 t = v * 257 for uint8,
    t = v for uint16), computed independently in float64."""
    from vkvol.gpu import memory
    monkeypatch.setattr(memory.Prefault, "CHUNK", 4096)
    rng = np.random.default_rng(11)
    info = np.iinfo(dtype)
    data = rng.integers(info.min, info.max, (11, 37, 53), endpoint=True).astype(dtype)
    data.flat[:2] = info.min, info.max
    path = tmp_path / "v.npy"
    np.save(path, data)
    mapped = np.load(path, mmap_mode="r")
    want = _reference_texels(data, Upload.choose(data))
    for source in (data, mapped):
        for depth, buffers, host_fill in ((1, 2, False), (3, 2, False), (4, 3, False), (64, 2, False),
                                          (3, 1, False), (3, 2, True), (64, 2, True)):
            got, u = _upload_and_read_back(renderer, source, depth, buffers, host_fill)
            assert u.fmt == "r16" and got.dtype == np.uint16
            np.testing.assert_array_equal(got, want, err_msg=f"depth {depth}, {buffers} buffers, {host_fill}")


def test_staging_memory_never_exceeds_its_bound(renderer, monkeypatch):
    """A render's upload never holds more than STAGING_BUFFERS staging slabs of at most
    UPLOAD_SLAB_BYTES each at once, and never has more copies in flight than buffers (every
    buffer's copy is waited on before it is rewritten): live transfer-source buffers are
    counted as they are made and destroyed."""
    from vkvol.gpu import image as gimage
    slab = 5 * 40 * 48 * 2  # five R16 slices of 48 x 40
    monkeypatch.setattr(upload, "UPLOAD_SLAB_BYTES", slab)
    live, peak, sizes, active = [0], [0], [], [False]

    class Counted(gimage.Buffer):  # the staging buffers made inside upload_slabs
        def __init__(self, ctx, size, usage, location="host"):
            super().__init__(ctx, size, usage, location)
            self.counted = active[0]
            if self.counted:
                sizes.append(self.size)
                live[0] += self.size
                peak[0] = max(peak[0], live[0])

        def destroy(self):
            if self.counted and self._handles:
                live[0] -= self.size
            super().destroy()

    fills = []
    orig_upload_slabs = gimage.Image.upload_slabs

    def upload_slabs(self, submitter, fill, depth, buffers=None):
        def counting(z0, z1, out):
            fills.append(z1 - z0)
            fill(z0, z1, out)
        active[0] = True
        try:
            return orig_upload_slabs(self, submitter, counting, depth, buffers)
        finally:
            active[0] = False

    monkeypatch.setattr(gimage, "Buffer", Counted)
    monkeypatch.setattr(gimage.Image, "upload_slabs", upload_slabs)
    data = (vkvol.phantom("sphere", 48).data[:, 4:44] * 200).astype(np.uint8)  # 48 x 40 x 48
    host_fill = gimage._linear_fill_ok
    monkeypatch.setattr(gimage, "_linear_fill_ok", lambda *a: False)  # the staging path (GPUs)
    vol = vkvol.Volume(data)
    want = renderer.render(vol, size=(16, 16)).rgba
    renderer.release(vol)
    assert sum(fills) == 48 and max(fills) <= 5 and len(fills) >= 10
    assert sizes and max(sizes) <= slab
    assert peak[0] <= gimage.STAGING_BUFFERS * slab, (peak[0], sizes)
    assert live[0] == 0  # every staging buffer was destroyed
    # a CPU device fills the image in place: no staging at all, the same image
    monkeypatch.setattr(gimage, "_linear_fill_ok", host_fill)
    sizes.clear()
    vol = vkvol.Volume(data)
    got = renderer.render(vol, size=(16, 16)).rgba
    renderer.release(vol)
    np.testing.assert_array_equal(got, want)
    if renderer.ctx.device_type == "cpu":
        assert sizes == []


def test_bricks_of_a_memmap_are_uploaded_in_lockstep(renderer, tmp_path, monkeypatch):
    """Forced bricks of a memory-mapped volume (3 along x, 2 along z) are filled row by row in
    lockstep: at each step every brick of a row reads the same source slices, and the mapping's
    pages are let go once per step (not once per brick and slab); the render is bit for bit the
    one the same bricks give when each is uploaded on its own."""
    from vkvol.rendering import resident as rmod
    z, y, x = np.meshgrid(*(np.linspace(-1, 1, n) for n in (24, 12, 40)), indexing="ij")
    data = (np.clip(1 - (x * x + y * y + z * z), 0, 1) * 250).astype(np.uint8)
    path = tmp_path / "b.npy"
    np.save(path, data)
    monkeypatch.setattr(upload, "UPLOAD_SLAB_BYTES", 3 * 17 * 26 * 2)  # about 3 slices of a brick
    kw = dict(size=(24, 20), brick_size=16)

    def render():
        vol = vkvol.Volume(np.load(path, mmap_mode="r"))
        assert slabs.shared_mapping(vol.data) is not None
        out = renderer.render(vol, **kw).rgba
        renderer.release(vol)
        return out

    together = rmod.Resident.upload_bricks
    monkeypatch.setattr(rmod.Resident, "upload_bricks", lambda self, parts: None)
    per_brick = render()
    monkeypatch.setattr(rmod.Resident, "upload_bricks", together)
    fills, releases = [], []
    orig_filler = Upload.slab_filler

    def slab_filler(self, d, release=True):
        fill, depth = orig_filler(self, d, release)

        def recorded(z0, z1, out):
            fills.append((id(d), d.shape, z0, z1))
            fill(z0, z1, out)
        return recorded, depth

    monkeypatch.setattr(Upload, "slab_filler", slab_filler)
    monkeypatch.setattr(slabs, "release_pages", lambda m: releases.append(len(fills)))
    lock = render()
    np.testing.assert_array_equal(lock, per_brick)
    assert per_brick[..., 3].max() > 0.1
    bricks = {}
    for key, shape, *_ in fills:
        bricks.setdefault(key, shape)
    assert len(bricks) == 6
    # rows of three bricks (same z size), each step: three distinct bricks, the same slices
    steps = [fills[i:i + 3] for i in range(0, len(fills), 3)]
    assert len(fills) % 3 == 0 and len(steps) > 2
    for step in steps:
        assert len({f[0] for f in step}) == 3 and len({f[1][0] for f in step}) == 1
        assert len({(f[2], f[3]) for f in step}) == 1, step
    # pages let go once after each step (other passes, e.g. the value range, release too)
    during = [n for n in releases if 0 < n <= len(fills)]
    assert during == list(range(3, len(fills) + 1, 3)), (during, len(fills))
    for key, shape in bricks.items():  # every brick got every slice once
        got = sorted((f[2], f[3]) for f in fills if f[0] == key)
        assert got[0][0] == 0 and got[-1][1] == shape[0]
        assert all(a[1] == b[0] for a, b in zip(got, got[1:]))
