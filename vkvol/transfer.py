"""Transfer functions: scalar value -> straight RGB colour and opacity, as a table the GPU samples.

Conventions (the renderer relies on them):

* A transfer function (TF) is defined over its own coordinate ``x``. With ``domain=None`` that is
  the normalized window coordinate ``u`` in [0, 1]; with ``domain=(lo, hi)`` it is in data units
  (CT presets are in Hounsfield units) and ``u = (x - lo) / (hi - lo)``.
* ``table(n)`` row ``i`` is the TF at ``u = i / (n - 1)``: straight (not premultiplied) RGB and
  opacity, all in [0, 1]. The GPU interpolates linearly between rows and clamps outside [0, 1].
* Opacity is the opacity of one voxel length of material; the renderer corrects a step of ``d``
  voxel lengths with ``1 - (1 - a) ** d``.
* Evaluation follows VTK exactly: opacity as ``vtkPiecewiseFunction`` (per-point midpoint and
  sharpness), colour as ``vtkColorTransferFunction`` in RGB, HSV, CIELAB or Diverging (Moreland's
  Msh) space; values outside the points clamp to the end points.
* Files are ParaView JSON presets (``RGBPoints``, ``Points``, ``ColorSpace``, ``Name``).
"""

from __future__ import annotations

import json
import os
import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import NamedTuple

import numpy as np

from .errors import VkvolError

# Interpolation spaces by their lower-case ParaView/VTK spellings. VTK's Lab/CIEDE2000 chooses a
# path by perceptual distance; vkvol interpolates straight through CIELAB there instead.
_COLOR_SPACE_ALIASES = {"rgb": "rgb", "hsv": "hsv", "lab": "lab", "cielab": "lab",
                        "lab/ciede2000": "lab", "diverging": "diverging"}
_PARAVIEW_COLOR_SPACE = {"rgb": "RGB", "hsv": "HSV", "lab": "Lab", "diverging": "Diverging"}
# Key vkvol adds to the ParaView JSON it writes so that a TF in data units survives a round trip.
_DOMAIN_KEY = "vkvolDomain"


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


def _interpolate_color(space, s, rgb1, rgb2):
    """Colour at fraction ``s`` of the way from ``rgb1`` to ``rgb2`` in ``space``, as VTK does."""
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


def _eval_opacity(points, x):
    """vtkPiecewiseFunction value at ``x``: points are rows (x, a, midpoint, sharpness)."""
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


def _eval_color(points, space, x):
    """vtkColorTransferFunction colour at ``x`` (midpoint 0.5, sharpness 0 on every point)."""
    x = np.asarray(x, dtype=np.float64)
    if len(points) == 1:
        return np.broadcast_to(points[0, 1:], x.shape + (3,)).copy()
    hi, s, before, after = _locate(points[:, 0], x)
    with np.errstate(divide="ignore", invalid="ignore"):
        rgb = _interpolate_color(space, s, points[hi - 1, 1:], points[hi, 1:])
    rgb = np.where(before[..., None], points[0, 1:], rgb)
    return np.where(after[..., None], points[-1, 1:], rgb)


# ----------------------------------------------------------------------------------------------
# Validation: private checks raise ValueError with the problem; public entry points add context.

def _float_array(value, label):
    try:
        arr = np.array(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise ValueError(f"{label} must contain only numbers") from None
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{label} contains NaN or infinite values")
    return arr


def _check_ascending(xs, label):
    drops = np.nonzero(np.diff(xs) < 0)[0]
    if drops.size:
        i = int(drops[0]) + 1
        raise ValueError(f"{label} x values must not decrease (point {i}: {xs[i]:g} after "
                         f"{xs[i - 1]:g})")


def _check_unit(values, label, what):
    bad = np.nonzero((values < 0) | (values > 1))[0]
    if bad.size:
        raise ValueError(f"{label} {what} must lie in [0, 1] (got {values[bad[0]]:g})")


def _check_color_points(value, label="color_points"):
    arr = _float_array(value, label)
    if arr.ndim != 2 or arr.shape[1] != 4 or len(arr) == 0:
        raise ValueError(f"{label} must be rows (x, r, g, b), got shape {arr.shape}")
    _check_ascending(arr[:, 0], label)
    _check_unit(arr[:, 1:].ravel(), label, "colour values")
    return arr


def _check_opacity_points(value, label="opacity_points"):
    arr = _float_array(value, label)
    if arr.ndim != 2 or arr.shape[1] not in (2, 4) or len(arr) == 0:
        raise ValueError(f"{label} must be rows (x, a) or (x, a, midpoint, sharpness), "
                         f"got shape {arr.shape}")
    if arr.shape[1] == 2:
        arr = np.column_stack([arr, np.full(len(arr), 0.5), np.zeros(len(arr))])
    _check_ascending(arr[:, 0], label)
    _check_unit(arr[:, 1], label, "opacity values")
    _check_unit(arr[:, 2], label, "midpoints")
    _check_unit(arr[:, 3], label, "sharpness values")
    return arr


def _check_domain(value):
    if value is None:
        return None
    arr = _float_array(value, "domain").reshape(-1)
    if arr.size != 2 or not arr[1] > arr[0]:
        raise ValueError(f"domain must be two numbers lo < hi, got {value!r}")
    return (float(arr[0]), float(arr[1]))


def _check_color_space(value):
    space = _COLOR_SPACE_ALIASES.get(str(value).strip().lower())
    if space is None:
        raise ValueError(f"unknown colour space {value!r}; use RGB, HSV, Lab or Diverging")
    return space


# ----------------------------------------------------------------------------------------------

@dataclass(eq=False)
class TransferFunction:
    """A colour and opacity transfer function, evaluated as ParaView/VTK would.

    Parameters
    ----------
    color_points : array_like, shape (k, 4)
        Rows ``(x, r, g, b)``, x non-decreasing (an equal x makes a jump), colour in [0, 1].
    opacity_points : array_like, shape (m, 2) or (m, 4)
        Rows ``(x, a)`` or ``(x, a, midpoint, sharpness)`` with vtkPiecewiseFunction meaning:
        between a point and the next, the value is halfway at ``midpoint`` (fraction of the
        segment) and ``sharpness`` blends from linear (0) to a step at the midpoint (1).
        Stored as (m, 4), with midpoint 0.5 and sharpness 0 where not given.
    domain : (float, float) or None
        Data values that ``u = 0`` and ``u = 1`` stand for when ``x`` is in data units;
        None means ``x`` is already the normalized window coordinate ``u``.
    color_space : str
        ``"rgb"``, ``"hsv"``, ``"lab"`` or ``"diverging"`` (ParaView spellings such as
        ``"Lab"`` or ``"CIELAB"`` are accepted).
    name : str
        Shown in messages and written to saved files.
    """

    color_points: np.ndarray
    opacity_points: np.ndarray
    domain: tuple[float, float] | None = None
    color_space: str = "rgb"
    name: str = "custom"

    def __post_init__(self):
        try:
            self.color_points = _check_color_points(self.color_points)
            self.opacity_points = _check_opacity_points(self.opacity_points)
            self.domain = _check_domain(self.domain)
            self.color_space = _check_color_space(self.color_space)
        except ValueError as exc:
            raise VkvolError(f"transfer function '{self.name}': {exc}") from None

    def _u_to_x(self, u):
        u = np.asarray(u, dtype=np.float64)
        if self.domain is None:
            return u
        lo, hi = self.domain
        return lo + u * (hi - lo)

    def table(self, n: int = 256) -> np.ndarray:
        """Sample the TF at ``u = i / (n - 1)`` for the GPU.

        Parameters
        ----------
        n : int
            Number of rows, at least 2.

        Returns
        -------
        numpy.ndarray, float32, shape (n, 4)
            Straight RGB and per-voxel-length opacity, each in [0, 1].
        """
        if int(n) != n or n < 2:
            raise VkvolError(f"transfer function table size must be an integer >= 2, got {n!r}")
        x = self._u_to_x(np.linspace(0.0, 1.0, int(n)))
        rgba = np.empty((int(n), 4))
        rgba[:, :3] = _eval_color(self.color_points, self.color_space, x)
        rgba[:, 3] = _eval_opacity(self.opacity_points, x)
        return np.clip(rgba, 0.0, 1.0).astype(np.float32)

    def max_opacity_between(self, u0: float, u1: float) -> float:
        """Largest opacity of the TF curve for ``u`` in ``[u0, u1]``, for empty-space skipping.

        ``u`` is first clamped to [0, 1], as the GPU's table sampler does. Each segment of a
        vtkPiecewiseFunction is monotone (linear, step or clamped Hermite), so the maximum is
        attained at an end of the interval or at a point inside it; the result is exact for the
        curve. Between two table rows the GPU's linear interpolation can differ from the curve
        by up to one row spacing times the curve's slope.

        Parameters
        ----------
        u0, u1 : float
            Interval ends in normalized window units (either order).
        """
        lo_u, hi_u = sorted((float(np.clip(u0, 0, 1)), float(np.clip(u1, 0, 1))))
        x0, x1 = self._u_to_x([lo_u, hi_u])
        xs = self.opacity_points[:, 0]
        probes = np.concatenate([[x0, x1], xs[(xs > x0) & (xs < x1)]])
        return float(_eval_opacity(self.opacity_points, probes).max())

    @classmethod
    def from_points(cls, color_points, opacity_points, domain=None, color_space="rgb",
                    name="custom") -> TransferFunction:
        """Build a TF from point arrays; see the class docstring for their meaning."""
        return cls(color_points, opacity_points, domain, color_space, name)

    @classmethod
    def preset(cls, name: str) -> TransferFunction:
        """A built-in TF by name (see ``PRESETS``; names are case-insensitive)."""
        key = str(name).strip().lower()
        if key not in PRESETS:
            raise VkvolError(f"unknown transfer function preset '{name}'; choose one of: "
                             f"{', '.join(PRESETS)}")
        spec = PRESETS[key]
        return cls(spec.color, spec.opacity, spec.domain, spec.color_space, key)

    @classmethod
    def load(cls, path, name: str | None = None, absolute: bool | None = None
             ) -> TransferFunction:
        """Read a ParaView JSON colour-map preset.

        The file may hold one preset (an object) or a list of them, as ParaView's own
        ``ColorMaps.json`` does; trailing commas are tolerated. Keys read: ``RGBPoints`` (flat
        x, r, g, b, ...), ``Points`` (flat x, alpha, midpoint, sharpness, ...; optional, default
        an opacity ramp 0 -> 1 over the colour points' x range), ``ColorSpace`` (default RGB),
        ``Name`` and ``vkvolDomain`` (written by :meth:`save` for TFs in data units).

        Parameters
        ----------
        path : str or os.PathLike
            The JSON file.
        name : str, optional
            Pick the preset whose ``Name`` matches; default the first one with ``RGBPoints``.
        absolute : bool, optional
            True keeps x in data units and sets ``domain`` (from ``vkvolDomain``, else the
            colour points' x range). False gives a normalized TF (``domain=None``): x values
            not all in [0, 1] are mapped so that the colour points' x range (or ``vkvolDomain``)
            becomes [0, 1], like ParaView rescaling a preset to the data range. None (default)
            means True for files that carry ``vkvolDomain`` and False otherwise.
        """
        path = Path(path)
        preset = _read_preset(path, name)
        try:
            color = _check_color_points(_flat_rows(preset["RGBPoints"], 4, "RGBPoints"),
                                        "RGBPoints")
            if "Points" in preset:
                opacity = _check_opacity_points(_flat_rows(preset["Points"], 4, "Points"),
                                                "Points")
            else:
                opacity = np.array([[color[0, 0], 0.0, 0.5, 0.0], [color[-1, 0], 1.0, 0.5, 0.0]])
            space = _check_color_space(preset.get("ColorSpace", "RGB"))
            stored = _check_domain(preset.get(_DOMAIN_KEY))
            if absolute is None:
                absolute = stored is not None
            lo, hi = stored if stored is not None else (color[0, 0], color[-1, 0])
            xs = np.concatenate([color[:, 0], opacity[:, 0]])
            rescale = not absolute and (stored is not None or xs.min() < 0 or xs.max() > 1)
            if (absolute or rescale) and not hi > lo:
                raise ValueError(f"RGBPoints span the single value {lo:g}, so there is no range "
                                 "to rescale or to use as the domain")
            if rescale:
                color[:, 0] = (color[:, 0] - lo) / (hi - lo)
                opacity[:, 0] = (opacity[:, 0] - lo) / (hi - lo)
            domain = (float(lo), float(hi)) if absolute else None
        except ValueError as exc:
            raise VkvolError(f"transfer function file {path}: {exc}") from None
        return cls(color, opacity, domain, space, str(preset.get("Name", path.stem)))

    def save(self, path) -> None:
        """Write the TF as a ParaView JSON preset (a list with one object), atomically.

        A TF with a ``domain`` keeps its x values in data units and records the domain under
        ``vkvolDomain`` (ParaView ignores the key), so :meth:`load` restores it.
        """
        path = Path(path)
        preset = {
            "Name": self.name,
            "Creator": "vkvol",
            "ColorSpace": _PARAVIEW_COLOR_SPACE[self.color_space],
            "RGBPoints": [float(v) for v in self.color_points.ravel()],
            "Points": [float(v) for v in self.opacity_points.ravel()],
        }
        if self.domain is not None:
            preset[_DOMAIN_KEY] = list(self.domain)
        text = json.dumps([preset], indent=1) + "\n"
        tmp = None
        try:
            fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
            with os.fdopen(fd, "w", encoding="utf-8") as f:
                f.write(text)
            os.replace(tmp, path)
        except OSError as exc:
            if tmp is not None and os.path.exists(tmp):
                os.unlink(tmp)
            raise VkvolError(f"cannot write transfer function file {path}: "
                             f"{exc.strerror or exc}") from None

    @classmethod
    def from_cmap(cls, name: str, opacity="0:0,1:1") -> TransferFunction:
        """A TF with a matplotlib colour map's colours (needs matplotlib).

        Parameters
        ----------
        name : str
            A name in ``matplotlib.colormaps``; the map is sampled at 256 evenly spaced points.
        opacity : str or array_like
            Opacity points: a :func:`parse_opacity` string or rows (x, a[, midpoint, sharpness]).
        """
        try:
            import matplotlib
        except ImportError:
            raise VkvolError(f"colour map '{name}' needs matplotlib: pip install matplotlib"
                             ) from None
        try:
            cmap = matplotlib.colormaps[name]
        except KeyError:
            raise VkvolError(f"unknown matplotlib colour map '{name}'; see "
                             "list(matplotlib.colormaps) for the names") from None
        u = np.linspace(0.0, 1.0, 256)
        color = np.column_stack([u, np.asarray(cmap(u))[:, :3]])
        if isinstance(opacity, str):
            opacity = parse_opacity(opacity)
        return cls(color, opacity, None, "rgb", name)


def _flat_rows(value, width, key):
    if not isinstance(value, list) or not value:
        raise ValueError(f"{key} must be a non-empty list of numbers")
    if len(value) % width:
        raise ValueError(f"{key} has {len(value)} numbers, not a multiple of {width}")
    if not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in value):
        raise ValueError(f"{key} must contain only numbers")
    return np.array(value, dtype=np.float64).reshape(-1, width)


def _strip_trailing_commas(text):
    """Drop commas that directly precede ``]`` or ``}`` outside strings (ParaView writes them)."""
    out, i, in_string = [], 0, False
    while i < len(text):
        c = text[i]
        if in_string:
            out.append(c)
            if c == "\\":
                out.append(text[i + 1:i + 2])
                i += 1
            elif c == '"':
                in_string = False
        elif c == '"':
            in_string = True
            out.append(c)
        elif c == ",":
            j = i + 1
            while j < len(text) and text[j] in " \t\r\n":
                j += 1
            if j >= len(text) or text[j] not in "]}":
                out.append(c)
        else:
            out.append(c)
        i += 1
    return "".join(out)


def _read_preset(path, name):
    """The chosen preset object of a ParaView JSON file."""
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        reason = exc.strerror if isinstance(exc, OSError) and exc.strerror else str(exc)
        raise VkvolError(f"cannot read transfer function file {path}: {reason}") from None
    try:
        data = json.loads(_strip_trailing_commas(text))
    except json.JSONDecodeError as exc:
        raise VkvolError(f"transfer function file {path} is not valid JSON (line {exc.lineno}, "
                         f"column {exc.colno}: {exc.msg})") from None
    entries = [data] if isinstance(data, dict) else data
    if not isinstance(entries, list) or not all(isinstance(e, dict) for e in entries):
        raise VkvolError(f"transfer function file {path}: expected a ParaView preset object or "
                         "a list of them")
    if name is not None:
        for entry in entries:
            if entry.get("Name") == name:
                if "RGBPoints" not in entry:
                    raise VkvolError(f"transfer function file {path}: preset '{name}' has no "
                                     "RGBPoints")
                return entry
        names = [str(e["Name"]) for e in entries if "Name" in e]
        shown = ", ".join(names[:10]) + (f" and {len(names) - 10} more" if len(names) > 10 else "")
        raise VkvolError(f"transfer function file {path} has no preset named '{name}'"
                         + (f"; it has: {shown}" if names else ""))
    for entry in entries:
        if "RGBPoints" in entry:
            return entry
    raise VkvolError(f"transfer function file {path}: no preset with RGBPoints (a ParaView "
                     "colour-map preset needs RGBPoints = [x, r, g, b, ...])")


def parse_opacity(text: str) -> np.ndarray:
    """Parse opacity points written ``"x:a,x:a,..."``, e.g. ``"0:0,0.3:0,0.5:0.8,1:1"``.

    Parameters
    ----------
    text : str
        Comma-separated ``x:a`` pairs, x in normalized window units, non-decreasing, and both
        x and a in [0, 1].

    Returns
    -------
    numpy.ndarray, float64, shape (m, 2)
    """
    hint = "write it as x:a pairs with x and a in [0, 1], e.g. 0:0,0.5:0.8,1:1"
    if not isinstance(text, str) or not text.strip():
        raise VkvolError(f"opacity {text!r} is empty or not text; {hint}")
    rows = []
    for part in text.split(","):
        fields = part.split(":")
        try:
            if len(fields) != 2:
                raise ValueError
            rows.append((float(fields[0]), float(fields[1])))
        except ValueError:
            raise VkvolError(f"opacity '{text}': cannot read '{part.strip()}'; {hint}") from None
    arr = np.array(rows)
    try:
        if not np.all(np.isfinite(arr)):
            raise ValueError("contains NaN or infinite values")
        _check_unit(arr[:, 0], "opacity", "x values")
        _check_unit(arr[:, 1], "opacity", "opacity values")
        _check_ascending(arr[:, 0], "opacity")
    except ValueError as exc:
        raise VkvolError(f"opacity '{text}': {exc}; {hint}") from None
    return arr


def resolve_tf(spec: str) -> TransferFunction:
    """The TF a command-line argument names: a preset name, or a path to a ParaView JSON file."""
    spec = str(spec).strip()
    if spec.lower() in PRESETS:
        return TransferFunction.preset(spec)
    path = Path(spec).expanduser()
    if path.is_file():
        return TransferFunction.load(path)
    if spec.lower().endswith(".json"):
        raise VkvolError(f"transfer function file {spec} does not exist")
    raise VkvolError(f"unknown transfer function '{spec}': not a preset ({', '.join(PRESETS)}) "
                     "and not a ParaView .json file")


# At most this many voxels feed the histogram; a regular subsample keeps large scans fast.
_AUTO_WINDOW_SAMPLES = 1 << 24


def auto_window(data: np.ndarray, bins: int = 256) -> tuple[float, float]:
    """A window whose ``u = 0`` sits at the Otsu threshold between background and material.

    Returns ``(t, vmax)``: ``vmax`` is the largest finite value in ``data`` and ``t`` is Otsu's
    threshold, the histogram bin edge that splits the bins into two classes of maximal
    between-class variance (the first such edge on ties). With this window a TF ramp starting
    at ``u = 0`` leaves everything at or below the background class transparent (the window
    clamps it to the TF's value at 0) and spreads the brighter class over ``(0, 1]``, so the
    first surface above the background is the first thing a ray meets.

    Parameters
    ----------
    data : numpy.ndarray
        Scalar values of any shape; non-finite values are ignored. Arrays larger than 2**24
        voxels are histogrammed from a regular subsample (every k-th voxel).
    bins : int
        Histogram bins over ``[min, max]``. Integer data with fewer distinct possible values
        than ``bins`` gets one bin per integer, so ``t`` falls halfway between two integers.
    """
    if int(bins) != bins or bins < 2:
        raise VkvolError(f"auto window needs at least 2 histogram bins, got {bins!r}")
    values = np.ravel(np.asarray(data))
    if values.dtype == np.bool_:
        values = values.astype(np.uint8)
    if values.dtype.kind not in "uif":
        raise VkvolError(f"auto window needs numeric data, got dtype {values.dtype}")
    if values.dtype.kind == "f":
        values = values[np.isfinite(values)]
    if values.size == 0:
        raise VkvolError("auto window: the data has no finite values")
    vmin, vmax = values.min(), values.max()
    if vmin == vmax:
        raise VkvolError(f"auto window: the data is constant ({vmin}), so there is no surface "
                         "to find; give the window range explicitly")
    sample = values[::max(1, values.size // _AUTO_WINDOW_SAMPLES)]
    if values.dtype.kind in "ui" and int(vmax) - int(vmin) + 1 <= bins:
        edges = np.arange(int(vmin), int(vmax) + 2) - 0.5
    else:
        edges = np.linspace(float(vmin), float(vmax), int(bins) + 1)
    counts = np.histogram(sample, bins=edges)[0].astype(np.float64)
    p = counts / counts.sum()
    centres = 0.5 * (edges[:-1] + edges[1:])
    # Class 0 is bins 0..k; between-class variance (mu_T w0 - mu_k)^2 / (w0 (1 - w0)).
    w0 = np.cumsum(p)[:-1]
    mu_k = np.cumsum(p * centres)[:-1]
    mu_t = float(np.sum(p * centres))
    denom = w0 * (1.0 - w0)
    with np.errstate(divide="ignore", invalid="ignore"):
        between = np.where(denom > 0, (mu_t * w0 - mu_k) ** 2 / denom, -1.0)
    k = int(np.argmax(between))
    return float(edges[k + 1]), float(vmax)


# ----------------------------------------------------------------------------------------------
# 2D transfer functions over (u, |grad u|)


def _resample_axis(table: np.ndarray, n: int, axis: int) -> np.ndarray:
    """Linear resampling of ``table`` along ``axis`` from its own even grid over [0, 1] to ``n``
    even points over [0, 1]; a single sample stays constant."""
    k = table.shape[axis]
    if k == n:
        return table
    if k == 1:
        return np.repeat(table, n, axis=axis)
    x = np.linspace(0.0, 1.0, n) * (k - 1)
    i0 = np.clip(np.floor(x).astype(np.int64), 0, k - 2)
    f = (x - i0).reshape([-1 if d == axis else 1 for d in range(table.ndim)])
    return np.take(table, i0, axis=axis) * (1.0 - f) + np.take(table, i0 + 1, axis=axis) * f


def _check_m_max(m_max, label: str):
    if m_max is None:
        return None
    try:
        m = float(m_max)
    except (TypeError, ValueError):
        raise VkvolError(f"{label}: gradient-magnitude maximum must be a number, got {m_max!r}") from None
    if not (np.isfinite(m) and m > 0):
        raise VkvolError(f"{label}: gradient-magnitude maximum must be positive and finite, got {m_max!r}")
    return m


class TransferFunction2D:
    """A 2D transfer function over the windowed value u and the gradient magnitude m = |grad u|
    (the classification of Kniss et al.; VTK's and ParaView's 2D transfer functions).

    The gradient magnitude is in the renderer's gradient units: the gradient of u (the value
    mapped through the window, 0 at its low end and 1 at its high end) per min-spacing voxel,
    as ``glsl/include/gradients.glsl`` estimates it; a ramp rising by one window width over ten
    voxels has m = 0.1. The table spans m in [0, m_max]; samples with a larger m classify as
    the top row. Entries are straight RGB and opacity per voxel length, in [0, 1], interpolated
    bilinearly by the GPU.

    Build one with :meth:`from_image` or :meth:`from_boxes`; :meth:`table` samples it.

    Parameters
    ----------
    rgba : array_like, shape (nm, nu, 4), optional
        Samples at ``u = i / (nu - 1)`` (columns) and ``m = j / (nm - 1) * m_max`` (rows, row 0
        at m = 0).
    boxes : list of (u0, u1, m0, m1, (r, g, b, a)), optional
        Rectangles, later ones painted over earlier ones; m in gradient units (not relative
        to m_max). Exactly one of ``rgba`` and ``boxes`` is given.
    m_max : float or None
        The m of the top row. None: the renderer picks the 99th percentile of the volume's
        central-difference |grad u| (see :func:`vkvol.upload.gradient_scale`).
    name : str
        Shown in messages.
    """

    def __init__(self, rgba=None, boxes=None, m_max=None, name: str = "custom"):
        if (rgba is None) == (boxes is None):
            raise VkvolError(f"2D transfer function '{name}': give either a table or boxes")
        self.name = name
        self.m_max = _check_m_max(m_max, f"2D transfer function '{name}'")
        self.rgba = None
        self.boxes = None
        if rgba is not None:
            arr = np.asarray(rgba, dtype=np.float64)
            if arr.ndim != 3 or arr.shape[2] != 4 or min(arr.shape[:2]) < 1:
                raise VkvolError(f"2D transfer function '{name}': the table must have shape "
                                 f"(rows, columns, 4), got {arr.shape}")
            if not np.all(np.isfinite(arr)):
                raise VkvolError(f"2D transfer function '{name}': the table holds NaN or infinite values")
            self.rgba = np.clip(arr, 0.0, 1.0)
        else:
            self.boxes = [self._check_box(b, k) for k, b in enumerate(boxes)]
            if not self.boxes:
                raise VkvolError(f"2D transfer function '{name}': no boxes given")

    def _check_box(self, box, k: int):
        hint = "a box is (u0, u1, m0, m1, (r, g, b, a)) with u0 <= u1, 0 <= m0 <= m1 and r, g, b, a in [0, 1]"
        try:
            u0, u1, m0, m1, color = box
            u0, u1, m0, m1 = (float(v) for v in (u0, u1, m0, m1))
            color = tuple(float(c) for c in color)
        except (TypeError, ValueError):
            raise VkvolError(f"2D transfer function '{self.name}': box {k + 1} is {box!r}; {hint}") from None
        values = (u0, u1, m0, m1) + color
        if (len(color) != 4 or not all(np.isfinite(v) for v in values) or u0 > u1 or m0 > m1
                or m0 < 0 or min(color) < 0 or max(color) > 1):
            raise VkvolError(f"2D transfer function '{self.name}': box {k + 1} is {box!r}; {hint}")
        return u0, u1, m0, m1, color

    @classmethod
    def from_image(cls, image, m_max=None, name: str | None = None) -> "TransferFunction2D":
        """A 2D TF painted as an image: columns are u from 0 (left) to 1 (right), rows the
        gradient magnitude from 0 at the BOTTOM row to ``m_max`` at the top.

        Parameters
        ----------
        image : str, os.PathLike or array_like (h, w, 4)
            A file any reader of :func:`vkvol.imageio.read_image` opens (PNG, EXR, TIFF, ...)
            or an array in the image's own row order (row 0 at the top). Pixels are straight
            RGB and opacity per voxel length. 8-bit and 16-bit files are sRGB-decoded to linear
            colour (unless they declare a linear colour space); alpha is taken as stored, not
            decoded. Float files (EXR) are taken as stored. Two-channel images are grey + alpha.
        m_max : float or None
            Gradient magnitude of the top row (see the class docstring); None: chosen by the
            renderer.
        """
        if isinstance(image, (str, os.PathLike)):
            from .imageio import read_image
            label = str(image)
            pixels = read_image(image)
        else:
            label = "array"
            pixels = np.asarray(image, dtype=np.float64)
        if pixels.ndim == 3 and pixels.shape[2] == 2:
            pixels = pixels[:, :, [0, 0, 0, 1]]
        if pixels.ndim != 3 or pixels.shape[2] != 4:
            raise VkvolError(f"2D transfer function {label}: needs an RGBA (or grey + alpha) image, "
                             f"got shape {np.shape(pixels)}; the alpha channel is the opacity")
        return cls(rgba=np.asarray(pixels)[::-1], m_max=m_max, name=name or label)

    @classmethod
    def from_boxes(cls, boxes, m_max=None, name: str = "boxes") -> "TransferFunction2D":
        """A 2D TF of constant-colour rectangles ``(u0, u1, m0, m1, (r, g, b, a))``, u in the
        window and m in gradient units, later boxes painted over earlier ones; transparent
        black elsewhere. A table sample lies in a box when ``u0 <= u <= u1`` and
        ``m0 <= m <= m1``; an m1 at or above ``m_max`` reaches the top row, so every larger
        magnitude too."""
        return cls(boxes=list(boxes), m_max=m_max, name=name)

    def table(self, nu: int = 256, nm: int = 64, m_max=None) -> np.ndarray:
        """Sample the 2D TF for the GPU.

        Parameters
        ----------
        nu, nm : int
            Columns (u = i / (nu - 1)) and rows (m = j / (nm - 1) * m_max), each at least 2.
        m_max : float, optional
            Overrides the TF's own ``m_max`` (needed when that is None).

        Returns
        -------
        numpy.ndarray, float32, shape (nm, nu, 4)
            Straight RGB and opacity per voxel length; row 0 at m = 0.
        """
        for n, what in ((nu, "nu"), (nm, "nm")):
            if int(n) != n or n < 2:
                raise VkvolError(f"2D transfer function table {what} must be an integer >= 2, got {n!r}")
        nu, nm = int(nu), int(nm)
        if self.rgba is not None:
            return _resample_axis(_resample_axis(self.rgba, nm, 0), nu, 1).astype(np.float32)
        top = _check_m_max(m_max, f"2D transfer function '{self.name}'") or self.m_max
        if top is None:
            raise VkvolError(f"2D transfer function '{self.name}': boxes need m_max to be tabulated")
        u = np.linspace(0.0, 1.0, nu)
        m = np.linspace(0.0, top, nm)
        out = np.zeros((nm, nu, 4), np.float32)
        for u0, u1, m0, m1, color in self.boxes:
            rows = (m >= m0) & (m <= m1)
            cols = (u >= u0) & (u <= u1)
            out[np.ix_(rows, cols)] = color
        return out


def parse_box(text: str) -> tuple:
    """Parse a 2D TF box written ``"u0,u1,m0,m1:r,g,b,a"`` (the CLI's --tf2d-box).

    Returns
    -------
    (u0, u1, m0, m1, (r, g, b, a))
    """
    hint = ("write it as u0,u1,m0,m1:r,g,b,a with u0 <= u1, 0 <= m0 <= m1 (gradient units) and "
            "r,g,b,a in [0, 1], e.g. 0.3,0.7,0.05,1:1,0.9,0.8,0.5")
    try:
        ranges, color = str(text).split(":")
        u0, u1, m0, m1 = (float(v) for v in ranges.split(","))
        r, g, b, a = (float(v) for v in color.split(","))
    except ValueError:
        raise VkvolError(f"--tf2d-box '{text}': cannot read it; {hint}") from None
    box = (u0, u1, m0, m1, (r, g, b, a))
    values = box[:4] + box[4]
    if not all(np.isfinite(v) for v in values) or u0 > u1 or m0 > m1 or m0 < 0 or min(box[4]) < 0 or max(box[4]) > 1:
        raise VkvolError(f"--tf2d-box '{text}': out of range; {hint}")
    return box


# ----------------------------------------------------------------------------------------------

class PresetSpec(NamedTuple):
    """A built-in TF: its points and what it is for."""

    description: str
    color: tuple
    opacity: tuple
    domain: tuple[float, float] | None = None
    color_space: str = "rgb"


_RAMP = ((0.0, 0.0), (1.0, 1.0))
_CT_DOMAIN = (-1024.0, 3071.0)  # air .. the top of 12-bit CT, in HU

#: Built-in transfer functions by name. Normalized ones (domain None) follow the window the
#: renderer picks from the data range or --range; CT ones are in Hounsfield units.
PRESETS: dict[str, PresetSpec] = {
    "default": PresetSpec(
        "the default scene's TF (the MRI head in normalized units): 3D Slicer's MR-Default colours "
        "(dark red, tan, ivory) with opacity rising from 0.08 to 0.38, so skin is translucent "
        "and the brain shows through",
        color=((0.0, 0.0, 0.0, 0.0), (0.0784, 0.168627, 0.0, 0.0),
               (0.1569, 0.403922, 0.145098, 0.0784314), (0.4706, 0.780392, 0.607843, 0.380392),
               (0.8627, 0.847059, 0.835294, 0.788235), (1.0, 0.8537, 0.8425, 0.7975)),
        opacity=((0.0, 0.0), (0.0784, 0.0), (0.1569, 0.15), (0.4706, 0.3), (0.8627, 0.375),
                 (1.0, 0.3804))),
    "grayscale": PresetSpec(
        "black to white, opacity a linear ramp 0 to 1",
        color=((0.0, 0.0, 0.0, 0.0), (1.0, 1.0, 1.0, 1.0)), opacity=_RAMP),
    "iso-like": PresetSpec(
        "benchmark scene: opacity 0 up to 0.45, 0.6 at 0.5, 0.9 from 0.55; grey 0.2 at 0, "
        "0.9 at 0.5, 1.0 at 1",
        color=((0.0, 0.2, 0.2, 0.2), (0.5, 0.9, 0.9, 0.9), (1.0, 1.0, 1.0, 1.0)),
        opacity=((0.0, 0.0), (0.45, 0.0), (0.5, 0.6), (0.55, 0.9), (1.0, 0.9))),
    "hot": PresetSpec(
        "black, red, yellow, white (matplotlib's hot), opacity a linear ramp",
        color=((0.0, 0.0416, 0.0, 0.0), (0.365, 1.0, 0.0, 0.0), (0.746, 1.0, 1.0, 0.0),
               (1.0, 1.0, 1.0, 1.0)),
        opacity=_RAMP),
    "cool-warm": PresetSpec(
        "ParaView's Cool to Warm diverging map (blue, grey-white, red), opacity a linear ramp",
        color=((0.0, 0.23137254902, 0.298039215686, 0.752941176471), (0.5, 0.865, 0.865, 0.865),
               (1.0, 0.705882352941, 0.0156862745098, 0.149019607843)),
        opacity=_RAMP, color_space="diverging"),
    "ct-bone": PresetSpec(
        "3D Slicer's CT-Bone (HU): soft tissue faint red, bone opaque ivory to white",
        color=((-3024.0, 0.0, 0.0, 0.0), (-16.4458, 0.729412, 0.254902, 0.301961),
               (641.385, 0.905882, 0.815686, 0.552941), (3071.0, 1.0, 1.0, 1.0)),
        opacity=((-3024.0, 0.0), (-16.4458, 0.0), (641.385, 0.715686), (3071.0, 0.705882)),
        domain=_CT_DOMAIN),
    "ct-skin": PresetSpec(
        "after 3D Slicer's CT-Skin (HU): an opaque skin-coloured body surface from -500 HU",
        color=((-3024.0, 0.0, 0.0, 0.0), (-1000.0, 0.62, 0.36, 0.18), (-500.0, 0.88, 0.60, 0.29),
               (3071.0, 0.83, 0.66, 1.0)),
        opacity=((-3024.0, 0.0), (-1000.0, 0.0), (-500.0, 1.0), (3071.0, 1.0)),
        domain=_CT_DOMAIN),
    "ct-soft-tissue": PresetSpec(
        "CT soft tissue (HU): faint yellow fat, translucent red muscle and organs, opaque "
        "ivory bone",
        color=((-1024.0, 0.0, 0.0, 0.0), (-100.0, 0.85, 0.75, 0.45), (20.0, 0.75, 0.3, 0.25),
               (80.0, 0.9, 0.45, 0.35), (400.0, 0.95, 0.92, 0.85), (3071.0, 1.0, 1.0, 1.0)),
        opacity=((-1024.0, 0.0), (-300.0, 0.0), (-100.0, 0.002), (20.0, 0.01), (80.0, 0.02),
                 (200.0, 0.05), (400.0, 0.5), (3071.0, 0.8)),
        domain=_CT_DOMAIN),
    "mr-default": PresetSpec(
        "3D Slicer's MR-Default with its 0..255 part stretched over the window: dark red to "
        "tan to white, opacity rising to 0.38",
        color=((0.0, 0.0, 0.0, 0.0), (0.0784, 0.168627, 0.0, 0.0),
               (0.1569, 0.403922, 0.145098, 0.0784314), (0.4706, 0.780392, 0.607843, 0.380392),
               (0.8627, 0.847059, 0.835294, 0.788235), (1.0, 0.8537, 0.8425, 0.7975)),
        opacity=((0.0, 0.0), (0.0784, 0.0), (0.1569, 0.15), (0.4706, 0.3), (0.8627, 0.375),
                 (1.0, 0.3804))),
    "viridis": PresetSpec(
        "matplotlib's viridis at 9 stops chosen for the least error (under 0.02 per channel; "
        "no matplotlib needed), opacity a linear ramp",
        color=((0.0, 0.267, 0.0049, 0.3294), (0.1255, 0.2788, 0.1755, 0.4834),
               (0.251, 0.2297, 0.3224, 0.5457), (0.3765, 0.1727, 0.4488, 0.5579),
               (0.5216, 0.1226, 0.5854, 0.5466), (0.6235, 0.1539, 0.6802, 0.5042),
               (0.7412, 0.3441, 0.78, 0.3974), (0.949, 0.866, 0.8899, 0.096),
               (1.0, 0.9932, 0.9062, 0.1439)),
        opacity=_RAMP),
}
