"""What a frame is made of: :class:`VolumeFacts` (the numbers of a resident volume packing
needs), :class:`Pass` (one step, with what it reads and writes) and :class:`Frame` (what
:func:`vkvol.frame.pack.pack_frame` returns). Plain data, no GPU objects."""

from __future__ import annotations

import weakref
from dataclasses import dataclass, field

import numpy as np

from ..contract import layout
from ..sources.upload import Upload, gradient_scale
from ..sources.volume import Volume


@dataclass
class VolumeFacts:
    """The numbers of a resident volume that packing a frame needs (no GPU objects).

    ``s_scale``/``s_offset`` map a value texel t to the stored alpha s = t * s_scale + s_offset of
    the precomputed-gradient images, spanning [0, 1] over the data range.
    """

    dims: tuple
    spacing: tuple
    origin: tuple
    value_range: tuple
    upload: Upload
    s_scale: float
    s_offset: float
    _volume: object = None           # weak reference: the gradient scale is computed on demand
    _gradient_scale: float | None = None
    channels: int | None = None      # a multi-channel volume's channel count (vkvol.classify.channels)
    channel_ranges: tuple = ()       # (min, max) of each channel

    @classmethod
    def of(cls, volume: Volume, upload: Upload) -> "VolumeFacts":
        lo, hi = volume.value_range
        t_lo, t_hi = upload.texel_of(lo), upload.texel_of(hi)
        s_scale = 1.0 / (t_hi - t_lo) if t_hi > t_lo else 1.0
        return cls(volume.dims, volume.spacing, volume.origin, volume.value_range, upload, s_scale,
                   -t_lo * s_scale, weakref.ref(volume), channels=volume.channels,
                   channel_ranges=volume.channel_ranges if volume.channels is not None else ())

    def volume(self):
        """The volume these facts were taken of, or None once it has been released (a weak reference)."""
        return self._volume() if self._volume is not None else None

    def gradient_scale(self) -> float:
        """The 99th-percentile |grad v| (see :func:`vkvol.sources.upload.gradient_scale`), computed once."""
        if self._gradient_scale is None:
            vol = self._volume() if self._volume is not None else None
            self._gradient_scale = gradient_scale(vol) if vol is not None else 1.0
        return self._gradient_scale

    @property
    def brick_grid(self) -> tuple[int, int, int]:
        return tuple(-(-int(d) // layout.BRICK_SIZE) for d in self.dims)


@dataclass(frozen=True)
class Pass:
    """One step of a frame: an executor name, the resources it reads and writes, its inputs."""

    name: str
    reads: tuple = ()
    writes: tuple = ()
    args: dict = field(default_factory=dict)


@dataclass
class Frame:
    """Everything the renderer needs to run one frame, made without a device."""

    params: np.ndarray           # a layout.RENDER_PARAMS record
    constants: dict              # specialization-constant id -> value
    passes: list                 # Pass, in order
    window: tuple                # (lo, hi) in data units
    metadata: dict
