"""Where a box lands on the screen: the pixels a camera's rays can meet it through (plain numpy).

The ray caster dispatches only over this rectangle (see docs/performance.md); it lives with the
camera because it is the camera's projection of a box, not a property of the volume's values.
"""

from __future__ import annotations

import numpy as np

from .objects import Camera


def screen_rect(camera: Camera, box_min, box_max, size: tuple[int, int]) -> tuple[int, int, int, int]:
    """Pixels ``(x0, y0, x1, y1)`` (half-open) that hold every ray which can meet the box: the
    bounding rectangle of its projected corners, one pixel wider for rounding; the whole image
    when a corner lies behind a perspective camera."""
    w, h = size
    eye, right, up, forward = camera.rays_basis(w / h)
    corners = np.array([[(box_min, box_max)[i >> k & 1][k] for k in range(3)] for i in range(8)], float)
    d = corners - eye
    depth = d @ forward if not camera.orthographic else np.ones(8)
    if np.any(depth <= 1e-6 * max(1.0, float(np.linalg.norm(d, axis=1).max()))):
        return 0, 0, w, h
    x = (d @ right) / (right @ right) / depth
    y = (d @ up) / (up @ up) / depth
    px = (x + 1.0) * 0.5 * w - 0.5  # pixel whose centre the ray through x passes
    py = (1.0 - y) * 0.5 * h - 0.5
    x0, x1 = int(np.clip(np.floor(px.min()) - 1, 0, w)), int(np.clip(np.ceil(px.max()) + 2, 0, w))
    y0, y1 = int(np.clip(np.floor(py.min()) - 1, 0, h)), int(np.clip(np.ceil(py.max()) + 2, 0, h))
    return x0, y0, max(x1, x0), max(y1, y0)
