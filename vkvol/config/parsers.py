"""Parsers of command-line text: the strings of the CLI's flags and scene-file values become
library objects here, at the edge, so that the library itself takes objects only.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..errors import VkvolError
from ..classify.presets import PRESETS
from ..classify.transfer import TransferFunction


def resolve_tf(spec: str) -> TransferFunction:
    """The TF a command-line or scene-file value names.

    Parameters
    ----------
    spec : str
        A preset name (any case; see :data:`vkvol.classify.presets.PRESETS`) or the path of a ParaView
        JSON preset file (``~`` expanded), read with :meth:`TransferFunction.load`.

    Raises
    ------
    VkvolError
        Neither a preset nor an existing file; the message lists the presets.
    """
    spec = str(spec).strip()
    if spec.lower() in PRESETS:
        return TransferFunction.preset(spec)
    path = Path(spec).expanduser()
    if path.is_file():
        return TransferFunction.load(path)
    if spec.lower().endswith(".json"):
        raise VkvolError(f"transfer function file {spec} does not exist")
    raise VkvolError(f"unknown transfer function '{spec}': not a preset ({', '.join(PRESETS)}) "
                     "and not a ParaView .json file")


def parse_box(text: str) -> tuple:
    """Parse a 2D TF box written ``"u0,u1,m0,m1:r,g,b,a"`` (the CLI's --tf2d-box).

    Returns
    -------
    (u0, u1, m0, m1, (r, g, b, a))
    """
    hint = ("write it as u0,u1,m0,m1:r,g,b,a with u0 <= u1, 0 <= m0 <= m1 (gradient units) and "
            "r,g,b,a in [0, 1], e.g. 0.3,0.7,0.05,1:1,0.9,0.8,0.5")
    try:
        ranges, color = str(text).split(":")
        u0, u1, m0, m1 = (float(v) for v in ranges.split(","))
        r, g, b, a = (float(v) for v in color.split(","))
    except ValueError:
        raise VkvolError(f"--tf2d-box '{text}': cannot read it; {hint}") from None
    box = (u0, u1, m0, m1, (r, g, b, a))
    values = box[:4] + box[4]
    if not all(np.isfinite(v) for v in values) or u0 > u1 or m0 > m1 or m0 < 0 or min(box[4]) < 0 or max(box[4]) > 1:
        raise VkvolError(f"--tf2d-box '{text}': out of range; {hint}")
    return box


def parse_pairs(text: str, what: str) -> np.ndarray:
    """Parse ``"m:f,m:f,..."`` pairs (the CLI's --gradient-opacity) into rows (m, f).

    Parameters
    ----------
    text : str
        Comma-separated ``m:f`` pairs; empty items are skipped.
    what : str
        The flag, for the message (``"--gradient-opacity"``).

    Returns
    -------
    numpy.ndarray, float64, shape (k, 2)
    """
    try:
        pts = [tuple(float(x) for x in item.split(":")) for item in text.split(",") if item.strip()]
        arr = np.asarray(pts, dtype=np.float64)
    except ValueError:
        raise VkvolError(f"{what} must look like 0:0,0.05:1, got {text!r}") from None
    if arr.ndim != 2 or arr.shape[1] != 2:
        raise VkvolError(f"{what} must be pairs M:F, got {text!r}")
    return arr
