"""Multiresolution volumes: the levels of a pyramid (an OME-Zarr image), which one to render for a
camera and a device-memory budget (progressive refinement, coarse first and then the chosen
level, is :func:`vkvol.rendering.progressive.render_progressive`).

Level choice (``level="auto"``): the level whose voxel footprint best matches the pixel
footprint, i.e. the smallest ``|log2(voxel / pixel)|`` (ties to the finer level), where

* pixel footprint: the world height one pixel covers at the volume's centre:
  ``2 d tan(fov / 2) / height`` for a perspective camera at distance ``d`` from the centre,
  ``ortho_height / height`` for an orthographic one;
* voxel footprint: the geometric mean of the level's spacing.

A budget (``memory_budget``, bytes) caps the device memory the level's images may take (the
value image, plus the precomputed gradient image when the gradient mode stores one): the chosen
level is moved to the finest level that fits. A budget that no level fits is an error. The
renderer then never uploads more than the budget for the volume; per-brick residency (only the
bricks a view needs) is not done here: a level is resident whole.

Plain numpy; the readers live in :mod:`vkvol.sources.formats.omezarr`.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass

import numpy as np

from ..contract.modes import GRADIENTS
from ..errors import VkvolError
from .upload import Upload
from .volume import Volume

_UNITS = {"": 1, "b": 1, "k": 10**3, "kb": 10**3, "m": 10**6, "mb": 10**6, "g": 10**9, "gb": 10**9,
          "t": 10**12, "tb": 10**12, "kib": 2**10, "mib": 2**20, "gib": 2**30, "tib": 2**40}


def parse_size(text) -> int:
    """``1GiB``, ``512MiB``, ``1.5GB``, ``2000000`` -> bytes (KiB/MiB/GiB are powers of 2, kB/MB/GB of 10)."""
    if isinstance(text, (int, np.integer)) and not isinstance(text, bool):
        value, unit = float(text), ""
    else:
        m = re.fullmatch(r"\s*([0-9]*\.?[0-9]+(?:e[0-9]+)?)\s*([a-z]*)\s*", str(text).lower())
        if m is None or m.group(2) not in _UNITS:
            raise VkvolError(f"memory budget must be a size such as 1GiB, 512MiB or 2GB, got {text!r}")
        value, unit = float(m.group(1)), m.group(2)
    size = int(value * _UNITS[unit])
    if size < 1:
        raise VkvolError(f"memory budget must be positive, got {text!r}")
    return size


def parse_level(text):
    """``auto`` (or None) -> ``"auto"``; ``N`` -> the level index N >= 0."""
    if text is None or str(text).strip().lower() == "auto":
        return "auto"
    try:
        n = int(str(text).strip())
    except ValueError:
        n = -1
    if n < 0 or isinstance(text, bool):
        raise VkvolError(f"level must be auto or a level number from 0 (the finest), got {text!r}")
    return n


def format_bytes(n: int) -> str:
    for unit, size in (("GiB", 2**30), ("MiB", 2**20), ("KiB", 2**10)):
        if n >= size:
            return f"{n / size:.1f} {unit}"
    return f"{n} B"


@dataclass(frozen=True, eq=False)
class Level:
    """One resolution level: lazy data ``[z, y, x]`` with its spacing and origin (x, y, z)."""

    index: int
    path: str
    data: object
    spacing: tuple[float, float, float]
    origin: tuple[float, float, float]

    @property
    def shape(self) -> tuple[int, int, int]:
        return tuple(int(n) for n in self.data.shape)

    @property
    def dims(self) -> tuple[int, int, int]:
        nz, ny, nx = self.shape
        return (nx, ny, nz)

    @property
    def voxels(self) -> int:
        return int(np.prod(self.shape, dtype=np.int64))

    @property
    def nbytes(self) -> int:
        """Bytes of the source voxels."""
        return self.voxels * np.dtype(self.data.dtype).itemsize

    @property
    def footprint(self) -> float:
        """The geometric mean of the spacing: a voxel's world size."""
        return float(np.prod(self.spacing)) ** (1.0 / 3.0)


class Multiscale:
    """The levels of a multiresolution image, finest (0) first.

    Parameters
    ----------
    levels : list of Level
    name : str
    """

    def __init__(self, levels: list[Level], name: str = "multiscale"):
        if not levels:
            raise VkvolError(f"multiscale image {name!r} has no levels")
        self.levels = list(levels)
        self.name = name
        self._volumes: dict[int, Volume] = {}

    def __len__(self) -> int:
        return len(self.levels)

    def level(self, n: int) -> Level:
        if not isinstance(n, (int, np.integer)) or isinstance(n, bool) or not -len(self) <= n < len(self):
            raise VkvolError(f"{self.name} has levels 0 to {len(self) - 1}, got level {n!r}")
        return self.levels[n]

    def volume(self, n: int) -> Volume:
        """Level ``n`` as a Volume (lazy: read slab by slab when uploaded), made once."""
        n = self.level(n).index
        if n not in self._volumes:
            lv = self.levels[n]
            self._volumes[n] = Volume(lv.data, spacing=lv.spacing, origin=lv.origin, name=f"{self.name} level {n}")
        return self._volumes[n]

    def loaded(self) -> list[Volume]:
        """The level volumes :meth:`volume` has made so far (the ones a renderer may hold)."""
        return list(self._volumes.values())

    def level_of(self, volume) -> int | None:
        """The level index of a Volume that :meth:`volume` made, else None."""
        return next((n for n, v in self._volumes.items() if v is volume), None)

    def device_bytes(self, n: int, gradient: str = "central", precision: str = "auto") -> int:
        """Device memory the level's images take: the value image (texels of its storage format),
        and the precomputed gradient image when ``gradient`` stores one."""
        lv = self.level(n)
        texel = Upload.choose(lv.data, precision, (0.0, 0.0) if lv.data.dtype.kind in "iu" else None).texel_dtype
        size = lv.voxels * texel.itemsize
        fmt = getattr(GRADIENTS.get(gradient), "precomputed_format", None)
        if fmt:
            size += lv.voxels * {"rgba8": 4, "rgba16f": 8}[fmt]
        return size

    def pixel_footprint(self, camera, size) -> float:
        """World height one pixel covers at the centre of level 0's box."""
        lv = self.levels[0]
        lo = np.asarray(lv.origin, float)
        center = lo + 0.5 * np.asarray(lv.spacing) * (np.asarray(lv.dims) - 1)
        height = int(size[1])
        if camera.ortho_height is not None:
            return float(camera.ortho_height) / height
        d = float(np.linalg.norm(center - np.asarray(camera.position, float)))
        return 2.0 * max(d, 1e-12) * math.tan(math.radians(camera.fov) / 2.0) / height

    def choose(self, camera, size, level="auto", memory_budget=None, gradient: str = "central",
               precision: str = "auto") -> int:
        """The level to render: ``level`` (``auto``: by footprint, see the module), then the finest
        one at or after it whose :meth:`device_bytes` fit ``memory_budget`` (bytes or ``1GiB``).

        Raises
        ------
        VkvolError
            No level fits the budget, or ``level`` is not a level.
        """
        level = parse_level(level)
        if level == "auto":
            pixel = self.pixel_footprint(camera, size)
            n = min(range(len(self)), key=lambda k: (abs(math.log2(self.levels[k].footprint / pixel)), k))
        else:
            n = self.level(level).index
        if memory_budget is None:
            return n
        budget = parse_size(memory_budget)
        for k in range(n, len(self)):
            if self.device_bytes(k, gradient, precision) <= budget:
                return k
        raise VkvolError(f"no level of {self.name} fits the memory budget of {format_bytes(budget)}: the "
                         f"coarsest (level {len(self) - 1}) needs "
                         f"{format_bytes(self.device_bytes(len(self) - 1, gradient, precision))}")

    def describe(self) -> str:
        """One line per level: shape (x, y, z), spacing, source bytes, dtype."""
        lines = [f"{'level':<7}{'dims (x, y, z)':<22}{'spacing':<26}{'bytes':<12}dtype"]
        for lv in self.levels:
            lines.append(f"{lv.index:<7}{' x '.join(map(str, lv.dims)):<22}"
                         f"{' x '.join(f'{s:g}' for s in lv.spacing):<26}{format_bytes(lv.nbytes):<12}"
                         f"{np.dtype(lv.data.dtype)}")
        return "\n".join(lines)
