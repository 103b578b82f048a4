"""NIfTI-1/2 ``.nii`` (memory-mapped) and ``.nii.gz`` files, read with nibabel.

The result is in RAS+ world coordinates: the affine's axis flips and permutations are undone so
every index axis runs along +x (right), +y (anterior), +z (superior) and nothing is mirrored.
Vector images are multi-channel volumes (vkvol.classify.channels): the NIfTI form ``(x, y, z, 1, c)``
(vectors along dimension 5, one time point) and the RGB24 / RGBA32 colour types.
"""

from __future__ import annotations

import numpy as np

from ...classify.channels import MAX_CHANNELS
from ._common import Loaded, check_size, fail, patient_frame, require, rescale


def read(path, frame: int) -> Loaded:
    """Read volume ``frame`` of a NIfTI image, scaled by scl_slope / scl_inter."""
    nib = require("nibabel", "nibabel", ".nii", "nifti")
    # mmap 'r' (nibabel's default is copy-on-write): a read-only map whose pages the upload may
    # drop after each slab (vkvol.util.slabs), so a large .nii never stays resident whole.
    img = nib.load(path, mmap="r")
    if not isinstance(img, (nib.Nifti1Image, nib.Nifti2Image)):
        raise fail(path, f"is a {type(img).__name__}, not a NIfTI image")
    shape = tuple(int(n) for n in img.shape)
    channels = None
    if len(shape) == 5 and shape[3] == 1:  # vectors along dimension 5 at one time point
        channels = shape[4]
    elif img.get_data_dtype().names is not None:  # RGB24 / RGBA32: one structured value per voxel
        channels = len(img.get_data_dtype().names)
    if channels is not None:
        return _read_vectors(path, img, shape, channels, frame)
    if len(shape) not in (3, 4):
        raise fail(path, f"holds a {len(shape)}D image of shape {shape}; vkvol needs 3D or 4D (one frame)")
    frames = shape[3] if len(shape) == 4 else 1
    if not 0 <= frame < frames:
        raise fail(path, f"frame {frame} is out of range: the file holds {frames} frame(s), 0..{frames - 1}")
    proxy = img.dataobj
    if not path.name.lower().endswith(".gz"):
        # nibabel memory-maps .nii; say plainly when the header promises more bytes than exist.
        nbytes = int(np.prod(shape, dtype=np.int64)) * img.get_data_dtype().itemsize
        check_size(path, nbytes, path.stat().st_size - int(proxy.offset),
                   f"{img.get_data_dtype()} image of shape {shape}", exact=False)
    raw = np.asanyarray(proxy.get_unscaled())
    if raw.ndim == 4:
        raw = raw[..., frame]
    data = rescale(raw.T, proxy.slope, proxy.inter)    # nibabel indexes [x, y, z]
    # nibabel's affine (sform, else qform, else the Analyze default) already maps voxels to RAS+.
    return patient_frame(path, data, img.affine[:3, :3], img.affine[:3, 3], "RAS")


def _read_vectors(path, img, shape, channels: int, frame: int) -> Loaded:
    """A vector or colour NIfTI image as a multi-channel volume, channels last."""
    if frame != 0:
        raise fail(path, "holds a vector image at one time point; frame must be 0")
    if not 1 <= channels <= MAX_CHANNELS:
        raise fail(path, f"holds {channels}-component vectors; vkvol renders 1 to {MAX_CHANNELS} channels")
    proxy = img.dataobj
    raw = np.asanyarray(proxy.get_unscaled())
    if raw.dtype.names is not None:  # [x, y, z] of (r, g, b[, a]) records
        raw = np.stack([raw[name] for name in raw.dtype.names], axis=-1)
    else:
        raw = raw[:, :, :, 0, :]
    raw = np.ascontiguousarray(np.transpose(raw, (2, 1, 0, 3)))  # [z, y, x, c]
    data = rescale(raw, proxy.slope, proxy.inter)
    return patient_frame(path, data, img.affine[:3, :3], img.affine[:3, 3], "RAS")._replace(channel_axis=3)
