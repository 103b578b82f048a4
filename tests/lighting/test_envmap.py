"""Tests for vkvol.lighting.envmap: the Vulkan cube layout, lat-long and cross conversion, loaders, built-ins,
SH irradiance and reflection mips. Expected values come from the spec's face table written out by
hand, closed-form integrals, or plain numpy, never from the module under test."""

from pathlib import Path

import numpy as np
import pytest

from vkvol.lighting.envload import load_environment, load_faces
from vkvol.lighting.envmap import (
    BUILTINS,
    CubeMap,
    cross_to_cube,
    cube_to_latlong,
    direction_to_face_st,
    face_directions,
    latlong_directions,
    latlong_to_cube,
    mip_level_for_roughness,
    reflection_mips,
    texel_solid_angles,
)
from vkvol.lighting.irradiance import irradiance_cube, irradiance_from_sh, sh9_basis, sh9_project
from vkvol.errors import VkvolError
from vkvol.util.imageio import write_image

DATA = Path(__file__).resolve().parents[3] / "shared" / "data"
AXES = np.array([[1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1], [0, 0, -1]], float)


def _latlong_dirs(width, height):
    """Pixel-centre directions from the stated convention u = 0.5 + atan2(x, -z)/2pi, v = acos(y)/pi."""
    phi = ((np.arange(width) + 0.5) / width - 0.5) * 2 * np.pi
    theta = (np.arange(height) + 0.5) / height * np.pi
    p, t = np.meshgrid(phi, theta)
    return np.stack([np.sin(t) * np.sin(p), np.cos(t), -np.sin(t) * np.cos(p)], axis=-1)


def _table_face_st(d):
    """The Vulkan 'Cube Map Face Selection' table, transcribed literally (one direction)."""
    rx, ry, rz = d
    ax, ay, az = abs(rx), abs(ry), abs(rz)
    if ax >= ay and ax >= az:
        face, sc, tc, ma = (0, -rz, -ry, rx) if rx > 0 else (1, rz, -ry, rx)
    elif ay >= az:
        face, sc, tc, ma = (2, rx, rz, ry) if ry > 0 else (3, rx, -rz, ry)
    else:
        face, sc, tc, ma = (4, rx, -ry, rz) if rz > 0 else (5, -rx, -ry, rz)
    return face, (sc / abs(ma) + 1) / 2, (tc / abs(ma) + 1) / 2


def _rgb_cube(values):
    """CubeMap with a scalar field (6, n, n) copied into all three channels."""
    return CubeMap(np.repeat(np.asarray(values)[..., None], 3, axis=-1))


def _smooth(d):
    x, y, z = d[..., 0], d[..., 1], d[..., 2]
    return np.stack([0.5 + 0.3 * x + 0.2 * y * y, 0.4 + 0.25 * z + 0.1 * x * y,
                     0.6 - 0.2 * y + 0.15 * x * z], axis=-1)


# ---------------------------------------------------------------- cube layout


def test_face_centres_are_the_face_axes():
    """The centre texel of face k (odd n) looks exactly along face k's axis, in order +X -X +Y -Y +Z -Z."""
    d = face_directions(9)
    assert d.shape == (6, 9, 9, 3)
    np.testing.assert_allclose(d[:, 4, 4], AXES, atol=1e-15)
    np.testing.assert_allclose(np.linalg.norm(d, axis=-1), 1.0, atol=1e-15)


# Texel [row 0, col 0], [row 0, col n-1] and [row n-1, col 0] of each face point towards these cube
# corners; derived by hand from the table (s = 0 means sc = -|ma|, t = 0 means tc = -|ma|).
CORNERS = {
    0: [(1, 1, 1), (1, 1, -1), (1, -1, 1)],        # +X: sc = -rz, tc = -ry
    1: [(-1, 1, -1), (-1, 1, 1), (-1, -1, -1)],    # -X: sc = +rz, tc = -ry
    2: [(-1, 1, -1), (1, 1, -1), (-1, 1, 1)],      # +Y: sc = +rx, tc = +rz
    3: [(-1, -1, 1), (1, -1, 1), (-1, -1, -1)],    # -Y: sc = +rx, tc = -rz
    4: [(-1, 1, 1), (1, 1, 1), (-1, -1, 1)],       # +Z: sc = +rx, tc = -ry
    5: [(1, 1, -1), (-1, 1, -1), (1, -1, -1)],     # -Z: sc = -rx, tc = -ry
}


@pytest.mark.parametrize("face", range(6))
def test_face_corner_texels_follow_the_vulkan_table(face):
    """Row 0 is t near 0 and column 0 is s near 0: the corner texels of each face point into the cube
    corner the spec's table gives (signs of all three components)."""
    n = 8
    d = face_directions(n)[face]
    for texel, corner in zip([d[0, 0], d[0, n - 1], d[n - 1, 0]], CORNERS[face]):
        assert tuple(np.sign(texel).astype(int)) == corner


def test_direction_to_face_st_matches_the_literal_table():
    """For 500 random directions, face, s and t agree with the transcribed table to 1e-12."""
    rng = np.random.default_rng(7)
    dirs = rng.normal(size=(500, 3))
    face, s, t = direction_to_face_st(dirs)
    expected = np.array([_table_face_st(d) for d in dirs])
    np.testing.assert_array_equal(face, expected[:, 0].astype(int))
    np.testing.assert_allclose(s, expected[:, 1], atol=1e-12)
    np.testing.assert_allclose(t, expected[:, 2], atol=1e-12)


def test_direction_to_face_st_round_trips_texel_centres():
    """direction_to_face_st(face_directions(n)) gives face k, s = (j + 0.5)/n, t = (i + 0.5)/n (1e-12)."""
    n = 16
    face, s, t = direction_to_face_st(face_directions(n))
    k, i, j = np.meshgrid(np.arange(6), np.arange(n), np.arange(n), indexing="ij")
    np.testing.assert_array_equal(face, k)
    np.testing.assert_allclose(s, (j + 0.5) / n, atol=1e-12)
    np.testing.assert_allclose(t, (i + 0.5) / n, atol=1e-12)


def test_sample_is_bilinear_within_a_face_and_clamps_at_edges():
    """At texel centres sample returns the texel exactly; halfway between columns j and j+1 it returns
    their mean (1e-6); at a face corner it returns the corner texel (clamp to edge)."""
    n = 8
    rng = np.random.default_rng(2)
    cube = CubeMap(rng.random((6, n, n, 3), dtype=np.float32))
    np.testing.assert_array_equal(cube.sample(face_directions(n)), cube.faces)
    # +Z face: sc = +rx over |rz| = 1, so s = (x + 1)/2 and t = (1 - y)/2.
    i, j = 3, 5
    x = 2 * (j + 1.0) / n - 1
    y = 1 - 2 * (i + 0.5) / n
    mid = cube.sample(np.array([x, y, 1.0]))
    np.testing.assert_allclose(mid, (cube.faces[4, i, j] + cube.faces[4, i, j + 1]) / 2, atol=1e-6)
    corner = cube.sample(np.array([-0.999999, 0.999999, 1.0]))
    np.testing.assert_allclose(corner, cube.faces[4, 0, 0], atol=1e-6)


def test_texel_solid_angles():
    """Solid angles sum to 4 pi (1e-12); a texel at face-plane point p covers ~(2/n)^2 / |p|^3 (the
    dA cos / r^2 estimate; 1e-3 relative at n = 64) at the face centre and at a corner."""
    n = 64
    w = texel_solid_angles(n)
    assert w.shape == (6, n, n)
    assert w.sum() == pytest.approx(4 * np.pi, abs=1e-12)
    assert w[0, n // 2, n // 2] == pytest.approx((2 / n) ** 2, rel=1e-3)
    c = 1 - 1 / n   # the corner texel's centre on the face plane is (c, c, 1)
    assert w[0, 0, 0] == pytest.approx((2 / n) ** 2 / (1 + 2 * c * c) ** 1.5, rel=1e-3)


# ---------------------------------------------------------------- lat-long


def test_latlong_directions_follow_the_convention():
    """latlong_directions matches the convention computed here; row 0 is +Y, the centre -Z, 3/4 across +X."""
    w, h = 64, 32
    d = latlong_directions(w, h)
    np.testing.assert_allclose(d, _latlong_dirs(w, h), atol=1e-12)
    np.testing.assert_allclose(latlong_directions(5, 3)[1, 2], (0, 0, -1), atol=1e-15)   # u = 0.5, v = 0.5
    np.testing.assert_allclose(latlong_directions(6, 3)[1, 4], (1, 0, 0), atol=1e-15)    # u = 0.75
    np.testing.assert_allclose(d[0, :, 1], np.cos(np.pi / (2 * h)), atol=1e-15)          # top row: up


@pytest.mark.parametrize("axis, channel, selector", [
    (0, 0, lambda d: d[..., 0] > 0.9),    # red near +X
    (2, 1, lambda d: d[..., 1] > 0.9),    # green near +Y
    (5, 2, lambda d: -d[..., 2] > 0.9),   # blue near -Z
])
def test_latlong_to_cube_puts_colour_caps_on_the_right_face(axis, channel, selector):
    """A lat-long image coloured only where d.{x,y,-z} > 0.9 becomes a cube whose matching face is that
    colour (1 exactly) at its centre 2x2 texels and whose other five faces have none of it there."""
    w, h, n = 512, 256, 16
    img = np.zeros((h, w, 3), np.float32)
    img[..., channel] = selector(_latlong_dirs(w, h))
    cube = latlong_to_cube(img, n)
    centres = cube.faces[:, n // 2 - 1:n // 2 + 1, n // 2 - 1:n // 2 + 1, channel]
    np.testing.assert_array_equal(centres[axis], 1.0)
    others = np.delete(centres, axis, axis=0)
    np.testing.assert_array_equal(others, 0.0)


def test_latlong_to_cube_resamples_a_smooth_image():
    """Every cube texel of a smooth lat-long image (512x256) equals the function at the texel's
    direction within 1e-4 (bilinear error, ~2e-5 measured); RGBA input drops alpha."""
    img = _smooth(_latlong_dirs(512, 256)).astype(np.float32)
    rgba = np.concatenate([img, np.full(img.shape[:2] + (1,), 0.25, np.float32)], axis=2)
    cube = latlong_to_cube(rgba, 64)
    assert cube.faces.shape == (6, 64, 64, 3) and cube.faces.dtype == np.float32
    np.testing.assert_allclose(cube.faces, _smooth(face_directions(64)), atol=1e-4)


def test_latlong_cube_latlong_round_trip():
    """lat-long 512x256 -> cube 128 -> lat-long 256x128 of a smooth image is within 3e-3 of the function
    (~1.4e-3 measured: the cube sampler clamps within half a texel of face edges)."""
    img = _smooth(_latlong_dirs(512, 256)).astype(np.float32)
    back = cube_to_latlong(latlong_to_cube(img, 128), 256)
    assert back.shape == (128, 256, 3)
    np.testing.assert_allclose(back, _smooth(_latlong_dirs(256, 128)), atol=3e-3)


# ---------------------------------------------------------------- crosses


def _horizontal_cross(cube):
    n = cube.size
    img = np.zeros((3 * n, 4 * n, 3), np.float32)
    for face, (r, c) in {2: (0, 1), 1: (1, 0), 4: (1, 1), 0: (1, 2), 5: (1, 3), 3: (2, 1)}.items():
        img[r * n:(r + 1) * n, c * n:(c + 1) * n] = cube.faces[face]
    return img


def _vertical_cross(cube):
    n = cube.size
    img = np.zeros((4 * n, 3 * n, 3), np.float32)
    for face, (r, c) in {2: (0, 1), 1: (1, 0), 4: (1, 1), 0: (1, 2), 3: (2, 1)}.items():
        img[r * n:(r + 1) * n, c * n:(c + 1) * n] = cube.faces[face]
    img[3 * n:, n:2 * n] = cube.faces[5][::-1, ::-1]   # -Z turned 180 degrees
    return img


@pytest.mark.parametrize("build", [_horizontal_cross, _vertical_cross])
def test_cross_round_trip(build):
    """A cross assembled by hand from a random cube (layouts as documented) reads back exactly, RGBA too."""
    rng = np.random.default_rng(4)
    cube = CubeMap(rng.random((6, 8, 8, 3), dtype=np.float32))
    img = build(cube)
    np.testing.assert_array_equal(cross_to_cube(img).faces, cube.faces)
    rgba = np.concatenate([img, np.ones(img.shape[:2] + (1,), np.float32)], axis=2)
    np.testing.assert_array_equal(cross_to_cube(rgba).faces, cube.faces)


@pytest.mark.parametrize("build", [_horizontal_cross, _vertical_cross])
def test_cross_tiles_share_edges(build):
    """The layouts are true unfoldings: filling a cross with each texel's direction, every pair of
    neighbouring pixels inside tiles (across tile seams too) is less than 1.5 texel widths apart."""
    n = 16
    img = build(CubeMap(face_directions(n)))
    inside = np.linalg.norm(img, axis=-1) > 0.5
    limit = 1.5 * (np.pi / 2) / n
    for a, b, both in [(img[:, 1:], img[:, :-1], inside[:, 1:] & inside[:, :-1]),
                       (img[1:], img[:-1], inside[1:] & inside[:-1])]:
        a, b = a[both], b[both]
        cos = np.sum(a * b, axis=-1) / (np.linalg.norm(a, axis=-1) * np.linalg.norm(b, axis=-1))
        angle = np.arccos(np.clip(cos, -1, 1))
        assert angle.max() < limit


def test_cross_wrong_shape_raises():
    """A 4:3 image whose width is not a multiple of 4 and a 1:1 image are refused with their size."""
    with pytest.raises(VkvolError, match="10x8"):
        cross_to_cube(np.zeros((8, 10, 3)))
    with pytest.raises(VkvolError, match="12x12"):
        cross_to_cube(np.zeros((12, 12, 3)))


# ---------------------------------------------------------------- loaders


def _write_faces(folder, faces, ext=".exr"):
    folder.mkdir(exist_ok=True)
    for name, face in zip(("px", "nx", "py", "ny", "pz", "nz"), faces):
        rgba = np.concatenate([face, np.ones(face.shape[:2] + (1,), np.float32)], axis=2)
        write_image(folder / f"{name}{ext}", rgba)


def test_load_faces_reads_six_files_in_layer_order(tmp_path):
    """px..nz EXR files load into layers 0..5 exactly, alpha dropped."""
    faces = np.random.default_rng(5).random((6, 4, 4, 3), dtype=np.float32) * 9
    _write_faces(tmp_path / "cube", faces)
    np.testing.assert_array_equal(load_faces(tmp_path / "cube").faces, faces)


def test_load_faces_errors(tmp_path):
    """A missing face, a non-square face, faces of different sizes, a duplicate face and a missing
    folder each raise VkvolError naming the problem."""
    faces = np.zeros((6, 4, 4, 3), np.float32)
    _write_faces(tmp_path / "a", faces)
    (tmp_path / "a" / "nz.exr").unlink()
    with pytest.raises(VkvolError, match="no nz"):
        load_faces(tmp_path / "a")

    _write_faces(tmp_path / "b", faces)
    write_image(tmp_path / "b" / "py.exr", np.ones((4, 6, 4), np.float32))
    with pytest.raises(VkvolError, match="square"):
        load_faces(tmp_path / "b")

    _write_faces(tmp_path / "c", faces)
    write_image(tmp_path / "c" / "ny.exr", np.ones((8, 8, 4), np.float32))
    with pytest.raises(VkvolError, match="same size"):
        load_faces(tmp_path / "c")

    _write_faces(tmp_path / "d", faces)
    write_image(tmp_path / "d" / "px.png", np.ones((4, 4, 4), np.float32))
    with pytest.raises(VkvolError, match="several"):
        load_faces(tmp_path / "d")

    with pytest.raises(VkvolError, match="does not exist"):
        load_faces(tmp_path / "nothing")


def test_load_environment_dispatches_on_aspect(tmp_path):
    """A 2:1 file loads as lat-long (equal to latlong_to_cube), a 4:3 file as a cross (equal to its
    faces at the tile size, and to their 2x2 box average at half the size), a folder as faces."""
    img = _smooth(_latlong_dirs(64, 32)).astype(np.float32)
    rgba = np.concatenate([img, np.ones((32, 64, 1), np.float32)], axis=2)
    write_image(tmp_path / "ll.exr", rgba)
    np.testing.assert_array_equal(load_environment(str(tmp_path / "ll.exr"), 16).faces,
                                  latlong_to_cube(img, 16).faces)

    faces = np.random.default_rng(6).random((6, 8, 8, 3), dtype=np.float32)
    cross = _horizontal_cross(CubeMap(faces))
    write_image(tmp_path / "cross.exr", np.concatenate([cross, np.ones(cross.shape[:2] + (1,), np.float32)], 2))
    np.testing.assert_array_equal(load_environment(str(tmp_path / "cross.exr"), 8).faces, faces)
    box = (faces[:, 0::2, 0::2] + faces[:, 1::2, 0::2] + faces[:, 0::2, 1::2] + faces[:, 1::2, 1::2]) / 4
    np.testing.assert_allclose(load_environment(str(tmp_path / "cross.exr"), 4).faces, box, atol=1e-6)

    _write_faces(tmp_path / "cube", faces)
    np.testing.assert_array_equal(load_environment(str(tmp_path / "cube"), 8).faces, faces)


def test_load_environment_errors(tmp_path):
    """A 3:2 image raises VkvolError naming its size and aspect; an unknown name/path raises listing
    the built-ins; a lat-long with NaN raises."""
    write_image(tmp_path / "wide.exr", np.ones((20, 30, 4), np.float32))
    with pytest.raises(VkvolError, match=r"30x20 \(aspect 1.5:1\)"):
        load_environment(str(tmp_path / "wide.exr"))
    with pytest.raises(VkvolError, match="sky, studio, white"):
        load_environment(str(tmp_path / "nope.exr"))
    bad = np.ones((16, 32, 4), np.float32)
    bad[8, 16, 0] = np.nan
    write_image(tmp_path / "nan.exr", bad)
    with pytest.raises(VkvolError, match="non-finite"):
        load_environment(str(tmp_path / "nan.exr"), 16)


@pytest.fixture(scope="module")
def courtyard():
    path = DATA / "courtyard.exr"
    if not path.is_file():
        pytest.skip(f"real HDR data not present ({path}); it lives in the shared data folder beside the checkout")
    return load_environment(str(path), 128)


def test_courtyard_loads_as_finite_positive_cube(courtyard):
    """The real courtyard.exr (1024x512 lat-long) loads as a 128 cube: finite, >= 0 everywhere, > 0 in
    all but 0.1% of texels (the file holds a few values <= 0, clamped to 0), peak in the file's ~56
    range; its SH irradiance is positive everywhere and brighter from above than from below (sky)."""
    f = courtyard.faces
    assert f.shape == (6, 128, 128, 3)
    assert np.all(np.isfinite(f)) and f.min() >= 0
    assert np.mean(f > 0) > 0.999
    assert 20 < f.max() < 100
    e = irradiance_cube(courtyard, 16, method="sh")
    assert e.faces.min() > 0
    assert e.faces[2].mean() > e.faces[3].mean()


def test_sunset_sun_lands_where_the_latlong_says():
    """The brightest pixel of sunset.exr, mapped through the lat-long convention, is within 2 degrees
    of the brightest texel of its 128 cube."""
    path = DATA / "sunset.exr"
    if not path.is_file():
        pytest.skip(f"real HDR data not present ({path})")
    from vkvol.util.imageio import read_image
    img = read_image(path)
    h, w = img.shape[:2]
    row, col = np.unravel_index(np.argmax(img.sum(-1)), (h, w))
    sun = _latlong_dirs(w, h)[row, col]
    cube = latlong_to_cube(img, 128)
    k, i, j = np.unravel_index(np.argmax(cube.faces.sum(-1)), (6, 128, 128))
    assert np.degrees(np.arccos(np.clip(face_directions(128)[k, i, j] @ sun, -1, 1))) < 2.0


# ---------------------------------------------------------------- built-ins


def test_builtin_white_is_constant_one():
    """white is 1.0 in every texel and channel."""
    np.testing.assert_array_equal(load_environment("white", 8).faces, 1.0)


def test_builtin_sky():
    """sky: blue (b > r) above the horizon, brighter at the horizon than at the zenith, darker brownish
    ground (r > g > b, below the sky's brightness), and a sun 30-80x the sky around it whose brightest
    texel is at 35 +- 2 degrees elevation."""
    sky = load_environment("sky", 128)
    zenith, horizon = sky.sample(np.array([0, 1.0, 0])), sky.sample(np.array([0.3, 0.03, -1.0]))
    ground = sky.sample(np.array([0.2, -1.0, 0.3]))
    assert zenith[2] > zenith[0] and horizon.sum() > zenith.sum()
    assert ground[0] > ground[1] > ground[2] and ground.sum() < zenith.sum()
    k, i, j = np.unravel_index(np.argmax(sky.faces.sum(-1)), (6, 128, 128))
    sun = face_directions(128)[k, i, j]
    assert np.degrees(np.arcsin(sun[1])) == pytest.approx(35.0, abs=2.0)
    lum = sky.faces.sum(-1)
    near = np.arccos(np.clip(face_directions(128) @ sun, -1, 1))
    ring = lum[(near > np.radians(5)) & (near < np.radians(10))].mean()
    assert 30 < lum[k, i, j] / ring < 80


def test_builtin_studio():
    """studio: most of the sphere is the 0.05 background; the brightest radiance is 5-10; bright
    (> 1) texels cover a small but non-trivial share of the sphere and no texel exceeds 10."""
    studio = load_environment("studio", 64)
    f = studio.faces
    np.testing.assert_allclose(np.median(f), 0.05, atol=1e-6)
    assert 5 <= f.max() <= 10
    bright = f.max(-1) > 1
    share = (texel_solid_angles(64) * bright).sum() / (4 * np.pi)
    assert 0.01 < share < 0.15


@pytest.mark.parametrize("name", BUILTINS)
def test_builtin_sizes(name):
    """Every built-in honours the size argument and is finite and non-negative."""
    cube = load_environment(name, 16)
    assert cube.faces.shape == (6, 16, 16, 3)
    assert np.all(np.isfinite(cube.faces)) and cube.faces.min() >= 0


# ---------------------------------------------------------------- spherical harmonics


def test_sh_projection_of_each_basis_function():
    """Projecting L = Y_k (any of the nine, n = 32) returns the unit vector e_k within 1e-3 (solid-angle
    quadrature error, ~4e-4 measured)."""
    d = face_directions(32)
    basis = sh9_basis(d)
    for k in range(9):
        coeffs = sh9_project(_rgb_cube(basis[..., k]))
        expected = np.zeros((9, 3))
        expected[k] = 1.0
        np.testing.assert_allclose(coeffs, expected, atol=1e-3)


def test_sh_basis_is_the_standard_real_basis():
    """sh9_basis at +Y, +Z, +X and (1,1,0)/sqrt2 equals the textbook constants 0.282095, 0.488603,
    1.092548, 0.315392, 0.546274 in the documented order (1e-6)."""
    c0, c1, c2, c20, c22 = 0.282095, 0.488603, 1.092548, 0.315392, 0.546274
    np.testing.assert_allclose(sh9_basis([0, 1, 0]), [c0, c1, 0, 0, 0, 0, -c20, 0, -c22], atol=1e-6)
    np.testing.assert_allclose(sh9_basis([0, 0, 1]), [c0, 0, c1, 0, 0, 0, 2 * c20, 0, 0], atol=1e-6)
    np.testing.assert_allclose(sh9_basis([1, 0, 0]), [c0, 0, 0, c1, 0, 0, -c20, 0, c22], atol=1e-6)
    h = np.sqrt(0.5)
    np.testing.assert_allclose(sh9_basis([1, 1, 0]),
                               [c0, c1 * h, 0, c1 * h, c2 / 2, 0, -c20, 0, 0], atol=1e-6)


def test_constant_environment_irradiance_is_pi_l():
    """Constant L = 2 gives E = 2 pi at every normal of the irradiance cube (1e-3 relative; exact in
    practice because texel solid angles sum to 4 pi)."""
    e = irradiance_cube(CubeMap(np.full((6, 16, 16, 3), 2.0)), 8, method="sh")
    np.testing.assert_allclose(e.faces, 2 * np.pi, rtol=1e-3)


def test_upper_hemisphere_irradiance():
    """L = 1 for y > 0, else 0. True irradiance: E(n) = pi (1 + n.y) / 2, so E(+Y) = pi, E(-Y) = 0,
    E(horizontal) = pi/2. Its exact order-2 SH (L00 = sqrt(pi), the y-coefficient sqrt(3 pi)/2, all
    others 0) reproduces this exactly: the hemisphere has no l = 2 part and the clamped-cosine factors
    vanish for odd l >= 3, so the order-2 approximation error is 0. Checks: irradiance_from_sh on the
    analytic coefficients equals the true E to 1e-12; sh9_project of a 32 cube gives those
    coefficients within 1e-3 and E within 1e-3 of the truth (quadrature; ~5e-4 measured)."""
    normals = np.array([[0, 1, 0], [0, -1, 0], [1, 0, 0], [0, 0, -1], [0.6, 0.8, 0], [0, -0.6, 0.8]], float)
    truth = np.pi * (1 + normals[:, 1]) / 2
    analytic = np.zeros((9, 3))
    analytic[0] = np.sqrt(np.pi)
    analytic[1] = np.sqrt(3 * np.pi) / 2      # Y1-1 is the y-linear basis function
    np.testing.assert_allclose(irradiance_from_sh(analytic, normals), truth[:, None].repeat(3, 1), atol=1e-12)

    d = face_directions(32)
    coeffs = sh9_project(_rgb_cube((d[..., 1] > 0).astype(np.float32)))
    np.testing.assert_allclose(coeffs, analytic, atol=1e-3)
    np.testing.assert_allclose(irradiance_from_sh(coeffs, normals)[:, 0], truth, atol=1e-3)


def test_band_limited_environment_irradiance_checks_every_band_factor():
    """L = 0.7 + 0.5 x + 0.8 y^2 lies in bands 0..2, so order-2 SH is exact: E(n) = 0.7 pi
    + 0.5 (2 pi/3) n.x + 0.8 (pi/4)(1 + n.y^2) (from the clamped-cosine integrals). The irradiance
    cube matches within 1e-4 relative at n = 32 (~5e-5 measured)."""
    d = face_directions(32)
    x, y = d[..., 0], d[..., 1]
    e = irradiance_cube(_rgb_cube(0.7 + 0.5 * x + 0.8 * y * y), 8, method="sh").faces[..., 0]
    n = face_directions(8)
    exact = 0.7 * np.pi + 0.5 * 2 * np.pi / 3 * n[..., 0] + 0.8 * np.pi / 4 * (1 + n[..., 1] ** 2)
    np.testing.assert_allclose(e, exact, rtol=1e-4)


# ---------------------------------------------------------------- reflection mips


def test_reflection_mips_are_2x2_box_averages():
    """A 16 cube gives 5 levels (16, 8, 4, 2, 1); each is the 2x2 mean of the previous (1e-6) and the
    1x1 level is the mean of each face; levels=2 stops early."""
    rng = np.random.default_rng(8)
    cube = CubeMap(rng.random((6, 16, 16, 3), dtype=np.float32))
    mips = reflection_mips(cube)
    assert [m.size for m in mips] == [16, 8, 4, 2, 1]
    for fine, coarse in zip(mips, mips[1:]):
        f = fine.faces
        box = (f[:, 0::2, 0::2] + f[:, 1::2, 0::2] + f[:, 0::2, 1::2] + f[:, 1::2, 1::2]) / 4
        np.testing.assert_allclose(coarse.faces, box, atol=1e-6)
    np.testing.assert_allclose(mips[-1].faces[:, 0, 0], cube.faces.mean(axis=(1, 2)), atol=1e-6)
    assert len(reflection_mips(cube, 2)) == 2


def test_reflection_mips_errors():
    """A non-power-of-two face and a level count beyond the chain raise VkvolError."""
    with pytest.raises(VkvolError, match="power-of-two"):
        reflection_mips(CubeMap(np.zeros((6, 12, 12, 3))))
    with pytest.raises(VkvolError, match="1 to 5"):
        reflection_mips(CubeMap(np.zeros((6, 16, 16, 3))), 6)


def test_mip_level_for_roughness():
    """level = r (n_levels - 1), r clamped to [0, 1]."""
    assert mip_level_for_roughness(0.0, 8) == 0
    assert mip_level_for_roughness(1.0, 8) == 7
    assert mip_level_for_roughness(0.5, 8) == pytest.approx(3.5)
    assert mip_level_for_roughness(2.0, 8) == 7
    np.testing.assert_allclose(mip_level_for_roughness(np.array([0.25, -1.0]), 5), [1.0, 0.0])


def test_cubemap_validates_shape():
    """A non-(6, n, n, 3) array is refused with its shape."""
    with pytest.raises(VkvolError, match=r"\(6, 4, 5, 3\)"):
        CubeMap(np.zeros((6, 4, 5, 3)))
