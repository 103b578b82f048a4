"""How a volume is stored on the GPU: texel format and value map per dtype, and the per-volume
gradient scale (plain numpy; the renderer does the upload)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .volume import Volume


@dataclass
class Upload:
    """How a volume's dtype is stored on the GPU: format, host conversion, texel -> value map.

    The sampled texel ``t`` relates to the data value ``v`` by ``v = t * scale + offset``.
    """

    fmt: str
    scale: float
    offset: float

    @staticmethod
    def choose(data: np.ndarray, precision: str = "auto") -> "Upload":
        dt = data.dtype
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
            lo, hi = float(data.min()), float(data.max())
            if hi - lo <= 65535:  # 32-bit integers of 16-bit range: shift losslessly
                return Upload("r16", 65535.0, lo)
            return Upload("r32f", 1.0, 0.0)
        return Upload("r16f" if precision == "half" else "r32f", 1.0, 0.0)

    def texels(self, data: np.ndarray) -> np.ndarray:
        if self.fmt == "r16":
            if data.dtype == np.uint16:
                return data
            if data.dtype.itemsize == 1:  # 8-bit: t = (v - offset) * 257 / 65535 = (v - offset) / 255
                return ((data.astype(np.int32) - int(self.offset)) * 257).astype(np.uint16)
            return (data.astype(np.int64) - int(self.offset)).astype(np.uint16)
        return data.astype(np.float16 if self.fmt == "r16f" else np.float32, copy=False)

    def texel_of(self, value: float) -> float:
        return (value - self.offset) / self.scale


def gradient_scale(volume: Volume, percentile: float = 99.0, max_samples: int = 1 << 18) -> float:
    """A high percentile of the central-difference |grad v| (data units per min-spacing voxel)
    over voxels with a non-zero gradient: the divisor that makes directional derivatives
    comparable to unit-normal dot products. Estimated from a deterministic subset of voxels."""
    d = volume.data
    nz, ny, nx = d.shape
    rng = np.random.default_rng(0)
    n = min(max_samples, d.size)
    idx = [rng.integers(0, s, n) for s in (nz, ny, nx)]
    scale = min(volume.spacing) / np.asarray(volume.spacing)[::-1]  # z, y, x order
    comps = []
    for axis, s in enumerate((nz, ny, nx)):
        hi = [i.copy() for i in idx]
        lo = [i.copy() for i in idx]
        hi[axis] = np.minimum(hi[axis] + 1, s - 1)
        lo[axis] = np.maximum(lo[axis] - 1, 0)
        comps.append((d[tuple(hi)].astype(np.float64) - d[tuple(lo)]) * 0.5 * scale[axis])
    mag = np.sqrt(sum(c * c for c in comps))
    mag = mag[mag > 0]
    return float(np.percentile(mag, percentile)) if mag.size else 1.0
