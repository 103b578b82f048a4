"""vkvol.sources.formats: every reader on small synthetic files written with the format's own writer.

Volumes are 7 (x) by 6 (y) by 5 (z) voxels with distinct values, so a swapped or flipped axis
fails. Data are compared exactly; spacing and origin to 1e-6 (they pass through float32 in
NIfTI and through decimal text in DICOM/NRRD/VTI).
"""

from __future__ import annotations

import base64
import gzip
import mmap
import struct
import sys
import zlib
from pathlib import Path

import numpy as np
import pytest

from vkvol.errors import VkvolError
from vkvol.sources.formats import SUPPORTED, describe_formats, load

NZ, NY, NX = 5, 6, 7
MRI = [Path(__file__).resolve().parents[3] / "shared" / "data" / "mri-head-volpack.nrrd",
       Path("/work/shared/data/mri-head-volpack.nrrd")]


def ramp(dtype=np.int16, shape=(NZ, NY, NX), start=-100):
    """Distinct values, negative ones included for signed types."""
    return (np.arange(np.prod(shape)).reshape(shape) + (start if np.dtype(dtype).kind != "u" else 0)
            ).astype(dtype)


def is_mapped(array) -> bool:
    """True when the array's memory is a file mapping (np.memmap or mmap.mmap somewhere in its bases)."""
    while array is not None:
        if isinstance(array, (np.memmap, mmap.mmap)):
            return True
        array = getattr(array, "base", None) if not isinstance(array, memoryview) else array.obj
    return False


def assert_world(vol, values, world_xyz):
    """Each value must sit at the voxel whose centre is its world position (the no-mirroring check)."""
    index = vol.world_to_index(np.asarray(world_xyz, dtype=np.float64).reshape(-1, 3))
    rounded = np.rint(index)
    np.testing.assert_allclose(index, rounded, atol=1e-6)
    i = rounded.astype(int)
    assert (i >= 0).all() and (i < np.asarray(vol.dims)).all()
    np.testing.assert_array_equal(vol.data[i[:, 2], i[:, 1], i[:, 0]], np.asarray(values).reshape(-1))


def grid_world(shape_zyx, origin, axes):
    """World position of every voxel of a [k, j, i] array; column n of axes steps index axis n (n=0: i)."""
    k, j, i = np.meshgrid(*[np.arange(n) for n in shape_zyx], indexing="ij")
    ijk = np.stack([i, j, k], axis=-1).reshape(-1, 3)
    return np.asarray(origin) + ijk @ np.asarray(axes, dtype=np.float64).T


# --- NumPy -----------------------------------------------------------------------------------

def test_npy_exact_and_memory_mapped(tmp_path):
    """.npy: data, dtype and [z, y, x] shape unchanged; read through a read-only memory map; defaults 1/0."""
    data = ramp(np.int16)
    np.save(tmp_path / "v.npy", data)
    vol = load(tmp_path / "v.npy")
    assert vol.data.dtype == np.int16 and vol.data.shape == (NZ, NY, NX)
    np.testing.assert_array_equal(vol.data, data)
    assert is_mapped(vol.data)
    assert vol.spacing == (1.0, 1.0, 1.0) and vol.origin == (0.0, 0.0, 0.0) and vol.name == "v.npy"


def test_npy_big_endian_becomes_native(tmp_path):
    """A big-endian .npy keeps its values and comes back in host byte order (what the GPU upload takes)."""
    data = ramp(np.dtype(">u2"))
    np.save(tmp_path / "be.npy", data)
    vol = load(tmp_path / "be.npy")
    assert vol.data.dtype == np.dtype("=u2")
    np.testing.assert_array_equal(vol.data, data)


def test_npz_single_array_and_keys(tmp_path):
    """.npz: the only array, else key 'volume' or 'data'; otherwise an error listing the keys."""
    data = ramp(np.float32)
    np.savez(tmp_path / "one.npz", anything=data)
    np.testing.assert_array_equal(load(tmp_path / "one.npz").data, data)
    np.savez_compressed(tmp_path / "keyed.npz", mask=data > 0, data=data)
    np.testing.assert_array_equal(load(tmp_path / "keyed.npz").data, data)
    np.savez(tmp_path / "many.npz", a=data, b=data)
    with pytest.raises(VkvolError, match=r"many\.npz.*\['a', 'b'\]"):
        load(tmp_path / "many.npz")


def test_npy_rejects_pickles_non3d_and_nan(tmp_path):
    """Object arrays (pickles), 2D arrays, NaN floats and truncation are VkvolErrors naming the file."""
    np.save(tmp_path / "obj.npy", np.array([{"a": 1}], dtype=object), allow_pickle=True)
    np.save(tmp_path / "flat.npy", np.zeros((6, 7)))
    nan = ramp(np.float32)
    nan[1, 2, 3] = np.nan
    np.save(tmp_path / "nan.npy", nan)
    (tmp_path / "cut.npy").write_bytes((tmp_path / "nan.npy").read_bytes()[:-8])
    for name, pattern in (("obj.npy", "obj.npy.*pickle"), ("flat.npy", r"shape \(6, 7\).*3D"), ("nan.npy", "NaN"),
                          ("cut.npy", r"cut\.npy.*840 bytes.*832 bytes")):
        with pytest.raises(VkvolError, match=pattern):
            load(tmp_path / name)


# --- raw -------------------------------------------------------------------------------------

def test_raw_big_endian(tmp_path):
    """.raw with shape=(X, Y, Z), dtype and endian='big': exact values, x fastest, native dtype out."""
    data = ramp(np.uint16)
    (tmp_path / "v.raw").write_bytes(data.astype(">u2").tobytes())
    vol = load(tmp_path / "v.raw", shape=(NX, NY, NZ), dtype="uint16", endian="big", spacing=(0.5, 1, 2))
    assert vol.data.dtype == np.uint16 and vol.data.shape == (NZ, NY, NX)
    np.testing.assert_array_equal(vol.data, data)
    assert vol.spacing == (0.5, 1.0, 2.0)


def test_raw_little_is_memory_mapped(tmp_path):
    """A little-endian .dat is handed out as the memory map itself."""
    data = ramp(np.float32)
    data.tofile(tmp_path / "v.dat")
    vol = load(tmp_path / "v.dat", shape=(NX, NY, NZ), dtype="float32")
    np.testing.assert_array_equal(vol.data, data)
    assert is_mapped(vol.data)


def test_raw_errors(tmp_path):
    """Wrong size names both byte counts; missing shape/dtype and bad dtype/shape/endian are explained."""
    ramp(np.uint16).tofile(tmp_path / "v.raw")
    with pytest.raises(VkvolError, match=r"v\.raw.*840 bytes.*420 bytes") as info:
        load(tmp_path / "v.raw", shape=(NX, NY, 2 * NZ), dtype="uint16")
    # issue 25: a headerless file has no header to disagree with; the flag takes X,Y,Z
    assert "the header and the file disagree" not in str(info.value) and "--shape X,Y,Z" in str(info.value)
    with pytest.raises(VkvolError, match="shape") as info:
        load(tmp_path / "v.raw", dtype="uint16")
    assert "--shape X,Y,Z " in str(info.value)
    with pytest.raises(VkvolError, match="dtype"):
        load(tmp_path / "v.raw", shape=(NX, NY, NZ), dtype="pixels")
    with pytest.raises(VkvolError, match="three positive"):
        load(tmp_path / "v.raw", shape=(NX, NY), dtype="uint16")
    with pytest.raises(VkvolError, match="endian"):
        load(tmp_path / "v.raw", shape=(NX, NY, NZ), dtype="uint16", endian="middle")


# --- NRRD ------------------------------------------------------------------------------------

def nrrd_lib():
    return pytest.importorskip("nrrd")


LPS_TO_RAS = np.diag([-1.0, -1.0, 1.0])


def test_nrrd_negative_direction_flips_not_mirrors(tmp_path):
    """LPS space directions diag(0.5, -0.7, 2) are diag(-0.5, 0.7, 2) in RAS+: x is flipped so
    spacing is (0.5, 0.7, 2), origin (10, -5, 3) LPS = (-10, 5, 3) RAS moves to the far x end, every
    voxel keeps its (RAS) world position; raw data stay memory-mapped."""
    nrrd = nrrd_lib()
    data = ramp(np.int16)
    axes = np.diag([0.5, -0.7, 2.0])
    origin = np.array([10.0, -5.0, 3.0])
    nrrd.write(str(tmp_path / "v.nrrd"), data, {"encoding": "raw", "space": "left-posterior-superior",
               "space directions": axes.T, "space origin": origin}, index_order="C")
    vol = load(tmp_path / "v.nrrd")
    np.testing.assert_array_equal(vol.data, data[:, :, ::-1])
    np.testing.assert_allclose(vol.spacing, (0.5, 0.7, 2.0), atol=1e-9)
    np.testing.assert_allclose(vol.origin, (-10.0 - 0.5 * (NX - 1), 5.0, 3.0), atol=1e-9)
    assert_world(vol, data, grid_world(data.shape, LPS_TO_RAS @ origin, LPS_TO_RAS @ axes))
    assert vol.data.dtype == np.int16 and is_mapped(vol.data)
    assert vol.orientation.axes == "LAS -> RAS"  # i towards left (+L), j anterior (-P), k superior


def test_nrrd_permuted_axes(tmp_path):
    """Axis 0 along -y, axis 1 along +z, axis 2 along +x: transposed and flipped into world order."""
    nrrd = nrrd_lib()
    data = ramp(np.uint8, start=0)
    axes = np.array([[0, 0, 1.5], [-0.5, 0, 0], [0, 2.0, 0]])  # columns: index axes i, j, k
    origin = np.array([1.0, 2.0, 3.0])
    nrrd.write(str(tmp_path / "p.nrrd"), data, {"space directions": axes.T, "space origin": origin},
               index_order="C")
    vol = load(tmp_path / "p.nrrd")
    assert vol.data.shape == (NY, NX, NZ)  # world z = j (6), world y = i (7), world x = k (5)
    np.testing.assert_allclose(vol.spacing, (1.5, 0.5, 2.0))
    assert_world(vol, data, grid_world(data.shape, origin, axes))


def test_nhdr_detached_raw_and_gzip(tmp_path):
    """Detached headers: raw data memory-mapped, gzip data decoded; both exact, with big-endian data."""
    nrrd = nrrd_lib()
    data = ramp(np.dtype(">i2"))
    for encoding in ("raw", "gzip"):
        name = f"{encoding}.nhdr"
        nrrd.write(str(tmp_path / name), data, {"encoding": encoding, "spacings": [0.25, 0.5, 4.0]},
                   index_order="C")
        vol = load(tmp_path / name)
        np.testing.assert_array_equal(vol.data, data)
        assert vol.data.dtype == np.dtype("=i2")
        assert vol.spacing == (0.25, 0.5, 4.0) and vol.origin == (0.0, 0.0, 0.0)
    assert (tmp_path / "raw.raw").exists() and (tmp_path / "gzip.raw.gz").exists()


def test_nrrd_oblique_is_refused(tmp_path):
    """A 20 degree rotation about z is oblique: VkvolError 'oblique orientation not supported'."""
    nrrd = nrrd_lib()
    c, s = np.cos(np.radians(20)), np.sin(np.radians(20))
    rot = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])
    nrrd.write(str(tmp_path / "o.nrrd"), ramp(), {"space directions": rot.T}, index_order="C")
    with pytest.raises(VkvolError, match="oblique orientation not supported"):
        load(tmp_path / "o.nrrd")


def test_nrrd_damaged(tmp_path):
    """Truncated raw data, a gzip stream missing its trailer, a header that lies about the type, a
    missing detached file and a wrong magic are VkvolErrors naming the file."""
    nrrd = nrrd_lib()
    for encoding, cut in (("raw", 40), ("gzip", 4)):  # gzip: only the CRC/size trailer is lost
        nrrd.write(str(tmp_path / f"{encoding}.nrrd"), ramp(), {"encoding": encoding}, index_order="C")
        full = (tmp_path / f"{encoding}.nrrd").read_bytes()
        (tmp_path / f"cut_{encoding}.nrrd").write_bytes(full[:-cut])
        with pytest.raises(VkvolError, match=f"cut_{encoding}.nrrd"):
            load(tmp_path / f"cut_{encoding}.nrrd")
    lie = (tmp_path / "raw.nrrd").read_bytes().replace(b"type: int16", b"type: int32")
    (tmp_path / "lie.nrrd").write_bytes(lie)
    with pytest.raises(VkvolError, match=r"lie\.nrrd.*840 bytes.*420 bytes"):
        load(tmp_path / "lie.nrrd")
    nrrd.write(str(tmp_path / "d.nhdr"), ramp(), {"encoding": "raw"}, index_order="C")
    (tmp_path / "d.raw").unlink()
    with pytest.raises(VkvolError, match="d.raw not found"):
        load(tmp_path / "d.nhdr")
    (tmp_path / "magic.nrrd").write_bytes(b"NOPE0004\n" + lie[9:])
    with pytest.raises(VkvolError, match="magic.nrrd"):
        load(tmp_path / "magic.nrrd")


def test_real_mri_head():
    """The shipped MRI (NRRD gzip, 128x128x84 uint8, spacing 1) loads as (84, 128, 128) uint8, max 202."""
    path = next((p for p in MRI if p.is_file()), None)
    if path is None:
        pytest.skip("shared/data/mri-head-volpack.nrrd is absent (real data lives beside the checkout)")
    vol = load(path)
    assert vol.data.shape == (84, 128, 128) and vol.data.dtype == np.uint8
    assert int(vol.data.max()) == 202 and vol.spacing == (1.0, 1.0, 1.0)


# --- NIfTI -----------------------------------------------------------------------------------

def nib_lib():
    return pytest.importorskip("nibabel")


def test_nifti_flipped_affine_is_ras(tmp_path):
    """Affine with x flipped (-0.8) : result matches nibabel's own as_closest_canonical (RAS+) exactly,
    every voxel keeps its world position, int16 stays int16, .nii memory-mapped; .nii.gz identical."""
    nib = nib_lib()
    data_xyz = ramp(np.int16).T.copy()  # nibabel indexes [x, y, z]
    affine = np.array([[-0.8, 0, 0, 10], [0, 0.9, 0, -5], [0, 0, 1.1, 3], [0, 0, 0, 1]])
    img = nib.Nifti1Image(data_xyz, affine)
    canonical = nib.as_closest_canonical(img)
    for name in ("v.nii", "v.nii.gz"):
        nib.save(img, tmp_path / name)
        vol = load(tmp_path / name)
        assert vol.data.dtype == np.int16
        np.testing.assert_array_equal(vol.data, np.asarray(canonical.dataobj).T)
        np.testing.assert_allclose(vol.spacing, canonical.header.get_zooms(), atol=1e-6)
        np.testing.assert_allclose(vol.origin, canonical.affine[:3, 3], atol=1e-5)
        assert_world(vol, data_xyz.T, grid_world(data_xyz.T.shape, affine[:3, 3], affine[:3, :3]))
    assert is_mapped(load(tmp_path / "v.nii").data)


def test_nifti_permuted_affine(tmp_path):
    """i along -y, j along +x, k along +z: transposed and flipped like nibabel's canonical form."""
    nib = nib_lib()
    data_xyz = ramp(np.float32).T.copy()
    affine = np.array([[0, 1.5, 0, 0], [-0.5, 0, 0, 4], [0, 0, 2, -1], [0, 0, 0, 1]])
    nib.save(nib.Nifti1Image(data_xyz, affine), tmp_path / "p.nii")
    vol = load(tmp_path / "p.nii")
    canonical = nib.as_closest_canonical(nib.Nifti1Image(data_xyz, affine))
    np.testing.assert_array_equal(vol.data, np.asarray(canonical.dataobj).T)
    assert_world(vol, data_xyz.T, grid_world(data_xyz.T.shape, affine[:3, 3], affine[:3, :3]))


def _patch_scaling(path, slope, inter):
    """Write scl_slope / scl_inter (float32 at bytes 112 and 116 of a NIfTI-1 header)."""
    raw = bytearray(path.read_bytes())
    raw[112:120] = struct.pack("<ff", slope, inter)
    path.write_bytes(bytes(raw))


def test_nifti_scaling(tmp_path):
    """scl_slope/inter applied: whole numbers within int16 give int16, a fractional slope float32."""
    nib = nib_lib()
    raw = ramp(np.int16).T.copy()
    nib.save(nib.Nifti1Image(raw, np.eye(4)), tmp_path / "s.nii")
    _patch_scaling(tmp_path / "s.nii", 2.0, -1024.0)
    vol = load(tmp_path / "s.nii")
    assert vol.data.dtype == np.int16
    np.testing.assert_array_equal(vol.data, raw.T.astype(np.int32) * 2 - 1024)
    _patch_scaling(tmp_path / "s.nii", 0.5, 1.0)
    vol = load(tmp_path / "s.nii")
    assert vol.data.dtype == np.float32
    np.testing.assert_array_equal(vol.data, raw.T * 0.5 + 1.0)


def test_nifti_4d_frame(tmp_path):
    """4D: frame picks the volume; out of range names the frame count."""
    nib = nib_lib()
    data = np.stack([ramp(np.int16).T + 1000 * t for t in range(3)], axis=-1).astype(np.int16)
    nib.save(nib.Nifti1Image(data, np.eye(4)), tmp_path / "t.nii")
    np.testing.assert_array_equal(load(tmp_path / "t.nii", frame=2).data, data[..., 2].T)
    np.testing.assert_array_equal(load(tmp_path / "t.nii").data, data[..., 0].T)
    with pytest.raises(VkvolError, match=r"frame 3 is out of range.*3 frame"):
        load(tmp_path / "t.nii", frame=3)


def test_nifti_oblique_tolerance(tmp_path):
    """A 1e-6 rad tilt passes as axis-aligned; a 5 degree one is 'oblique orientation not supported'."""
    nib = nib_lib()
    for angle, ok in ((1e-6, True), (np.radians(5), False)):
        c, s = np.cos(angle), np.sin(angle)
        affine = np.eye(4)
        affine[:2, :2] = [[c, -s], [s, c]]
        nib.save(nib.Nifti1Image(ramp(np.int16).T.copy(), affine), tmp_path / "r.nii")
        if ok:
            np.testing.assert_array_equal(load(tmp_path / "r.nii").data, ramp(np.int16))
        else:
            with pytest.raises(VkvolError, match="oblique orientation not supported"):
                load(tmp_path / "r.nii")


def test_nifti_truncated_and_bad_magic(tmp_path):
    """A truncated .nii / .nii.gz or a wrong magic gives VkvolError naming the file."""
    nib = nib_lib()
    img = nib.Nifti1Image(ramp(np.int16).T.copy(), np.eye(4))
    nib.save(img, tmp_path / "v.nii")
    full = (tmp_path / "v.nii").read_bytes()
    (tmp_path / "cut.nii").write_bytes(full[:-100])
    (tmp_path / "cut.nii.gz").write_bytes(gzip.compress(full[:-100]))
    (tmp_path / "magic.nii").write_bytes(full[:344] + b"xxxx" + full[348:])
    for name in ("cut.nii", "cut.nii.gz", "magic.nii"):
        with pytest.raises(VkvolError, match=name.replace(".", r"\.")):
            load(tmp_path / name)


# --- DICOM -----------------------------------------------------------------------------------

def write_dicom_series(folder, raw_zyx, positions, *, orientation=(1, 0, 0, 0, 1, 0), pixel_spacing=(0.6, 0.8),
                       slope=1.0, intercept=-1024.0, series_uid="1.2.826.0.1.3680043.8.498.1", names=None):
    """One CT slice per file, explicit VR little endian, built from pydicom Dataset + file_meta."""
    from pydicom.dataset import FileDataset, FileMetaDataset
    from pydicom.uid import CTImageStorage, ExplicitVRLittleEndian, generate_uid
    folder.mkdir(exist_ok=True)
    names = names or [f"slice{k}.dcm" for k in range(len(raw_zyx))]
    for pixels, position, name in zip(raw_zyx, positions, names):
        meta = FileMetaDataset()
        meta.MediaStorageSOPClassUID = CTImageStorage
        meta.MediaStorageSOPInstanceUID = generate_uid()
        meta.TransferSyntaxUID = ExplicitVRLittleEndian
        ds = FileDataset(str(folder / name), {}, file_meta=meta, preamble=b"\0" * 128)
        ds.SOPClassUID, ds.SOPInstanceUID = CTImageStorage, meta.MediaStorageSOPInstanceUID
        ds.Modality, ds.StudyInstanceUID, ds.SeriesInstanceUID = "CT", "1.2.3", series_uid
        ds.ImagePositionPatient = [float(v) for v in position]
        ds.ImageOrientationPatient = [float(v) for v in orientation]
        ds.PixelSpacing = list(pixel_spacing)
        ds.Rows, ds.Columns = pixels.shape
        ds.SamplesPerPixel, ds.PhotometricInterpretation = 1, "MONOCHROME2"
        ds.BitsAllocated, ds.BitsStored, ds.HighBit = 16, 16, 15
        ds.PixelRepresentation = 1 if pixels.dtype.kind == "i" else 0
        ds.RescaleSlope, ds.RescaleIntercept = slope, intercept
        ds.PixelData = pixels.astype(pixels.dtype.newbyteorder("<")).tobytes()
        ds.save_as(folder / name, enforce_file_format=True)


def write_report(path):
    """A non-image DICOM object (Basic Text SR) of another series, which a series folder may hold."""
    from pydicom.dataset import FileDataset, FileMetaDataset
    from pydicom.uid import BasicTextSRStorage, ExplicitVRLittleEndian, generate_uid
    meta = FileMetaDataset()
    meta.MediaStorageSOPClassUID, meta.MediaStorageSOPInstanceUID = BasicTextSRStorage, generate_uid()
    meta.TransferSyntaxUID = ExplicitVRLittleEndian
    ds = FileDataset(str(path), {}, file_meta=meta, preamble=b"\0" * 128)
    ds.SOPClassUID, ds.SOPInstanceUID = BasicTextSRStorage, meta.MediaStorageSOPInstanceUID
    ds.Modality, ds.SeriesInstanceUID = "SR", "9.9.9"
    ds.save_as(path, enforce_file_format=True)


def dicom_raw():
    return ramp(np.uint16, start=0) * 7  # 0..1463: CT-like stored values


def test_dicom_series_sorted_and_rescaled(tmp_path):
    """Shuffled file names, positions descending in z: sorted by position along the normal, spacing
    (PixelSpacing[1], PixelSpacing[0], gap) = (0.8, 0.6, 2.5); rows run to the left (+x LPS) and
    columns posterior, so in RAS+ x and y are flipped and the origin is the lowest slice's far
    corner; intercept -1024 gives int16 HU; a text file and a DICOM text report are ignored."""
    pytest.importorskip("pydicom")
    raw = dicom_raw()
    positions = [(-20.0, 30.0, 40.0 - 2.5 * k) for k in range(NZ)]      # raw[k] lies at z = 40 - 2.5 k
    names = [f"IM{n}" for n in (3, 0, 4, 1, 2)]                          # unrelated to position
    write_dicom_series(tmp_path / "ct", raw, positions, names=names)
    (tmp_path / "ct" / "README.txt").write_text("not dicom")
    write_report(tmp_path / "ct" / "REPORT")
    vol = load(tmp_path / "ct")
    assert vol.data.dtype == np.int16 and vol.data.shape == (NZ, NY, NX)
    np.testing.assert_array_equal(vol.data, raw[::-1, ::-1, ::-1].astype(np.int32) - 1024)
    np.testing.assert_allclose(vol.spacing, (0.8, 0.6, 2.5), atol=1e-9)
    np.testing.assert_allclose(vol.origin, (20.0 - 0.8 * (NX - 1), -30.0 - 0.6 * (NY - 1),
                                            40.0 - 2.5 * (NZ - 1)), atol=1e-9)
    assert vol.orientation.axes == "LPS -> RAS" and vol.orientation.space == "LPS"  # k: along the normal
    single = load(tmp_path / "ct" / "IM0")  # one file stands for its series
    np.testing.assert_array_equal(single.data, vol.data)


def test_dicom_fractional_slope_is_float32(tmp_path):
    """RescaleSlope 0.5 cannot stay integral: float32 values raw * 0.5 - 1024."""
    pytest.importorskip("pydicom")
    raw = dicom_raw()
    write_dicom_series(tmp_path / "ct", raw, [(0, 0, 2.0 * k) for k in range(NZ)], slope=0.5)
    vol = load(tmp_path / "ct")
    assert vol.data.dtype == np.float32
    np.testing.assert_array_equal(vol.data, raw[:, ::-1, ::-1] * 0.5 - 1024)  # LPS rows/columns


def test_dicom_sagittal_reoriented_into_patient_frame(tmp_path):
    """Sagittal slices (rows along +y, columns along -z, normal -x) land in RAS+ order with every pixel
    at its patient position row*dx*c + col*dy*r + position (LPS), x and y negated."""
    pytest.importorskip("pydicom")
    raw = dicom_raw()
    row, col = np.array([0, 1.0, 0]), np.array([0, 0, -1.0])
    positions = [np.array([5.0 - 3.0 * k, -10.0, 50.0]) for k in range(NZ)]
    write_dicom_series(tmp_path / "sag", raw, positions, orientation=(*row, *col), intercept=0.0)
    vol = load(tmp_path / "sag")
    world = np.concatenate([positions[k] + grid_world((1, NY, NX), (0, 0, 0),
                                                      np.column_stack([row * 0.8, col * 0.6, [0, 0, 0]]))
                            for k in range(NZ)])
    assert_world(vol, raw, world @ LPS_TO_RAS)
    np.testing.assert_allclose(vol.spacing, (3.0, 0.8, 0.6))
    assert vol.orientation.axes == "PIR -> RAS"  # rows +y LPS (posterior), columns -z, normal -x LPS


def test_dicom_errors(tmp_path):
    """Two series (both UIDs named), uneven spacing, a slice truncated anywhere: VkvolError naming the
    folder or file (a damaged slice is never skipped as if it were a foreign file)."""
    pytest.importorskip("pydicom")
    raw = dicom_raw()
    write_dicom_series(tmp_path / "two", raw[:3], [(0, 0, k) for k in range(3)], series_uid="1.2.3.4")
    write_dicom_series(tmp_path / "two", raw[3:], [(0, 0, 5 + k) for k in range(2)], series_uid="1.2.3.5",
                       names=["b0.dcm", "b1.dcm"])
    with pytest.raises(VkvolError, match=r"2 DICOM series: 1\.2\.3\.4 \(3 files\), 1\.2\.3\.5 \(2 files\)"):
        load(tmp_path / "two")
    write_dicom_series(tmp_path / "gap", raw, [(0, 0, z) for z in (0, 1, 2, 4, 5)])
    with pytest.raises(VkvolError, match="uneven"):
        load(tmp_path / "gap")
    write_dicom_series(tmp_path / "cut", raw, [(0, 0, k) for k in range(NZ)])
    victim = tmp_path / "cut" / "slice2.dcm"
    full = victim.read_bytes()
    for cut in (len(full) - 30, 400, 100):  # into the pixels, into the header, before the DICM marker
        victim.write_bytes(full[:cut])
        with pytest.raises(VkvolError, match="slice2.dcm"):
            load(tmp_path / "cut")


# --- TIFF ------------------------------------------------------------------------------------

def tiff_lib():
    return pytest.importorskip("tifffile")


def test_tiff_multipage(tmp_path):
    """Multi-page TIFF: pages are z; uncompressed is memory-mapped, zlib-compressed decoded; both exact."""
    tifffile = tiff_lib()
    data = ramp(np.uint16)
    tifffile.imwrite(tmp_path / "v.tif", data, photometric="minisblack")
    tifffile.imwrite(tmp_path / "z.tiff", data, photometric="minisblack", compression="zlib")
    vol = load(tmp_path / "v.tif")
    np.testing.assert_array_equal(vol.data, data)
    assert is_mapped(vol.data)
    np.testing.assert_array_equal(load(tmp_path / "z.tiff").data, data)


def test_tiff_folder_natural_order(tmp_path):
    """A folder of 11 single-page slices sorts slice2 before slice10 (natural order); other files ignored."""
    tifffile = tiff_lib()
    data = ramp(np.int16, shape=(11, NY, NX))
    (tmp_path / "stack").mkdir()
    for z in range(11):
        tifffile.imwrite(tmp_path / "stack" / f"slice{z + 1}.tif", data[z], photometric="minisblack")
    (tmp_path / "stack" / "notes.txt").write_text("ignored")
    vol = load(tmp_path / "stack", spacing=(0.5, 0.5, 3), origin=(1, 2, 3))
    np.testing.assert_array_equal(vol.data, data)
    assert vol.spacing == (0.5, 0.5, 3.0) and vol.origin == (1.0, 2.0, 3.0)


def test_tiff_errors(tmp_path):
    """A single 2D page, a stack truncated anywhere before its final page pointer, and mismatched
    slices are VkvolErrors naming the file (tifffile would skip damaged pages and tags)."""
    tifffile = tiff_lib()
    tifffile.imwrite(tmp_path / "flat.tif", ramp(np.uint8, start=0)[0], photometric="minisblack")
    with pytest.raises(VkvolError, match="flat.tif.*single-channel pages"):
        load(tmp_path / "flat.tif")
    tifffile.imwrite(tmp_path / "v.tif", ramp(np.uint16), photometric="minisblack")
    full = (tmp_path / "v.tif").read_bytes()
    for cut in range(0, len(full) - 20, 3):  # the last 20 bytes are the final next-page pointer
        (tmp_path / "cut.tif").write_bytes(full[:cut])
        with pytest.raises(VkvolError, match="cut.tif"):
            load(tmp_path / "cut.tif")
    (tmp_path / "mixed").mkdir()
    tifffile.imwrite(tmp_path / "mixed" / "a1.tif", np.zeros((NY, NX), np.uint8))
    tifffile.imwrite(tmp_path / "mixed" / "a2.tif", np.zeros((NY, NX + 1), np.uint8))
    with pytest.raises(VkvolError, match="a2.tif.*must match"):
        load(tmp_path / "mixed")


# --- VTI -------------------------------------------------------------------------------------

def _zlib_blocks(payload: bytes, header: str, block: int = 64):
    """vtkZLibDataCompressor layout: [nblocks][blocksize][lastsize][csize...] then the blocks."""
    chunks = [zlib.compress(payload[i:i + block]) for i in range(0, len(payload), block)]
    last = len(payload) - block * (len(chunks) - 1)
    fmt = "<" + ("I" if header == "UInt32" else "Q") * (3 + len(chunks))
    return struct.pack(fmt, len(chunks), block, last if last != block else 0,
                       *map(len, chunks)), b"".join(chunks)


def write_vti(path, data, *, fmt, compressed=False, header="UInt64", start=(0, 0, 0),
              spacing=(0.5, 0.75, 2.0), origin=(1.0, -2.0, 3.0), direction=None, joint=True):
    """Hand-written VTK XML ImageData with a decoy array first and ``Scalars`` naming the real one.

    ``fmt`` is ascii, binary (inline base64) or appended-raw / appended-base64. ``joint`` base64-encodes
    an uncompressed header together with its data, as VTK does; False encodes them apart.
    """
    vtk_type = {"int16": "Int16", "float32": "Float32", "uint8": "UInt8"}[data.dtype.name]
    nz, ny, nx = data.shape
    extent = " ".join(f"{s} {s + n - 1}" for s, n in zip(start, (nx, ny, nz)))
    word = "<I" if header == "UInt32" else "<Q"
    payload = data.astype(data.dtype.newbyteorder("<")).tobytes()
    if compressed:
        head, body = _zlib_blocks(payload, header)
    else:
        head, body = struct.pack(word, len(payload)), payload
    decoy = np.zeros(data.size, np.uint8)
    attrs = f'type="{vtk_type}" Name="density" NumberOfComponents="1"'
    appended = b""
    if fmt == "ascii":
        array = f'<DataArray {attrs} format="ascii">{" ".join(map(str, data.ravel().tolist()))}</DataArray>'
    elif fmt == "binary":
        text = (base64.b64encode(head + body) if joint and not compressed
                else base64.b64encode(head) + base64.b64encode(body)).decode()
        array = f'<DataArray {attrs} format="binary">\n{text}\n</DataArray>'
    else:
        encoding = fmt.split("-")[1]
        blob = head + body if encoding == "raw" else base64.b64encode(head) + base64.b64encode(body)
        decoy_blob = struct.pack(word, decoy.size) + decoy.tobytes()
        if encoding == "base64":
            decoy_blob = base64.b64encode(decoy_blob)
        array = f'<DataArray {attrs} format="appended" offset="{len(decoy_blob)}"/>'
        appended = (f'<AppendedData encoding="{encoding}">\n_'.encode() + decoy_blob + blob
                    + b"\n</AppendedData>\n")
    decoy_xml = (f'<DataArray type="UInt8" Name="decoy" format="appended" offset="0"/>' if appended
                 else f'<DataArray type="UInt8" Name="decoy" format="ascii">{" 0" * decoy.size}</DataArray>')
    compressor = ' compressor="vtkZLibDataCompressor"' if compressed else ""
    direction = f' Direction="{direction}"' if direction else ""
    xml = (f'<?xml version="1.0"?>\n<VTKFile type="ImageData" version="1.0" byte_order="LittleEndian" '
           f'header_type="{header}"{compressor}>\n'
           f'<ImageData WholeExtent="{extent}" Origin="{" ".join(map(str, origin))}" '
           f'Spacing="{" ".join(map(str, spacing))}"{direction}>\n<Piece Extent="{extent}">\n'
           f'<PointData Scalars="density">\n{decoy_xml}\n{array}\n</PointData>\n<CellData/>\n</Piece>\n'
           f'</ImageData>\n').encode()
    Path(path).write_bytes(xml + appended + b"</VTKFile>\n")


VTI_CASES = [dict(fmt="ascii"), dict(fmt="binary"), dict(fmt="binary", joint=False),
             dict(fmt="binary", compressed=True, header="UInt32"), dict(fmt="appended-raw"),
             dict(fmt="appended-raw", compressed=True), dict(fmt="appended-raw", compressed=True, header="UInt32"),
             dict(fmt="appended-base64"), dict(fmt="appended-base64", compressed=True)]


@pytest.mark.parametrize("case", VTI_CASES, ids=lambda c: "-".join(map(str, c.values())))
@pytest.mark.parametrize("dtype", [np.int16, np.float32])
def test_vti_encodings(tmp_path, case, dtype):
    """Every encoding gives the exact named array; origin = Origin + Spacing * extent start."""
    data = ramp(dtype)
    write_vti(tmp_path / "v.vti", data, start=(2, 0, 1), **case)
    vol = load(tmp_path / "v.vti")
    assert vol.data.dtype == np.dtype(dtype)
    np.testing.assert_array_equal(vol.data, data)
    np.testing.assert_allclose(vol.spacing, (0.5, 0.75, 2.0))
    np.testing.assert_allclose(vol.origin, (1.0 + 0.5 * 2, -2.0, 3.0 + 2.0 * 1))


def test_vti_raw_appended_is_memory_mapped(tmp_path):
    """Uncompressed raw appended data are served from the file mapping."""
    write_vti(tmp_path / "v.vti", ramp(np.float32), fmt="appended-raw")
    assert is_mapped(load(tmp_path / "v.vti").data)


def test_vti_errors(tmp_path):
    """Non-identity Direction, truncation, a lying extent and a wrong root are VkvolErrors."""
    write_vti(tmp_path / "rot.vti", ramp(), fmt="ascii", direction="0 1 0 -1 0 0 0 0 1")
    with pytest.raises(VkvolError, match="rot.vti.*Direction"):
        load(tmp_path / "rot.vti")
    write_vti(tmp_path / "v.vti", ramp(), fmt="appended-raw", compressed=True)
    full = (tmp_path / "v.vti").read_bytes()
    for cut in (60, 12):  # into the data; only the closing tags
        (tmp_path / "cut.vti").write_bytes(full[:len(full) - cut])
        with pytest.raises(VkvolError, match="cut.vti"):
            load(tmp_path / "cut.vti")
    (tmp_path / "lie.vti").write_bytes(full.replace(b'WholeExtent="0 6', b'WholeExtent="0 7')
                                       .replace(b'Extent="0 6', b'Extent="0 7'))
    with pytest.raises(VkvolError, match="lie.vti.*needs"):
        load(tmp_path / "lie.vti")
    (tmp_path / "poly.vti").write_bytes(b'<VTKFile type="PolyData"><PolyData/></VTKFile>')
    with pytest.raises(VkvolError, match="poly.vti.*not a VTK ImageData"):
        load(tmp_path / "poly.vti")


# --- dispatch, options, optional libraries ---------------------------------------------------

def test_dispatch_errors(tmp_path):
    """Missing path, unknown suffix, an empty folder and options that do not fit the format."""
    with pytest.raises(VkvolError, match="no such file"):
        load(tmp_path / "absent.nrrd")
    (tmp_path / "v.xyz").write_bytes(b"1234")
    with pytest.raises(VkvolError, match=r"v\.xyz.*unknown volume format"):
        load(tmp_path / "v.xyz")
    (tmp_path / "empty").mkdir()
    with pytest.raises(VkvolError, match="without DICOM files or .tif"):
        load(tmp_path / "empty")
    np.save(tmp_path / "v.npy", ramp())
    with pytest.raises(VkvolError, match="only to .raw"):
        load(tmp_path / "v.npy", shape=(NX, NY, NZ))
    with pytest.raises(VkvolError, match="4D NIfTI"):
        load(tmp_path / "v.npy", frame=1)
    with pytest.raises(VkvolError, match="spacing must be positive"):
        load(tmp_path / "v.npy", spacing=(1, 0, 1))


@pytest.mark.parametrize("module, suffix, extra", [("nrrd", ".nrrd", "nrrd"), ("nibabel", ".nii", "nifti"),
                                                   ("pydicom", ".dcm", "dicom"), ("tifffile", ".tif", "tiff")])
def test_missing_library_names_the_extra(tmp_path, monkeypatch, module, suffix, extra):
    """Without the optional library the error, and describe_formats(), say which pip extra to install."""
    monkeypatch.setitem(sys.modules, module, None)  # makes `import module` raise ImportError
    path = tmp_path / f"v{suffix}"
    path.write_bytes(b"\0" * 128 + b"DICM")
    with pytest.raises(VkvolError, match=rf"needs .*pip install 'vkvol\[{extra}\]'"):
        load(path)
    assert f"missing: pip install 'vkvol[{extra}]'" in describe_formats()


def test_format_tables_list_every_suffix():
    """SUPPORTED and describe_formats() name every suffix load() dispatches on."""
    for suffix in (".npy", ".npz", ".nrrd", ".nhdr", ".nii", ".nii.gz", ".dcm", ".tif", ".tiff",
                   ".raw", ".dat", ".vti"):
        assert suffix in SUPPORTED and suffix in describe_formats()
