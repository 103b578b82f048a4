"""Majorants per brick for the path tracer's delta and ratio tracking (plain numpy).

The bricks are empty-space skipping's (``layout.BRICK_SIZE``^3 voxels, each one's texel range
with a one-voxel apron, so it bounds every trilinear sample inside the brick). A brick's
majorant is the largest extinction ``-ln(1 - a)`` the TF gives over the brick's u range: the
shader interpolates the TF table linearly between rows, so the largest opacity over a u
interval is the largest of the rows the interval touches (rows on both sides of each end).
"""

from __future__ import annotations

import numpy as np

#: Relative allowance for the shader's rounding of u and of the TF lookup.
_ROUNDING = 1e-5


def brick_majorants(ranges: np.ndarray, u_scale: float, u_offset: float, alpha: np.ndarray,
                    max_opacity: float) -> np.ndarray:
    """Extinction majorants per voxel length of bricks with texel ranges ``ranges`` ``(..., 2)``,
    ``u = t * u_scale + u_offset``, for TF opacity rows ``alpha`` over u in [0, 1] (capped at
    ``max_opacity``); float32 of shape ``ranges.shape[:-1]``. A brick with no finite range gets
    the TF's largest extinction."""
    a = np.minimum(np.asarray(alpha, np.float64), max_opacity)
    rows = len(a) - 1
    t0, t1 = ranges[..., 0].astype(np.float64), ranges[..., 1].astype(np.float64)
    with np.errstate(invalid="ignore", over="ignore"):
        u0, u1 = t0 * u_scale + u_offset, t1 * u_scale + u_offset
        bad = ~((np.abs(u0) <= 1e37) & (np.abs(u1) <= 1e37))
    lo, hi = np.minimum(u0, u1), np.maximum(u0, u1)
    m = _ROUNDING * (1.0 + np.maximum(np.abs(lo), np.abs(hi)))
    j0 = np.floor(np.clip(np.where(bad, 0.0, lo - m), 0, 1) * rows).astype(np.int64)
    j1 = np.minimum(np.ceil(np.clip(np.where(bad, 1.0, hi + m), 0, 1) * rows).astype(np.int64), rows)
    # the largest row in [j0, j1] for every brick: a sparse table of running maxima (log2 rows levels)
    table = [a]
    while (1 << len(table)) <= rows + 1:
        prev, half = table[-1], 1 << (len(table) - 1)
        table.append(np.maximum(prev[:-half], prev[half:]))
    span = j1 - j0 + 1
    level = np.floor(np.log2(span)).astype(np.int64)
    best = np.zeros(span.shape)
    for k in range(len(table)):
        sel = level == k
        if sel.any():
            best[sel] = np.maximum(table[k][j0[sel]], table[k][j1[sel] - (1 << k) + 1])
    sigma = -np.log1p(-best) * (1.0 + 1e-4)
    return sigma.astype(np.float32)
