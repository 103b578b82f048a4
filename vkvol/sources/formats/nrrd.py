"""NRRD ``.nrrd`` and detached-header ``.nhdr`` files, read with pynrrd.

NRRD axis 0 is the fastest (x); ``space directions`` row ``n`` is the world step along axis ``n``.
Every ``space`` the NRRD spec names is honoured: the patient spaces (RAS, LAS, LPS and their
``-time`` forms) are turned into RAS+; ``scanner-xyz`` and ``3D-right-handed`` keep their axes;
``3D-left-handed`` has z negated so the grid is not mirrored in vkvol's right-handed world. A file
with directions but no ``space`` keeps its axes as given.
Raw-encoded data is memory-mapped and gzip data inflated here (so a cut stream is caught);
pynrrd parses the header and decodes the other encodings (ascii, bzip2).
A 4D file with one non-spatial axis (its ``kinds`` entry not ``domain``/``space``, e.g.
``vector``, ``RGB-color``, ``list``; or, without kinds, the axis whose ``space directions`` entry
is ``none``) of at most MAX_CHANNELS samples is a multi-channel volume.
"""

from __future__ import annotations

import zlib

import numpy as np

from ...classify.channels import MAX_CHANNELS
from ._common import Loaded, axis_aligned, check_size, fail, patient_frame, require

# NRRD type names (spec section "type") to numpy kinds; byte order comes from the "endian" field.
_TYPES = {}
for _names, _kind in (
        ("signed char|int8|int8_t", "i1"),
        ("uchar|unsigned char|uint8|uint8_t", "u1"),
        ("short|short int|signed short|signed short int|int16|int16_t", "i2"),
        ("ushort|unsigned short|unsigned short int|uint16|uint16_t", "u2"),
        ("int|signed int|int32|int32_t", "i4"),
        ("uint|unsigned int|uint32|uint32_t", "u4"),
        ("longlong|long long|long long int|signed long long|signed long long int|int64|int64_t", "i8"),
        ("ulonglong|unsigned long long|unsigned long long int|uint64|uint64_t", "u8"),
        ("float", "f4"),
        ("double", "f8")):
    _TYPES.update(dict.fromkeys(_names.split("|"), _kind))


# NRRD ``space`` values (spec section 4; Teem compares them case-insensitively) -> (sign taking the
# space's x, y, z to vkvol's world, whether the space is anatomical, its dimension). The -time forms
# are 4D spaces that map the same way; a 3D grid in them must not step in time.
_SPACES = {}
for _names, _sign, _anatomical in (
        ("right-anterior-superior|RAS", (1, 1, 1), True),
        ("left-anterior-superior|LAS", (-1, 1, 1), True),
        ("left-posterior-superior|LPS", (-1, -1, 1), True),
        ("scanner-xyz", (1, 1, 1), False),
        ("3D-right-handed", (1, 1, 1), False),
        ("3D-left-handed", (1, 1, -1), False)):
    for _name in _names.split("|"):
        _time = _name + ("T" if len(_name) == 3 else "-time")
        _SPACES[_name.lower()] = (_sign, _anatomical, 3)
        _SPACES[_time.lower()] = (_sign, _anatomical, 4)


def read(path) -> Loaded:
    """Read an NRRD volume; spacing and origin from ``space directions`` / ``spacings`` / ``space origin``."""
    pynrrd = require("nrrd", "pynrrd", ".nrrd", "nrrd")
    with open(path, "rb") as fh:
        header = pynrrd.read_header(fh)
        data = _read_raw_or_gzip(path, header, fh)
        if data is None:  # ascii, bzip2, line skips: pynrrd decodes those
            data = pynrrd.read_data(header, fh, str(path), index_order="C")
    channel_axis = None
    if data.ndim == 4:
        data, header = _channels_last(path, header, data)
        channel_axis = 3
    if data.ndim != 3 + (channel_axis is not None):
        raise fail(path, f"holds a {data.ndim}D array of sizes {list(header['sizes'])}; vkvol needs 3D "
                         "(or 4D with one vector/list/colour axis)")
    loaded = _place(path, header, data)
    return loaded._replace(channel_axis=channel_axis)


#: NRRD kinds of an axis that lies in space (every other kind is a channel axis).
_SPATIAL_KINDS = ("domain", "space", "time")


def _channels_last(path, header, data):
    """A 4D NRRD's data with its one non-spatial axis last, and the header of the other three."""
    kinds = header.get("kinds")
    directions = header.get("space directions")
    if kinds is not None and len(kinds) == 4:
        axes = [n for n, k in enumerate(kinds) if str(k).lower() not in _SPATIAL_KINDS]
    elif directions is not None and len(directions) == 4:
        axes = [n for n, row in enumerate(np.asarray(directions, np.float64)) if not np.all(np.isfinite(row))]
    else:
        axes = []
    if len(axes) != 1:
        raise fail(path, f"holds a 4D array of sizes {list(header['sizes'])} without one non-spatial axis; a "
                         "multi-channel NRRD names it with kinds (e.g. vector domain domain domain)")
    n = axes[0]  # NRRD axis n (0 fastest) is data axis 3 - n in C order
    if not 1 <= data.shape[3 - n] <= MAX_CHANNELS:
        raise fail(path, f"has {data.shape[3 - n]} channels on axis {n}; vkvol renders 1 to {MAX_CHANNELS}")
    header = dict(header)
    header["sizes"] = [s for k, s in enumerate(header["sizes"]) if k != n]
    if directions is not None:
        header["space directions"] = np.asarray([r for k, r in enumerate(np.asarray(directions, np.float64))
                                                 if k != n])
    if header.get("spacings") is not None:
        header["spacings"] = [s for k, s in enumerate(header["spacings"]) if k != n]
    return np.moveaxis(data, 3 - n, -1), header


def _place(path, header, data) -> Loaded:
    """The grid of a 3D (or channels-last 4D) array in vkvol's world, from the header."""
    directions = header.get("space directions")
    if directions is not None:
        space = header.get("space")
        directions, origin = _space_vectors(path, header, space)
        if space is None:  # no named frame: nothing says which way is left, so keep the axes
            return axis_aligned(path, data, directions.T, origin)
        sign, anatomical, _ = _SPACES[space.lower()]
        return patient_frame(path, data, directions.T, origin, space, sign, anatomical)
    spacing = header.get("spacings")
    if spacing is not None:
        spacing = tuple(float(s) if np.isfinite(s) else 1.0 for s in spacing)
    origin = header.get("space origin")
    return Loaded(data, spacing, None if origin is None else tuple(float(v) for v in origin))


def _space_vectors(path, header, space):
    """``space directions`` (one row per axis) and ``space origin`` as 3D vectors, checked."""
    if space is not None and space.lower() not in _SPACES:
        raise fail(path, f"space {space!r} is not a NRRD space; use one of right-anterior-superior, "
                         "left-anterior-superior, left-posterior-superior (or RAS, LAS, LPS), "
                         "scanner-xyz, 3D-right-handed, 3D-left-handed or a -time form of these")
    directions = np.asarray(header["space directions"], dtype=np.float64)
    origin = np.asarray(header.get("space origin", np.zeros(directions.shape[-1])), dtype=np.float64)
    width = 3 if space is None else _SPACES[space.lower()][2]
    if directions.shape != (3, width) or not np.all(np.isfinite(directions)):
        raise fail(path, f"space directions {directions.tolist()} are not three {width}D vectors")
    if origin.shape != (width,):
        raise fail(path, f"space origin {origin.tolist()} is not a {width}D point")
    if width == 4 and np.any(directions[:, 3] != 0):
        raise fail(path, f"space directions {directions.tolist()} step in time; vkvol reads a 3D grid "
                         "at one time (the fourth component of every direction must be 0)")
    return directions[:, :3], origin[:3]


def _read_raw_or_gzip(path, header, fh):
    """Memory-map raw data, inflate gzip data checking the stream is complete; None for the rest.

    pynrrd accepts a gzip stream that stops after the last data byte (no CRC check), so vkvol
    inflates gzip itself to catch truncated files.
    """
    encoding = header.get("encoding")
    line_skip = header.get("line skip", header.get("lineskip", 0))
    if encoding not in ("raw", "gzip", "gz") or line_skip != 0:
        return None
    kind = _TYPES.get(header.get("type", ""))
    if kind is None:
        raise fail(path, f"NRRD type {header.get('type')!r} is not a scalar type vkvol reads")
    dtype = np.dtype(kind).newbyteorder(">" if header.get("endian") == "big" else "<")
    sizes = tuple(int(n) for n in header["sizes"])
    if not sizes or min(sizes) < 1:
        raise fail(path, f"sizes {list(sizes)} must be positive")
    data_file = header.get("data file", header.get("datafile"))
    data_path = path if data_file is None else path.parent / data_file
    if not data_path.is_file():
        raise fail(path, f"detached data file {data_path} not found")
    start = fh.tell() if data_file is None else 0
    nbytes = int(np.prod(sizes, dtype=np.int64)) * dtype.itemsize
    byte_skip = header.get("byte skip", header.get("byteskip", 0))
    if byte_skip < -1:
        raise fail(path, f"byte skip {byte_skip} is invalid (must be -1 or >= 0)")
    what = f"{dtype.name} data of sizes {list(sizes)}"
    if encoding == "raw":
        available = data_path.stat().st_size
        start = available - nbytes if byte_skip == -1 else start + byte_skip  # -1: data end the file
        check_size(data_path, nbytes, available - max(start, 0), what)
        return np.memmap(data_path, dtype=dtype, mode="r", offset=start, shape=sizes[::-1])
    with open(data_path, "rb") as src:
        src.seek(start)
        inflated = _gunzip(data_path, src, nbytes + max(byte_skip, 0))
    skip = len(inflated) - nbytes if byte_skip == -1 else byte_skip  # byte skip counts inflated bytes
    check_size(data_path, nbytes, len(inflated) - skip, what)
    return np.frombuffer(inflated, dtype=dtype, offset=skip).reshape(sizes[::-1])


def _gunzip(path, src, limit: int) -> bytearray:
    """Inflate a whole gzip stream, refusing one cut short or inflating past ``limit`` bytes."""
    inflater = zlib.decompressobj(zlib.MAX_WBITS | 16)
    out = bytearray()
    while not inflater.eof:
        chunk = inflater.unconsumed_tail or src.read(1 << 20)
        if not chunk:
            raise fail(path, "gzip data end early (truncated file)")
        try:
            out += inflater.decompress(chunk, limit + 1 - len(out))
        except zlib.error as exc:
            raise fail(path, f"gzip data are damaged ({exc})") from None
        if len(out) > limit:
            raise fail(path, f"gzip data inflate to more than the {limit} bytes the header describes")
    return out
