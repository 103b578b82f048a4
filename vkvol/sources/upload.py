"""How a volume is stored on the GPU: texel format and value map per dtype, and the per-volume
gradient scale (plain numpy; the renderer does the upload)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..util.slabs import data_range, gather, read_slab, release_pages, shared_mapping, slab_depth
from .volume import Volume


# Texel bytes of one upload slab: small enough that the staging slab the host has just written
# is still in cache when the driver copies it into the image (on lavapipe 16 MiB slabs upload
# 1.5-3x faster than 64 MiB ones; docs/scaling.md).
UPLOAD_SLAB_BYTES = 16 << 20


@dataclass
class Upload:
    """How a volume's dtype is stored on the GPU: format, host conversion, texel -> value map.

    The sampled texel ``t`` relates to the data value ``v`` by ``v = t * scale + offset``.
    """

    fmt: str
    scale: float
    offset: float
    #: Channels of a multi-channel volume (``[z, y, x, c]`` data): 1 (R), 2 (RG), 3 or 4 (RGBA,
    #: a fourth component of 0 for three); every channel is stored with the same map.
    channels: int = 1

    @staticmethod
    def choose(data, precision: str = "auto", value_range: tuple[float, float] | None = None) -> "Upload":
        """The storage of ``data`` (an array or array-like: only its dtype is read, and for 32-bit
        integers its range, ``value_range`` when given, else computed slab by slab)."""
        dt = data.dtype
        if data.ndim == 4:  # [z, y, x, c]: the scalar choice, with one component per channel
            if dt.kind in "iu" and dt.itemsize == 4 and value_range is None:
                value_range = data_range(data)  # of every channel
            return Upload.choose(data[..., 0], precision, value_range).with_channels(int(data.shape[3]))
        # 8-bit data goes into R16 UNORM (v * 257, exact): lavapipe filters R8 to 8-bit results,
        # which makes gradients staircase, and samples R16 faster than R8 anyway.
        if dt == np.uint8:
            return Upload("r16", 255.0, 0.0)
        if dt == np.int8:
            return Upload("r16", 255.0, -128.0)
        if dt == np.uint16:
            return Upload("r16", 65535.0, 0.0)
        if dt == np.int16:  # CT in HU: shifted into UNORM, range kept exactly
            return Upload("r16", 65535.0, -32768.0)
        if dt.kind in "iu":
            lo, hi = value_range if value_range is not None else data_range(data)
            if hi - lo <= 65535:  # 32-bit integers of 16-bit range: shift losslessly
                return Upload("r16", 65535.0, lo)
            return Upload("r32f", 1.0, 0.0)
        return Upload("r16f" if precision == "half" else "r32f", 1.0, 0.0)

    def with_channels(self, n: int) -> "Upload":
        """The same map for an ``n``-channel volume: one image component per channel."""
        prefix = {1: "r", 2: "rg", 3: "rgba", 4: "rgba"}[n]
        return Upload(prefix + self.fmt[1:], self.scale, self.offset, n)

    @property
    def components(self) -> int:
        """Components of one texel (3 channels take 4)."""
        return 4 if self.channels == 3 else self.channels

    @property
    def texel_bytes(self) -> int:
        return self.texel_dtype.itemsize * self.components

    @property
    def texel_dtype(self) -> np.dtype:
        """The dtype of one component."""
        return np.dtype({"16": np.uint16, "16f": np.float16, "32f": np.float32}[self.fmt.lstrip("rgba")])

    def texels(self, data: np.ndarray) -> np.ndarray:
        """The texels of an in-memory array, whole (tests and small volumes; the renderer
        streams through :meth:`texels_into`)."""
        if self.fmt == "r16" and data.dtype == np.uint16:
            return data
        shape = data.shape[:3] + ((self.components,) if data.ndim == 4 else ())
        out = np.empty(shape, self.texel_dtype)
        self.texels_into(np.asarray(data), out)
        return out

    def texels_into(self, data: np.ndarray, out: np.ndarray) -> None:
        """Write the texels of ``data`` (one slab, numpy) into ``out`` (same shape, of
        :attr:`texel_dtype`, e.g. mapped staging memory), with at most one slab-sized temporary.

        R16: ``t = (v - offset) * 65535 / scale`` exactly: 8-bit ``(v - offset) * 257``, 16-bit
        ``v - offset`` (int8/int16 shift by flipping the sign bit), 32-bit integers ``v - lo``.
        Floats are rounded to the format as numpy's cast does.
        """
        if data.ndim == 4 and out.ndim == 3:  # one channel: an R image
            data = data[..., 0]
        if self.channels == 3:  # RGBA texels: the fourth component is 0
            out[..., 3] = 0
            out = out[..., :3]
        if not self.fmt.endswith("16"):
            np.copyto(out, data, casting="unsafe")
            return
        dt = data.dtype
        if dt == np.uint8:
            np.multiply(data, np.uint16(257), out=out, dtype=np.uint16)
        elif dt == np.int8:  # v + 128 is the byte with its sign bit flipped
            np.multiply(np.bitwise_xor(data.view(np.uint8), np.uint8(0x80)), np.uint16(257), out=out,
                        dtype=np.uint16)
        elif dt == np.uint16:
            np.copyto(out, data)
        elif dt == np.int16:  # v + 32768, likewise
            np.bitwise_xor(data.view(np.uint16), np.uint16(0x8000), out=out)
        else:
            np.copyto(out, np.subtract(data, int(self.offset), dtype=np.int64), casting="unsafe")

    def slab_filler(self, data, release: bool = True, ranges: list | None = None):
        """``(fill, depth)`` for ``Image.upload_slabs``: ``fill(z0, z1, out)`` reads slices
        ``z0 .. z1 - 1`` of ``data`` (in memory, mapped or lazy) and writes their texels into
        ``out``; a mapped source's pages are let go after each slab (unless ``release`` is
        False: the bricks of one volume, uploaded in lockstep, let them go once all have read
        the slab). ``depth`` keeps both the source slab and its texels within SLAB_BYTES.
        ``ranges``: a list that gets each slab's ``(min, max)``, taken while the slab is in cache
        (the value range without a second pass over the source)."""
        mapped = shared_mapping(data) if release else None

        def fill(z0: int, z1: int, out: np.ndarray) -> None:
            slab = read_slab(data, z0, z1)
            self.texels_into(slab, out)
            if ranges is not None:
                ranges.append((float(slab.min()), float(slab.max())))
            if mapped is not None:
                release_pages(mapped)

        return fill, slab_depth(data.shape, max(data.dtype.itemsize, self.texel_dtype.itemsize) * self.components,
                                UPLOAD_SLAB_BYTES)

    def texel_of(self, value: float) -> float:
        return (value - self.offset) / self.scale


def gradient_scale(volume: Volume, percentile: float = 99.0, max_samples: int = 1 << 18) -> float:
    """A high percentile of the central-difference |grad v| (data units per min-spacing voxel)
    over voxels with a non-zero gradient: the divisor that makes directional derivatives
    comparable to unit-normal dot products. Estimated from a deterministic subset of voxels."""
    d = volume.data
    nz, ny, nx = d.shape
    rng = np.random.default_rng(0)
    n = min(max_samples, int(np.prod(d.shape)))
    idx = [rng.integers(0, s, n) for s in (nz, ny, nx)]
    scale = min(volume.spacing) / np.asarray(volume.spacing)[::-1]  # z, y, x order
    # The six neighbours of every sample, gathered in one pass (a mapped or lazy source is
    # read slab by slab, once).
    points = []
    for axis, s in enumerate((nz, ny, nx)):
        hi = [i.copy() for i in idx]
        lo = [i.copy() for i in idx]
        hi[axis] = np.minimum(hi[axis] + 1, s - 1)
        lo[axis] = np.maximum(lo[axis] - 1, 0)
        points += [hi, lo]
    values = gather(d, *(np.concatenate([p[k] for p in points]) for k in range(3))).reshape(6, n)
    comps = [(values[2 * axis].astype(np.float64) - values[2 * axis + 1]) * 0.5 * scale[axis]
             for axis in range(3)]
    mag = np.sqrt(sum(c * c for c in comps))
    mag = mag[mag > 0]
    return float(np.percentile(mag, percentile)) if mag.size else 1.0
