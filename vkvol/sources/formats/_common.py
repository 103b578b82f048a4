"""Pieces every format reader shares: the result record, error wording, lazy imports, reorientation."""

from __future__ import annotations

import importlib
import re
from pathlib import Path
from typing import NamedTuple

import numpy as np

from ...errors import VkvolError
from ..volume import Orientation

# Largest relative off-axis component a direction vector may have and still count as axis-aligned.
# 1e-4 is far above float32 rounding of stored direction cosines and moves a voxel centre by at most
# 0.05 voxel across a 512-voxel axis.
AXIS_TOLERANCE = 1e-4


class Loaded(NamedTuple):
    """What a reader returns; ``None`` spacing or origin means the file does not record it."""

    data: np.ndarray  # [z, y, x], or [z, y, x, c] with channel_axis 3
    spacing: tuple[float, float, float] | None = None
    origin: tuple[float, float, float] | None = None
    orientation: Orientation | None = None  # None: the file records no patient frame
    channel_axis: int | None = None  # 3: a multi-channel volume, channels last (vkvol.classify.channels)


def fail(path, problem: str) -> VkvolError:
    """The error for a file the user must fix: the file first, then what is wrong with it."""
    return VkvolError(one_line(f"{path}: {problem}"))


def one_line(text: str) -> str:
    """Escape control characters, which damaged files put into quoted values, so the CLI prints one line."""
    return "".join(c if c.isprintable() else repr(c)[1:-1] for c in text)


def require(module: str, package: str, what: str, extra: str):
    """Import an optional reader library, or say which extra installs it."""
    try:
        return importlib.import_module(module)
    except ImportError:
        raise VkvolError(f"reading {what} needs {package}: pip install 'vkvol[{extra}]'") from None


HEADER_MISMATCH = "the header and the file disagree (truncated or wrong shape/type)"


def check_size(path, expected: int, actual: int, what: str = "data", exact: bool = True,
               mismatch: str = HEADER_MISMATCH) -> None:
    """Refuse before reading when the bytes on disk cannot be the data the header describes.

    ``exact=False`` accepts trailing bytes, for formats that allow padding after the data;
    ``mismatch`` says what disagrees (a headerless file has no header: the caller's shape does).
    """
    if actual < expected or (exact and actual != expected):
        raise fail(path, f"{what} should be {expected} bytes but the file holds {actual} bytes; {mismatch}")


def axis_aligned(path, data: np.ndarray, axes, origin) -> Loaded:
    """Reorder and flip ``data`` so its index axes run along +x, +y, +z of the file's world frame.

    Parameters
    ----------
    path : path-like
        Named in errors.
    data : ndarray, shape (nk, nj, ni)
        Indexed ``[k, j, i]``, i fastest.
    axes : array_like, shape (3, 3)
        Column ``n`` is the world step of one voxel along index axis ``n`` (``n = 0`` is i).
    origin : array_like, shape (3,)
        World position of voxel ``(0, 0, 0)``.

    Returns
    -------
    Loaded
        Data indexed ``[z, y, x]`` with positive spacing; the world position of every voxel is
        unchanged, so nothing is mirrored. Raises VkvolError for an oblique grid.
    """
    axes = np.asarray(axes, dtype=np.float64).reshape(3, 3)
    origin = np.asarray(origin, dtype=np.float64).reshape(3)
    norms = np.linalg.norm(axes, axis=0)
    if not (np.all(np.isfinite(axes)) and np.all(norms > 0) and np.all(np.isfinite(origin))):
        raise fail(path, f"voxel axes {axes.T.tolist()} / origin {origin.tolist()} are not a valid grid")
    unit = axes / norms
    world_axis = np.argmax(np.abs(unit), axis=0)           # world axis each index axis runs along
    off_axis = np.abs(unit).copy()
    off_axis[world_axis, range(3)] = 0.0
    if sorted(world_axis.tolist()) != [0, 1, 2] or off_axis.max() > AXIS_TOLERANCE:
        raise fail(path, "oblique orientation not supported (voxel axes "
                         f"{np.round(unit.T, 4).tolist()}); resample to an axis-aligned grid first")
    # A multi-channel array ([k, j, i, c]) is moved as its first three axes are.
    sizes = data.shape[:3][::-1]                            # per index axis i, j, k
    for n in range(3):
        if unit[world_axis[n], n] < 0:
            # The far voxel of a flipped axis becomes index 0, so its world position is the new origin.
            origin = origin + axes[:, n] * (sizes[n] - 1)
            data = np.flip(data, axis=2 - n)
    source = [int(np.flatnonzero(world_axis == w)[0]) for w in range(3)]  # index axis along world w
    data = np.transpose(data, [2 - source[2 - a] for a in range(3)] + list(range(3, data.ndim)))
    spacing = tuple(float(norms[source[w]]) for w in range(3))
    return Loaded(data, spacing, tuple(float(v) for v in origin))


# RAS letters: where +x, +y, +z of RAS+ point, and where their negatives point.
_TOWARDS = (("R", "L"), ("A", "P"), ("S", "I"))


def patient_frame(path, data, axes, origin, space: str, to_ras=(1, 1, 1), anatomical: bool = True) -> Loaded:
    """Place a grid given in a file's patient frame into vkvol's RAS+ world, axis-aligned.

    Parameters
    ----------
    path, data, axes, origin
        As for :func:`axis_aligned`, with ``axes`` and ``origin`` in the file's frame.
    space : str
        The file's name for its frame, recorded in the result's ``orientation``.
    to_ras : 3 of +1 / -1
        Sign that takes each coordinate of the file's frame to RAS+ (LPS: ``(-1, -1, 1)``). For a
        space without anatomy, the sign that makes it right-handed.
    anatomical : bool
        False for spaces without patient directions: no axis codes, world named as stored.
    """
    sign = np.asarray(to_ras, dtype=np.float64)
    axes = np.asarray(axes, dtype=np.float64).reshape(3, 3) * sign[:, None]
    loaded = axis_aligned(path, data, axes, np.asarray(origin, dtype=np.float64).reshape(3) * sign)
    if anatomical:
        # axis_aligned has checked that each column runs along one world axis.
        world_axis = np.argmax(np.abs(axes), axis=0)
        code = "".join(_TOWARDS[w][0 if axes[w, n] > 0 else 1] for n, w in enumerate(world_axis))
        orientation = Orientation(space, code, "RAS")
    else:
        orientation = Orientation(space, None, "as stored" if np.all(sign > 0) else "z negated")
    return loaded._replace(orientation=orientation)


def rescale(raw: np.ndarray, slope, intercept) -> np.ndarray:
    """Apply ``value = raw * slope + intercept`` per z slice (DICOM rescale, NIfTI scl_*).

    The identity keeps ``raw`` and its dtype. Otherwise the result is int16 when slope and
    intercept are whole numbers and every value fits int16 (CT in Hounsfield units), else float32.
    """
    nz = raw.shape[0]
    slope = np.broadcast_to(np.asarray(slope, dtype=np.float64), (nz,))
    intercept = np.broadcast_to(np.asarray(intercept, dtype=np.float64), (nz,))
    if np.all(slope == 1) and np.all(intercept == 0):
        return raw
    out = np.empty(raw.shape, dtype=np.float32)
    lo, hi = np.inf, -np.inf
    for z in range(nz):  # one slice at a time keeps the float64 temporary small
        values = raw[z].astype(np.float64) * slope[z] + intercept[z]
        lo, hi = min(lo, values.min()), max(hi, values.max())
        out[z] = values
    whole = np.all(slope == np.round(slope)) and np.all(intercept == np.round(intercept))
    if whole and lo >= -32768 and hi <= 32767:
        return out.astype(np.int16)  # exact: float32 holds every int16 value
    return out


def natural_key(path: Path):
    """Sort key putting ``slice2`` before ``slice10``."""
    parts = re.split(r"(\d+)", path.name.lower())
    return [int(p) if i % 2 else p for i, p in enumerate(parts)]
