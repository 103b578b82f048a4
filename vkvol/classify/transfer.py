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

The colour maths and curve evaluation live in :mod:`vkvol.classify.colorspace`, the file format in
:mod:`vkvol.classify.paraview`, the built-in TFs in :mod:`vkvol.classify.presets`; the 2D TF and the Otsu window in
:mod:`vkvol.classify.classification`; the parsers of CLI text in :mod:`vkvol.config.parsers`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from . import paraview, presets
from .colorspace import (
    check_ascending,
    check_color_points,
    check_color_space,
    check_domain,
    check_opacity_points,
    check_unit,
    eval_color,
    eval_opacity,
)
from ..errors import VkvolError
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
            self.color_points = check_color_points(self.color_points)
            self.opacity_points = check_opacity_points(self.opacity_points)
            self.domain = check_domain(self.domain)
            self.color_space = check_color_space(self.color_space)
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
        rgba[:, :3] = eval_color(self.color_points, self.color_space, x)
        rgba[:, 3] = eval_opacity(self.opacity_points, x)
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
        return float(eval_opacity(self.opacity_points, probes).max())

    @classmethod
    def from_points(cls, color_points, opacity_points, domain=None, color_space="rgb",
                    name="custom") -> TransferFunction:
        """Build a TF from point arrays; see the class docstring for their meaning."""
        return cls(color_points, opacity_points, domain, color_space, name)

    @classmethod
    def preset(cls, name: str) -> TransferFunction:
        """A built-in TF by name (see :data:`vkvol.classify.presets.PRESETS`; names are case-insensitive)."""
        key, spec = presets.lookup(name)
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
        return cls(**paraview.read(path, name, absolute))

    def save(self, path) -> None:
        """Write the TF as a ParaView JSON preset (a list with one object), atomically.

        A TF with a ``domain`` keeps its x values in data units and records the domain under
        ``vkvolDomain`` (ParaView ignores the key), so :meth:`load` restores it.
        """
        paraview.write(path, self.name, self.color_space, self.color_points, self.opacity_points,
                       self.domain)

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
            import matplotlib  # matplotlib: the "plot" extra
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


# ----------------------------------------------------------------------------------------------
# The opacity-points notation. It stays beside the TF, not in cli_parsers: from_cmap takes it
# (a library call), its messages speak of opacity, not of a flag, and cli_parsers imports this
# module, so a home there would make from_cmap import upward.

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
        check_unit(arr[:, 0], "opacity", "x values")
        check_unit(arr[:, 1], "opacity", "opacity values")
        check_ascending(arr[:, 0], "opacity")
    except ValueError as exc:
        raise VkvolError(f"opacity '{text}': {exc}; {hint}") from None
    return arr
