"""Interactive viewing of volumes on rendercanvas: desktop windows, notebook widgets, offscreen.

Needs the ``view`` extra (``pip install 'vkvol[view]'``); importing :mod:`vkvol` does not import
this package. See :class:`Viewer` and docs/viewer.md.
"""

from __future__ import annotations

from .interactive import Viewer
from .orbit import DEGREES_PER_WIDTH, ZOOM_PER_STEP, Orbit

__all__ = ["DEGREES_PER_WIDTH", "Orbit", "Viewer", "ZOOM_PER_STEP"]
