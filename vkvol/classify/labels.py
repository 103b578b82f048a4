"""Label maps: a categorical transfer function (colour, opacity and visibility per integer label).

A :class:`LabelTable` says how each label of a label volume looks. Tables come from a 3D Slicer
colour table or an ITK-SNAP label description file (:meth:`LabelTable.read`, from the rows of
:mod:`vkvol.classify.colortable`), or :meth:`LabelTable.auto`, a built-in colour cycle with label
0 transparent. Tables are immutable: :meth:`~LabelTable.hide`, :meth:`~LabelTable.show` and
:meth:`~LabelTable.with_opacity` return new ones, and rendering with another table re-uploads only
the small table image (no volume upload, no new pipeline). Plain numpy; docs/labels.md gives the
rules.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field

import numpy as np

from ..errors import VkvolError
from ..contract.layout import (ALPHA_EPS, BRICK_OCCUPIED, BRICK_OCCUPIED_VALUE, LABEL_TABLE_WIDTH,
                               MAX_LABEL)
from ..util.slabs import iter_slabs
from . import colortable
from .skipping import empty_radius

#: The built-in colour cycle (sRGB 0..255): Tableau's 20 categorical colours (matplotlib's tab20,
#: Vega's category20), dark and light of each hue in turn, so neighbouring labels differ.
CYCLE = ((31, 119, 180), (255, 127, 14), (44, 160, 44), (214, 39, 40), (148, 103, 189), (140, 86, 75),
         (227, 119, 194), (127, 127, 127), (188, 189, 34), (23, 190, 207), (174, 199, 232), (255, 187, 120),
         (152, 223, 138), (255, 152, 150), (197, 176, 213), (196, 156, 148), (247, 182, 210), (199, 199, 199),
         (219, 219, 141), (158, 218, 229))


def cycle_color(label: int) -> tuple[float, float, float]:
    """The auto colour of a label (sRGB in [0, 1]): label k > 0 takes CYCLE[(k - 1) % 20]."""
    return tuple(c / 255.0 for c in CYCLE[(int(label) - 1) % len(CYCLE)])


def _srgb_to_linear(x: np.ndarray) -> np.ndarray:
    # The renderer composites linear RGB; table colours are display (sRGB) values, as the files
    # and the cycle give them, so a flat label shows its table colour in a PNG.
    x = np.asarray(x, np.float64)
    return np.where(x <= 0.04045, x / 12.92, ((x + 0.055) / 1.055) ** 2.4)


def check_label(value, what: str = "label") -> int:
    """An integer label 0..MAX_LABEL, or VkvolError."""
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
        try:
            f = float(value)
        except (TypeError, ValueError):
            raise VkvolError(f"{what} must be an integer from 0 to {MAX_LABEL}, got {value!r}") from None
        if not f.is_integer():
            raise VkvolError(f"{what} must be an integer from 0 to {MAX_LABEL}, got {value!r}")
        value = int(f)
    if not 0 <= int(value) <= MAX_LABEL:
        raise VkvolError(f"{what} must be an integer from 0 to {MAX_LABEL}, got {value!r}")
    return int(value)


def parse_label_list(text: str, what: str = "label list") -> tuple[int, ...]:
    """``"3,5,10"`` -> (3, 5, 10); ``"10-12"`` spans 10, 11, 12."""
    out = []
    for part in str(text).split(","):
        part = part.strip()
        if not part:
            continue
        lo, sep, hi = part.partition("-")
        try:
            a, b = (int(lo), int(hi)) if sep else (int(part), int(part))
        except ValueError:
            raise VkvolError(f"{what} must be integer labels such as 3,5 or 10-12, got {text!r}") from None
        if a > b:
            raise VkvolError(f"{what}: a range must go up, got {part!r}")
        out.extend(range(check_label(a, what), check_label(b, what) + 1))
    if not out:
        raise VkvolError(f"{what} names no label, got {text!r}")
    return tuple(out)


@dataclass(frozen=True)
class Label:
    """One label of a table.

    Parameters
    ----------
    value : int
        The integer in the label volume, 0..65535.
    name : str
    color : 3 floats
        sRGB (display) colour in [0, 1], as colour tables write it.
    opacity : float
        Opacity per voxel length in [0, 1] (0: transparent, as label 0 usually is).
    visible : bool
    """

    value: int
    name: str = ""
    color: tuple = (1.0, 1.0, 1.0)
    opacity: float = 1.0
    visible: bool = True

    def __post_init__(self):
        object.__setattr__(self, "value", check_label(self.value))
        try:
            color = tuple(float(c) for c in self.color)
            opacity = float(self.opacity)
        except (TypeError, ValueError):
            raise VkvolError(f"label {self.value}: colour must be three numbers and opacity a number") from None
        if len(color) != 3 or not all(0.0 <= c <= 1.0 for c in color):
            raise VkvolError(f"label {self.value}: colour must be three numbers from 0 to 1, got {self.color!r}")
        if not 0.0 <= opacity <= 1.0:
            raise VkvolError(f"label {self.value}: opacity must be from 0 to 1, got {self.opacity!r}")
        object.__setattr__(self, "color", color)
        object.__setattr__(self, "opacity", opacity)
        object.__setattr__(self, "visible", bool(self.visible))
        object.__setattr__(self, "name", str(self.name))


@dataclass(frozen=True, eq=False)
class LabelTable:
    """Colour, opacity and visibility of every label.

    Parameters
    ----------
    labels : sequence of Label
        The listed labels (a label listed twice keeps the last entry). A label not listed takes
        the built-in colour cycle, opaque (all of them for ``auto``), so no structure vanishes
        silently (``vkvol info --labels`` marks them); label 0, unless listed, is transparent.
    hidden : labels hidden whatever their entry says.
    only : labels that alone are shown (None: all).
    name : str
        Where the table came from (``auto``, a file name), shown in messages and metadata.
    """

    labels: tuple = ()
    hidden: frozenset = frozenset()
    only: frozenset | None = None
    name: str = "auto"
    _by_value: dict = field(default_factory=dict, repr=False)

    def __post_init__(self):
        labels = tuple(self.labels)
        if any(not isinstance(x, Label) for x in labels):
            raise VkvolError("a LabelTable holds vkvol.classify.labels.Label entries")
        object.__setattr__(self, "labels", labels)
        object.__setattr__(self, "_by_value", {x.value: x for x in labels})
        object.__setattr__(self, "hidden", frozenset(check_label(v) for v in self.hidden))
        if self.only is not None:
            object.__setattr__(self, "only", frozenset(check_label(v) for v in self.only))

    @classmethod
    def auto(cls) -> "LabelTable":
        """The built-in cycle for every label, label 0 transparent."""
        return cls((), name="auto")

    @classmethod
    def read(cls, path) -> "LabelTable":
        """A 3D Slicer colour table or an ITK-SNAP label description file (by its content)."""
        rows = colortable.read(path)
        return cls(tuple(Label(*row) for row in rows), name=os.path.basename(os.fspath(path)))

    @classmethod
    def resolve(cls, spec) -> "LabelTable":
        """A LabelTable from ``"auto"``, a file path, or a LabelTable (returned as is)."""
        if isinstance(spec, LabelTable):
            return spec
        if isinstance(spec, str) and spec.strip().lower() == "auto":
            return cls.auto()
        if isinstance(spec, str):
            return cls.read(spec)
        raise VkvolError(f"labels must be 'auto', a colour-table file or a vkvol LabelTable, got {spec!r}")

    # -- one label ------------------------------------------------------------------------------

    def entry(self, value: int) -> Label:
        """The label's entry: listed, or the cycle's (label 0 transparent)."""
        value = check_label(value)
        if value in self._by_value:
            return self._by_value[value]
        if value == 0:
            return Label(0, "background", (0.0, 0.0, 0.0), 0.0, True)
        return Label(value, f"label {value}", cycle_color(value), 1.0, True)

    def listed(self, value: int) -> bool:
        return check_label(value) in self._by_value

    def is_visible(self, value: int) -> bool:
        """Shown: its entry is visible with an opacity > 0, it is not hidden, and ``only`` allows it."""
        e = self.entry(value)
        return (e.visible and e.opacity > 0 and e.value not in self.hidden
                and (self.only is None or e.value in self.only))

    # -- new tables -----------------------------------------------------------------------------

    def _replace(self, **kw) -> "LabelTable":
        args = dict(labels=self.labels, hidden=self.hidden, only=self.only, name=self.name)
        args.update(kw)
        return LabelTable(**args)

    def hide(self, *values) -> "LabelTable":
        """A table with these labels hidden too."""
        return self._replace(hidden=self.hidden | {check_label(v) for v in _flat(values)})

    def show(self, *values) -> "LabelTable":
        """A table that shows only these labels (of those visible): every other label is hidden."""
        return self._replace(only=frozenset(check_label(v) for v in _flat(values)))

    def show_all(self) -> "LabelTable":
        """A table without hidden labels or a ``show`` list (entries marked invisible stay so)."""
        return self._replace(hidden=frozenset(), only=None)

    def with_opacity(self, value: int, opacity: float) -> "LabelTable":
        """A table with label ``value``'s opacity set (it becomes a listed entry)."""
        e = self.entry(value)
        entry = Label(e.value, e.name, e.color, opacity, e.visible)
        return self._replace(labels=tuple(x for x in self.labels if x.value != e.value) + (entry,))

    # -- for the GPU ----------------------------------------------------------------------------

    @property
    def max_listed(self) -> int:
        return max(self._by_value, default=0)

    def rgba(self, count: int) -> np.ndarray:
        """Straight RGBA of labels 0 .. count - 1, (count, 4) float32: linear colour, opacity 0 where
        a label is not shown."""
        count = int(count)
        out = np.zeros((count, 4), np.float64)
        values = np.arange(count)
        # the cycle, vectorized: most of a large table is unlisted
        cyc = _srgb_to_linear(np.asarray(CYCLE, np.float64) / 255.0)
        out[1:, :3] = cyc[(values[1:] - 1) % len(CYCLE)]
        out[1:, 3] = 1.0
        for v, e in self._by_value.items():
            if v < count:
                out[v, :3] = _srgb_to_linear(e.color)
                out[v, 3] = e.opacity if e.visible else 0.0
        if self.hidden:
            h = np.fromiter((v for v in self.hidden if v < count), np.int64)
            out[h, 3] = 0.0
        if self.only is not None:
            keep = np.zeros(count, bool)
            keep[[v for v in self.only if v < count]] = True
            out[~keep, 3] = 0.0
        return out.astype(np.float32)

    def image(self, max_label: int) -> np.ndarray:
        """The label table image for labels 0..max_label: (rows, LABEL_TABLE_WIDTH, 4) float32,
        label k at [k // width, k % width]; at least two labels (the event intervals need two rows)."""
        count = max(int(max_label) + 1, self.max_listed + 1, 2)
        rows = -(-count // LABEL_TABLE_WIDTH)
        out = np.zeros((rows * LABEL_TABLE_WIDTH, 4), np.float32)
        out[:count] = self.rgba(count)
        return out.reshape(rows, LABEL_TABLE_WIDTH, 4)

    def describe(self, counts: dict | None = None) -> str:
        """Lines ``value  name  #rrggbb  opacity  shown`` for the listed labels and those in ``counts``
        (label -> voxels), with voxel counts when given."""
        values = sorted(set(self._by_value) | set(counts or {}))
        lines = []
        for v in values:
            e = self.entry(v)
            rgb = "#" + "".join(f"{round(c * 255):02x}" for c in e.color)
            note = "" if self.listed(v) or v == 0 else "  (not in the table: cycle colour)"
            voxels = f"  {counts.get(v, 0):>10d}" if counts is not None else ""
            lines.append(f"{v:>5d}  {e.name[:28]:<28}  {rgb}  {e.opacity:4.2f}  "
                         f"{'shown ' if self.is_visible(v) else 'hidden'}{voxels}{note}")
        return "\n".join(lines)


def _flat(values) -> list:
    out = []
    for v in values:
        if isinstance(v, (list, tuple, set, frozenset, np.ndarray)):
            out.extend(_flat(v))
        else:
            out.append(v)
    return out


def label_counts(data) -> dict[int, int]:
    """Voxels per label of an integer (or integer-valued) label volume, slab by slab."""
    total = np.zeros(0, np.int64)
    for _, slab in iter_slabs(data):
        s = np.asarray(slab)
        if s.dtype.kind == "f":
            if not np.all(s == np.round(s)):
                raise VkvolError("a label volume holds integers; this one has fractional values")
            s = s.astype(np.int64)
        if s.size and (s.min() < 0 or s.max() > MAX_LABEL):
            raise VkvolError(f"labels must be integers from 0 to {MAX_LABEL}, the volume holds "
                             f"{int(s.min())}..{int(s.max())}")
        c = np.bincount(s.reshape(-1).astype(np.int64))
        if len(c) > len(total):
            c[:len(total)] += total
            total = c
        else:
            total[:len(c)] += c
    return {int(v): int(n) for v, n in enumerate(total) if n}


def label_events(alpha: np.ndarray, n: int) -> tuple[np.ndarray, np.ndarray]:
    """At most ``n`` label intervals ``[a - 0.5, b + 0.5]`` covering every label whose table opacity
    ``alpha`` reaches ALPHA_EPS (the shader compares exact integer labels to them); beyond ``n``
    runs of visible labels the closest are merged (a superset: the shader classifies again).
    Unused slots are empty (lo > hi). Labels are categories: unlike a TF's rows, a visible label
    makes no neighbouring label visible."""
    vis = np.asarray(alpha) >= ALPHA_EPS
    edges = np.flatnonzero(np.diff(np.concatenate([[0], vis.astype(np.int8), [0]])))
    runs = [[int(a), int(b) - 1] for a, b in zip(edges[0::2], edges[1::2])]  # labels a..b
    while len(runs) > n:
        gaps = [runs[i + 1][0] - runs[i][1] for i in range(len(runs) - 1)]
        i = int(np.argmin(gaps))
        runs[i:i + 2] = [[runs[i][0], runs[i + 1][1]]]
    lo = np.full(n, 3.0e38, np.float32)
    hi = np.full(n, -3.0e38, np.float32)
    for i, (a, b) in enumerate(runs):
        lo[i], hi[i] = a - 0.5, b + 0.5
    return lo, hi


def label_brick_values(ranges: np.ndarray, t_scale: float, t_offset: float, alpha: np.ndarray) -> np.ndarray:
    """The BRICKS buffer of a label volume: a brick is occupied when a visible label (``alpha`` >=
    ALPHA_EPS) lies within its label range (the texel range ``ranges`` (..., 2), which includes a
    one-voxel apron, mapped by ``label = t * t_scale + t_offset``); the empty-cube radius as
    :func:`vkvol.classify.skipping.empty_radius`."""
    vis = np.asarray(alpha) >= ALPHA_EPS
    cum = np.concatenate([[0], np.cumsum(vis)])
    with np.errstate(invalid="ignore", over="ignore"):
        l0 = ranges[..., 0].astype(np.float64) * t_scale + t_offset
        l1 = ranges[..., 1].astype(np.float64) * t_scale + t_offset
    bad = ~(np.isfinite(l0) & np.isfinite(l1))
    last = len(vis) - 1
    j0 = np.clip(np.floor(np.where(bad, 0, l0) + 0.5), 0, last).astype(np.int64)
    j1 = np.clip(np.floor(np.where(bad, 0, l1) + 0.5), 0, last).astype(np.int64)
    occupied = bad | (cum[j1 + 1] > cum[j0])
    out = np.empty(ranges.shape[:-1] + (2,), np.float32)
    out[..., 0] = np.where(occupied, BRICK_OCCUPIED_VALUE, 0.0)
    out[..., 1] = empty_radius(~occupied)
    return out


def overlay_brick_values(values: np.ndarray, labels: np.ndarray) -> np.ndarray:
    """The BRICKS buffer of an intensity volume under an overlay: a brick is occupied where the
    intensity's (``values``, from :func:`vkvol.classify.skipping.brick_values`) or the overlay's
    (``labels``, from :func:`label_brick_values`) is; empty-cube radii of the union."""
    occupied = (values[..., 0] >= BRICK_OCCUPIED) | (labels[..., 0] >= BRICK_OCCUPIED)
    out = values.copy()
    out[..., 0] = np.where(occupied, BRICK_OCCUPIED_VALUE, values[..., 0])
    out[..., 1] = empty_radius(~occupied)
    return out


def check_label_range(value_range, what: str = "the label volume") -> tuple[int, int]:
    """The (min, max) label of a volume's value range, or VkvolError when it holds no labels."""
    lo, hi = value_range
    if lo < 0 or hi > MAX_LABEL:
        raise VkvolError(f"labels must be integers from 0 to {MAX_LABEL}; {what} holds values "
                         f"{lo:g}..{hi:g}")
    return int(round(lo)), int(round(hi))
