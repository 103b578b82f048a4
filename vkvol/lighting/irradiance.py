"""Irradiance cube maps of an environment: the order-2 spherical-harmonics fit and the exact
cosine convolution (numpy); the cube layout is :mod:`vkvol.lighting.envmap`'s.

Irradiance normalization
------------------------
``E(n) = integral over the sphere of L(w) max(<n, w>, 0) dw``, so a constant environment ``L`` gives
``E = pi * L``. The renderer shades diffuse environment light as ``kd * Md * E(n) / pi``.
"""

from __future__ import annotations

import numpy as np

from ..errors import VkvolError
from .envmap import FACE_AXES, CubeMap, check_size, face_directions, face_solid_angles, face_unit_vectors, unit


# Real orthonormal spherical harmonics up to l = 2, in the order
# [Y00, Y1-1 (y), Y10 (z), Y11 (x), Y2-2 (xy), Y2-1 (yz), Y20 (3z^2-1), Y21 (xz), Y22 (x^2-y^2)].
_C0 = 0.5 / np.sqrt(np.pi)
_C1 = np.sqrt(3.0 / (4.0 * np.pi))
_C2 = 0.5 * np.sqrt(15.0 / np.pi)
_C20 = 0.25 * np.sqrt(5.0 / np.pi)
_C22 = 0.25 * np.sqrt(15.0 / np.pi)
# Clamped-cosine convolution factors per band (Ramamoorthi & Hanrahan 2001).
_SH_BAND_FACTOR = np.array([np.pi] + [2.0 * np.pi / 3.0] * 3 + [np.pi / 4.0] * 5)


def sh9_basis(dirs) -> np.ndarray:
    """The nine real SH basis functions (order above) at unit directions: ``(..., 3) -> (..., 9)``."""
    d = unit(dirs)
    x, y, z = d[..., 0], d[..., 1], d[..., 2]
    return np.stack([np.full_like(x, _C0), _C1 * y, _C1 * z, _C1 * x, _C2 * x * y, _C2 * y * z,
                     _C20 * (3.0 * z * z - 1.0), _C2 * x * z, _C22 * (x * x - y * y)], axis=-1)


def sh9_project(cube: CubeMap) -> np.ndarray:
    """Project radiance onto real SH up to order 2: ``L_k = sum L(w) Y_k(w) dw`` over texels.

    Texels are weighted by their exact solid angle (:func:`~vkvol.lighting.envmap.texel_solid_angles`).

    Returns
    -------
    numpy.ndarray
        ``(9, 3)`` float64 coefficients per RGB channel, in :func:`sh9_basis` order.
    """
    # The nine basis functions are polynomials of degree <= 2 in w, so the coefficients are sums
    # of the radiance's zeroth, first and second moments: no per-texel basis array (a 512 cube
    # took 0.4 s that way, now about 0.05 s).
    m0, m1, m2 = _radiance_moments(cube)
    x, y, z = 0, 1, 2
    return np.stack([_C0 * m0, _C1 * m1[:, y], _C1 * m1[:, z], _C1 * m1[:, x], _C2 * m2[:, x, y],
                     _C2 * m2[:, y, z], _C20 * (3.0 * m2[:, z, z] - m0), _C2 * m2[:, x, z],
                     _C22 * (m2[:, x, x] - m2[:, y, y])])


def _radiance_moments(cube: CubeMap):
    """``sum L_c dw``, ``sum L_c w dw`` and ``sum L_c w w^T dw`` over all texels (exact solid
    angles), float64: ``(3,)``, ``(3, 3)`` and ``(3, 3, 3)``, channel first.

    Every face shares one grid of face-local unit vectors ``u = (x, y, 1) / r`` (``w = u R`` with
    ``R`` the face's rows s_axis, t_axis, major), so the per-texel weights are made once per row
    chunk and each face is one (channel x texel) @ (texel x 10) product."""
    n = cube.size
    sums = np.zeros((6, 3, 10))
    pairs = [(0, 0), (0, 1), (0, 2), (1, 1), (1, 2), (2, 2)]
    chunk = max(1, (1 << 18) // n)  # rows per step: 2^18 texels of float64 weights, 20 MB
    for r0 in range(0, n, chunk):
        rows = slice(r0, min(n, r0 + chunk))
        u = face_unit_vectors(n, rows)
        w = face_solid_angles(n, rows)[..., None]
        g = np.concatenate([w, w * u] + [w * u[..., a:a + 1] * u[..., b:b + 1] for a, b in pairs], axis=-1)
        g = g.reshape(-1, 10)
        for f in range(6):
            sums[f] += cube.faces[f, rows].reshape(-1, 3).T.astype(np.float64) @ g
    m0 = sums[:, :, 0].sum(axis=0)
    m1 = np.zeros((3, 3))
    m2 = np.zeros((3, 3, 3))
    for f in range(6):
        rot = FACE_AXES[f][[1, 2, 0]]  # local (sc, tc, major) -> world
        local2 = np.zeros((3, 3, 3))
        for k, (a, b) in enumerate(pairs):
            local2[:, a, b] = local2[:, b, a] = sums[f, :, 4 + k]
        m1 += sums[f, :, 1:4] @ rot
        m2 += rot.T @ local2 @ rot
    return m0, m1, m2


def irradiance_from_sh(coeffs, dirs) -> np.ndarray:
    """Irradiance ``E(n) = sum_k A_l(k) L_k Y_k(n)`` (Ramamoorthi-Hanrahan 2001; A = pi, 2pi/3, pi/4).

    Normalized so that a constant environment ``L`` gives ``E = pi * L`` (module docstring).

    Parameters
    ----------
    coeffs : array_like
        ``(9, 3)`` from :func:`sh9_project`.
    dirs : array_like
        ``(..., 3)`` surface normals.

    Returns
    -------
    numpy.ndarray
        ``(..., 3)`` float64; not clamped, so SH ringing can make it slightly negative.
    """
    c = np.asarray(coeffs, dtype=np.float64)
    if c.shape != (9, 3):
        raise VkvolError(f"SH coefficients must have shape (9, 3), got {c.shape}")
    return sh9_basis(dirs) @ (_SH_BAND_FACTOR[:, None] * c)


IRRADIANCE_METHODS = ("exact", "sh")
# Face size the exact convolution reduces the environment to: 6 * 32^2 = 6144 source blocks, each
# about 2.8 degrees across. Each block keeps its radiance-weighted first moment (below), so the
# block size only matters for blocks the cosine's horizon cuts through.
EXACT_SOURCE_SIZE = 32
_EXACT_ROWS = 1024  # output normals per block of the (normals x sources) cosine matrix: 25 MB


def irradiance_cube(cube: CubeMap, size: int = 32, method: str = "exact") -> CubeMap:
    """Cube of irradiance ``E(n)`` at each texel-centre normal of an ``size`` x ``size`` cube.

    Parameters
    ----------
    cube : CubeMap
        Radiance.
    size : int
        Face edge length of the result.
    method : ``exact`` or ``sh``
        ``exact``: direct cosine convolution of the environment reduced to
        :data:`EXACT_SOURCE_SIZE` texels per face (:func:`irradiance_exact`). ``sh``: the order-2
        spherical-harmonics fit (Ramamoorthi & Hanrahan 2001), clamped at 0; faster, but it rings
        around small bright sources (docs in README, "Environment lighting").
    """
    size = check_size(size)
    if method == "exact":
        return irradiance_exact(cube, size)
    if method != "sh":
        raise VkvolError(f"irradiance method must be one of {', '.join(IRRADIANCE_METHODS)}, got {method!r}")
    e = irradiance_from_sh(sh9_project(cube), face_directions(size))
    return CubeMap(np.maximum(e, 0.0))


def _block_starts(n: int, m: int) -> np.ndarray:
    """First fine index of each of ``m`` blocks over ``n`` texels (equal blocks when m divides n)."""
    return (np.arange(m) * n) // m


def source_moments(cube: CubeMap, size: int = EXACT_SOURCE_SIZE) -> tuple[np.ndarray, np.ndarray]:
    """The environment reduced to ``size`` x ``size`` blocks per face, each a point source.

    Every block holds the first moment of its radiance, ``V_c = sum L_c(w) w dw`` over its fine
    texels (exact solid angles). For a normal ``n`` that sees the whole block above its horizon the
    block's irradiance ``sum L_c max(<n, w>, 0) dw`` is exactly ``<n, V_c>``: the clamped cosine is
    linear there. Only blocks the horizon of ``n`` cuts through are approximated. The three
    channels share one direction (that of the luminance moment) so the convolution is one matrix
    product; each channel's strength is its moment's projection on it, exact where a block's
    colour is uniform.

    Returns
    -------
    directions : numpy.ndarray
        ``(6 * size * size, 3)`` float32 unit directions.
    strengths : numpy.ndarray
        ``(6 * size * size, 3)`` float32 per-channel strengths (radiance x solid angle).
    """
    n = cube.size
    m = min(check_size(size), n)
    starts = _block_starts(n, m)
    bounds = np.append(starts, n)
    b = n // m
    # Block rows per step, so that the (rows, n, channel, axis) product stays near 2^20 texels
    # (36 MB) even for a 4096 cube.
    step = max(1, (1 << 20) // (n * max(1, b)))
    local = np.empty((6, m, m, 3, 3), np.float64)  # [face, bi, bj, channel, local axis]
    for b0 in range(0, m, step):
        b1 = min(m, b0 + step)
        rows = slice(bounds[b0], bounds[b1])
        # In a face's own frame (sc, tc, major) the moment is sum L omega u: the same weights
        # serve all six faces.
        weights = (face_unit_vectors(n, rows) * face_solid_angles(n, rows)[..., None]).astype(np.float32)
        for f in range(6):
            if b * m == n:
                # Equal b x b blocks: one batched (channel x texel) @ (texel x axis) product per block.
                lr = cube.faces[f, rows].reshape(b1 - b0, b, m, b, 3).transpose(0, 2, 4, 1, 3)
                gr = weights.reshape(b1 - b0, b, m, b, 3).transpose(0, 2, 1, 3, 4)
                local[f, b0:b1] = np.matmul(lr.reshape(b1 - b0, m, 3, b * b), gr.reshape(b1 - b0, m, b * b, 3))
            else:
                prod = cube.faces[f, rows, :, :, None] * weights[:, :, None, :]  # (rows, n, channel, axis)
                prod = np.add.reduceat(prod, starts[b0:b1] - bounds[b0], axis=0, dtype=np.float64)
                local[f, b0:b1] = np.add.reduceat(prod, starts, axis=1)
    # local axes (sc, tc, major) -> world: rows s_axis, t_axis, major of the face table
    moments = np.einsum("fijca,fab->fijcb", local, FACE_AXES[:, [1, 2, 0]])
    moments = moments.reshape(-1, 3, 3)
    lum = moments.transpose(0, 2, 1) @ _LUMINANCE                                 # (blocks, 3)
    length = np.linalg.norm(lum, axis=-1, keepdims=True)
    dark = length[:, 0] <= 0
    # A black block has no direction of its own; any unit vector does (its strengths are 0).
    direction = np.where(dark[:, None], np.array([1.0, 0.0, 0.0]), lum / np.where(dark[:, None], 1.0, length))
    strengths = np.maximum(np.einsum("bca,ba->bc", moments, direction), 0.0)
    return direction.astype(np.float32), strengths.astype(np.float32)


# Rec. 709 luminance: the direction each source block is placed in weighs the channels so.
_LUMINANCE = np.array([0.2126, 0.7152, 0.0722])


def irradiance_exact(cube: CubeMap, size: int = 32, source_size: int = EXACT_SOURCE_SIZE) -> CubeMap:
    """Irradiance by direct convolution: ``E(n) = sum over blocks max(<n, w_b>, 0) S_b``.

    The blocks are :func:`source_moments` of the environment (``source_size`` per face; a smaller
    cube is used as it is). Cost: ``6 size^2 x 6 source_size^2`` clamped dot products, done in row
    blocks of one float32 matrix product each; about 0.04 s for the defaults.

    Parameters
    ----------
    cube : CubeMap
        Radiance.
    size : int
        Face edge length of the result.
    source_size : int
        Blocks per face edge the environment is reduced to.

    Returns
    -------
    CubeMap
        ``E(n)`` at each texel-centre normal, normalized as in the module docstring (a constant
        ``L`` gives ``pi L``).
    """
    size = check_size(size)
    directions, strengths = source_moments(cube, source_size)
    normals = face_directions(size).reshape(-1, 3).astype(np.float32)
    out = np.empty((normals.shape[0], 3), np.float32)
    for lo in range(0, normals.shape[0], _EXACT_ROWS):
        cos = normals[lo:lo + _EXACT_ROWS] @ directions.T
        np.maximum(cos, 0.0, out=cos)
        out[lo:lo + _EXACT_ROWS] = cos @ strengths
    return CubeMap(out.reshape(6, size, size, 3))
