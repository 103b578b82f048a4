"""What the ray caster may skip, computed on the host (plain numpy): the TF's visible value
intervals and the empty-brick table with its distance field (the screen rectangle a volume can
cover is :func:`vkvol.scene.screen.screen_rect`). See docs/performance.md for how the shader
uses them."""

from __future__ import annotations

import numpy as np

from ..contract import layout
from ..contract.layout import GradientMode

# Rounding allowance (relative) between the host's u of a texel and the shader's u of a filtered
# sample; and, in TF rows, between the shader's clamp(u) * (TF_WIDTH - 1) and the host's.
_U_ROUNDING = 1e-5
_ROW_ROUNDING = 1e-3
# Quantization of the stored value in the precomputed-gradient images, in stored-alpha units:
# RGBA8 rounds to 1/255 (and lavapipe filters it at 8 bits), RGBA16F keeps 11 significant bits.
STORED_QUANTUM = {GradientMode.PRECOMPUTED: 2.0 / 255.0, GradientMode.PRECOMPUTED16: 2.0 ** -10}
_BIG = 3.0e38  # "infinite" for the shader's float compares


def ordered_init(shape) -> np.ndarray:
    """The brick-range slots glsl/brick_minmax.comp merges into: ``(..., 2)`` uint32 holding the
    ordered image of (+largest, -largest), i.e. (0xffffffff, 0), for atomicMin / atomicMax."""
    out = np.zeros(tuple(shape) + (2,), np.uint32)
    out[..., 0] = 0xFFFFFFFF
    return out


def decode_ordered(bits: np.ndarray) -> np.ndarray:
    """Floats from the shader's order-preserving uint32 images (``u | sign`` for non-negative
    floats, ``~u`` for negative ones): the exact float32 values, same shape."""
    bits = np.asarray(bits, dtype=np.uint32)
    neg = (bits & np.uint32(0x80000000)) == 0
    return np.where(neg, ~bits, bits & np.uint32(0x7FFFFFFF)).view(np.float32)


def visible_segments(alpha: np.ndarray) -> np.ndarray:
    """Which segments between neighbouring TF rows can classify to an opacity >= ALPHA_EPS.

    The GPU interpolates linearly between rows, so a sample between rows i and i + 1 has an
    opacity between theirs: segment i can reach the bound only if one of its rows does.
    """
    a = np.asarray(alpha, dtype=np.float64)
    return np.maximum(a[:-1], a[1:]) >= layout.ALPHA_EPS


def event_intervals(alpha: np.ndarray, n: int = 4) -> tuple[np.ndarray, np.ndarray]:
    """At most ``n`` u intervals ``[lo, hi]`` outside which the TF opacity is below ALPHA_EPS.

    Runs of visible segments become intervals; beyond ``n`` runs the closest ones are merged
    (a superset costs speed, never correctness: the shader classifies every sample inside).
    Intervals reaching the first or last row extend to -/+infinity, as the GPU clamps u.
    Unused slots are empty (lo > hi).
    """
    seg = visible_segments(alpha)
    rows = len(seg)
    edges = np.flatnonzero(np.diff(np.concatenate([[0], seg.astype(np.int8), [0]])))
    runs = [[int(a), int(b)] for a, b in zip(edges[0::2], edges[1::2])]  # segments [a, b)
    while len(runs) > n:
        gaps = [runs[i + 1][0] - runs[i][1] for i in range(len(runs) - 1)]
        i = int(np.argmin(gaps))
        runs[i:i + 2] = [[runs[i][0], runs[i + 1][1]]]
    lo = np.full(n, _BIG, np.float32)
    hi = np.full(n, -_BIG, np.float32)
    for i, (a, b) in enumerate(runs):
        lo[i] = -_BIG if a == 0 else (a - _ROW_ROUNDING) / rows
        hi[i] = _BIG if b == rows else (b + _ROW_ROUNDING) / rows
    return lo, hi


def brick_values(ranges: np.ndarray, u_scale: float, u_offset: float, margin: float,
                 alpha: np.ndarray | None = None, iso_u=()) -> np.ndarray:
    """The BRICKS buffer (see layout.py) for bricks of texel range ``ranges`` (..., 2).

    ``u = t * u_scale + u_offset`` maps texels to u; each brick's u range is widened by
    ``margin`` plus rounding. A brick is occupied when ``alpha`` (the TF table's opacity column;
    None in iso mode) has a visible segment among the rows the range touches, or an iso value in
    ``iso_u`` lies in the range. Bricks whose range is not finite (or beyond +-1e37) are
    occupied.
    """
    t0, t1 = ranges[..., 0].astype(np.float64), ranges[..., 1].astype(np.float64)
    with np.errstate(invalid="ignore", over="ignore"):
        u0, u1 = t0 * u_scale + u_offset, t1 * u_scale + u_offset
        bad = ~((np.abs(u0) <= 1e37) & (np.abs(u1) <= 1e37))
    u0, u1 = np.where(bad, 0.0, u0), np.where(bad, 0.0, u1)
    m = margin + _U_ROUNDING * (1.0 + np.maximum(np.abs(u0), np.abs(u1)))
    lo, hi = u0 - m, u1 + m
    occupied = bad
    if alpha is not None:
        seg = visible_segments(alpha)
        rows = len(seg)
        counts = np.concatenate([[0], np.cumsum(seg)])
        j0 = np.clip(np.floor(np.clip(lo, 0, 1) * rows - _ROW_ROUNDING), 0, rows - 1).astype(np.int64)
        j1 = np.clip(np.floor(np.clip(hi, 0, 1) * rows + _ROW_ROUNDING), 0, rows - 1).astype(np.int64)
        occupied = occupied | (counts[j1 + 1] > counts[j0])
    for v in iso_u:
        occupied = occupied | ((lo <= v) & (v <= hi))
    out = np.empty(ranges.shape[:-1] + (2,), np.float32)
    # u0 is on the same side of every iso value as the whole (empty) brick
    out[..., 0] = np.where(occupied, layout.BRICK_OCCUPIED_VALUE, u0)
    out[..., 1] = empty_radius(~occupied)
    return out


def empty_radius(empty: np.ndarray) -> np.ndarray:
    """For each brick, the largest r such that every brick within Chebyshev distance r of it is
    empty (bricks outside the grid count as empty: no ray samples there); -1 where occupied.

    A ray in such a brick may jump to the exit of that cube of bricks. Iso values: all samples
    in the cube lie on one side of each iso value, since the field is continuous and a crossing
    would make its brick occupied.
    """
    radius = np.full(empty.shape, -1, np.int32)
    cur = empty.copy()
    r = 0
    while cur.any():
        radius[cur] = r
        for axis in range(cur.ndim):  # erode by one brick: a 3x3x3 cube, as three 1D passes
            nxt = cur.copy()
            lo = [slice(None)] * cur.ndim
            hi = [slice(None)] * cur.ndim
            lo[axis], hi[axis] = slice(0, -1), slice(1, None)
            nxt[tuple(lo)] &= cur[tuple(hi)]
            nxt[tuple(hi)] &= cur[tuple(lo)]
            cur = nxt
        r += 1
        if r > max(empty.shape):  # all empty: the cube covers the grid
            radius[cur] = r
            break
    return radius
