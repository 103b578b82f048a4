"""VTK XML ImageData (``.vti``) without VTK: a small parser on xml.etree.

Reads ascii, inline base64 ``binary`` and ``appended`` (raw or base64) data arrays, uncompressed or
zlib-compressed (vtkZLibDataCompressor block header), with UInt32 or UInt64 headers. Raw
uncompressed appended data is memory-mapped. The first point-data array is used, or the one the
``Scalars`` attribute names.
"""

from __future__ import annotations

import base64
import binascii
import mmap
import re
import xml.etree.ElementTree as ET
import zlib

import numpy as np

from ._common import Loaded, fail

_TYPES = {"Int8": "i1", "UInt8": "u1", "Int16": "i2", "UInt16": "u2", "Int32": "i4", "UInt32": "u4",
          "Int64": "i8", "UInt64": "u8", "Float32": "f4", "Float64": "f8"}
_HEADER_TYPES = {"UInt32": "u4", "UInt64": "u8"}


def read(path) -> Loaded:
    """Read the scalar point data of a single-piece ``.vti`` image."""
    with open(path, "rb") as fh:
        if path.stat().st_size == 0:
            raise fail(path, "is empty")
        buf = mmap.mmap(fh.fileno(), 0, access=mmap.ACCESS_READ)
    # Raw appended data is binary and no XML parser takes it: parse the markup before it alone.
    cut = buf.find(b"<AppendedData")
    markup = buf[:] if cut < 0 else buf[:cut] + b"</VTKFile>"
    try:
        root = ET.fromstring(markup)
    except ET.ParseError as exc:
        raise fail(path, f"is not valid VTK XML ({exc})") from None
    if root.tag != "VTKFile" or root.get("type") != "ImageData":
        raise fail(path, f"is not a VTK ImageData file (root <{root.tag} type={root.get('type')!r}>)")
    order = {"LittleEndian": "<", "BigEndian": ">"}.get(root.get("byte_order", "LittleEndian"))
    header_kind = _HEADER_TYPES.get(root.get("header_type", "UInt32"))
    compressor = root.get("compressor")
    if order is None or header_kind is None:
        raise fail(path, f"byte_order {root.get('byte_order')!r} / header_type {root.get('header_type')!r} "
                         "unknown")
    if compressor not in (None, "", "vtkZLibDataCompressor"):
        raise fail(path, f"compressor {compressor} is not supported (only vtkZLibDataCompressor)")
    image = root.find("ImageData")
    if image is None:
        raise fail(path, "has no <ImageData> element")
    extent = _numbers(path, image, "WholeExtent", 6, int)
    spacing = _numbers(path, image, "Spacing", 3, float, "1 1 1")
    origin = _numbers(path, image, "Origin", 3, float, "0 0 0")
    if not np.allclose(_numbers(path, image, "Direction", 9, float, "1 0 0 0 1 0 0 0 1"), np.eye(3).ravel()):
        raise fail(path, f"Direction {image.get('Direction')} is not the identity; rotated images are "
                         "not supported")
    pieces = image.findall("Piece")
    if len(pieces) != 1 or _numbers(path, pieces[0], "Extent", 6, int) != extent:
        raise fail(path, "must hold exactly one Piece covering the WholeExtent")
    dims = tuple(extent[2 * a + 1] - extent[2 * a] + 1 for a in range(3))
    if min(dims) < 1:
        raise fail(path, f"WholeExtent {extent} is empty")
    array = _scalar_array(path, pieces[0])
    if array.get("type") not in _TYPES:
        raise fail(path, f"array type {array.get('type')!r} is not a numeric VTK type")
    if array.get("NumberOfComponents", "1").strip() != "1":
        raise fail(path, f"array {array.get('Name')!r} has {array.get('NumberOfComponents')} components; "
                         "vkvol needs one scalar per point")
    dtype = np.dtype(_TYPES[array.get("type")]).newbyteorder(order)
    count = dims[0] * dims[1] * dims[2]
    fmt = array.get("format", "ascii")
    if fmt == "ascii":
        values = np.array((array.text or "").split(), dtype=np.float64)
        if values.size != count:
            raise fail(path, f"ascii array has {values.size} values, WholeExtent needs {count}")
        flat = values.astype(dtype.newbyteorder("="))
        if dtype.kind in "iu" and not np.array_equal(flat, values):
            raise fail(path, f"ascii values do not fit the declared type {array.get('type')}")
    else:
        if fmt == "binary":
            block, start = _b64decode(path, array.text or ""), 0
        elif fmt == "appended":
            block, start = _appended(path, buf, cut, int(array.get("offset", "0")))
        else:
            raise fail(path, f"array format {fmt!r} is not ascii, binary or appended")
        header = np.dtype(header_kind).newbyteorder(order)
        flat, end = _unpack(path, block, start, header, bool(compressor), count * dtype.itemsize, dtype)
        if block is buf and not _closed(buf, end):
            raise fail(path, "</AppendedData></VTKFile> is missing after the data (truncated file)")
    # Point (i, j, k) of the extent lies at Origin + Spacing * (i, j, k); the extent may not start at 0.
    first = np.asarray(origin) + np.asarray(spacing) * np.asarray(extent[0::2])
    return Loaded(flat.reshape(dims[::-1]), tuple(spacing), tuple(float(v) for v in first))


def _numbers(path, element, name, count, kind, default=None):
    text = element.get(name, default)
    try:
        values = [kind(v) for v in (text or "").split()]
    except ValueError:
        values = []
    if len(values) != count or not np.all(np.isfinite(values)):
        raise fail(path, f"{name}={text!r} must be {count} numbers")
    return values


def _scalar_array(path, piece):
    point_data = piece.find("PointData")
    arrays = [] if point_data is None else point_data.findall("DataArray")
    if not arrays:
        raise fail(path, "has no point-data array")
    wanted = point_data.get("Scalars")
    for array in arrays:
        if wanted is not None and array.get("Name") == wanted:
            return array
    if wanted is not None:
        raise fail(path, f"Scalars names {wanted!r} but no point-data array has that Name")
    return arrays[0]


def _b64decode(path, text: str) -> bytes:
    """Decode base64 made of one or more separately padded streams (VTK encodes header and data apart)."""
    text = re.sub(r"\s+", "", text)
    try:
        return b"".join(base64.b64decode(part, validate=True)
                        for part in re.findall(r"[^=]*=*", text) if part)
    except (binascii.Error, ValueError) as exc:
        raise fail(path, f"base64 data are damaged ({exc})") from None


def _appended(path, buf, cut, offset):
    if cut < 0:
        raise fail(path, "an array is 'appended' but the file has no <AppendedData>")
    end = buf.find(b">", cut)
    underscore = buf.find(b"_", end)
    if end < 0 or underscore < 0:
        raise fail(path, "<AppendedData> has no '_' marker before its data")
    encoding = re.search(rb'encoding\s*=\s*"(\w+)"', buf[cut:end])
    start = underscore + 1 + offset
    if encoding is not None and encoding.group(1) == b"base64":
        stop = buf.find(b"</AppendedData>", start)
        if not _closed(buf, start):
            raise fail(path, "</AppendedData></VTKFile> is missing (truncated file)")
        return _b64decode(path, buf[start:stop].decode("ascii", "replace")), 0
    if encoding is None or encoding.group(1) != b"raw":
        raise fail(path, "<AppendedData> encoding must be raw or base64")
    return buf, start


def _closed(buf, after: int) -> bool:
    """The appended section still ends with its closing tags after byte ``after`` (not truncated)."""
    closing = buf.find(b"</AppendedData>", after)
    return closing >= 0 and buf.find(b"</VTKFile>", closing) >= 0


def _unpack(path, block, start, header, compressed, nbytes, dtype):
    """One array's data and the offset past it.

    Layout: ``[nbytes][data]``, or with zlib ``[nblocks][blocksize][lastsize][sizes...][blocks]``.
    """
    def words(at, n):
        if at + n * header.itemsize > len(block):
            raise fail(path, "array header runs past the end of the data (truncated)")
        return np.frombuffer(block, dtype=header, count=n, offset=at).astype(np.int64)

    if not compressed:
        (size,) = words(start, 1)
        if size != nbytes:
            raise fail(path, f"array holds {size} bytes, WholeExtent x {dtype.name} needs {nbytes}")
        if start + header.itemsize + nbytes > len(block):
            raise fail(path, "array data run past the end of the file (truncated)")
        begin = start + header.itemsize
        return np.frombuffer(block, dtype=dtype, count=nbytes // dtype.itemsize, offset=begin), begin + nbytes
    nblocks, block_size, last_size = words(start, 3)
    if nblocks < 0 or nblocks > len(block) or block_size <= 0:
        raise fail(path, f"compression header claims {nblocks} blocks of {block_size} bytes")
    sizes = words(start + 3 * header.itemsize, int(nblocks))
    last_size = last_size or block_size
    if max(nblocks - 1, 0) * block_size + (last_size if nblocks else 0) != nbytes:
        raise fail(path, f"compressed array holds {nblocks} blocks of {block_size} bytes, "
                         f"WholeExtent x {dtype.name} needs {nbytes} bytes")
    at = start + (3 + int(nblocks)) * header.itemsize
    out = bytearray()
    for i, size in enumerate(sizes):
        expected = last_size if i == nblocks - 1 else block_size
        if size < 0 or at + size > len(block):
            raise fail(path, "compressed block runs past the end of the data (truncated)")
        try:
            # max_length caps the output so a damaged stream cannot inflate without bound.
            inflater = zlib.decompressobj()
            chunk = inflater.decompress(block[at:at + size], int(expected))
        except zlib.error as exc:
            raise fail(path, f"compressed block {i} is damaged ({exc})") from None
        if len(chunk) != expected:
            raise fail(path, f"compressed block {i} inflates to {len(chunk)} bytes, expected {expected}")
        out += chunk
        at += int(size)
    return np.frombuffer(out, dtype=dtype), at
