"""Colour-space maths and VTK-style piecewise evaluation, in plain numpy.

* Colour spaces (sRGB with D65 white, CIELAB, HSV, Moreland's Msh) and interpolation between
  two colours in RGB, HSV, CIELAB or Diverging space, transcribed from vtkMath and
  vtkColorTransferFunction.
* Evaluation of point rows as VTK does: opacity as ``vtkPiecewiseFunction`` (per-point midpoint
  and sharpness), colour as ``vtkColorTransferFunction``; values outside the points clamp to the
  end points.
* The checks of those point rows. They raise ``ValueError`` with the problem; the caller adds
  the context (which TF, which file).

This module imports nothing from vkvol.
"""

from __future__ import annotations

import numpy as np

#: Interpolation spaces by their lower-case ParaView/VTK spellings. VTK's Lab/CIEDE2000 chooses a
#: path by perceptual distance; vkvol interpolates straight through CIELAB there instead.
COLOR_SPACES = {"rgb": "rgb", "hsv": "hsv", "lab": "lab", "cielab": "lab",
                "lab/ciede2000": "lab", "diverging": "diverging"}


# ----------------------------------------------------------------------------------------------
# Colour spaces, transcribed from vtkMath (sRGB with D65 white (0.9505, 1, 1.089)) and
# vtkColorTransferFunction; every function maps arrays of shape (..., 3).

_RGB_TO_XYZ = np.array([[0.4124, 0.3576, 0.1805],
                        [0.2126, 0.7152, 0.0722],
                        [0.0193, 0.1192, 0.9505]])
_XYZ_TO_RGB = np.array([[3.2406, -1.5372, -0.4986],
                        [-0.9689, 1.8758, 0.0415],
                        [0.0557, -0.2040, 1.0570]])
_WHITE_XYZ = np.array([0.9505, 1.0, 1.089])


def _rgb_to_lab(rgb):
    linear = np.where(rgb > 0.04045, ((rgb + 0.055) / 1.055) ** 2.4, rgb / 12.92)
    v = (linear @ _RGB_TO_XYZ.T) / _WHITE_XYZ
    f = np.where(v > 0.008856, np.cbrt(v), 7.787 * v + 16.0 / 116.0)
    return np.stack([116.0 * f[..., 1] - 16.0, 500.0 * (f[..., 0] - f[..., 1]),
                     200.0 * (f[..., 1] - f[..., 2])], axis=-1)


def _lab_to_rgb(lab):
    fy = (lab[..., 0] + 16.0) / 116.0
    f = np.stack([lab[..., 1] / 500.0 + fy, fy, fy - lab[..., 2] / 200.0], axis=-1)
    xyz = np.where(f ** 3 > 0.008856, f ** 3, (f - 16.0 / 116.0) / 7.787) * _WHITE_XYZ
    linear = xyz @ _XYZ_TO_RGB.T
    rgb = np.where(linear > 0.0031308,
                   1.055 * np.maximum(linear, 0.0031308) ** (1 / 2.4) - 0.055, 12.92 * linear)
    # vtkMath clips out-of-gamut colours by scaling the brightest channel down to 1, then at 0.
    rgb = rgb / np.maximum(rgb.max(axis=-1, keepdims=True), 1.0)
    return np.maximum(rgb, 0.0)


def _rgb_to_hsv(rgb):
    r, g, b = rgb[..., 0], rgb[..., 1], rgb[..., 2]
    cmax, cmin = rgb.max(axis=-1), rgb.min(axis=-1)
    delta = cmax - cmin
    sat = np.where(cmax > 0, delta / np.where(cmax > 0, cmax, 1.0), 0.0)
    d = np.where(delta > 0, delta, 1.0)
    hue = np.where(r == cmax, (g - b) / (6 * d),
                   np.where(g == cmax, 1 / 3 + (b - r) / (6 * d), 2 / 3 + (r - g) / (6 * d)))
    hue = np.where(hue < 0, hue + 1.0, hue)
    return np.stack([np.where(sat > 0, hue, 0.0), sat, cmax], axis=-1)


def _hsv_to_rgb(hsv):
    h, s, v = hsv[..., 0], hsv[..., 1], hsv[..., 2]
    sixth = 1 / 6
    # The six hue sextants of vtkMath::HSVToRGB, each a (r, g, b) formula.
    sextants = [
        (h <= sixth, (1.0, h / sixth, 0.0)),
        (h <= 2 * sixth, ((2 * sixth - h) / sixth, 1.0, 0.0)),
        (h <= 3 * sixth, (0.0, 1.0, (h - 2 * sixth) / sixth)),
        (h <= 4 * sixth, (0.0, (4 * sixth - h) / sixth, 1.0)),
        (h <= 5 * sixth, ((h - 4 * sixth) / sixth, 0.0, 1.0)),
        (h <= 1.0, (1.0, 0.0, (1.0 - h) / sixth)),
    ]
    pure = np.zeros(h.shape + (3,))  # every h in [0, 1] matches a sextant below
    # Applied last to first so that the first matching sextant wins, as in VTK's if-chain.
    for cond, rgb in reversed(sextants):
        pure = np.where(cond[..., None], np.stack(np.broadcast_arrays(*rgb), axis=-1), pure)
    return (s[..., None] * pure + (1.0 - s[..., None])) * v[..., None]


def _lab_to_msh(lab):
    m = np.linalg.norm(lab, axis=-1)
    s = np.where(m > 0.001, np.arccos(np.clip(lab[..., 0] / np.where(m > 0, m, 1.0), -1, 1)), 0.0)
    h = np.where(s > 0.001, np.arctan2(lab[..., 2], lab[..., 1]), 0.0)
    return np.stack([m, s, h], axis=-1)


def _msh_to_lab(msh):
    m, s, h = msh[..., 0], msh[..., 1], msh[..., 2]
    return np.stack([m * np.cos(s), m * np.sin(s) * np.cos(h), m * np.sin(s) * np.sin(h)], axis=-1)


def _adjust_hue(msh, unsat_m):
    """Hue for an unsaturated end so that a saturated -> unsaturated ramp looks even (VTK)."""
    m, s, h = msh[..., 0], msh[..., 1], msh[..., 2]
    spin = s * np.sqrt(np.maximum(unsat_m ** 2 - m ** 2, 0.0)) / (m * np.sin(s))
    spun = np.where(h > -0.3 * np.pi, h + spin, h - spin)
    return np.where(m >= unsat_m - 0.1, h, spun)


def _interpolate_diverging(s, rgb1, rgb2):
    msh1, msh2 = _lab_to_msh(_rgb_to_lab(rgb1)), _lab_to_msh(_rgb_to_lab(rgb2))
    hue_gap = np.abs(msh1[..., 2] - msh2[..., 2]) % (2 * np.pi)
    hue_gap = np.where(hue_gap > np.pi, 2 * np.pi - hue_gap, hue_gap)
    # Distinct saturated ends: pass through white (M = max(88, M1, M2)) at s = 0.5.
    white = (msh1[..., 1] > 0.05) & (msh2[..., 1] > 0.05) & (hue_gap > 0.33 * np.pi)
    m_mid = np.maximum(np.maximum(msh1[..., 0], msh2[..., 0]), 88.0)
    mid = np.stack([m_mid, np.zeros_like(m_mid), np.zeros_like(m_mid)], axis=-1)
    first_half = white & (s < 0.5)
    second_half = white & ~(s < 0.5)
    msh2 = np.where(first_half[..., None], mid, msh2)
    msh1 = np.where(second_half[..., None], mid, msh1)
    s = np.where(first_half, 2 * s, np.where(second_half, 2 * s - 1, s))
    # An unsaturated end has no meaningful hue; borrow one from the saturated end.
    fix1 = (msh1[..., 1] < 0.05) & (msh2[..., 1] > 0.05)
    fix2 = (msh2[..., 1] < 0.05) & (msh1[..., 1] > 0.05)
    msh1[..., 2] = np.where(fix1, _adjust_hue(msh2, msh1[..., 0]), msh1[..., 2])
    msh2[..., 2] = np.where(fix2, _adjust_hue(msh1, msh2[..., 0]), msh2[..., 2])
    msh = (1 - s[..., None]) * msh1 + s[..., None] * msh2
    return _lab_to_rgb(_msh_to_lab(msh))


def interpolate_color(space, s, rgb1, rgb2):
    """Colour at fraction ``s`` of the way from ``rgb1`` to ``rgb2`` in ``space``, as VTK does.

    Parameters
    ----------
    space : str
        ``"rgb"``, ``"hsv"``, ``"lab"`` or ``"diverging"`` (a value of :data:`COLOR_SPACES`).
    s : numpy.ndarray, shape (...)
        Fractions in [0, 1].
    rgb1, rgb2 : numpy.ndarray, shape (..., 3)
        Straight sRGB end colours in [0, 1], broadcast against ``s``.

    Returns
    -------
    numpy.ndarray, shape (..., 3)
    """
    t = s[..., None]
    if space == "rgb":
        return (1 - t) * rgb1 + t * rgb2
    if space == "lab":
        return _lab_to_rgb((1 - t) * _rgb_to_lab(rgb1) + t * _rgb_to_lab(rgb2))
    if space == "hsv":
        hsv1, hsv2 = _rgb_to_hsv(rgb1), _rgb_to_hsv(rgb2)
        # Go the short way round the hue circle (VTK's HSVWrap, on by default).
        wrap = np.abs(hsv1[..., 0] - hsv2[..., 0]) > 0.5
        first_larger = hsv1[..., 0] > hsv2[..., 0]
        hsv1[..., 0] -= np.where(wrap & first_larger, 1.0, 0.0)
        hsv2[..., 0] -= np.where(wrap & ~first_larger, 1.0, 0.0)
        hsv = (1 - t) * hsv1 + t * hsv2
        hsv[..., 0] = np.where(hsv[..., 0] < 0, hsv[..., 0] + 1.0, hsv[..., 0])
        return _hsv_to_rgb(hsv)
    return _interpolate_diverging(s, rgb1, rgb2)


# ----------------------------------------------------------------------------------------------
# Piecewise evaluation, following vtkPiecewiseFunction::GetTable.

def _locate(xs, x):
    """Segment of each ``x``: upper node index ``hi`` (>= 1), fraction ``s`` and clamp masks.

    A sample at a node's x belongs to the segment that ends there (VTK's ``x > X[idx]`` walk), so
    equal x values make a jump and a zero-width segment is never used.
    """
    idx = np.searchsorted(xs, x, side="left")
    hi = np.clip(idx, 1, len(xs) - 1)
    width = xs[hi] - xs[hi - 1]
    s = np.where(width > 0, (x - xs[hi - 1]) / np.where(width > 0, width, 1.0), 0.0)
    # Clamped samples (before the first / after the last node) are replaced by the callers;
    # keeping their s in [0, 1] keeps the curve formulas free of NaN.
    return hi, np.clip(s, 0.0, 1.0), idx == 0, idx == len(xs)


def eval_opacity(points, x):
    """The vtkPiecewiseFunction value at ``x``.

    Parameters
    ----------
    points : numpy.ndarray, shape (m, 4)
        Rows (x, a, midpoint, sharpness) as :func:`check_opacity_points` returns them.
    x : array_like
        Where to evaluate, in the points' x units.

    Returns
    -------
    numpy.ndarray, float64, shaped like ``x``
    """
    x = np.asarray(x, dtype=np.float64)
    if len(points) == 1:
        return np.full(x.shape, points[0, 1])
    hi, s, before, after = _locate(points[:, 0], x)
    y1, y2 = points[hi - 1, 1], points[hi, 1]
    # The left node's midpoint and sharpness shape the segment.
    mid = np.clip(points[hi - 1, 2], 0.00001, 0.99999)
    sharp = points[hi - 1, 3]
    s = np.where(s < mid, 0.5 * s / mid, 0.5 + 0.5 * (s - mid) / (1.0 - mid))
    linear = (1 - s) * y1 + s * y2
    step = np.where(s < 0.5, y1, y2)
    # Sharpness in [0.01, 0.99]: push s toward the ends, then a Hermite curve whose end slopes
    # shrink to zero as sharpness -> 1; clamped to the segment's value range.
    power = 1.0 + 10.0 * sharp
    sp = np.where(s < 0.5, 0.5 * (2 * s) ** power,
                  np.where(s > 0.5, 1.0 - 0.5 * (2 * (1.0 - s)) ** power, s))
    ss, sss = sp * sp, sp * sp * sp
    slope = (1.0 - sharp) * (y2 - y1)
    hermite = ((2 * sss - 3 * ss + 1) * y1 + (-2 * sss + 3 * ss) * y2
               + (sss - 2 * ss + sp) * slope + (sss - ss) * slope)
    hermite = np.clip(hermite, np.minimum(y1, y2), np.maximum(y1, y2))
    value = np.where(sharp > 0.99, step, np.where(sharp < 0.01, linear, hermite))
    return np.where(before, points[0, 1], np.where(after, points[-1, 1], value))


def eval_color(points, space, x):
    """The vtkColorTransferFunction colour at ``x`` (midpoint 0.5, sharpness 0 on every point).

    Parameters
    ----------
    points : numpy.ndarray, shape (k, 4)
        Rows (x, r, g, b) as :func:`check_color_points` returns them.
    space : str
        Interpolation space, as for :func:`interpolate_color`.
    x : array_like
        Where to evaluate, in the points' x units.

    Returns
    -------
    numpy.ndarray, float64, shape ``x.shape + (3,)``
    """
    x = np.asarray(x, dtype=np.float64)
    if len(points) == 1:
        return np.broadcast_to(points[0, 1:], x.shape + (3,)).copy()
    hi, s, before, after = _locate(points[:, 0], x)
    with np.errstate(divide="ignore", invalid="ignore"):
        rgb = interpolate_color(space, s, points[hi - 1, 1:], points[hi, 1:])
    rgb = np.where(before[..., None], points[0, 1:], rgb)
    return np.where(after[..., None], points[-1, 1:], rgb)


# ----------------------------------------------------------------------------------------------
# The checks of point rows: each raises ValueError with the problem, named by ``label``; the
# public entry points that call them (TransferFunction, the ParaView reader) add the context.

def _float_array(value, label):
    try:
        arr = np.array(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise ValueError(f"{label} must contain only numbers") from None
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{label} contains NaN or infinite values")
    return arr


def check_ascending(xs, label):
    """Raise ValueError at the first x in ``xs`` below the one before it."""
    drops = np.nonzero(np.diff(xs) < 0)[0]
    if drops.size:
        i = int(drops[0]) + 1
        raise ValueError(f"{label} x values must not decrease (point {i}: {xs[i]:g} after "
                         f"{xs[i - 1]:g})")


def check_unit(values, label, what):
    """Raise ValueError at the first of ``values`` outside [0, 1]."""
    bad = np.nonzero((values < 0) | (values > 1))[0]
    if bad.size:
        raise ValueError(f"{label} {what} must lie in [0, 1] (got {values[bad[0]]:g})")


def check_color_points(value, label="color_points"):
    """``value`` as float64 rows (x, r, g, b), x non-decreasing, colour in [0, 1]."""
    arr = _float_array(value, label)
    if arr.ndim != 2 or arr.shape[1] != 4 or len(arr) == 0:
        raise ValueError(f"{label} must be rows (x, r, g, b), got shape {arr.shape}")
    check_ascending(arr[:, 0], label)
    check_unit(arr[:, 1:].ravel(), label, "colour values")
    return arr


def check_opacity_points(value, label="opacity_points"):
    """``value`` (rows (x, a) or (x, a, midpoint, sharpness)) as float64 rows of four, midpoint
    0.5 and sharpness 0 where not given; x non-decreasing, the rest in [0, 1]."""
    arr = _float_array(value, label)
    if arr.ndim != 2 or arr.shape[1] not in (2, 4) or len(arr) == 0:
        raise ValueError(f"{label} must be rows (x, a) or (x, a, midpoint, sharpness), "
                         f"got shape {arr.shape}")
    if arr.shape[1] == 2:
        arr = np.column_stack([arr, np.full(len(arr), 0.5), np.zeros(len(arr))])
    check_ascending(arr[:, 0], label)
    check_unit(arr[:, 1], label, "opacity values")
    check_unit(arr[:, 2], label, "midpoints")
    check_unit(arr[:, 3], label, "sharpness values")
    return arr


def check_domain(value):
    """None, or ``value`` as a float pair ``(lo, hi)`` with ``lo < hi``."""
    if value is None:
        return None
    arr = _float_array(value, "domain").reshape(-1)
    if arr.size != 2 or not arr[1] > arr[0]:
        raise ValueError(f"domain must be two numbers lo < hi, got {value!r}")
    return (float(arr[0]), float(arr[1]))


def check_color_space(value):
    """The vkvol name (a value of :data:`COLOR_SPACES`) of a ParaView/VTK colour-space spelling."""
    space = COLOR_SPACES.get(str(value).strip().lower())
    if space is None:
        raise ValueError(f"unknown colour space {value!r}; use RGB, HSV, Lab or Diverging")
    return space

