"""Cameras that frame what is rendered."""

from __future__ import annotations

import numpy as np

from ..sources.volume import Volume
from .objects import Camera


def default_camera(volume: Volume, **kwargs) -> Camera:
    """The orbit camera that frames the volume's bounding sphere."""
    radius = 0.5 * float(np.linalg.norm(volume.world_max - volume.world_min))
    return Camera.orbit(volume.center, max(radius, 1e-6), **kwargs)
