"""NumPy ``.npy`` (memory-mapped) and ``.npz`` files; no spacing or origin is stored.

A 4D array is a multi-channel volume ``[c, z, y, x]`` (numpy's and napari's channel-first order)
when its first axis holds at most MAX_CHANNELS channels."""

from __future__ import annotations

import numpy as np

from ...classify.channels import MAX_CHANNELS
from ._common import Loaded, check_size, fail

_NPZ_KEYS = ("volume", "data")


def read(path) -> Loaded:
    """Read a ``.npy`` array memory-mapped, or the volume array of a ``.npz`` archive."""
    if path.suffix.lower() == ".npy":
        _check_npy_size(path)
        return _channels(np.load(path, mmap_mode="r", allow_pickle=False))
    with np.load(path, allow_pickle=False) as archive:
        keys = list(archive.files)
        if len(keys) == 1:
            return _channels(archive[keys[0]])
        for key in _NPZ_KEYS:
            if key in keys:
                return _channels(archive[key])
    raise fail(path, f"holds arrays {keys}; save the volume alone or under the key 'volume' or 'data'")


def _channels(data) -> Loaded:
    """A 4D ``[c, z, y, x]`` array of at most MAX_CHANNELS channels as a multi-channel volume."""
    if data.ndim == 4 and data.shape[0] <= MAX_CHANNELS:
        return Loaded(np.moveaxis(data, 0, -1), channel_axis=3)
    return Loaded(data)


def _check_npy_size(path) -> None:
    """Name a truncated file plainly instead of numpy's mmap error."""
    with open(path, "rb") as fh:
        version = np.lib.format.read_magic(fh)
        read_header = (np.lib.format.read_array_header_1_0 if version == (1, 0)
                       else np.lib.format.read_array_header_2_0)  # 2.0 and 3.0 share the layout
        shape, _, dtype = read_header(fh)
        start = fh.tell()
    if dtype.hasobject:
        raise fail(path, "holds Python objects (a pickle); vkvol reads plain numeric arrays only")
    nbytes = int(np.prod(shape, dtype=np.int64)) * dtype.itemsize
    check_size(path, nbytes, path.stat().st_size - start, f"{dtype} array of shape {shape}", exact=False)
