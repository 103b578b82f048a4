"""Zarr folders (the ``zarr`` library, extra ``vkvol[scale]``): an array, or a group holding one
array or one named ``volume``, ``data`` or ``0``. The array is returned as it is, unread: the
volume is read slab by slab when it is uploaded, so it never has to fit host memory. No spacing
or origin is read (give them as options)."""

from __future__ import annotations

from ._common import Loaded, fail, require

_KEYS = ("volume", "data", "0")


def is_zarr(path) -> bool:
    """A folder named ``*.zarr`` or holding Zarr metadata (v2 ``.zarray``/``.zgroup``, v3 ``zarr.json``)."""
    return path.is_dir() and (path.name.lower().endswith(".zarr")
                              or any((path / m).is_file() for m in (".zarray", ".zgroup", "zarr.json")))


def read(path) -> Loaded:
    zarr = require("zarr", "zarr", "Zarr folders", "scale")
    node = zarr.open(str(path), mode="r")
    if hasattr(node, "shape"):
        return Loaded(node)
    arrays = dict(node.arrays())
    if len(arrays) == 1:
        return Loaded(next(iter(arrays.values())))
    for key in _KEYS:
        if key in arrays:
            return Loaded(arrays[key])
    raise fail(path, f"is a Zarr group with arrays {sorted(arrays)}; keep the volume alone or name it "
                     "'volume', 'data' or '0'")
