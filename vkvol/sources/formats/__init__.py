"""Read volume files into :class:`vkvol.sources.volume.Volume` (data ``[z, y, x]``, x fastest).

One module per format; the libraries for NRRD, NIfTI, DICOM and TIFF are optional extras imported
only when such a file is read. Every problem with an input file is raised as :class:`VkvolError`
naming the file.

The patient frame: every file that says where the patient is comes out in **RAS+** world
coordinates, as NIfTI and 3D Slicer use: +x towards the patient's right, +y anterior, +z superior,
in the file's units (mm). So one head renders the same from every format under one camera.

* NIfTI: the affine (sform, else qform) is RAS+ already.
* DICOM: ImagePositionPatient / ImageOrientationPatient are LPS; x and y are negated.
* NRRD: every ``space`` value is honoured. ``right-anterior-superior`` (``RAS``) is kept,
  ``left-anterior-superior`` (``LAS``) has x negated, ``left-posterior-superior`` (``LPS``) x and
  y; their ``-time`` forms (``RAST``, ``LAST``, ``LPST``) likewise, for a grid at one time.
  ``scanner-xyz`` and ``3D-right-handed`` have no anatomical meaning and keep their axes;
  ``3D-left-handed`` has z negated so that the grid is not mirrored in vkvol's right-handed world.
  A NRRD without ``space`` (directions only, or only ``spacings``) keeps its axes as given.
* NumPy, raw, TIFF and VTI record no patient frame: their x, y, z are the array's axes as given.

Flipped or permuted voxel axes are then undone (the data array is flipped and transposed, never
resampled) so that data index ``[z, y, x]`` runs along +z, +y, +x with positive spacing and every
voxel keeps its world position: nothing is mirrored. Oblique grids are refused. The result's
``Volume.orientation`` records the file's space and its voxel-axis code, e.g. ``LSA -> RAS``: the
stored axes i, j, k ran towards the patient's left, superior and anterior. :func:`describe` prints
it with the dims, spacing and world origin (``vkvol info FILE``).
"""

from __future__ import annotations

import importlib.util
import os
from pathlib import Path

import numpy as np

from ...classify.channels import describe as describe_channels
from ...errors import VkvolError
from ...util.slabs import is_lazy
from ..volume import Volume
from . import dicom, nifti, npy, nrrd, omezarr, raw, tiff, vti, zarrfolder
from ._common import fail, one_line

__all__ = ["SUPPORTED", "describe", "describe_formats", "load"]

# (suffixes, reader module, what it is, library module, pip extra); the order is the help order.
_FORMATS = (
    ((".npy", ".npz"), npy, "NumPy array (npz: the single array or key volume/data)", None, None),
    ((".nrrd", ".nhdr"), nrrd, "NRRD, attached or detached data", "nrrd", "nrrd"),
    ((".nii", ".nii.gz"), nifti, "NIfTI-1/2 (4D: frame picks one volume)", "nibabel", "nifti"),
    (("<folder>", ".dcm"), dicom, "DICOM series (a folder of slices)", "pydicom", "dicom"),
    ((".tif", ".tiff"), tiff, "TIFF stack: multi-page file or folder of slices", "tifffile", "tiff"),
    ((".raw", ".dat"), raw, "headerless voxels: needs shape=(X,Y,Z) and dtype", None, None),
    ((".vti",), vti, "VTK XML ImageData", None, None),
    ((".zarr",), zarrfolder, "Zarr folder (array, or volume/data/0), read slab by slab", "zarr", "scale"),
    (("<ome.zarr>",), omezarr, "OME-Zarr multiscale image (--level auto|N, --memory-budget)", "ome_zarr", "scale"),
)

SUPPORTED = "\n".join(f"  {', '.join(suffixes):<16} {what}" + (f"  [vkvol[{extra}]]" if extra else "")
                      for suffixes, _, what, _, extra in _FORMATS)


def describe_formats() -> str:
    """The table of readable formats, each marked with whether its library is installed.

    Returns
    -------
    str
        One line per format: suffixes, description, and ``ok`` or the pip command that enables it.
    """
    lines = []
    for suffixes, _, what, library, extra in _FORMATS:
        ready = library is None or importlib.util.find_spec(library) is not None
        status = "ok" if ready else f"missing: pip install 'vkvol[{extra}]'"
        lines.append(f"  {', '.join(suffixes):<16} {what:<50} {status}")
    return "\n".join(lines)


def load(path, *, spacing=None, origin=None, shape=None, dtype=None, endian="little", frame=0) -> Volume:
    """Read a volume file or DICOM/TIFF folder, choosing the reader by suffix or folder contents.

    Parameters
    ----------
    path : str or os.PathLike
        A file with a suffix from :data:`SUPPORTED`, or a folder of DICOM or TIFF slices.
    spacing, origin : float or 3 floats, optional
        Override the voxel spacing / origin (x, y, z of the world frame, RAS+ for patient files)
        that the file records (default 1 and 0 when it records none).
    shape : 3 ints, optional
        ``(X, Y, Z)`` voxel counts; raw files only.
    dtype : str or numpy dtype, optional
        Voxel type such as ``"uint16"``; raw files only.
    endian : {"little", "big"}
        Byte order; raw files only.
    frame : int
        Which volume of a 4D NIfTI image to read.

    Returns
    -------
    Volume
        Data ``[z, y, x]`` in the file's dtype and value range (DICOM and scaled NIfTI: the rescaled
        values), memory-mapped where the format stores raw voxels, in the world frame described
        above; ``orientation`` says how the file's axes were mapped (None: no patient frame).

    Raises
    ------
    VkvolError
        The file is missing, of unknown type, damaged, not 3D, or an option does not fit it.
    """
    path = Path(os.fspath(path)).expanduser()
    if not path.exists():
        raise fail(path, "no such file or folder")
    module = _reader(path)
    if endian not in ("little", "big"):
        raise VkvolError(f"endian must be 'little' or 'big', got {endian!r}")
    if module is not raw and (shape is not None or dtype is not None or endian != "little"):
        raise fail(path, "shape, dtype and endian apply only to .raw/.dat files; this file records its own")
    if not isinstance(frame, (int, np.integer)) or isinstance(frame, bool) or frame < 0:
        raise VkvolError(f"frame must be a non-negative integer, got {frame!r}")
    if module is not nifti and frame != 0:
        raise fail(path, "frame selects a volume of a 4D NIfTI image; this file holds one volume")
    try:
        if module is raw:
            loaded = raw.read(path, shape, dtype, endian)
        elif module is nifti:
            loaded = nifti.read(path, int(frame))
        else:
            loaded = module.read(path)
        data = loaded.data
        if data.ndim != 3 + (loaded.channel_axis is not None):
            raise fail(path, f"holds an array of shape {data.shape}; vkvol needs a 3D volume "
                             "(or a 4D one with a channel axis)")
        if not data.dtype.isnative and not is_lazy(data):
            data = data.astype(data.dtype.newbyteorder("="))  # GPU upload wants host byte order
    except VkvolError:
        raise
    except Exception as exc:  # the boundary: library errors on damaged files become one-line messages
        cause = one_line(" ".join(str(exc).split()))[:200] or "no detail"
        raise fail(path, f"damaged or not a valid {module.__name__.rsplit('.', 1)[-1]} file "
                         f"({type(exc).__name__}: {cause})") from exc
    try:
        return Volume(data,
                      spacing=spacing if spacing is not None else loaded.spacing or (1.0, 1.0, 1.0),
                      origin=origin if origin is not None else loaded.origin or (0.0, 0.0, 0.0),
                      name=path.name, orientation=loaded.orientation, channel_axis=loaded.channel_axis)
    except VkvolError as exc:  # dtype, NaN or spacing problems: say which file
        raise fail(path, str(exc)) from None


def describe(volume, **load_options) -> str:
    """A few lines on a volume's grid and frame: dims, dtype and values, spacing, origin, axes.

    Parameters
    ----------
    volume : Volume, str or os.PathLike
        A loaded volume, or a file or folder to :func:`load`.
    **load_options
        Passed to :func:`load` when ``volume`` is a path (e.g. ``shape`` and ``dtype`` for raw).

    Returns
    -------
    str
        Lines ``name: value``; ``axes`` reads e.g. ``LPS -> RAS`` (the file's voxel axes ran
        towards left, posterior, superior and were turned into RAS+).

    Raises
    ------
    VkvolError
        When ``volume`` is a path that :func:`load` cannot read.
    """
    if not isinstance(volume, Volume):
        volume = load(volume, **load_options)
    lo, hi = volume.value_range
    orientation = volume.orientation
    if orientation is None:
        frame = "none recorded: x, y, z are the file's axes as given"
        axes = "as given"
    elif orientation.file_axes is None:
        frame = f"{orientation.space} (no patient directions), {orientation.world}"
        axes = orientation.axes
    else:
        frame = f"RAS+ patient (x right, y anterior, z superior); file space {orientation.space}"
        axes = orientation.axes
    rows = (("volume", volume.name),
            ("dims", " x ".join(str(n) for n in volume.dims) + " voxels (x, y, z)"),
            ("values", f"{volume.data.dtype}, {lo:g} .. {hi:g}"),
            *((("channels", _channels(volume)),) if volume.channels is not None else ()),
            ("spacing", " x ".join(f"{v:g}" for v in volume.spacing)),
            ("world origin", _point(volume.world_min) + "  (centre of voxel 0, 0, 0)"),
            ("world max", _point(volume.world_max)),
            ("frame", frame),
            ("axes", axes))
    return "\n".join(f"{key + ':':<14}{value}" for key, value in rows)


def _channels(volume) -> str:
    return describe_channels(volume)


def _point(xyz) -> str:
    return "(" + ", ".join(f"{float(v):g}" for v in xyz) + ")"


def _reader(path: Path):
    if omezarr.is_omezarr(path):
        return omezarr
    if zarrfolder.is_zarr(path):
        return zarrfolder
    if path.is_dir():
        files = [p for p in path.iterdir() if p.is_file()]
        if any(dicom.is_dicom(p) for p in files):
            return dicom
        if any(p.suffix.lower() in tiff.SUFFIXES for p in files):
            return tiff
        raise fail(path, "is a folder without DICOM files or .tif slices")
    name = path.name.lower()
    for suffixes, module, *_ in _FORMATS:
        if any(name.endswith(s) for s in suffixes if s.startswith(".")):
            return module
    if dicom.is_dicom(path):  # DICOM slices often have no suffix at all
        return dicom
    known = ", ".join(s for suffixes, *_ in _FORMATS for s in suffixes if s.startswith("."))
    raise fail(path, f"unknown volume format; vkvol reads {known} "
                     "(headerless data: name it .raw and give shape and dtype)")
