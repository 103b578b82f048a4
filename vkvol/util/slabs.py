"""Reading a volume's array piecewise, in slabs of z-slices (plain numpy).

A Volume's data may be an in-memory array, a numpy memmap (e.g. a .npy read with mmap), or a
lazy array (zarr, dask) that is never read whole. Everything that visits every voxel (upload,
value range, finite check, auto window, gradient-scale samples) goes through :func:`iter_slabs`,
so no pass makes a full-size temporary, and a memmap's pages are let go after each slab:
otherwise every page read stays in the process's RSS until it exits.
"""

from __future__ import annotations

import mmap

import numpy as np

# Bytes of source voxels one slab holds: bounds the host memory a piecewise pass adds.
SLAB_BYTES = 64 << 20


def is_lazy(data) -> bool:
    """Whether ``data`` is an array-like to read piecewise rather than convert with np.asarray
    (a zarr or dask array: anything with shape, dtype and slicing that is not a numpy array)."""
    return (not isinstance(data, np.ndarray) and hasattr(data, "shape") and hasattr(data, "dtype")
            and hasattr(data, "__getitem__") and hasattr(data, "ndim"))


def slab_depth(shape, itemsize: int, max_bytes: int = SLAB_BYTES) -> int:
    """z-slices per slab so that one slab of ``itemsize``-byte voxels holds at most ``max_bytes``
    (at least one slice)."""
    slice_bytes = max(1, int(shape[1]) * int(shape[2]) * int(itemsize))
    return max(1, min(int(shape[0]), max_bytes // slice_bytes))


def dask_scheduler() -> str | None:
    """The dask scheduler a slab is computed with: the default, except inside a task on a Dask
    distributed worker, where it is the calling thread ("synchronous").

    A plain ``compute()`` inside a worker's task goes to the cluster and waits for a free worker
    thread; when every thread is rendering (``vkvol batch --workers 2`` on an OME-Zarr, whose
    levels are dask arrays), none ever frees and the batch hangs. A slab read needs no cluster.
    """
    try:
        from distributed import get_worker  # distributed: the "cluster" extra, absent elsewhere
    except ImportError:
        return None
    try:
        get_worker()
    except ValueError:  # not inside a worker's task
        return None
    return "synchronous"


def read_slab(data, z0: int, z1: int) -> np.ndarray:
    """``data[z0:z1]`` as a numpy array (a view of an in-memory or mapped array; read from a
    zarr array, computed from a dask one)."""
    part = data[z0:z1]
    if hasattr(part, "compute"):  # dask
        part = part.compute(scheduler=dask_scheduler())
    return np.asarray(part)


def iter_slabs(data, depth: int | None = None):
    """``(z0, slab)`` over the whole array, ``slab = data[z0:z0 + depth]`` as numpy, in order.

    A memmap's pages are dropped from the process once the caller is done with a slab (when
    the generator resumes), so mapped files do not accumulate in RSS.
    """
    depth = depth or slab_depth(data.shape, data.dtype.itemsize)
    mapped = shared_mapping(data)
    for z0 in range(0, int(data.shape[0]), depth):
        yield z0, read_slab(data, z0, min(z0 + depth, int(data.shape[0])))
        if mapped is not None:
            release_pages(mapped)


def data_range(data) -> tuple[float, float]:
    """``(min, max)`` of an in-memory, mapped or lazy array, slab by slab."""
    if isinstance(data, np.ndarray) and shared_mapping(data) is None:
        return float(data.min()), float(data.max())
    lo, hi = np.inf, -np.inf
    for _, s in iter_slabs(data):
        lo, hi = min(lo, float(s.min())), max(hi, float(s.max()))
    return lo, hi


def gather(data, z, y, x) -> np.ndarray:
    """``data[z, y, x]`` for index arrays; a mapped or lazy source is read once, slab by slab."""
    z, y, x = (np.asarray(i, dtype=np.int64) for i in (z, y, x))
    if isinstance(data, np.ndarray) and shared_mapping(data) is None:
        return data[z, y, x]
    out = np.empty(z.shape, dtype=data.dtype)
    order = np.argsort(z, kind="stable")
    zs = z[order]
    for z0, s in iter_slabs(data):
        a, b = np.searchsorted(zs, [z0, z0 + s.shape[0]])
        if b > a:
            sel = order[a:b]
            out[sel] = s[z[sel] - z0, y[sel], x[sel]]
    return out


def shared_mapping(data):
    """The mmap behind a numpy memmap view whose pages may be dropped (read-only or shared:
    they are re-read from the file; never a copy-on-write map, whose private changes would be
    lost), or None."""
    obj, seen = data, 0
    while isinstance(obj, np.ndarray) and seen < 64:
        if isinstance(obj, np.memmap) and getattr(obj, "mode", None) in ("r", "r+", "w+", "readonly",
                                                                          "readwrite", "write"):
            m = getattr(obj, "_mmap", None)
            if isinstance(m, mmap.mmap):
                return m
        obj, seen = obj.base, seen + 1
    return None  # in memory, or a bare mmap base whose access mode is unknown


def release_pages(mapped: mmap.mmap) -> None:
    """Drop a shared or read-only mapping's resident pages (they stay in the page cache)."""
    try:
        mapped.madvise(mmap.MADV_DONTNEED)
    except (ValueError, OSError, AttributeError):  # closed map or a platform without madvise
        pass
