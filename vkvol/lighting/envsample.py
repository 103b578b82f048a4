"""Importance sampling of an environment cube map for the path tracer (numpy).

The path tracer's next-event estimation to the environment picks a direction with probability
proportional to the environment's luminance times each texel's solid angle: a texel by a
two-level table (a row of the 6 n faces' rows by their summed weight, then a texel of that row),
then a point uniformly inside the texel's square on its face plane. ``glsl/include/envsample.glsl``
reads the table this module builds and evaluates the same density; :func:`pdf` and
:func:`sample` here are its numpy mirror, for tests.

Table layout (float32, the ENV_CDF storage buffer): ``6 n`` entries of the row CDF (row ``r`` is
face ``r // n``, texel row ``r % n``; the cumulative probability up to the end of row ``r``, the
last 1), then ``6 n`` rows of ``n`` entries of each row's texel CDF (the last of each 1).

Density over solid angle of a direction in face coordinates ``(sc, tc)`` of texel ``(r, j)``:
``P(r) P(j | r) r^3 / A`` with ``A = (2 / n)^2`` the texel's area on the face plane at distance 1
and ``r = sqrt(1 + sc^2 + tc^2)`` (``dw = dA / r^3``).
"""

from __future__ import annotations

import numpy as np

from .envmap import FACE_AXES, CubeMap, direction_to_face_st, texel_solid_angles

#: Rec. 709 luminance: the weight of a texel's linear RGB.
LUMINANCE = np.array([0.2126, 0.7152, 0.0722])


def texel_weights(cube: CubeMap) -> np.ndarray:
    """Luminance times solid angle of every texel, ``(6, n, n)`` float64; the solid angle alone
    where the environment is black everywhere (a valid density, though nothing is lit)."""
    lum = np.maximum(cube.faces.astype(np.float64) @ LUMINANCE, 0.0)
    w = lum * texel_solid_angles(cube.size)
    return w if w.sum() > 0 else texel_solid_angles(cube.size)


def sampling_table(cube: CubeMap) -> np.ndarray:
    """The ENV_CDF buffer of ``cube`` (see the module docstring), float32."""
    n = cube.size
    w = texel_weights(cube).reshape(6 * n, n)
    rows = w.sum(axis=1)
    row_cdf = np.cumsum(rows) / rows.sum()
    row_cdf[-1] = 1.0
    safe = np.where(rows > 0, rows, 1.0)[:, None]
    texel_cdf = np.where(rows[:, None] > 0, np.cumsum(w, axis=1) / safe, (np.arange(n) + 1.0) / n)
    texel_cdf[:, -1] = 1.0
    return np.concatenate([row_cdf, texel_cdf.ravel()]).astype(np.float32)


def _split(table: np.ndarray, n: int):
    row_cdf = table[:6 * n].astype(np.float64)
    texel_cdf = table[6 * n:].astype(np.float64).reshape(6 * n, n)
    p_row = np.diff(row_cdf, prepend=0.0)
    p_texel = np.diff(texel_cdf, axis=1, prepend=0.0)
    return row_cdf, texel_cdf, p_row, p_texel


def pdf(table: np.ndarray, n: int, dirs) -> np.ndarray:
    """Density over solid angle of the table's sampler at unit environment directions ``dirs``."""
    _, _, p_row, p_texel = _split(table, n)
    d = np.asarray(dirs, np.float64)
    face, s, t = direction_to_face_st(d)
    j = np.clip((s * n).astype(np.int64), 0, n - 1)
    i = np.clip((t * n).astype(np.int64), 0, n - 1)
    r = face * n + i
    ma = np.max(np.abs(d), axis=-1)
    return p_row[r] * p_texel[r, j] / ma ** 3 * n * n / 4.0


def sample(table: np.ndarray, n: int, u: np.ndarray) -> np.ndarray:
    """Directions for uniform numbers ``u`` of shape ``(..., 4)`` (row, texel, and the point in the
    texel), as the shader draws them."""
    row_cdf, texel_cdf, _, _ = _split(table, n)
    r = np.minimum(np.searchsorted(row_cdf, u[..., 0], side="right"), 6 * n - 1)
    j = np.minimum([np.searchsorted(texel_cdf[k], x, side="right") for k, x in zip(r.ravel(), u[..., 1].ravel())],
                   n - 1).reshape(r.shape)
    face, i = r // n, r % n
    sc = -1.0 + 2.0 * (j + u[..., 2]) / n
    tc = -1.0 + 2.0 * (i + u[..., 3]) / n
    axes = FACE_AXES[face]
    d = axes[..., 0, :] + sc[..., None] * axes[..., 1, :] + tc[..., None] * axes[..., 2, :]
    return d / np.linalg.norm(d, axis=-1, keepdims=True)
