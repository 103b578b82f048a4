"""Compositing ray segments of bricks front to back (plain numpy): sort-last rendering.

Each brick's segment image comes from :meth:`vkvol.Renderer.render_segment` (a
:class:`Segment`); given in visibility order (:func:`vkvol.rendering.bricked.visibility_order`), the
segments combine into the whole volume's image: premultiplied "over" for DVR and iso, the
running max / min / sum of the windowed value for MIP, MinIP and average, classified at the end.
docs/scaling.md, "Bricked volumes".
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..errors import VkvolError

COMPOSITE_MODES = ("dvr", "iso")
PROJECTION_MODES = ("mip", "minip", "average")


@dataclass
class Segment:
    """One brick's ray segments.

    ``rgba`` (h, w, 4) is premultiplied, linear float32: what the brick's samples composite to
    from an empty ray (no early ray termination inside a brick). ``state`` (h, w, 4) is the
    projection modes' running value: windowed u (max, min or sum), samples, t of the max/min,
    and unused; for DVR and iso its x, y hold the bit masks of the iso values hit.
    ``table`` is the TF table (TF_WIDTH, 4) the projection modes classify with.
    """

    mode: str
    rgba: np.ndarray
    state: np.ndarray
    table: np.ndarray | None = None
    placement: object = None
    aov: dict = field(default_factory=dict)
    gpu_ms: float = float("nan")


def over(front: np.ndarray, back: np.ndarray) -> np.ndarray:
    """Premultiplied ``front`` over ``back``: front + (1 - front.a) back."""
    return front + (1.0 - front[..., 3:4]) * back


def composite_rgba(images) -> np.ndarray:
    """Premultiplied RGBA images (front first) composited front to back."""
    images = list(images)
    if not images:
        raise VkvolError("nothing to composite: no segment images")
    acc = np.array(images[0], dtype=np.float32, copy=True)
    for img in images[1:]:
        acc = over(acc, np.asarray(img, dtype=np.float32))
    return acc


def classify(table: np.ndarray, u: np.ndarray) -> np.ndarray:
    """transfer.glsl's classify(): the piecewise-linear table at u (clamped to [0, 1]), straight RGBA."""
    table = np.asarray(table, np.float32)
    n = table.shape[0]
    x = np.clip(np.nan_to_num(np.asarray(u, np.float32)), 0.0, 1.0) * np.float32(n - 1)
    i = np.clip(x.astype(np.int64), 0, n - 2)
    f = (x - i)[..., None]
    return table[i] * (1.0 - f) + table[i + 1] * f


def merge_projections(mode: str, states) -> np.ndarray:
    """The running (u, samples, t of the max/min, 0) of projection segments (front first)."""
    if mode not in PROJECTION_MODES:
        raise VkvolError(f"projection modes are {', '.join(PROJECTION_MODES)}, got {mode!r}")
    states = [np.asarray(s, np.float32) for s in states]
    if not states:
        raise VkvolError("nothing to composite: no segment states")
    acc = states[0].copy()
    for s in states[1:]:
        has = s[..., 1] > 0
        if mode == "average":
            acc[..., 0] += np.where(has, s[..., 0], 0.0)
        else:
            better = has & ((s[..., 0] > acc[..., 0]) if mode == "mip" else (s[..., 0] < acc[..., 0]))
            better |= has & (acc[..., 1] == 0)
            acc[..., 0] = np.where(better, s[..., 0], acc[..., 0])
            acc[..., 2] = np.where(better, s[..., 2], acc[..., 2])
        acc[..., 1] += s[..., 1]
    return acc


def projection_rgba(mode: str, state: np.ndarray, table: np.ndarray) -> np.ndarray:
    """A projection's premultiplied colour from its merged state (raycast.comp's projection_color)."""
    n = state[..., 1]
    u = state[..., 0] / np.maximum(n, 1.0) if mode == "average" else state[..., 0]
    c = classify(table, u)
    out = np.concatenate([c[..., :3] * c[..., 3:4], c[..., 3:4]], axis=-1).astype(np.float32)
    out[n <= 0] = 0.0
    return out


def composite_segments(segments) -> np.ndarray:
    """The image of :class:`Segment` s given front to back: premultiplied RGBA (h, w, 4).

    DVR and iso: "over" of the segments' RGBA, equal to the whole volume's render without early
    ray termination (``ert=1``). Projections: the merged running value, classified.
    """
    segments = list(segments)
    if not segments:
        raise VkvolError("nothing to composite: no segments")
    mode = segments[0].mode
    if any(s.mode != mode for s in segments):
        raise VkvolError("segments of different render modes cannot be composited together")
    if mode in COMPOSITE_MODES:
        return composite_rgba(s.rgba for s in segments)
    return projection_rgba(mode, merge_projections(mode, [s.state for s in segments]), segments[0].table)
