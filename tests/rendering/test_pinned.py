"""Closed forms for what the reference comparisons leave unpinned (issue 12, item 13): opacity
correction at steps that are not powers of two, off-axis Blinn and Phong highlights, the
environment's blur, rotation, emission and default up, and the perspective field of view.

Every expected value here is built in this file from numpy and the formula in the docstring, not
from vkvol.rendering.reference, vkvol.lighting.envmap or vkvol.util.math3d, which share camera, TF, light and cube-map code
with the renderer. tools/mutate.py checks that these tests fail for plausible one-line shader bugs.
Validation layer on.
"""

from __future__ import annotations

import numpy as np
import pytest

import vkvol
from vkvol.lighting.envmap import CubeMap
from vkvol.scene.objects import Camera, Iso, Light, Shading
from vkvol.scene.settings import Environment
from vkvol.classify.transfer import TransferFunction

GREY = TransferFunction.preset("grayscale")
EMPTY = TransferFunction.from_points([(0, 0, 0, 0), (1, 0, 0, 0)], [(0, 0), (1, 0)])


def _unit(v) -> np.ndarray:
    v = np.asarray(v, np.float64)
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def _plane(renderer, normal, toward_eye, *, color=(0.8, 0.5, 0.2), size=(5, 5), **options):
    """An opaque iso plane through the centre of a 24^3 linear ramp f = -<normal, x> (so the
    renderer's normal -grad f / |grad f| is ``normal`` exactly: trilinear interpolation and every
    difference scheme reproduce a linear field), seen orthographically from ``toward_eye`` (the
    unit v, from the plane to the eye). Every pixel sees the same n, v and l."""
    n = _unit(normal)
    z, y, x = np.mgrid[0:24, 0:24, 0:24].astype(np.float64)
    vol = vkvol.Volume((-(n[0] * x + n[1] * y + n[2] * z)).astype(np.float32))
    c = vol.center
    v = _unit(toward_eye)
    up = (0.0, 1.0, 0.0) if abs(v[1]) < 0.9 else (1.0, 0.0, 0.0)
    cam = Camera(position=tuple(c + 60 * v), target=tuple(c), up=up, ortho_height=3.0)
    res = renderer.render(vol, cam, GREY, size=size, mode="iso", iso=[Iso(float(-(n @ c)), color=color)],
                          gradient="central", jitter=False, **options)
    renderer.release(vol)
    return res


# --- opacity correction -------------------------------------------------------------------------

@pytest.mark.parametrize("step", [0.3, 0.7, 0.37, 1.3, 1.7])
@pytest.mark.parametrize("a", [0.1, 0.35])
def test_slab_alpha_counts_the_samples_at_any_step(renderer, a, step):
    """A 15-voxel slab (16 voxel centres along z) of constant TF opacity a per voxel length, seen
    head-on orthographically without jitter: the ray takes the samples t_near + (k + 1/2) step
    that lie inside the box, n = floor(15 / step - 1/2) + 1 of them, each of opacity
    1 - (1 - a)^step, so alpha = 1 - (1 - a)^(n step) (and white RGB, premultiplied, the same),
    to 1e-5. None of these steps is 2^-k, so the shader's pow() branch runs (step 0.3: 50
    samples, 0.7941 for a = 0.1; pow(t, 1/step) would give 0.99999994)."""
    length = 15
    n = int(np.floor(length / step - 0.5)) + 1
    # the count must not hang on float rounding: the last sample is clear of the far face
    assert length - (n - 0.5) * step > 1e-3 and (n + 0.5) * step - length > 1e-3
    vol = vkvol.Volume(np.full((length + 1, 6, 6), 0.5, np.float32))
    c = vol.center
    cam = Camera(position=(c[0], c[1], 100.0), target=(c[0], c[1], 0.0), up=(0, 1, 0), ortho_height=2.0)
    tf = TransferFunction.from_points([(0, 1, 1, 1), (1, 1, 1, 1)], [(0, a), (1, a)])
    res = renderer.render(vol, cam, tf, size=(4, 4), step=step, gradient="none", jitter=False, ert=1.0,
                          value_range=(0, 1))
    expected = 1.0 - (1.0 - a) ** (n * step)
    np.testing.assert_allclose(res.rgba[..., 3], expected, atol=1e-5)
    np.testing.assert_allclose(res.rgba[..., :3], expected, atol=1e-5)


@pytest.mark.parametrize("ert", [0.5, 0.9])
def test_early_termination_stops_at_the_first_sample_past_the_threshold(renderer, ert):
    """The same slab (a = 0.1, step 0.3, 50 samples, 0.7941 without termination) with early
    termination at ert: the march stops after the first sample k at which 1 - (1 - a)^(k step)
    reaches ert, so alpha = 1 - (1 - a)^(k step) with k = ceil(ln(1 - ert) / (step ln(1 - a)))
    (22 samples and 0.5006 for ert 0.5; 0.9 is never reached: 0.7941), to 1e-5; the counters
    (a counting variant) show k samples on each of the 16 rays."""
    a, step, n = 0.1, 0.3, 50
    k = min(int(np.ceil(np.log(1 - ert) / (step * np.log(1 - a)))), n)
    vol = vkvol.Volume(np.full((16, 6, 6), 0.5, np.float32))
    c = vol.center
    cam = Camera(position=(c[0], c[1], 100.0), target=(c[0], c[1], 0.0), up=(0, 1, 0), ortho_height=2.0)
    tf = TransferFunction.from_points([(0, 1, 1, 1), (1, 1, 1, 1)], [(0, a), (1, a)])
    res = renderer.render(vol, cam, tf, size=(4, 4), step=step, gradient="none", jitter=False, ert=ert,
                          value_range=(0, 1), count=True)
    np.testing.assert_allclose(res.rgba[..., 3], 1.0 - (1.0 - a) ** (k * step), atol=1e-5)
    assert res.counters["rays"] == 16 and res.counters["samples"] == 16 * k, res.counters


# --- Blinn and Phong off-axis --------------------------------------------------------------------

def _tangent_dir(n, theta, phi):
    """The unit vector at angle theta (degrees) from n, azimuth phi about it."""
    t1 = _unit(np.cross(n, [1.0, 0.0, 0.0]))
    t2 = np.cross(n, t1)
    th, ph = np.radians(theta), np.radians(phi)
    return np.cos(th) * n + np.sin(th) * (np.cos(ph) * t1 + np.sin(ph) * t2)


PLANE_N = _unit([0.3, -0.5, 0.8])
# (v from the normal: theta, phi; l: theta, phi; shininess). Blinn's spec for these:
# 0.941, 0.961, 0.168 (with h from n + l instead: 0.681, 0.520, 0.885); Phong's: 0.783, 0.852,
# 1.1e-4 (with r = <n,l> n - l: 1e-10, 6e-4, 0).
OFF_AXIS = [(35, 0, 25, 180, 16.0), (50, 20, 40, 200, 10.5), (60, 0, 20, 60, 8.0)]


@pytest.mark.parametrize("model", ["blinn", "phong"])
@pytest.mark.parametrize("geometry", OFF_AXIS, ids=["16", "10.5", "8"])
def test_off_axis_specular_matches_closed_form(renderer, model, geometry):
    """A plane of known normal n, the eye along v and a directional world light along l, neither
    on the normal: I = ka M Ia + kd M max(<n,l>, 0) + ks spec with spec = max(<h,n>, 0)^s,
    h = (v + l) / |v + l| (Blinn) or max(<r,v>, 0)^s, r = 2 <n,l> n - l (Phong); ka 0.1, kd 0.6,
    ks 0.5, M = (0.8, 0.5, 0.2), white light and ambient, to 1e-4 in every pixel. The shininess
    16 and 8 take the integer squaring path, 10.5 pow()."""
    tv, pv, tl, pl, s = geometry
    n = PLANE_N
    v, l = _tangent_dir(n, tv, pv), _tangent_dir(n, tl, pl)
    m = np.array([0.8, 0.5, 0.2])
    sh = Shading(ka=0.1, kd=0.6, ks=0.5, shininess=s, specular=model, two_sided=False)
    res = _plane(renderer, n, v, color=tuple(m), lights=[Light("directional", vector=tuple(l))], shading=sh)
    ndl = n @ l
    if model == "blinn":
        spec = max(_unit(v + l) @ n, 0.0) ** s
    else:
        spec = max((2 * ndl * n - l) @ v, 0.0) ** s
    expected = 0.1 * m + 0.6 * m * max(ndl, 0.0) + 0.5 * spec
    np.testing.assert_allclose(res.rgba[..., :3], np.broadcast_to(expected, (5, 5, 3)), atol=1e-4)
    np.testing.assert_allclose(res.rgba[..., 3], 1.0, atol=1e-6)


# --- environment ---------------------------------------------------------------------------------

# The Vulkan cube-face table (spec, "Cube Map Face Selection"): per layer +X, -X, +Y, -Y, +Z, -Z
# the major axis and the axes that sc and tc read; a texel (row i, column j) of an n x n face
# lies at sc = 2 (j + 1/2) / n - 1, tc = 2 (i + 1/2) / n - 1.
_FACES = np.array([
    [[1, 0, 0], [0, 0, -1], [0, -1, 0]],
    [[-1, 0, 0], [0, 0, 1], [0, -1, 0]],
    [[0, 1, 0], [1, 0, 0], [0, 0, 1]],
    [[0, -1, 0], [1, 0, 0], [0, 0, -1]],
    [[0, 0, 1], [1, 0, 0], [0, -1, 0]],
    [[0, 0, -1], [-1, 0, 0], [0, -1, 0]],
], np.float64)


def _face_point(face, row, col, n):
    """The unit direction through continuous texel coordinates (row, col) of an n x n face."""
    major, s_axis, t_axis = _FACES[face]
    sc, tc = 2 * (col + 0.5) / n - 1, 2 * (row + 0.5) / n - 1
    return _unit(major + sc * s_axis + tc * t_axis)


def _texel_dirs(n):
    """(6, n, n, 3) unit directions through every texel centre."""
    rows, cols = np.meshgrid(np.arange(n), np.arange(n), indexing="ij")
    return np.stack([_face_point(f, rows[..., None], cols[..., None], n) for f in range(6)])


def _hemisphere(axis, n=16):
    """L = 1 where <w, axis> > 0 (texel centres; for an axis-aligned axis and even n the
    boundary falls on texel edges), 0 elsewhere."""
    return CubeMap(((_texel_dirs(n) @ np.asarray(axis, float)) > 0)[..., None] * np.ones(3))


def _rot_z(degrees):
    t = np.radians(degrees)
    return np.array([[np.cos(t), -np.sin(t), 0.0], [np.sin(t), np.cos(t), 0.0], [0.0, 0.0, 1.0]])


# Environment space has +y up. With the default world up +z, environment (x, y, z) lies along
# world (x, -z, y) (the quarter turn about x that takes +y to +z); Environment.rotate = theta then
# shows the map turned by ROTATE_SENSE * theta about world up (right-handed), i.e. a feature at
# environment +x moves from world +x to world -y for theta = 90. (That is the sense world_to_env
# implements: lookups are turned by +theta, so the picture turns by -theta.)
ENV_TO_WORLD_Z_UP = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])
ROTATE_SENSE = -1.0


def _env_to_world(rotate):
    return _rot_z(ROTATE_SENSE * rotate) @ ENV_TO_WORLD_Z_UP


AXES = [(1, 0, 0), (-1, 0, 0), (0, 1, 0), (0, -1, 0), (0, 0, 1), (0, 0, -1)]


@pytest.mark.parametrize("rotate", [0.0, 90.0, -90.0])
def test_default_up_is_z_and_rotate_turns_the_background(renderer, rotate):
    """A cube with three coloured caps (red around environment +x, green around +y, blue around
    +z; black elsewhere) as background, default up: looking along each world axis through an
    empty volume the centre pixel shows the cap whose environment axis lands on that world axis
    under ENV_TO_WORLD_Z_UP and the rotation (green always up, at world +z; red at world +x for
    0 degrees, at -y for 90, at +y for -90), the exact texel colour (1e-5), black along the
    other three axes."""
    d = _texel_dirs(16)
    cube = CubeMap(np.stack([d[..., 0] > 0.9, d[..., 1] > 0.9, d[..., 2] > 0.9], axis=-1).astype(np.float32))
    env = Environment(cube, rotate=rotate, background=True)  # up: the default
    vol = vkvol.Volume(np.zeros((4, 4, 4), np.float32))
    c = vol.center
    to_world = _env_to_world(rotate)
    for axis in AXES:
        up = (0.0, 1.0, 0.0) if axis[1] == 0 else (0.0, 0.0, 1.0)
        cam = Camera(position=tuple(c), target=tuple(c + np.asarray(axis, float)), up=up, fov=5.0)
        rgb = renderer.render(vol, cam, EMPTY, size=(3, 3), gradient="central", env=env, value_range=(0, 1),
                              lights=[]).rgba[1, 1, :3]
        expected = np.array([(to_world[:, k] @ axis) > 0.9 for k in range(3)], float)
        np.testing.assert_allclose(rgb, expected, atol=1e-5, err_msg=f"world axis {axis}")
    renderer.release(vol)


@pytest.mark.parametrize("rotate", [0.0, 90.0, 180.0])
def test_rotate_moves_the_lit_side_of_a_sphere(renderer, rotate):
    """A sphere lit by an environment bright (L = 1) over the hemisphere around environment +x
    only, default up, kd = 1, ks = 0, white, seen from world +z (orthographic): the irradiance of
    a hemisphere of axis a at normal n is E = pi (1 + <n, a>) / 2 (exact for the order-2 SH
    irradiance: the hemisphere has no l = 2 part and A_l = 0 for odd l > 1), so every pixel whose
    analytic sphere normal has n_z > 0.3 shows (1 + <n, a_w>) / 2 with a_w = the rotated world
    image of environment +x (+x, -y, -x for 0, 90, 180 degrees), to 5e-3."""
    size, radius = 32, 11.0
    z, y, x = np.mgrid[0:size, 0:size, 0:size].astype(np.float64)
    c0 = (size - 1) / 2
    vol = vkvol.Volume((radius - np.sqrt((x - c0) ** 2 + (y - c0) ** 2 + (z - c0) ** 2)).astype(np.float32))
    env = Environment(_hemisphere((1, 0, 0)), rotate=rotate)
    cam = Camera(position=(c0, c0, 100.0), target=(c0, c0, c0), up=(0, 1, 0), ortho_height=26.0)
    res = renderer.render(vol, cam, GREY, size=(26, 26), mode="iso", iso=[Iso(0.0, color=(1, 1, 1))],
                          gradient="central", jitter=False, lights=[], env=env, step=0.25,
                          shading=Shading(ka=0.0, kd=1.0, ks=0.0, two_sided=False))
    renderer.release(vol)
    # pixel (row i, col j) centre: x = c0 - 13 + j + 1/2, y = c0 + 13 - i - 1/2
    px = np.arange(26) + 0.5 - 13.0
    dx, dy = np.meshgrid(px, -px)
    r2 = (dx ** 2 + dy ** 2) / radius ** 2
    nz = np.sqrt(np.clip(1 - r2, 0, None))
    normals = np.stack([dx / radius, dy / radius, nz], axis=-1)
    a_w = _env_to_world(rotate)[:, 0]
    expected = (1 + normals @ a_w) / 2
    inside = nz > 0.3
    assert inside.sum() > 300
    got = res.rgba[..., :3]
    np.testing.assert_allclose(got[inside], np.repeat(expected[inside][:, None], 3, axis=1), atol=5e-3)


def _box_mips(faces):
    """Every 2x2 box-averaged level of (6, n, n, 3) faces, down to 1x1."""
    mips = [np.asarray(faces, np.float64)]
    while mips[-1].shape[1] > 1:
        f = mips[-1]
        m = f.shape[1] // 2
        mips.append(f.reshape(6, m, 2, m, 2, 3).mean(axis=(2, 4)))
    return mips


def _bilinear(face_img, row, col):
    """Bilinear value of one face at continuous texel coordinates (centres at integers); the
    caller keeps the four taps inside the face."""
    r0, c0 = int(np.floor(row)), int(np.floor(col))
    fr, fc = row - r0, col - c0
    top = face_img[r0, c0] * (1 - fc) + face_img[r0, c0 + 1] * fc
    bottom = face_img[r0 + 1, c0] * (1 - fc) + face_img[r0 + 1, c0 + 1] * fc
    return top * (1 - fr) + bottom * fr


RANDOM_CUBE = CubeMap(np.random.default_rng(12).uniform(0.0, 1.0, (6, 16, 16, 3)).astype(np.float32))


@pytest.mark.parametrize("level", [0, 1, 2, 3, 4, 1.5])
def test_blur_picks_the_box_filtered_mip(renderer, level):
    """A mirror (kd = 0, ks = 1, lights off) seen head-on reflects r = n. A 16^2 cube of random
    texels has 5 box-filtered mip levels; blur b reads level b (5 - 1). With n through the centre
    of texel (row, col) of face +X at that level (away from the face edges), the pixel shows that
    texel of the numpy 2x2-box mip chain, to 1e-4; blur 0.375 (level 1.5) shows the mean of
    level 1's texel and level 2's bilinear value there."""
    mips = _box_mips(RANDOM_CUBE.faces)
    face = 0
    if level == 1.5:
        row = col = 4  # a level-1 texel centre; on level 2 (4x4) it lies at 1.75
        expected = 0.5 * mips[1][face, row, col] + 0.5 * _bilinear(mips[2][face], 1.75, 1.75)
        normal = _face_point(face, row, col, 8)
    else:
        n = 16 >> level
        row, col = min(n // 2, n - 1), max(n // 2 - 1, 0)  # an interior texel, off-centre
        expected = mips[level][face, row, col]
        normal = _face_point(face, row, col, n)
    env = Environment(RANDOM_CUBE, up=(0.0, 1.0, 0.0), blur=level / 4)  # world = environment
    res = _plane(renderer, normal, normal, color=(1, 1, 1), lights=[], env=env,
                 shading=Shading(ka=0.0, kd=0.0, ks=1.0, two_sided=False))
    np.testing.assert_allclose(res.rgba[..., :3], np.broadcast_to(expected, (5, 5, 3)), atol=1e-4)


@pytest.mark.parametrize("emission", [False, True])
def test_emission_adds_the_terms_without_the_tf_colour(renderer, emission):
    """Environment light at intensity 0.8, bright (L = 1) over the world +x hemisphere, on a
    plane of normal n (<n, +x> = 0.6) seen head-on, lights off, kd 0.7, ks 0.2: the diffuse
    term is kd E(n) / pi = kd (1 + <n, x>) / 2 and the mirror term ks L(n) = ks, so the pixel
    shows 0.8 (kd M E/pi + ks) for a TF colour M, and with emission 0.8 (kd E/pi + ks) for every
    M (two colours give the same image), to 1e-3."""
    n = _unit([0.6, 0.48, 0.64])
    env = Environment(_hemisphere((1, 0, 0)), up=(0.0, 1.0, 0.0), intensity=0.8, emission=emission)
    sh = Shading(ka=0.3, kd=0.7, ks=0.2, two_sided=False)  # ka reaches lights only: none here
    e_over_pi = (1 + n[0]) / 2
    for m in (np.array([0.6, 0.4, 0.2]), np.array([0.1, 0.9, 0.5])):
        res = _plane(renderer, n, n, color=tuple(m), lights=[], env=env, shading=sh)
        diffuse = 1.0 if emission else m
        expected = 0.8 * (0.7 * diffuse * e_over_pi + 0.2)
        np.testing.assert_allclose(res.rgba[..., :3], np.broadcast_to(expected, (5, 5, 3)), atol=1e-3)


# --- perspective ---------------------------------------------------------------------------------

def test_perspective_pixels_follow_a_pinhole(renderer):
    """A 48x36 perspective image (fov 35 degrees vertical, aspect from the size) of the iso plane
    z = 9.3 of a ramp f = z in a 32 x 24 x 16 box, the camera off-centre and tilted. A pinhole
    built here (forward = target - eye, right = forward x up, up' = right x forward, pixel centre
    ndc (2 (j + 1/2) / w - 1, 1 - 2 (i + 1/2) / h), ray forward + ndc_x tan(fov/2) (w/h) right +
    ndc_y tan(fov/2) up') meets the plane at P: pixels whose P lies more than 0.5 inside the
    box's x, y range are hit (alpha 1) and their position AOV equals P to 1e-4 world units (a
    pixel is ~0.7 there); pixels whose P lies more than 0.5 outside are empty."""
    z0, (nx, ny, nz) = 9.3, (32, 24, 16)
    data = np.broadcast_to(np.arange(nz, dtype=np.float32)[:, None, None], (nz, ny, nx))
    vol = vkvol.Volume(np.ascontiguousarray(data))
    eye = np.array([19.0, 8.0, 55.0])
    target = np.array([13.0, 12.5, z0])
    w, h, fov = 48, 36, 35.0
    cam = Camera(position=tuple(eye), target=tuple(target), up=(0.0, 1.0, 0.0), fov=fov)
    res = renderer.render(vol, cam, GREY, size=(w, h), mode="iso", iso=[Iso(z0, color=(1, 1, 1))],
                          gradient="central", jitter=False, lights=[], aov=True, step=0.25)
    renderer.release(vol)

    fwd = _unit(target - eye)
    right = _unit(np.cross(fwd, [0.0, 1.0, 0.0]))
    up = np.cross(right, fwd)
    half = np.tan(np.radians(fov) / 2)
    cols, rows = np.meshgrid(np.arange(w), np.arange(h))
    ndc_x = 2 * (cols + 0.5) / w - 1
    ndc_y = 1 - 2 * (rows + 0.5) / h
    d = fwd + (ndc_x * half * w / h)[..., None] * right + (ndc_y * half)[..., None] * up
    p = eye + ((z0 - eye[2]) / d[..., 2])[..., None] * d
    inset = np.minimum.reduce([p[..., 0], nx - 1 - p[..., 0], p[..., 1], ny - 1 - p[..., 1]])
    hit, miss = inset > 0.5, inset < -0.5
    assert hit.sum() > 500 and miss.sum() > 100, "the box's edges must cross the image"
    alpha = res.rgba[..., 3]
    np.testing.assert_allclose(alpha[hit], 1.0, atol=1e-6)
    assert np.all(alpha[miss] == 0.0)
    np.testing.assert_allclose(res.aov["P"][hit], p[hit], atol=1e-4)
