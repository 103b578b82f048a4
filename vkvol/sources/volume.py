"""Volumes: a 3D scalar array with its place in the world.

Conventions (the README repeats them):

* ``Volume.data`` is indexed ``[z, y, x]`` (x fastest, the order a GPU 3D image lays out texels);
  a multi-channel volume's is ``[z, y, x, c]`` (``channel_axis`` 3: a voxel's channels side by
  side, as the GPU image stores them; see :mod:`vkvol.classify.channels`).
* The centre of voxel ``(x, y, z)`` lies at world position ``origin + spacing * (x, y, z)``.
* The volume's world box is the hull of voxel centres: ``[origin, origin + spacing * (dims - 1)]``.
* Volumes read from files that record a patient frame are in RAS+ world coordinates (x to the
  patient's right, y anterior, z superior; see :mod:`vkvol.sources.formats`), with ``orientation`` saying
  how the file's voxel axes were turned into that frame.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..classify.channels import MAX_CHANNELS
from ..errors import VkvolError
from ..util.slabs import data_range, is_lazy, iter_slabs

# dtypes the GPU upload knows how to store without losing range (see gpu format choice in renderer).
SUPPORTED_DTYPES = (np.uint8, np.int8, np.uint16, np.int16, np.float32, np.float64,
                    np.int32, np.uint32, np.bool_)


def _triple(name: str, value, positive: bool) -> tuple[float, float, float]:
    try:
        arr = np.asarray(value, dtype=np.float64).reshape(-1)
    except (TypeError, ValueError):
        raise VkvolError(f"{name} must be three numbers, got {value!r}") from None
    if arr.size == 1:
        arr = np.repeat(arr, 3)
    if arr.size != 3 or not np.all(np.isfinite(arr)):
        raise VkvolError(f"{name} must be three finite numbers, got {value!r}")
    if positive and np.any(arr <= 0):
        raise VkvolError(f"{name} must be positive, got {tuple(arr.tolist())}")
    return tuple(float(v) for v in arr)


@dataclass(frozen=True)
class Orientation:
    """How a file's voxel axes were placed in vkvol's world frame (recorded by :func:`vkvol.sources.formats.load`).

    Parameters
    ----------
    space : str
        The frame the file states positions in, in the file's words: NRRD's ``space`` value (e.g.
        ``left-posterior-superior``), ``LPS`` for DICOM, ``RAS`` for NIfTI.
    file_axes : str or None
        Where each stored voxel axis runs towards (fastest first) as RAS letters before
        reorientation: ``LSA`` means index i increases to the patient's left, j superior, k
        anterior. None when the space has no anatomical meaning.
    world : str
        The Volume's world frame: ``RAS`` (patient RAS+), or for a space without anatomy the file's
        own x, y, z (``as stored``, or ``z negated`` for a left-handed space).
    """

    space: str
    file_axes: str | None
    world: str

    @property
    def axes(self) -> str:
        """One line: ``LSA -> RAS``, or ``as stored (3D-right-handed has no anatomical directions)``."""
        if self.file_axes is None:
            return f"{self.world} ({self.space} has no anatomical directions)"
        return f"{self.file_axes} -> {self.world}"


@dataclass(eq=False)
class Volume:
    """A 3D scalar field sampled on a regular, axis-aligned grid.

    Parameters
    ----------
    data : array_like, shape (nz, ny, nx)
        Scalar values indexed ``[z, y, x]``. Integer data keeps its range (int16 CT stays in HU).
    spacing : float or 3 floats
        World distance between neighbouring voxel centres along x, y, z.
    origin : 3 floats
        World position of the centre of voxel ``(0, 0, 0)``.
    name : str
        Shown in messages and image metadata.
    orientation : Orientation, optional
        How a file's voxel axes became the world axes; None for arrays, phantoms and files that
        record no patient frame (their axes are kept as given).
    channel_axis : int, optional
        A multi-channel volume (fluorescence microscopy, RGB data): ``data`` is 4D and this axis
        holds up to :data:`MAX_CHANNELS` channels, e.g. ``Volume(stack, channel_axis=0)`` for a
        ``[c, z, y, x]`` array. The channels are moved last (``data`` becomes ``[z, y, x, c]``,
        and ``channel_axis`` 3). Each channel has its own transfer function, window and weight
        (``RenderSettings.channels``), or is a colour component (``RenderSettings.rgba``).
    """

    data: np.ndarray
    spacing: tuple[float, float, float] = (1.0, 1.0, 1.0)
    origin: tuple[float, float, float] = (0.0, 0.0, 0.0)
    name: str = "volume"
    # Phantoms carry their analytic field (value and gradient in world space) for tests and bench.
    analytic: object = field(default=None, repr=False)
    # Cached statistics; computed lazily because a 512^3 scan makes them cost a second.
    _range: tuple[float, float] | None = field(default=None, repr=False)
    orientation: Orientation | None = None
    channel_axis: int | None = None

    def __post_init__(self):
        data = self.data if is_lazy(self.data) else np.asarray(self.data)
        if self.channel_axis is not None:
            data = self._channels_last(data)
        if data.ndim != 3 + (self.channel_axis is not None):
            hint = " (a multi-channel one: Volume(data, channel_axis=AXIS))" if data.ndim == 4 else ""
            raise VkvolError(f"volume '{self.name}' must be a 3D array{hint}, got shape {data.shape}")
        if data.ndim == 3 and self.channel_axis is None and min(data.shape) < 1:
            raise VkvolError(f"volume '{self.name}' is empty (shape {data.shape})")
        if data.dtype == np.bool_ and is_lazy(data) and not hasattr(data, "compute"):
            raise VkvolError(f"volume '{self.name}' is a bool zarr array; store it as uint8")
        if not any(data.dtype == np.dtype(t) for t in SUPPORTED_DTYPES):
            raise VkvolError(
                f"volume '{self.name}' has unsupported dtype {data.dtype}; use uint8, int8, uint16, "
                "int16, int32, uint32, float32 or float64")
        if data.dtype == np.bool_:
            data = data.astype(np.uint8)  # lazy for a dask array
        if data.dtype.kind == "f" and not all(np.all(np.isfinite(s)) for _, s in iter_slabs(data)):
            raise VkvolError(f"volume '{self.name}' contains NaN or Inf values; replace them "
                             "(e.g. numpy.nan_to_num) before rendering")
        self.data = data
        self.spacing = _triple("spacing", self.spacing, positive=True)
        self.origin = _triple("origin", self.origin, positive=False)

    def _channels_last(self, data):
        """``data`` with its channel axis last, checked (channel_axis becomes 3)."""
        if is_lazy(data):
            raise VkvolError(f"volume '{self.name}': multi-channel volumes must be in memory (numpy), "
                             "not lazy arrays")
        axis = self.channel_axis
        if isinstance(axis, bool) or not isinstance(axis, (int, np.integer)):
            raise VkvolError(f"channel_axis must be an integer, got {axis!r}")
        if data.ndim != 4:
            raise VkvolError(f"volume '{self.name}' with a channel axis must be a 4D array, got shape {data.shape}")
        if not -4 <= axis < 4:
            raise VkvolError(f"channel_axis must be between -4 and 3 for a 4D array, got {axis}")
        data = np.moveaxis(data, int(axis), -1)
        if not 1 <= data.shape[-1] <= MAX_CHANNELS:
            raise VkvolError(f"volume '{self.name}' has {data.shape[-1]} channels along axis {axis}; vkvol "
                             f"renders 1 to {MAX_CHANNELS} (is channel_axis the right axis?)")
        if min(data.shape) < 1:
            raise VkvolError(f"volume '{self.name}' is empty (shape {data.shape})")
        object.__setattr__(self, "channel_axis", 3)
        return data

    @property
    def channels(self) -> int | None:
        """The number of channels of a multi-channel volume (``channel_axis`` given), else None."""
        return None if self.channel_axis is None else int(self.data.shape[3])

    def channel(self, k: int) -> np.ndarray:
        """Channel ``k`` as a 3D ``[z, y, x]`` view (a scalar volume's data for ``k = 0``)."""
        if self.channel_axis is None:
            if k != 0:
                raise VkvolError(f"volume '{self.name}' is a scalar volume: it has no channel {k}")
            return self.data
        if not 0 <= k < self.channels:
            raise VkvolError(f"volume '{self.name}' has {self.channels} channels: no channel {k}")
        return self.data[..., k]

    @property
    def dims(self) -> tuple[int, int, int]:
        """Voxel counts ``(nx, ny, nz)`` in x, y, z order."""
        nz, ny, nx = self.data.shape[:3]
        return (nx, ny, nz)

    @property
    def world_min(self) -> np.ndarray:
        return np.asarray(self.origin)

    @property
    def world_max(self) -> np.ndarray:
        return np.asarray(self.origin) + np.asarray(self.spacing) * (np.asarray(self.dims) - 1)

    @property
    def center(self) -> np.ndarray:
        return 0.5 * (self.world_min + self.world_max)

    @property
    def value_range(self) -> tuple[float, float]:
        """``(min, max)`` of the data, cached."""
        if self._range is None:
            self._range = data_range(self.data)
        return self._range

    @property
    def range_known(self) -> bool:
        """Whether :attr:`value_range` is cached already (no scan of the data left to make)."""
        return self._range is not None

    def record_range(self, lo: float, hi: float) -> None:
        """Cache ``(lo, hi)`` as :attr:`value_range`: the upload's one-pass range, taken from each
        slab as the upload converts it (so the data is read once, not once more for its range)."""
        self._range = (lo, hi)

    @property
    def channel_ranges(self) -> tuple[tuple[float, float], ...]:
        """``(min, max)`` of each channel (one entry for a scalar volume)."""
        if self.channel_axis is None:
            return (self.value_range,)
        return tuple((float(c.min()), float(c.max())) for c in (self.data[..., k] for k in range(self.channels)))

    @property
    def nbytes(self) -> int:
        """Bytes of the source voxels (whether in memory, mapped or lazy)."""
        return int(np.prod(self.data.shape, dtype=np.int64)) * self.data.dtype.itemsize

    def index_to_world(self, index_xyz) -> np.ndarray:
        """Voxel index coordinates ``(..., 3)`` in x, y, z order to world positions."""
        return np.asarray(self.origin) + np.asarray(self.spacing) * np.asarray(index_xyz)

    def world_to_index(self, world_xyz) -> np.ndarray:
        return (np.asarray(world_xyz) - np.asarray(self.origin)) / np.asarray(self.spacing)
