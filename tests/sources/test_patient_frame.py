"""One patient frame for every format: a head saved as NIfTI, NRRD (LPS, RAS, LAS) and DICOM loads
to the same RAS+ world and renders the same image (issue 12, item 4).

The truth is a head array defined directly in RAS+ (index x towards the patient's right, y
anterior, z superior; ``world = origin + spacing * index``) with a bright marker block in its
right-anterior-superior corner, so that no flip or turn of it equals itself. Each writer stores
that head the way such files are commonly stored (NIfTI x-flipped, NRRD LPS in LPS voxel order as
ITK writes it, a sagittal LAS NRRD, an axial DICOM series) with the header written in the file's
own frame; the sign tables below are taken from the format specifications, not from vkvol.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
import pytest

import vkvol
from test_formats import write_dicom_series  # noqa: E402 (tests/ is on sys.path under pytest)
from vkvol.errors import VkvolError
from vkvol.sources.formats import describe, load

_BESIDE = Path(__file__).resolve().parents[3] / "shared" / "data" / "mri-head-volpack.nrrd"
SHARED_MRI = next((p for p in (_BESIDE, Path("/work/shared/data/mri-head-volpack.nrrd")) if p.is_file()), _BESIDE)
SPACING = (0.9, 1.1, 1.3)
ORIGIN = (-12.5, 20.25, -7.0)
MARKER = 250

# Spec sign of each coordinate of a patient frame relative to RAS+ (NRRD format spec section 4,
# DICOM PS3.3 C.7.6.2.1.1: +x left, +y posterior). Diagonal, so it is its own inverse.
FRAME_TO_RAS = {"RAS": np.diag([1.0, 1, 1]), "LAS": np.diag([-1.0, 1, 1]), "LPS": np.diag([-1.0, -1, 1])}
# Where each RAS letter points as a world axis and sign.
LETTER = {"R": (0, 1), "L": (0, -1), "A": (1, 1), "P": (1, -1), "S": (2, 1), "I": (2, -1)}


def with_marker(data):
    """uint8 [z, y, x] head with a 3-voxel cube of MARKER at the high x, y, z corner (R, A, S)."""
    data = np.array(data, dtype=np.uint8)
    data[-4:-1, -4:-1, -4:-1] = MARKER
    return data


def phantom_head():
    return with_marker(vkvol.phantom("head").data[::4, ::4, ::4])  # 32 x 32 x 21, [z, y, x]


def shared_head():
    if not SHARED_MRI.is_file():
        pytest.skip(f"{SHARED_MRI} is absent (real data lives in shared/data beside the checkout)")
    nrrd = pytest.importorskip("nrrd")
    data, _ = nrrd.read(str(SHARED_MRI), index_order="C")
    return with_marker(data[::2, ::2, ::2])


@pytest.fixture(params=["phantom", "shared-mri"])
def truth(request):
    """The head in RAS+: data [z, y, x], SPACING, ORIGIN."""
    return phantom_head() if request.param == "phantom" else shared_head()


def stored(truth, code):
    """The truth stored with voxel axes running towards ``code`` (e.g. ``LSA``: i left, j superior,
    k anterior): the array [k, j, i], the RAS+ step of each index axis (columns) and the RAS+
    position of voxel (0, 0, 0)."""
    arr = truth.transpose(2, 1, 0)  # [x, y, z]
    world = [LETTER[c][0] for c in code]
    arr = arr.transpose(world)
    axes, origin = np.zeros((3, 3)), np.array(ORIGIN, dtype=np.float64)
    for n, c in enumerate(code):
        w, sign = LETTER[c]
        axes[w, n] = sign * SPACING[w]
        if sign < 0:  # stored index 0 is the far end of that world axis
            arr = np.flip(arr, axis=n)
            origin[w] += SPACING[w] * (truth.shape[2 - w] - 1)
    return np.ascontiguousarray(arr.transpose(2, 1, 0)), axes, origin


def write_nifti(folder, truth, code="LAS"):
    nib = pytest.importorskip("nibabel")
    arr, axes, origin = stored(truth, code)
    affine = np.eye(4)
    affine[:3, :3], affine[:3, 3] = axes, origin  # NIfTI's affine is RAS+ by definition
    path = folder / "head.nii.gz"
    nib.save(nib.Nifti1Image(arr.transpose(2, 1, 0), affine), str(path))  # nibabel indexes [i, j, k]
    return path


def write_nrrd(folder, truth, space, code):
    nrrd = pytest.importorskip("nrrd")
    arr, axes, origin = stored(truth, code)
    to_file = FRAME_TO_RAS[{"right-anterior-superior": "RAS", "left-anterior-superior": "LAS",
                            "left-posterior-superior": "LPS"}.get(space, space)]
    path = folder / f"head-{space}-{code}.nrrd"
    nrrd.write(str(path), arr, {"space": space, "space directions": (to_file @ axes).T,
                                "space origin": to_file @ origin, "encoding": "gzip"}, index_order="C")
    return path


def write_dicom(folder, truth):
    """Axial series in the usual LPS order: rows towards the left, columns posterior, slices up."""
    pytest.importorskip("pydicom")
    arr, axes, origin = stored(truth, "LPS")
    lps_axes, lps_origin = FRAME_TO_RAS["LPS"] @ axes, FRAME_TO_RAS["LPS"] @ origin
    positions = [lps_origin + k * lps_axes[:, 2] for k in range(arr.shape[0])]
    row, col = lps_axes[:, 0] / SPACING[0], lps_axes[:, 1] / SPACING[1]
    write_dicom_series(folder / "dicom", arr.astype(np.uint16), positions, orientation=(*row, *col),
                       pixel_spacing=(SPACING[1], SPACING[0]), intercept=0.0)
    return folder / "dicom"


def all_formats(folder, truth):
    """(label, path, expected axis code) for every way the head is saved."""
    return [("nifti", write_nifti(folder, truth), "LAS"),
            ("nrrd-lps", write_nrrd(folder, truth, "left-posterior-superior", "LPS"), "LPS"),
            ("nrrd-ras", write_nrrd(folder, truth, "RAS", "RAS"), "RAS"),
            ("nrrd-las", write_nrrd(folder, truth, "left-anterior-superior", "LSA"), "LSA"),
            ("dicom", write_dicom(folder, truth), "LPS")]


def test_every_format_loads_to_the_same_ras_frame(tmp_path, truth):
    """Each file loads to the truth exactly: data array equal, spacing and the world positions of corner
    and inner voxels within 1e-4 mm (NIfTI stores its affine as float32, DICOM positions as decimal
    strings; a flip or turn moves them by whole voxels), and
    the marker (placed right-anterior-superior) lies at +x, +y, +z of the centre. The file's voxel-axis
    code is recorded, e.g. ``LSA -> RAS``."""
    truth_vol = vkvol.Volume(truth, spacing=SPACING, origin=ORIGIN)
    nx, ny, nz = truth_vol.dims
    probes = np.array([[0, 0, 0], [nx - 1, 0, 0], [0, ny - 1, 0], [0, 0, nz - 1], [3, 5, 7],
                       [nx - 2, ny - 3, nz - 2]], dtype=np.float64)
    for label, path, code in all_formats(tmp_path, truth):
        vol = load(path)
        np.testing.assert_array_equal(vol.data.astype(np.int32), truth.astype(np.int32), err_msg=label)
        np.testing.assert_allclose(vol.spacing, SPACING, atol=1e-4, err_msg=label)
        np.testing.assert_allclose(vol.index_to_world(probes), truth_vol.index_to_world(probes),
                                   atol=1e-4, err_msg=label)
        marker = np.argwhere(vol.data == MARKER).mean(axis=0)[::-1]  # x, y, z
        assert np.all(vol.index_to_world(marker) > vol.center), label
        assert vol.orientation.world == "RAS" and vol.orientation.axes == f"{code} -> RAS", label


def test_nifti_matches_nibabel_canonical(tmp_path):
    """vkvol's RAS+ NIfTI equals nibabel's own as_closest_canonical (the reference RAS+ reorientation):
    same array and a diagonal affine of the same spacing and origin. Ties the frame to nibabel."""
    nib = pytest.importorskip("nibabel")
    head = phantom_head()
    path = write_nifti(tmp_path, head, "PIL")  # permuted and flipped on disk
    canonical = nib.as_closest_canonical(nib.load(str(path)))
    vol = load(path)
    np.testing.assert_array_equal(vol.data, np.asanyarray(canonical.dataobj).T)
    np.testing.assert_allclose(np.diag(canonical.affine)[:3], vol.spacing, atol=1e-6)
    np.testing.assert_allclose(canonical.affine[:3, 3], vol.origin, atol=1e-6)
    assert vol.orientation.axes == "PIL -> RAS"


def test_same_image_under_the_same_camera(tmp_path, renderer, truth):
    """Under one camera (framing the NIfTI head, azimuth 35, elevation 25), 32 x 32 DVR images of the
    NIfTI, NRRD-LPS, NRRD-RAS, NRRD-LAS and DICOM heads agree to 1e-5 in every rgba channel (the
    8-bit files give identical images on lavapipe; DICOM's 16-bit texels differ by 2e-7). The LPS
    file read as it was before the patient frame (its LPS numbers taken as world coordinates: the
    head turned 180 degrees about the vertical) and the head mirrored left-right (a LAS file read
    as RAS) differ by more than 0.1 (measured 0.8 to 0.99), so the tolerance sees either bug."""
    files = all_formats(tmp_path, truth)
    reference = load(files[0][1])
    camera = vkvol.default_camera(reference, azimuth=35.0, elevation=25.0)
    lo, hi = reference.value_range

    def image(vol):
        return renderer.render(vol, camera, size=(32, 32), value_range=(lo, hi)).rgba

    expected = image(reference)
    assert expected[..., 3].max() > 0.5  # the head is in view
    for label, path, _ in files[1:]:
        np.testing.assert_allclose(image(load(path)), expected, atol=1e-5, rtol=0, err_msg=label)
    arr, axes, origin = stored(truth, "LPS")
    as_before = vkvol.Volume(arr, spacing=SPACING, origin=FRAME_TO_RAS["LPS"] @ origin)
    assert np.abs(image(as_before) - expected).max() > 0.1
    mirrored = vkvol.Volume(reference.data[:, :, ::-1], spacing=reference.spacing, origin=reference.origin)
    assert np.abs(image(mirrored) - expected).max() > 0.1


# NRRD spec, section 4: every space name (and its -time form, 4D vectors whose time part is 0)
# -> the sign taking its coordinates to vkvol's world and the recorded axis code of diag(+1).
NRRD_SPACES = [("right-anterior-superior", (1, 1, 1), "RAS"), ("RAS", (1, 1, 1), "RAS"),
               ("left-anterior-superior", (-1, 1, 1), "LAS"), ("LAS", (-1, 1, 1), "LAS"),
               ("left-posterior-superior", (-1, -1, 1), "LPS"), ("LPS", (-1, -1, 1), "LPS"),
               ("scanner-xyz", (1, 1, 1), None), ("3D-right-handed", (1, 1, 1), None),
               ("3D-left-handed", (1, 1, -1), None)]


@pytest.mark.parametrize("timed", [False, True], ids=["3d", "time"])
@pytest.mark.parametrize("space,sign,code", NRRD_SPACES, ids=[s for s, _, _ in NRRD_SPACES])
def test_every_nrrd_space_is_honoured(tmp_path, space, sign, code, timed):
    """A ramp with directions diag(0.5, 0.75, 2) and origin (1, 2, 3) in ``space``: every voxel lands
    at sign * (its position in the file's frame); patient spaces record ``code -> RAS``, the others
    keep their axes (3D-left-handed with z negated, so nothing is mirrored)."""
    nrrd = pytest.importorskip("nrrd")
    data = np.arange(4 * 5 * 6, dtype=np.int16).reshape(4, 5, 6)
    axes, origin = np.diag([0.5, 0.75, 2.0]), np.array([1.0, 2.0, 3.0])
    name = space + ("T" if len(space) == 3 else "-time") if timed else space
    directions = np.hstack([axes.T, np.zeros((3, 1))]) if timed else axes.T
    header = {"space": name, "space directions": directions,
              "space origin": np.append(origin, 7.0) if timed else origin}
    nrrd.write(str(tmp_path / "s.nrrd"), data, header, index_order="C")
    vol = load(tmp_path / "s.nrrd")
    k, j, i = np.meshgrid(*[np.arange(n) for n in data.shape], indexing="ij")
    world = (origin + np.stack([i, j, k], axis=-1).reshape(-1, 3) @ axes.T) * np.asarray(sign)
    index = np.rint(vol.world_to_index(world)).astype(int)
    assert np.all(index >= 0) and np.all(index < np.asarray(vol.dims)), "voxels land outside the grid"
    np.testing.assert_allclose(vol.index_to_world(index), world, atol=1e-9)
    np.testing.assert_array_equal(vol.data[index[:, 2], index[:, 1], index[:, 0]], data.reshape(-1))
    assert vol.orientation.space == name and vol.orientation.file_axes == code


def test_nrrd_without_space_keeps_axes_and_bad_space_is_refused(tmp_path):
    """No ``space`` field: directions are used as given and no frame is recorded. An unknown space
    name, and a -time space whose directions step in time, are VkvolErrors naming the file."""
    nrrd = pytest.importorskip("nrrd")
    data = np.arange(24, dtype=np.uint8).reshape(2, 3, 4)
    nrrd.write(str(tmp_path / "plain.nrrd"), data, {"space dimension": 3, "space directions": np.eye(3),
                                                   "space origin": np.array([5.0, 6, 7])}, index_order="C")
    vol = load(tmp_path / "plain.nrrd")
    assert vol.origin == (5.0, 6.0, 7.0) and vol.orientation is None
    np.testing.assert_array_equal(vol.data, data)
    plain = (tmp_path / "plain.nrrd").read_bytes()
    (tmp_path / "odd.nrrd").write_bytes(plain.replace(b"space dimension: 3", b"space: posterior-up"))
    with pytest.raises(VkvolError, match=r"odd\.nrrd: space 'posterior-up' is not a NRRD space"):
        load(tmp_path / "odd.nrrd")
    stepping = np.eye(3, 4) + np.eye(3, 4, 1)  # the third axis also steps one unit in time
    nrrd.write(str(tmp_path / "t.nrrd"), data, {"space": "LPST", "space directions": stepping,
                                               "space origin": np.zeros(4)}, index_order="C")
    with pytest.raises(VkvolError, match=r"t\.nrrd: .*step in time"):
        load(tmp_path / "t.nrrd")


def test_describe_and_info_print_the_frame(tmp_path, capsys):
    """describe() of the LPS NRRD head names dims, spacing, the RAS world origin and ``LPS -> RAS``;
    ``vkvol info FILE`` prints the same lines; a damaged file raises VkvolError before anything is
    printed (the CLI edge turns it into one line and exit 2)."""
    head = phantom_head()
    path = write_nrrd(tmp_path, head, "left-posterior-superior", "LPS")
    text = describe(path)
    assert "dims:         21 x 32 x 32 voxels (x, y, z)" in text
    assert "spacing:      0.9 x 1.1 x 1.3" in text
    assert "world origin: (-12.5, 20.25, -7)" in text
    assert "axes:         LPS -> RAS" in text and "file space left-posterior-superior" in text
    assert describe(load(path)) == text
    assert "axes:         as given" in describe(vkvol.phantom("sphere", 8))
    from vkvol.cli.commands import info_command
    (tmp_path / "bad.nrrd").write_bytes(b"NRRD0004\ntype: uint8\n")
    with pytest.raises(VkvolError, match="bad.nrrd"):
        info_command(argparse.Namespace(volume_file=str(tmp_path / "bad.nrrd"), validate=False))
    assert capsys.readouterr().out == ""


def test_cli_info_file(tmp_path, capsys):
    """``vkvol info FILE`` ends with the file's description; a missing file: one line, exit 2."""
    from vkvol.cli.main import main
    path = write_nrrd(tmp_path, phantom_head(), "left-posterior-superior", "LPS")
    assert main(["info", str(path)]) == 0
    assert "  axes:         LPS -> RAS" in capsys.readouterr().out
    assert main(["info", str(tmp_path / "missing.nrrd")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "missing.nrrd: no such file or folder" in err
