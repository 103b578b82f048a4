"""Headerless ``.raw`` / ``.dat`` voxel dumps: the caller gives shape, dtype and byte order."""

from __future__ import annotations

import numpy as np

from ._common import Loaded, check_size, fail


def read(path, shape, dtype, endian: str) -> Loaded:
    """Memory-map ``path`` as ``shape=(X, Y, Z)`` voxels of ``dtype``, x fastest.

    The file size must equal ``X * Y * Z * itemsize``; that is checked before anything is read.
    """
    if shape is None or dtype is None:
        raise fail(path, "raw data needs shape=(X, Y, Z) and dtype (e.g. 'uint16'); "
                         "on the command line --shape X,Y,Z --dtype uint16")
    try:
        dims = tuple(int(n) for n in shape)
    except (TypeError, ValueError):
        raise fail(path, f"shape must be three integers (X, Y, Z), got {shape!r}") from None
    if len(dims) != 3 or min(dims) < 1:
        raise fail(path, f"shape must be three positive integers (X, Y, Z), got {shape!r}")
    try:
        kind = np.dtype(dtype)
    except TypeError:
        raise fail(path, f"dtype {dtype!r} is not a numpy type name such as 'uint16' or 'float32'") from None
    if kind.kind not in "biuf" or kind.itemsize > 8:
        raise fail(path, f"dtype {dtype!r} is not a plain integer or float type")
    kind = kind.newbyteorder("<" if endian == "little" else ">")
    expected = dims[0] * dims[1] * dims[2] * kind.itemsize
    check_size(path, expected, path.stat().st_size, f"shape {dims} of {kind.name}",
               mismatch="the shape and dtype given do not describe this headerless file (check --shape X,Y,Z and --dtype)")
    return Loaded(np.memmap(path, dtype=kind, mode="r", shape=dims[::-1]))
