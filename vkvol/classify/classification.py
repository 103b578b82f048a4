"""Classification: how a sample's value (and gradient) becomes colour and opacity, beyond the
1D transfer function of :mod:`vkvol.classify.transfer`.

* :class:`TransferFunction2D`, over the windowed value and the gradient magnitude;
* :func:`auto_window`, the Otsu window that puts ``u = 0`` between background and material;
* :class:`Classification`, what the renderer takes: TF, 2D TF, gradient-opacity curve and
  window, turned into the tables the shader samples.
"""

from __future__ import annotations

import dataclasses
import os
from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from ..errors import VkvolError
from .transfer import TransferFunction
from ..util.imageio import read_image
from ..util.slabs import is_lazy, iter_slabs, shared_mapping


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
    if is_lazy(data) or (isinstance(data, np.ndarray) and data.ndim == 3 and shared_mapping(data) is not None):
        dtype, vmin, vmax, sample = _stream_stats(data)  # mapped or lazy: two passes, slab by slab
    else:
        values = np.ravel(np.asarray(data))
        if values.dtype == np.bool_:
            values = values.astype(np.uint8)
        dtype = values.dtype
        if dtype.kind not in "uif":
            raise VkvolError(f"auto window needs numeric data, got dtype {values.dtype}")
        if dtype.kind == "f":
            values = values[np.isfinite(values)]
        if values.size == 0:
            raise VkvolError("auto window: the data has no finite values")
        vmin, vmax = values.min(), values.max()
        sample = values[::max(1, values.size // _AUTO_WINDOW_SAMPLES)]
    if vmin == vmax:
        raise VkvolError(f"auto window: the data is constant ({vmin}), so there is no surface "
                         "to find; give the window range explicitly")
    if dtype.kind in "ui" and int(vmax) - int(vmin) + 1 <= bins:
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


def _stream_stats(data):
    """auto_window's dtype, min, max and subsample of a mapped or lazy 3D array, read slab by
    slab: the same finite values, and the same every-k-th of them, as the in-memory path."""
    dtype = np.dtype(np.uint8) if data.dtype == np.bool_ else np.dtype(data.dtype)
    if dtype.kind not in "uif":
        raise VkvolError(f"auto window needs numeric data, got dtype {data.dtype}")

    def finite(slab):
        f = np.ravel(slab).astype(dtype, copy=False)
        return f[np.isfinite(f)] if dtype.kind == "f" else f

    count, vmin, vmax = 0, None, None
    for _, slab in iter_slabs(data):
        f = finite(slab)
        if f.size:
            lo, hi = f.min(), f.max()
            vmin = lo if vmin is None else min(vmin, lo)
            vmax = hi if vmax is None else max(vmax, hi)
        count += f.size
    if count == 0:
        raise VkvolError("auto window: the data has no finite values")
    step, seen, parts = max(1, count // _AUTO_WINDOW_SAMPLES), 0, []
    if vmin != vmax:  # constant data is refused by the caller; no need for a second pass
        for _, slab in iter_slabs(data):
            f = finite(slab)
            parts.append(f[(-seen) % step::step].copy())
            seen += f.size
    sample = np.concatenate(parts) if parts else np.empty(0, dtype)
    return dtype, vmin, vmax, sample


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
        central-difference |grad u| (see :func:`vkvol.sources.upload.gradient_scale`).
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
            A file any reader of :func:`vkvol.util.imageio.read_image` opens (PNG, EXR, TIFF, ...)
            or an array in the image's own row order (row 0 at the top). Pixels are straight
            RGB and opacity per voxel length. 8-bit and 16-bit files are sRGB-decoded to linear
            colour (unless they declare a linear colour space); alpha is taken as stored, not
            decoded. Float files (EXR) are taken as stored. Two-channel images are grey + alpha.
        m_max : float or None
            Gradient magnitude of the top row (see the class docstring); None: chosen by the
            renderer.
        """
        if isinstance(image, (str, os.PathLike)):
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


# --------------------------------------------------------------------------------------------
# Classification: the object the renderer takes
# --------------------------------------------------------------------------------------------

def _check_window(value_range) -> tuple[float, float] | None:
    if value_range is None:
        return None
    try:
        lo, hi = (float(v) for v in value_range)
    except (TypeError, ValueError):
        raise VkvolError(f"range must be two numbers lo,hi, got {value_range!r}") from None
    if not (np.isfinite(lo) and np.isfinite(hi) and hi > lo):
        raise VkvolError(f"range must be finite with hi > lo, got {lo},{hi}")
    return lo, hi


def _check_gradient_opacity(points) -> np.ndarray | None:
    if points is None:
        return None
    pts = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    if pts.shape[0] < 1 or np.any(np.diff(pts[:, 0]) <= 0) or np.any(pts < 0):
        raise VkvolError("gradient opacity points must be (magnitude, factor) pairs with "
                         "increasing, non-negative magnitudes")
    pts.setflags(write=False)
    return pts


@dataclass(frozen=True, eq=False)
class Classification:
    """How a sample becomes colour and opacity: the 1D TF, an optional 2D TF over (u, |grad u|),
    an optional gradient-opacity curve g(|grad u|), and the window that maps values to u.

    Parameters
    ----------
    tf : TransferFunction, optional
        Default: the ``default`` preset. An object, not a name: names and files are resolved
        where the user typed them (``TransferFunction.preset``, ``TransferFunction.load``).
    tf2d : TransferFunction2D, optional
        Classifies DVR samples instead of ``tf`` (which still colours iso surfaces without a
        colour of their own).
    gradient_opacity : (k, 2) array, optional
        Piecewise-linear g(|grad u|) as (magnitude, factor) points; opacity is multiplied by it.
    value_range : (lo, hi), optional
        The window in data units. Default: the TF's own domain, else the data range.
    """

    tf: object = None
    tf2d: TransferFunction2D | None = None
    gradient_opacity: np.ndarray | None = None
    value_range: tuple | None = None

    PARTS: ClassVar[tuple[str, ...]] = ("tf", "tf2d", "gradient_opacity", "value_range")

    def __post_init__(self):
        tf = self.tf
        if tf is None:
            tf = TransferFunction.preset("default")
        if not isinstance(tf, TransferFunction):
            raise VkvolError(f"tf must be a vkvol.TransferFunction, got {type(tf).__name__} {tf!r}; "
                             "make one with TransferFunction.preset(name) or TransferFunction.load(path)")
        if self.tf2d is not None and not isinstance(self.tf2d, TransferFunction2D):
            raise VkvolError(f"tf2d must be a vkvol.classify.classification.TransferFunction2D, got {type(self.tf2d).__name__}")
        object.__setattr__(self, "tf", tf)
        object.__setattr__(self, "gradient_opacity", _check_gradient_opacity(self.gradient_opacity))
        object.__setattr__(self, "value_range", _check_window(self.value_range))

    def replace(self, **parts) -> "Classification":
        return dataclasses.replace(self, **parts)

    def window(self, data_range) -> tuple[float, float]:
        """``(lo, hi)`` in data units: u = (v - lo) / (hi - lo)."""
        if self.value_range is not None:
            return self.value_range
        if getattr(self.tf, "domain", None) is not None:
            return tuple(float(v) for v in self.tf.domain)
        lo, hi = data_range
        return (lo, hi) if hi > lo else (lo, lo + 1.0)

    def tf_table(self, width: int) -> np.ndarray:
        """The 1D TF sampled at u = i / (width - 1), float32 (width, 4)."""
        return np.asarray(self.tf.table(width), dtype=np.float32)

    def gradient_opacity_table(self, width: int) -> tuple[np.ndarray | None, float]:
        """g sampled over |grad u| in [0, max], and that max (1 without a curve)."""
        pts = self.gradient_opacity
        if pts is None:
            return None, 1.0
        grad_max = float(pts[-1, 0]) if pts[-1, 0] > 0 else 1.0
        xs = np.linspace(0.0, grad_max, width)
        return np.interp(xs, pts[:, 0], pts[:, 1]).astype(np.float32), grad_max

    def check_tf2d(self, render_mode, gradient, gradient_of: str) -> None:
        """A 2D TF classifies DVR samples by the value's gradient magnitude: refuse what cannot."""
        if render_mode.name != "dvr":
            raise VkvolError(f"a 2D transfer function classifies DVR samples; use render mode dvr, not "
                             f"{render_mode.name}")
        if not (gradient.estimates_gradient and gradient.magnitude):
            raise VkvolError(f"a 2D transfer function needs the gradient magnitude, and gradient mode "
                             f"{gradient.name} estimates none; use central, forward, backward, central4 "
                             "or precomputed16")
        if gradient_of != "value":
            raise VkvolError("a 2D transfer function classifies by the value's gradient; use gradient-of value")
