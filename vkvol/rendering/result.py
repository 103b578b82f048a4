"""What a render returns, and the one call that writes it to a file."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..util.imageio import encode_png, write_image
from ..version import __version__


@dataclass
class RenderResult:
    """A rendered frame.

    ``rgba`` is linear, premultiplied float32 (h, w, 4), row 0 at the top. ``aov`` holds
    ``N`` (h, w, 3) world unit normals, ``P`` (h, w, 3) world positions, ``Z`` (h, w) distance
    from the camera and ``A`` (h, w) alpha when AOVs were asked for (NaN / +inf where nothing was
    hit). ``gpu_ms`` is the dispatch time from GPU timestamps, ``wall_ms`` the host time of the
    frame including readback. ``counters`` (bench) counts rays, samples, shaded samples and
    texture fetches.
    """

    rgba: np.ndarray
    aov: dict = field(default_factory=dict)
    gpu_ms: float = float("nan")
    wall_ms: float = float("nan")
    counters: dict | None = None
    metadata: dict = field(default_factory=dict)
    background: tuple = (0.0, 0.0, 0.0)

    def __repr__(self) -> str:
        h, w = self.rgba.shape[:2]
        extra = f", aov={sorted(self.aov)}" if self.aov else ""
        return (f"RenderResult({w}x{h}, mode={self.metadata.get('vkvol:mode', '?')}, "
                f"gpu_ms={self.gpu_ms:.2f}{extra})")

    def _repr_png_(self) -> bytes:
        return encode_png(self.rgba, background=self.background)


def save(path, result: RenderResult, *, background=None, aov=None, metadata=None) -> None:
    """Write a :class:`RenderResult` to ``path`` (.png, .exr, .tif), atomically.

    PNG and TIFF are sRGB-encoded and composited over ``background`` (default: the render's);
    EXR is linear, premultiplied float with the result's AOVs as extra channels.
    """
    bg = result.background if background is None else background
    meta = dict(result.metadata)
    meta.update(metadata or {})
    meta.setdefault("vkvol:version", __version__)
    if aov is None:
        # AOVs go into EXR only; "A" is the image's own alpha channel there already.
        is_exr = str(path).lower().endswith(".exr")
        aov = {k: v for k, v in result.aov.items() if k != "A"} if is_exr else None
    write_image(path, result.rgba, background=bg, aov=aov or None, metadata=meta)
