"""Fuzzing vkvol.sources.formats.load with damaged copies of small valid files of every format.

Contract: whatever the bytes, ``load`` returns a Volume or raises VkvolError; any other exception
escaping is a bug. A raw file whose size no longer matches shape x dtype must raise VkvolError.
Mutations: truncation at a random byte, or 1-4 random byte changes (half of them in the first
512 bytes, where the headers are).
"""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("hypothesis")
from hypothesis import HealthCheck, given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

from test_formats import ramp, write_dicom_series, write_vti  # noqa: E402
from vkvol.errors import VkvolError  # noqa: E402
from vkvol.sources.formats import load  # noqa: E402

SHAPE = (3, 4, 5)  # z, y, x
FUZZ = settings(max_examples=80, deadline=None, database=None,
                suppress_health_check=[HealthCheck.too_slow])


def _nrrd(folder, encoding):
    nrrd = pytest.importorskip("nrrd")
    path = folder / f"{encoding}.nrrd"
    header = {"encoding": encoding, "space directions": np.diag([1, -2, 3.0]), "space origin": np.array([1.0, 2, 3])}
    nrrd.write(str(path), ramp(np.int16, SHAPE), header, index_order="C")
    return path


def _nifti(folder, name):
    nib = pytest.importorskip("nibabel")
    affine = np.diag([-1.0, 2.0, 3.0, 1.0])
    nib.save(nib.Nifti1Image(ramp(np.int16, SHAPE).T.copy(), affine), folder / name)
    return folder / name


def _npy(folder, name):
    if name.endswith(".npz"):
        np.savez_compressed(folder / name, volume=ramp(np.uint8, SHAPE), other=np.zeros(3))
    else:
        np.save(folder / name, ramp(np.float32, SHAPE))
    return folder / name


def _vti(folder, name, **case):
    write_vti(folder / name, ramp(np.int16, SHAPE), **case)
    return folder / name


def _tiff(folder, name, **options):
    tifffile = pytest.importorskip("tifffile")
    tifffile.imwrite(folder / name, ramp(np.uint16, SHAPE), photometric="minisblack", **options)
    return folder / name


def _dicom(folder):
    pytest.importorskip("pydicom")
    write_dicom_series(folder / "series", ramp(np.uint16, SHAPE), [(0, 0, 2.0 * k) for k in range(SHAPE[0])])
    return folder / "series" / "slice1.dcm"  # the slice that gets damaged; the folder is loaded


SAMPLES = {
    "nrrd-raw": lambda d: _nrrd(d, "raw"),
    "nrrd-gzip": lambda d: _nrrd(d, "gzip"),
    "nii": lambda d: _nifti(d, "v.nii"),
    "nii.gz": lambda d: _nifti(d, "v.nii.gz"),
    "npy": lambda d: _npy(d, "v.npy"),
    "npz": lambda d: _npy(d, "v.npz"),
    "vti-ascii": lambda d: _vti(d, "a.vti", fmt="ascii"),
    "vti-binary-zlib": lambda d: _vti(d, "b.vti", fmt="binary", compressed=True, header="UInt32"),
    "vti-appended-raw": lambda d: _vti(d, "r.vti", fmt="appended-raw"),
    "vti-appended-zlib": lambda d: _vti(d, "z.vti", fmt="appended-raw", compressed=True),
    "tiff": lambda d: _tiff(d, "v.tif"),
    "tiff-zlib": lambda d: _tiff(d, "z.tif", compression="zlib"),
    "dicom": _dicom,
}


@st.composite
def damage(draw, size):
    """A function from the valid bytes to damaged bytes."""
    if draw(st.booleans()):
        cut = draw(st.integers(0, size - 1))
        return lambda b: b[:cut]
    where = st.one_of(st.integers(0, min(size, 512) - 1), st.integers(0, size - 1))
    flips = draw(st.lists(st.tuples(where, st.integers(1, 255)), min_size=1, max_size=4))

    def flip(b):
        out = bytearray(b)
        for at, xor in flips:
            out[at] ^= xor
        return bytes(out)
    return flip


def _only_vkvol_errors(path, **options):
    try:
        load(path, **options)
    except VkvolError as exc:
        assert str(exc).strip() and "\n" not in str(exc)  # one line for the CLI


@pytest.mark.filterwarnings("ignore")
@pytest.mark.parametrize("kind", list(SAMPLES))
def test_damaged_files_raise_only_vkvolerror(kind, tmp_path_factory):
    """Random truncation / byte changes of a valid file: load succeeds or raises VkvolError, nothing else."""
    folder = tmp_path_factory.mktemp(kind)
    path = SAMPLES[kind](folder)
    valid = path.read_bytes()
    target = path.parent if kind == "dicom" else path
    load(target)  # the undamaged file is valid

    @FUZZ
    @given(damage(len(valid)))
    def check(mutate):
        path.write_bytes(mutate(valid))
        _only_vkvol_errors(target)

    check()


@pytest.mark.filterwarnings("ignore")
def test_raw_with_wrong_size_always_refused(tmp_path_factory):
    """A .raw file of any other size than X*Y*Z*itemsize raises VkvolError; flips alone still load."""
    path = tmp_path_factory.mktemp("raw") / "v.raw"
    valid = ramp(np.uint16, SHAPE).tobytes()
    options = dict(shape=SHAPE[::-1], dtype="uint16")

    @FUZZ
    @given(damage(len(valid)), st.binary(max_size=8))
    def check(mutate, tail):
        data = mutate(valid) + tail
        path.write_bytes(data)
        if len(data) != len(valid):
            with pytest.raises(VkvolError, match="bytes"):
                load(path, **options)
        else:
            np.testing.assert_array_equal(load(path, **options).data.ravel(), np.frombuffer(data, np.uint16))

    check()
