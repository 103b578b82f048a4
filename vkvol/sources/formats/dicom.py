"""DICOM series: a folder of single-frame slices (or one ``.dcm`` file standing for its series).

Slices are sorted by ImagePositionPatient projected on the slice normal (row x column cosine), so z
runs along the normal. x runs along the rows' direction (spacing PixelSpacing[1]), y along the
columns' (PixelSpacing[0]). DICOM's patient frame is LPS (x to the patient's left, y posterior, z
superior); an axis-aligned series is mapped into vkvol's RAS+ world (x and y negated) and reoriented
like NRRD; an oblique or sheared (gantry-tilted) one is refused. Modality rescale gives Hounsfield
units for CT.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ._common import AXIS_TOLERANCE, Loaded, fail, patient_frame, require, rescale

# Slice gaps may differ by this fraction of their mean (decimal rounding of positions) and no more:
# a missing slice doubles one gap, and variable-thickness series differ by far more.
_GAP_TOLERANCE = 0.01


def is_dicom(path: Path) -> bool:
    """A DICOM Part 10 file: 128-byte preamble then ``DICM``."""
    try:
        with open(path, "rb") as fh:
            return fh.read(132)[128:] == b"DICM"
    except OSError:
        return False


def read(path) -> Loaded:
    """Read the series in folder ``path``, or the series that the file ``path`` belongs to."""
    pydicom = require("pydicom", "pydicom", "DICOM", "dicom")
    folder = path if path.is_dir() else path.parent
    headers = {}
    for file in sorted(p for p in folder.iterdir() if p.is_file()):
        if not is_dicom(file):
            if file.suffix.lower() == ".dcm":  # named DICOM but no marker: damaged, not foreign
                raise fail(file, "has no DICM marker at byte 128 (truncated or not DICOM)")
            continue
        ds = _checked(file, lambda f=file: pydicom.dcmread(f, stop_before_pixels=True))
        if _is_image(pydicom, file, ds):
            headers[file] = ds
    if not path.is_dir():
        if path not in headers:
            raise fail(path, "is not a DICOM image file")
        uid = headers[path].get("SeriesInstanceUID")
        headers = {f: ds for f, ds in headers.items() if ds.get("SeriesInstanceUID") == uid}
    if not headers:
        raise fail(folder, "holds no DICOM image files")
    series = {}
    for ds in headers.values():
        series.setdefault(str(ds.get("SeriesInstanceUID", "(none)")), []).append(ds)
    if len(series) > 1:
        listing = ", ".join(f"{uid} ({len(v)} files)" for uid, v in sorted(series.items()))
        raise fail(folder, f"holds {len(series)} DICOM series: {listing}; put each series in its own folder")
    return _assemble(pydicom, folder, headers)


def _is_image(pydicom, file, ds) -> bool:
    """Image slices are kept; DICOMDIR, reports and other non-image objects are skipped.

    The SOP class decides, so an image whose tags were cut off is an error, not a skipped file.
    """
    if "Rows" in ds and "Columns" in ds:
        return True
    sop = pydicom.uid.UID(str(ds.file_meta.get("MediaStorageSOPClassUID") or ds.get("SOPClassUID") or ""))
    if len(ds) == 0 or not sop.is_valid or sop.name == str(sop):  # no body, or an unregistered class
        raise fail(file, f"has a damaged header (SOP class {str(sop)!r}, {len(ds)} elements)")
    if "Image" in sop.name:
        raise fail(file, f"is a {sop.name} without Rows/Columns (truncated?)")
    return False


def _checked(file, get):
    """Run ``get`` and name ``file`` when its content is malformed."""
    try:
        return get()
    except Exception as exc:  # pydicom raises many types for damaged files
        raise fail(file, f"damaged DICOM file ({type(exc).__name__}: {exc})") from exc


def _attr(file, ds, name, count):
    value = ds.get(name)
    try:
        numbers = np.asarray([float(v) for v in value], dtype=np.float64)
    except (TypeError, ValueError):
        numbers = None
    if numbers is None or numbers.shape != (count,) or not np.all(np.isfinite(numbers)):
        raise fail(file, f"{name} is missing or not {count} numbers ({value!r}); cannot place the slice")
    return numbers


def _assemble(pydicom, folder, headers) -> Loaded:
    files = list(headers)
    first, ds0 = files[0], headers[files[0]]
    orientation = _attr(first, ds0, "ImageOrientationPatient", 6)
    row, col = orientation[:3], orientation[3:]
    if min(np.linalg.norm(row), np.linalg.norm(col)) < 0.5:
        raise fail(first, f"ImageOrientationPatient {orientation.tolist()} is not two direction cosines")
    row, col = row / np.linalg.norm(row), col / np.linalg.norm(col)
    normal = np.cross(row, col)
    rows, cols = int(ds0.Rows), int(ds0.Columns)
    pixel = _attr(first, ds0, "PixelSpacing", 2)
    positions = []
    for file, ds in headers.items():
        if int(ds.get("NumberOfFrames", 1) or 1) != 1:
            raise fail(file, "multi-frame DICOM is not supported; export the series as single-frame slices")
        if not np.allclose(_attr(file, ds, "ImageOrientationPatient", 6), orientation, atol=AXIS_TOLERANCE):
            raise fail(file, f"orientation differs from {first.name}'s; the folder mixes scan planes")
        if (int(ds.Rows), int(ds.Columns)) != (rows, cols):
            raise fail(file, f"is {ds.Rows}x{ds.Columns} pixels but {first.name} is {rows}x{cols}")
        if not np.allclose(_attr(file, ds, "PixelSpacing", 2), pixel):
            raise fail(file, f"PixelSpacing differs from {first.name}'s")
        positions.append(_attr(file, ds, "ImagePositionPatient", 3))
    positions = np.asarray(positions)
    depth = positions @ normal
    order = np.argsort(depth, kind="stable")
    files, positions, depth = [files[i] for i in order], positions[order], depth[order]
    gaps = np.diff(depth)
    if len(files) > 1:
        if gaps.min() <= 0:
            i = int(np.argmin(gaps))
            raise fail(folder, f"{files[i].name} and {files[i + 1].name} lie at the same position")
        if gaps.max() - gaps.min() > _GAP_TOLERANCE * gaps.mean():
            raise fail(folder, f"slice spacing is uneven ({gaps.min():.4g} to {gaps.max():.4g} mm); "
                               "a slice may be missing")
        dz = float(gaps.mean())
        # Offsets between slices must lie along the normal; anything in-plane is a gantry tilt.
        in_plane = (positions - positions[0]) - np.outer(depth - depth[0], normal)
        if np.any(np.linalg.norm(in_plane, axis=1) > _GAP_TOLERANCE * (depth - depth[0]) + 1e-3):
            raise fail(folder, "slices are sheared (gantry tilt); resample the series first")
    else:
        dz = float(ds0.get("SpacingBetweenSlices") or ds0.get("SliceThickness") or 1.0)
    raw, slopes, intercepts = None, [], []
    for z, file in enumerate(files):
        ds = _checked(file, lambda f=file: pydicom.dcmread(f))
        pixels = _checked(file, lambda d=ds: d.pixel_array)
        if pixels.shape != (rows, cols):
            raise fail(file, f"pixel data has shape {pixels.shape}, expected ({rows}, {cols}); "
                             "colour or multi-frame images are not supported")
        if raw is None:
            raw = np.empty((len(files), rows, cols), dtype=pixels.dtype)
        elif pixels.dtype != raw.dtype:
            raise fail(file, f"stores {pixels.dtype} pixels but {files[0].name} stores {raw.dtype}")
        raw[z] = pixels
        slopes.append(float(ds.get("RescaleSlope", 1) or 1))
        intercepts.append(float(ds.get("RescaleIntercept", 0) or 0))
    data = rescale(raw, slopes, intercepts)
    # PixelSpacing is (between rows, between columns) = (y, x).
    axes = np.column_stack([row * pixel[1], col * pixel[0], normal * dz])
    return patient_frame(folder, data, axes, positions[0], "LPS", to_ras=(-1, -1, 1))
