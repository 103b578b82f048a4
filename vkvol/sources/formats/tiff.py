"""TIFF stacks with tifffile: a multi-page file (pages are z) or a folder of single-page slices.

TIFF records no 3D spacing vkvol trusts, so spacing and origin come from the caller (default 1, 0).
Uncompressed contiguous stacks are memory-mapped. A 4D series whose axes (OME-XML or ImageJ
metadata, as tifffile reads them) name a channel axis ``C``, or RGB samples ``S``, is a
multi-channel volume; its other three axes are z, y, x in the stored order.
"""

from __future__ import annotations

import logging

import numpy as np

from ._common import Loaded, fail, natural_key, require

SUFFIXES = (".tif", ".tiff")


def read(path) -> Loaded:
    """Read a multi-page TIFF file, or the ``*.tif`` slices of a folder in natural filename order."""
    tifffile = require("tifffile", "tifffile", ".tif", "tiff")
    with _DamageReport(path):
        if path.is_dir():
            return _read_folder(tifffile, path)
        return _read_file(tifffile, path)


class _DamageReport(logging.Handler):
    """Turn what tifffile logs at ERROR level (bad offsets, pages it stopped at) into a VkvolError.

    tifffile skips damaged tags and pages and goes on, which would hand out a shorter stack.
    """

    def __init__(self, path):
        super().__init__(logging.ERROR)
        self.path, self.messages = path, []

    def emit(self, record):
        self.messages.append(record.getMessage())

    def __enter__(self):
        logging.getLogger("tifffile").addHandler(self)
        return self

    def __exit__(self, kind, value, traceback):
        logging.getLogger("tifffile").removeHandler(self)
        if kind is None and self.messages:
            raise fail(self.path, f"damaged TIFF ({self.messages[0][:200]})")


def _read_file(tifffile, path) -> Loaded:
    with tifffile.TiffFile(path) as tif:
        series = _series(path, tif)
        axes = str(series.axes).upper()
        channel = next((axes.index(a) for a in "CS" if a in axes), None) if len(series.shape) == 4 else None
        if len(series.shape) != 3 and channel is None:
            raise fail(path, f"holds an image of shape {tuple(series.shape)} (axes {series.axes}); "
                             "vkvol needs a stack of single-channel pages, or a 4D stack whose metadata "
                             "names a channel axis (C) or RGB samples (S)")
        offset = series.dataoffset
        if offset is not None and tif.pages[0].compression == 1:
            dtype = np.dtype(series.dtype).newbyteorder(tif.byteorder)
            data = np.memmap(path, dtype=dtype, mode="r", offset=offset, shape=tuple(series.shape))
        else:
            data = series.asarray()
        if channel is None:
            return Loaded(data)
        return Loaded(np.moveaxis(data, channel, -1), channel_axis=3)


def _series(path, tif):
    """The first image series, after checking every page's data lies inside the file."""
    size = path.stat().st_size
    for page in tif.pages:
        ends = [o + n for o, n in zip(page.dataoffsets, page.databytecounts)]
        if not ends or max(ends) > size:
            raise fail(path, f"page {page.index} points past the end of the file (truncated?)")
    if not tif.series:
        raise fail(path, "holds no image")
    return tif.series[0]


def _read_folder(tifffile, folder) -> Loaded:
    files = sorted((p for p in folder.iterdir() if p.is_file() and p.suffix.lower() in SUFFIXES),
                   key=natural_key)
    if not files:
        raise fail(folder, "holds no .tif/.tiff slices")
    data = None
    for z, file in enumerate(files):
        with tifffile.TiffFile(file) as tif:
            series = _series(file, tif)
            if len(tif.pages) != 1 or len(series.shape) != 2:
                raise fail(file, f"is not a single-page grayscale slice (shape {tuple(series.shape)})")
            page = series.asarray()
        if data is None:
            data = np.empty((len(files),) + page.shape, dtype=page.dtype)
        elif (page.shape, page.dtype) != (data.shape[1:], data.dtype):
            raise fail(file, f"is {page.shape} {page.dtype} but {files[0].name} is "
                             f"{data.shape[1:]} {data.dtype}; all slices must match")
        data[z] = page
    return Loaded(data)
