"""Cube maps for environment lighting: loading, lat-long <-> cube, irradiance, reflection mips (numpy).

Environment space is right-handed with +Y up; the renderer rotates world directions into it.

Cube map layout
---------------
``CubeMap.faces`` is float32 ``(6, n, n, 3)``, linear HDR radiance, faces in the Vulkan array-layer
order +X, -X, +Y, -Y, +Z, -Z, each face indexed ``[row i, column j]``. A direction ``r`` selects its
face by the component of largest magnitude (the major axis ``ma``) and a place on it by the table of
the Vulkan specification, section "Cube Map Face Selection" (the same as OpenGL's and
EXT_texture_cube_map's; checked against that table's text and, once, against lavapipe's samplerCube
with this layout uploaded: exact at texel centres with nearest filtering, within 5e-7 with linear)::

    major axis   layer   sc    tc    ma
    +X           0       -rz   -ry   rx
    -X           1       +rz   -ry   rx
    +Y           2       +rx   +rz   ry
    -Y           3       +rx   -rz   ry
    +Z           4       +rx   -ry   rz
    -Z           5       -rx   -ry   rz

    s = (sc / |ma| + 1) / 2,   t = (tc / |ma| + 1) / 2

Column ``j`` covers ``s = (j + 0.5) / n`` and row ``i`` covers ``t = (i + 0.5) / n`` (row 0 is near
``t = 0``), which is exactly how Vulkan addresses a cube image uploaded with face k in layer k and
row 0 first. So a GPU ``samplerCube`` lookup along ``r`` returns what :meth:`CubeMap.sample` returns,
except within half a texel of a face edge: Vulkan filters seamlessly across faces, ``sample``
clamps to the edge of the face it selected. Ties between axes (edge and corner directions) resolve
in x, y, z order here; a GPU may pick the other face, which holds the same value up to filtering.

Lat-long (equirectangular) images
---------------------------------
Direction ``d`` maps to ``u = 0.5 + atan2(d.x, -d.z) / (2 pi)``, ``v = acos(d.y) / pi``, image column
``u * W`` and row ``v * H``: row 0 is +Y (the top), the image centre looks along -Z and +X lies to its
right (three quarters across). Resampling is bilinear, wrapping in u and clamping in v.

Irradiance normalization
------------------------
``E(n) = integral over the sphere of L(w) max(<n, w>, 0) dw``, so a constant environment ``L`` gives
``E = pi * L``. The renderer shades diffuse environment light as ``kd * Md * E(n) / pi``.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..errors import VkvolError
from ..util.imageio import read_image

FACE_NAMES = ("px", "nx", "py", "ny", "pz", "nz")
BUILTINS = ("sky", "studio", "white")

# Per face (Vulkan layer order): the major axis, the axis sc reads, the axis tc reads. The direction of
# face coordinates (sc, tc) in [-1, 1] is major + sc * s_axis + tc * t_axis (the table above, inverted).
_FACE_AXES = np.array([
    [[1, 0, 0], [0, 0, -1], [0, -1, 0]],    # +X: sc = -rz, tc = -ry
    [[-1, 0, 0], [0, 0, 1], [0, -1, 0]],    # -X: sc = +rz, tc = -ry
    [[0, 1, 0], [1, 0, 0], [0, 0, 1]],      # +Y: sc = +rx, tc = +rz
    [[0, -1, 0], [1, 0, 0], [0, 0, -1]],    # -Y: sc = +rx, tc = -rz
    [[0, 0, 1], [1, 0, 0], [0, -1, 0]],     # +Z: sc = +rx, tc = -ry
    [[0, 0, -1], [-1, 0, 0], [0, -1, 0]],   # -Z: sc = -rx, tc = -ry
], dtype=np.float64)

# Cross layouts: (tile row, tile column) of each face, in units of the face size.
_CROSS_TILES = {
    "horizontal": {0: (1, 2), 1: (1, 0), 2: (0, 1), 3: (2, 1), 4: (1, 1), 5: (1, 3)},
    "vertical": {0: (1, 2), 1: (1, 0), 2: (0, 1), 3: (2, 1), 4: (1, 1), 5: (3, 1)},
}


@dataclass(eq=False)
class CubeMap:
    """Six square faces of linear HDR radiance in the Vulkan layout (see the module docstring).

    Parameters
    ----------
    faces : array_like
        ``(6, n, n, 3)`` linear RGB, face order +X, -X, +Y, -Y, +Z, -Z; stored as float32.
    """

    faces: np.ndarray

    def __post_init__(self):
        faces = np.ascontiguousarray(self.faces, dtype=np.float32)
        if faces.ndim != 4 or faces.shape[0] != 6 or faces.shape[1] != faces.shape[2] or faces.shape[3] != 3 \
                or faces.shape[1] == 0:
            raise VkvolError(f"cube map faces must be a (6, n, n, 3) array, got shape {faces.shape}")
        self.faces = faces

    @property
    def size(self) -> int:
        """Face edge length in texels."""
        return self.faces.shape[1]

    def sample(self, dirs) -> np.ndarray:
        """Bilinearly sample the cube along directions (need not be unit length).

        Filtering stays within the selected face and clamps at its edges (no seamless filtering).

        Parameters
        ----------
        dirs : array_like
            ``(..., 3)`` directions in environment space.

        Returns
        -------
        numpy.ndarray
            ``(..., 3)`` float32 radiance.
        """
        face, s, t = direction_to_face_st(dirs)
        n = self.size
        x0, x1, fx = _bilinear_taps(s * n - 0.5, n, wrap=False)
        y0, y1, fy = _bilinear_taps(t * n - 0.5, n, wrap=False)
        f = self.faces
        fx, fy = fx[..., None], fy[..., None]
        top = f[face, y0, x0] * (1 - fx) + f[face, y0, x1] * fx
        bottom = f[face, y1, x0] * (1 - fx) + f[face, y1, x1] * fx
        return (top * (1 - fy) + bottom * fy).astype(np.float32)


def _bilinear_taps(coord: np.ndarray, n: int, wrap: bool):
    """Two texel indices and the weight of the second, for continuous coordinates with centres at integers."""
    base = np.floor(coord)
    frac = coord - base
    i0 = base.astype(np.int64)
    i1 = i0 + 1
    if wrap:
        return i0 % n, i1 % n, frac
    return np.clip(i0, 0, n - 1), np.clip(i1, 0, n - 1), frac


def _unit(dirs) -> np.ndarray:
    d = np.asarray(dirs, dtype=np.float64)
    if d.shape[-1:] != (3,):
        raise VkvolError(f"directions must be an array of shape (..., 3), got shape {d.shape}")
    length = np.linalg.norm(d, axis=-1, keepdims=True)
    return d / np.where(length > 0, length, 1.0)


def face_directions(n: int) -> np.ndarray:
    """Unit direction through the centre of every texel of an ``n`` x ``n`` cube.

    Returns
    -------
    numpy.ndarray
        ``(6, n, n, 3)`` float64, indexed ``[face, row i, column j]``.
    """
    c = (np.arange(n) + 0.5) / n * 2.0 - 1.0
    major, s_axis, t_axis = (_FACE_AXES[:, k, None, None, :] for k in range(3))
    d = major + c[None, None, :, None] * s_axis + c[None, :, None, None] * t_axis
    return d / np.linalg.norm(d, axis=-1, keepdims=True)


def direction_to_face_st(dirs):
    """Vulkan cube face selection: the face and the (s, t) in [0, 1] a direction lands on.

    Parameters
    ----------
    dirs : array_like
        ``(..., 3)`` directions (need not be unit length; a zero vector lands on +X at its centre).

    Returns
    -------
    face : numpy.ndarray
        ``(...)`` int64 layer index 0..5 (+X, -X, +Y, -Y, +Z, -Z).
    s, t : numpy.ndarray
        ``(...)`` float64 face coordinates, ``s`` along columns and ``t`` along rows.
    """
    d = np.asarray(dirs, dtype=np.float64)
    if d.shape[-1:] != (3,):
        raise VkvolError(f"directions must be an array of shape (..., 3), got shape {d.shape}")
    axis = np.argmax(np.abs(d), axis=-1)  # first maximum on ties: x, then y, then z
    ma = np.take_along_axis(d, axis[..., None], axis=-1)[..., 0]
    face = 2 * axis + (ma < 0)
    s_axis, t_axis = _FACE_AXES[face, 1], _FACE_AXES[face, 2]
    size = np.where(ma != 0, np.abs(ma), 1.0)
    s = (np.sum(d * s_axis, axis=-1) / size + 1.0) / 2.0
    t = (np.sum(d * t_axis, axis=-1) / size + 1.0) / 2.0
    return face, s, t


def texel_solid_angles(n: int) -> np.ndarray:
    """Exact solid angle of every texel of an ``n`` x ``n`` cube (they sum to 4 pi).

    Uses the area of the projected rectangle ``[x0, x1] x [y0, y1]`` on the face plane at distance 1:
    ``A(x1, y1) - A(x0, y1) - A(x1, y0) + A(x0, y0)`` with ``A(x, y) = atan2(x y, sqrt(x^2 + y^2 + 1))``.

    Returns
    -------
    numpy.ndarray
        ``(6, n, n)`` float64.
    """
    return np.repeat(_face_solid_angles(n)[None], 6, axis=0)


def _face_solid_angles(n: int, rows: slice = slice(None)) -> np.ndarray:
    """:func:`texel_solid_angles` of one face (all faces hold the same), for some rows only."""
    e = np.linspace(-1.0, 1.0, n + 1)
    start, stop, _ = rows.indices(n)
    x, y = e[None, :], e[start:stop + 1, None]
    a = np.arctan2(x * y, np.sqrt(x * x + y * y + 1.0))
    return a[1:, 1:] - a[:-1, 1:] - a[1:, :-1] + a[:-1, :-1]


def _face_unit_vectors(n: int, rows: slice = slice(None)) -> np.ndarray:
    """Face-local unit vectors ``(x, y, 1) / r`` through the texel centres of some rows of a face,
    ``(rows, n, 3)`` float64: ``x`` along columns (sc), ``y`` along rows (tc). The world direction
    of face ``f`` is ``u @ _FACE_AXES[f][[1, 2, 0]]`` (rows s_axis, t_axis, major)."""
    c = (np.arange(n) + 0.5) / n * 2.0 - 1.0
    x, y = np.meshgrid(c, c[rows])
    r = np.sqrt(x * x + y * y + 1.0)
    return np.stack([x / r, y / r, 1.0 / r], axis=-1)


def _as_rgb(img, what: str) -> np.ndarray:
    """(H, W, 3) float32 from a grey, grey+alpha, RGB or RGBA image; alpha is dropped."""
    arr = np.asarray(img, dtype=np.float32)
    if arr.ndim == 2:
        arr = arr[:, :, None]
    if arr.ndim != 3 or arr.shape[2] not in (1, 2, 3, 4) or arr.shape[0] == 0 or arr.shape[1] == 0:
        raise VkvolError(f"{what} must be an (H, W, 1..4) image, got shape {arr.shape}")
    if arr.shape[2] <= 2:
        return np.repeat(arr[:, :, :1], 3, axis=2)
    return arr[:, :, :3]


def _latlong_lookup(img: np.ndarray, dirs: np.ndarray) -> np.ndarray:
    h, w = img.shape[:2]
    d = _unit(dirs)
    u = 0.5 + np.arctan2(d[..., 0], -d[..., 2]) / (2.0 * np.pi)
    v = np.arccos(np.clip(d[..., 1], -1.0, 1.0)) / np.pi
    x0, x1, fx = _bilinear_taps(u * w - 0.5, w, wrap=True)
    y0, y1, fy = _bilinear_taps(v * h - 0.5, h, wrap=False)
    fx, fy = fx[..., None], fy[..., None]
    top = img[y0, x0] * (1 - fx) + img[y0, x1] * fx
    bottom = img[y1, x0] * (1 - fx) + img[y1, x1] * fx
    return (top * (1 - fy) + bottom * fy).astype(np.float32)


def latlong_directions(width: int, height: int) -> np.ndarray:
    """Unit direction through the centre of every pixel of a lat-long image (the module's convention).

    Returns
    -------
    numpy.ndarray
        ``(height, width, 3)`` float64.
    """
    phi = ((np.arange(width) + 0.5) / width - 0.5) * 2.0 * np.pi   # atan2(x, -z)
    theta = (np.arange(height) + 0.5) / height * np.pi              # acos(y)
    sin_t = np.sin(theta)[:, None]
    return np.stack(np.broadcast_arrays(sin_t * np.sin(phi), np.cos(theta)[:, None],
                                        -sin_t * np.cos(phi)), axis=-1)


def latlong_to_cube(img, size: int) -> CubeMap:
    """Resample a lat-long image onto a cube by bilinear lookup at every texel centre.

    Parameters
    ----------
    img : array_like
        ``(H, W, 3|4)`` linear image in the module's lat-long convention; alpha is dropped.
    size : int
        Face edge length of the result.
    """
    rgb = _as_rgb(img, "lat-long image")
    return CubeMap(_latlong_lookup(rgb, face_directions(_check_size(size))))


def cube_to_latlong(cube: CubeMap, width: int) -> np.ndarray:
    """Resample a cube onto a ``(width // 2, width, 3)`` float32 lat-long image (bilinear)."""
    width = _check_size(width)
    if width < 2 or width % 2:
        raise VkvolError(f"lat-long width must be an even number >= 2, got {width}")
    return cube.sample(latlong_directions(width, width // 2))


def _check_size(size) -> int:
    if isinstance(size, bool) or not isinstance(size, (int, np.integer)) or size < 1:
        raise VkvolError(f"size must be a positive integer, got {size!r}")
    return int(size)


def cross_to_cube(img) -> CubeMap:
    """Cut a cube out of a cross image; its aspect ratio selects the layout.

    Supported layouts (face tiles ``n`` x ``n``; ``.`` is unused)::

        horizontal, 4:3        vertical, 3:4
        .  +Y .  .             .  +Y .
        -X +Z +X -Z            -X +Z +X
        .  -Y .  .             .  -Y .
                               .  -Z .    (-Z stored rotated 180 degrees)

    Every tile except the vertical cross's -Z is stored exactly as the corresponding
    ``CubeMap.faces[k]`` (row 0 at the top), so neighbouring tiles share their edges; the vertical
    cross's -Z tile is that face turned upside down (rows and columns reversed).

    Parameters
    ----------
    img : array_like
        ``(H, W, 3|4)`` with ``W:H`` exactly 4:3 or 3:4 and sides divisible into whole tiles.
    """
    rgb = _as_rgb(img, "cross image")
    h, w = rgb.shape[:2]
    if 3 * w == 4 * h and w % 4 == 0:
        layout, n = "horizontal", w // 4
    elif 4 * w == 3 * h and w % 3 == 0:
        layout, n = "vertical", w // 3
    else:
        raise VkvolError(f"cross image is {w}x{h}; a horizontal cross needs 4:3 and a vertical cross 3:4 "
                         "with whole square tiles")
    faces = np.empty((6, n, n, 3), dtype=np.float32)
    for k, (row, col) in _CROSS_TILES[layout].items():
        faces[k] = rgb[row * n:(row + 1) * n, col * n:(col + 1) * n]
    if layout == "vertical":
        faces[5] = faces[5, ::-1, ::-1]
    return CubeMap(faces)


def load_faces(folder) -> CubeMap:
    """Load six face images ``px.* nx.* py.* ny.* pz.* nz.*`` from a folder.

    Each file is one ``CubeMap.faces[k]`` as stored, row 0 at the top (the module's layout). Any
    extension :func:`vkvol.util.imageio.read_image` reads is accepted; alpha is dropped.

    Raises
    ------
    VkvolError
        The folder is missing, a face is missing or present twice, or the faces are not all square and
        the same size.
    """
    folder = Path(folder)
    if not folder.is_dir():
        raise VkvolError(f"cube face folder {folder} does not exist")
    files = [p for p in folder.iterdir() if p.is_file()]
    faces = []
    for name in FACE_NAMES:
        matches = sorted(p for p in files if p.stem.lower() == name)
        if not matches:
            raise VkvolError(f"cube face folder {folder} has no {name}.* file; it needs "
                             f"{', '.join(FACE_NAMES)} (e.g. px.exr)")
        if len(matches) > 1:
            raise VkvolError(f"cube face folder {folder} has several files for face {name}: "
                             f"{', '.join(p.name for p in matches)}; keep one")
        face = _as_rgb(read_image(matches[0]), f"face {matches[0]}")
        if face.shape[0] != face.shape[1]:
            raise VkvolError(f"cube face {matches[0]} is {face.shape[1]}x{face.shape[0]}; faces must be square")
        if faces and face.shape != faces[0].shape:
            raise VkvolError(f"cube face {matches[0]} is {face.shape[1]}x{face.shape[0]} but "
                             f"px is {faces[0].shape[1]}x{faces[0].shape[0]}; all faces must be the same size")
        faces.append(face)
    return CubeMap(np.stack(faces))


def _downsample(cube: CubeMap) -> CubeMap:
    m = cube.size // 2
    return CubeMap(cube.faces.reshape(6, m, 2, m, 2, 3).mean(axis=(2, 4)))


def _resize(cube: CubeMap, size: int) -> CubeMap:
    """Box-halve while at least twice too large (no aliasing), then bilinear to the exact size."""
    while cube.size >= 2 * size and cube.size % 2 == 0:
        cube = _downsample(cube)
    if cube.size != size:
        cube = CubeMap(cube.sample(face_directions(size)))
    return cube


def load_environment(spec: str, size: int = 128) -> CubeMap:
    """Load an environment as a cube of face size ``size``.

    Parameters
    ----------
    spec : str
        A built-in name (``sky``, ``studio``, ``white``; these win over a file of the same name), a
        folder of six faces (see :func:`load_faces`), or an image file: aspect 2:1 is a lat-long map,
        4:3 or 3:4 a cross (see :func:`cross_to_cube`). Files are read with
        :func:`vkvol.util.imageio.read_image`; alpha is dropped.
    size : int
        Face edge length of the result; cube sources of another size are resampled (box-halved while
        at least twice too large, then bilinear).

    Returns
    -------
    CubeMap
        Radiance with negative values (resampling ringing in some HDR files) clamped to 0.

    Raises
    ------
    VkvolError
        Unknown name, missing path, an unsupported aspect ratio, unreadable files or non-finite pixels.
    """
    size = _check_size(size)
    if spec in BUILTINS:
        return builtin_environment(spec, size)
    path = Path(spec)
    if path.is_dir():
        cube = _resize(load_faces(path), size)
    elif path.is_file():
        img = read_image(path)
        h, w = img.shape[:2]
        if w == 2 * h:
            cube = latlong_to_cube(img, size)
        elif 3 * w == 4 * h or 4 * w == 3 * h:
            cube = _resize(cross_to_cube(img), size)
        else:
            raise VkvolError(f"environment {path} is {w}x{h} (aspect {w / h:.3g}:1); use a 2:1 lat-long map, "
                             "a 4:3 or 3:4 cross, or a folder of six faces")
    else:
        raise VkvolError(f"environment {spec!r} is neither a built-in ({', '.join(BUILTINS)}) nor an existing "
                         "file or folder")
    bad = np.count_nonzero(~np.isfinite(cube.faces))
    if bad:
        raise VkvolError(f"environment {spec} has {bad} non-finite (NaN/inf) values after resampling; "
                         "fix the image")
    return CubeMap(np.maximum(cube.faces, 0.0))


def _smoothstep(e0, e1, x):
    t = np.clip((x - e0) / (e1 - e0), 0.0, 1.0)
    return t * t * (3.0 - 2.0 * t)


def _direction(azimuth_deg: float, elevation_deg: float) -> np.ndarray:
    """Unit vector at an elevation above the horizon and an azimuth measured from -Z towards +X."""
    az, el = np.radians(azimuth_deg), np.radians(elevation_deg)
    return np.array([np.cos(el) * np.sin(az), np.sin(el), -np.cos(el) * np.cos(az)])


_SUN_DIR = _direction(135.0, 35.0)          # behind and right of a viewer facing -Z, 35 deg up
_SUN_RADIUS = np.radians(2.0)


def _sky_radiance(d: np.ndarray) -> np.ndarray:
    y = d[..., 1:2]
    zenith = np.array([0.10, 0.22, 0.60])
    horizon = np.array([0.70, 0.80, 0.95])
    sky = zenith + (horizon - zenith) * (1.0 - np.clip(y, 0.0, 1.0)) ** 4
    ground = np.array([0.13, 0.09, 0.055]) * (0.5 + 0.5 * (1.0 + np.clip(y, -1.0, 0.0)))
    above = _smoothstep(-0.01, 0.01, y)   # a soft horizon, one texel wide at size 128
    radiance = ground + (sky - ground) * above
    # The sun: ~50x the sky around it, a disc of 2 deg radius with a 0.25 deg soft rim.
    angle = np.arccos(np.clip(d @ _SUN_DIR, -1.0, 1.0))[..., None]
    disc = 1.0 - _smoothstep(_SUN_RADIUS - np.radians(0.25), _SUN_RADIUS + np.radians(0.25), angle)
    sun = np.array([1.0, 0.93, 0.80]) * 18.0
    return radiance + (sun - radiance) * disc


# Studio area lights: (centre direction, shape, angular half-extents in degrees, RGB radiance).
_STUDIO_LIGHTS = (
    (_direction(-135.0, 35.0), "rect", (18.0, 12.0), (10.0, 9.7, 9.2)),  # key: front-left, high
    (_direction(120.0, 5.0), "disc", (15.0, 15.0), (4.5, 4.8, 5.0)),    # fill: front-right, low
    (_direction(15.0, 40.0), "rect", (25.0, 5.0), (8.0, 8.0, 8.0)),     # rim: behind, a strip up high
)


def _studio_radiance(d: np.ndarray) -> np.ndarray:
    radiance = np.full(d.shape, 0.05)
    up = np.array([0.0, 1.0, 0.0])
    for centre, shape, (half_a, half_b), rgb in _STUDIO_LIGHTS:
        across = np.cross(up, centre)
        across /= np.linalg.norm(across)
        along = np.cross(centre, across)
        forward = d @ centre
        a = np.arctan2(d @ across, forward) / np.radians(half_a)
        b = np.arctan2(d @ along, forward) / np.radians(half_b)
        if shape == "disc":
            mask = 1.0 - _smoothstep(0.9, 1.1, np.hypot(a, b))
        else:
            mask = (1.0 - _smoothstep(0.9, 1.1, np.abs(a))) * (1.0 - _smoothstep(0.9, 1.1, np.abs(b)))
        mask = np.where(forward > 0, mask, 0.0)[..., None]
        radiance = radiance + (np.asarray(rgb) - radiance) * mask
    return radiance


def builtin_environment(name: str, size: int = 128) -> CubeMap:
    """A procedural HDR environment, box-filtered from 2x2 samples per texel.

    ``sky``: blue sky brightening towards the horizon, a 2-degree sun disc ~50x the surrounding sky at
    35 degrees elevation (azimuth 135 degrees from -Z towards +X), brownish ground below the horizon.
    ``studio``: dark grey 0.05 with a rectangular key light (radiance ~10), a round fill (~5) and a
    strip rim light (8). ``white``: constant 1.0.
    """
    size = _check_size(size)
    if name == "white":
        return CubeMap(np.ones((6, size, size, 3), dtype=np.float32))
    if name not in BUILTINS:
        raise VkvolError(f"unknown built-in environment {name!r}; choose one of {', '.join(BUILTINS)}")
    radiance = _sky_radiance if name == "sky" else _studio_radiance
    return _downsample(CubeMap(radiance(face_directions(2 * size))))


# Real orthonormal spherical harmonics up to l = 2, in the order
# [Y00, Y1-1 (y), Y10 (z), Y11 (x), Y2-2 (xy), Y2-1 (yz), Y20 (3z^2-1), Y21 (xz), Y22 (x^2-y^2)].
_C0 = 0.5 / np.sqrt(np.pi)
_C1 = np.sqrt(3.0 / (4.0 * np.pi))
_C2 = 0.5 * np.sqrt(15.0 / np.pi)
_C20 = 0.25 * np.sqrt(5.0 / np.pi)
_C22 = 0.25 * np.sqrt(15.0 / np.pi)
# Clamped-cosine convolution factors per band (Ramamoorthi & Hanrahan 2001).
_SH_BAND_FACTOR = np.array([np.pi] + [2.0 * np.pi / 3.0] * 3 + [np.pi / 4.0] * 5)


def sh9_basis(dirs) -> np.ndarray:
    """The nine real SH basis functions (order above) at unit directions: ``(..., 3) -> (..., 9)``."""
    d = _unit(dirs)
    x, y, z = d[..., 0], d[..., 1], d[..., 2]
    return np.stack([np.full_like(x, _C0), _C1 * y, _C1 * z, _C1 * x, _C2 * x * y, _C2 * y * z,
                     _C20 * (3.0 * z * z - 1.0), _C2 * x * z, _C22 * (x * x - y * y)], axis=-1)


def sh9_project(cube: CubeMap) -> np.ndarray:
    """Project radiance onto real SH up to order 2: ``L_k = sum L(w) Y_k(w) dw`` over texels.

    Texels are weighted by their exact solid angle (:func:`texel_solid_angles`).

    Returns
    -------
    numpy.ndarray
        ``(9, 3)`` float64 coefficients per RGB channel, in :func:`sh9_basis` order.
    """
    # The nine basis functions are polynomials of degree <= 2 in w, so the coefficients are sums
    # of the radiance's zeroth, first and second moments: no per-texel basis array (a 512 cube
    # took 0.4 s that way, now about 0.05 s).
    m0, m1, m2 = _radiance_moments(cube)
    x, y, z = 0, 1, 2
    return np.stack([_C0 * m0, _C1 * m1[:, y], _C1 * m1[:, z], _C1 * m1[:, x], _C2 * m2[:, x, y],
                     _C2 * m2[:, y, z], _C20 * (3.0 * m2[:, z, z] - m0), _C2 * m2[:, x, z],
                     _C22 * (m2[:, x, x] - m2[:, y, y])])


def _radiance_moments(cube: CubeMap):
    """``sum L_c dw``, ``sum L_c w dw`` and ``sum L_c w w^T dw`` over all texels (exact solid
    angles), float64: ``(3,)``, ``(3, 3)`` and ``(3, 3, 3)``, channel first.

    Every face shares one grid of face-local unit vectors ``u = (x, y, 1) / r`` (``w = u R`` with
    ``R`` the face's rows s_axis, t_axis, major), so the per-texel weights are made once per row
    chunk and each face is one (channel x texel) @ (texel x 10) product."""
    n = cube.size
    sums = np.zeros((6, 3, 10))
    pairs = [(0, 0), (0, 1), (0, 2), (1, 1), (1, 2), (2, 2)]
    chunk = max(1, (1 << 18) // n)  # rows per step: 2^18 texels of float64 weights, 20 MB
    for r0 in range(0, n, chunk):
        rows = slice(r0, min(n, r0 + chunk))
        u = _face_unit_vectors(n, rows)
        w = _face_solid_angles(n, rows)[..., None]
        g = np.concatenate([w, w * u] + [w * u[..., a:a + 1] * u[..., b:b + 1] for a, b in pairs], axis=-1)
        g = g.reshape(-1, 10)
        for f in range(6):
            sums[f] += cube.faces[f, rows].reshape(-1, 3).T.astype(np.float64) @ g
    m0 = sums[:, :, 0].sum(axis=0)
    m1 = np.zeros((3, 3))
    m2 = np.zeros((3, 3, 3))
    for f in range(6):
        rot = _FACE_AXES[f][[1, 2, 0]]  # local (sc, tc, major) -> world
        local2 = np.zeros((3, 3, 3))
        for k, (a, b) in enumerate(pairs):
            local2[:, a, b] = local2[:, b, a] = sums[f, :, 4 + k]
        m1 += sums[f, :, 1:4] @ rot
        m2 += rot.T @ local2 @ rot
    return m0, m1, m2


def irradiance_from_sh(coeffs, dirs) -> np.ndarray:
    """Irradiance ``E(n) = sum_k A_l(k) L_k Y_k(n)`` (Ramamoorthi-Hanrahan 2001; A = pi, 2pi/3, pi/4).

    Normalized so that a constant environment ``L`` gives ``E = pi * L`` (module docstring).

    Parameters
    ----------
    coeffs : array_like
        ``(9, 3)`` from :func:`sh9_project`.
    dirs : array_like
        ``(..., 3)`` surface normals.

    Returns
    -------
    numpy.ndarray
        ``(..., 3)`` float64; not clamped, so SH ringing can make it slightly negative.
    """
    c = np.asarray(coeffs, dtype=np.float64)
    if c.shape != (9, 3):
        raise VkvolError(f"SH coefficients must have shape (9, 3), got {c.shape}")
    return sh9_basis(dirs) @ (_SH_BAND_FACTOR[:, None] * c)


IRRADIANCE_METHODS = ("exact", "sh")
# Face size the exact convolution reduces the environment to: 6 * 32^2 = 6144 source blocks, each
# about 2.8 degrees across. Each block keeps its radiance-weighted first moment (below), so the
# block size only matters for blocks the cosine's horizon cuts through.
EXACT_SOURCE_SIZE = 32
_EXACT_ROWS = 1024  # output normals per block of the (normals x sources) cosine matrix: 25 MB


def irradiance_cube(cube: CubeMap, size: int = 32, method: str = "exact") -> CubeMap:
    """Cube of irradiance ``E(n)`` at each texel-centre normal of an ``size`` x ``size`` cube.

    Parameters
    ----------
    cube : CubeMap
        Radiance.
    size : int
        Face edge length of the result.
    method : ``exact`` or ``sh``
        ``exact``: direct cosine convolution of the environment reduced to
        :data:`EXACT_SOURCE_SIZE` texels per face (:func:`irradiance_exact`). ``sh``: the order-2
        spherical-harmonics fit (Ramamoorthi & Hanrahan 2001), clamped at 0; faster, but it rings
        around small bright sources (docs in README, "Environment lighting").
    """
    size = _check_size(size)
    if method == "exact":
        return irradiance_exact(cube, size)
    if method != "sh":
        raise VkvolError(f"irradiance method must be one of {', '.join(IRRADIANCE_METHODS)}, got {method!r}")
    e = irradiance_from_sh(sh9_project(cube), face_directions(size))
    return CubeMap(np.maximum(e, 0.0))


def _block_starts(n: int, m: int) -> np.ndarray:
    """First fine index of each of ``m`` blocks over ``n`` texels (equal blocks when m divides n)."""
    return (np.arange(m) * n) // m


def source_moments(cube: CubeMap, size: int = EXACT_SOURCE_SIZE) -> tuple[np.ndarray, np.ndarray]:
    """The environment reduced to ``size`` x ``size`` blocks per face, each a point source.

    Every block holds the first moment of its radiance, ``V_c = sum L_c(w) w dw`` over its fine
    texels (exact solid angles). For a normal ``n`` that sees the whole block above its horizon the
    block's irradiance ``sum L_c max(<n, w>, 0) dw`` is exactly ``<n, V_c>``: the clamped cosine is
    linear there. Only blocks the horizon of ``n`` cuts through are approximated. The three
    channels share one direction (that of the luminance moment) so the convolution is one matrix
    product; each channel's strength is its moment's projection on it, exact where a block's
    colour is uniform.

    Returns
    -------
    directions : numpy.ndarray
        ``(6 * size * size, 3)`` float32 unit directions.
    strengths : numpy.ndarray
        ``(6 * size * size, 3)`` float32 per-channel strengths (radiance x solid angle).
    """
    n = cube.size
    m = min(_check_size(size), n)
    starts = _block_starts(n, m)
    bounds = np.append(starts, n)
    b = n // m
    # Block rows per step, so that the (rows, n, channel, axis) product stays near 2^20 texels
    # (36 MB) even for a 4096 cube.
    step = max(1, (1 << 20) // (n * max(1, b)))
    local = np.empty((6, m, m, 3, 3), np.float64)  # [face, bi, bj, channel, local axis]
    for b0 in range(0, m, step):
        b1 = min(m, b0 + step)
        rows = slice(bounds[b0], bounds[b1])
        # In a face's own frame (sc, tc, major) the moment is sum L omega u: the same weights
        # serve all six faces.
        weights = (_face_unit_vectors(n, rows) * _face_solid_angles(n, rows)[..., None]).astype(np.float32)
        for f in range(6):
            if b * m == n:
                # Equal b x b blocks: one batched (channel x texel) @ (texel x axis) product per block.
                lr = cube.faces[f, rows].reshape(b1 - b0, b, m, b, 3).transpose(0, 2, 4, 1, 3)
                gr = weights.reshape(b1 - b0, b, m, b, 3).transpose(0, 2, 1, 3, 4)
                local[f, b0:b1] = np.matmul(lr.reshape(b1 - b0, m, 3, b * b), gr.reshape(b1 - b0, m, b * b, 3))
            else:
                prod = cube.faces[f, rows, :, :, None] * weights[:, :, None, :]  # (rows, n, channel, axis)
                prod = np.add.reduceat(prod, starts[b0:b1] - bounds[b0], axis=0, dtype=np.float64)
                local[f, b0:b1] = np.add.reduceat(prod, starts, axis=1)
    # local axes (sc, tc, major) -> world: rows s_axis, t_axis, major of the face table
    moments = np.einsum("fijca,fab->fijcb", local, _FACE_AXES[:, [1, 2, 0]])
    moments = moments.reshape(-1, 3, 3)
    lum = moments.transpose(0, 2, 1) @ _LUMINANCE                                 # (blocks, 3)
    length = np.linalg.norm(lum, axis=-1, keepdims=True)
    dark = length[:, 0] <= 0
    # A black block has no direction of its own; any unit vector does (its strengths are 0).
    direction = np.where(dark[:, None], np.array([1.0, 0.0, 0.0]), lum / np.where(dark[:, None], 1.0, length))
    strengths = np.maximum(np.einsum("bca,ba->bc", moments, direction), 0.0)
    return direction.astype(np.float32), strengths.astype(np.float32)


# Rec. 709 luminance: the direction each source block is placed in weighs the channels so.
_LUMINANCE = np.array([0.2126, 0.7152, 0.0722])


def irradiance_exact(cube: CubeMap, size: int = 32, source_size: int = EXACT_SOURCE_SIZE) -> CubeMap:
    """Irradiance by direct convolution: ``E(n) = sum over blocks max(<n, w_b>, 0) S_b``.

    The blocks are :func:`source_moments` of the environment (``source_size`` per face; a smaller
    cube is used as it is). Cost: ``6 size^2 x 6 source_size^2`` clamped dot products, done in row
    blocks of one float32 matrix product each; about 0.04 s for the defaults.

    Parameters
    ----------
    cube : CubeMap
        Radiance.
    size : int
        Face edge length of the result.
    source_size : int
        Blocks per face edge the environment is reduced to.

    Returns
    -------
    CubeMap
        ``E(n)`` at each texel-centre normal, normalized as in the module docstring (a constant
        ``L`` gives ``pi L``).
    """
    size = _check_size(size)
    directions, strengths = source_moments(cube, source_size)
    normals = face_directions(size).reshape(-1, 3).astype(np.float32)
    out = np.empty((normals.shape[0], 3), np.float32)
    for lo in range(0, normals.shape[0], _EXACT_ROWS):
        cos = normals[lo:lo + _EXACT_ROWS] @ directions.T
        np.maximum(cos, 0.0, out=cos)
        out[lo:lo + _EXACT_ROWS] = cos @ strengths
    return CubeMap(out.reshape(6, size, size, 3))


def reflection_mip_count(cube: CubeMap) -> int:
    """Levels of the full reflection mip chain of ``cube``, down to 1x1: ``log2(n) + 1``."""
    return int(cube.size).bit_length()


def reflection_mips(cube: CubeMap, levels: int | None = None) -> list[CubeMap]:
    """Mip chain for glossy reflections: level 0 is ``cube``, each next level a 2x2 box average.

    This is a box prefilter of the radiance (what ``vkCmdBlitImage`` mip generation does), not a
    GGX-convolved prefilter; pair it with :func:`mip_level_for_roughness`.

    Parameters
    ----------
    cube : CubeMap
        Face size must be a power of two.
    levels : int, optional
        Number of levels; the full chain down to 1x1 (``log2(n) + 1``) when omitted.
    """
    n = cube.size
    if n & (n - 1):
        raise VkvolError(f"reflection mips need a power-of-two cube face size, got {n}; use e.g. 128")
    full = reflection_mip_count(cube)
    if levels is None:
        levels = full
    if isinstance(levels, bool) or not isinstance(levels, (int, np.integer)) or not 1 <= levels <= full:
        raise VkvolError(f"levels must be an integer from 1 to {full} for a {n}x{n} cube, got {levels!r}")
    mips = [cube]
    for _ in range(levels - 1):
        mips.append(_downsample(mips[-1]))
    return mips


def mip_level_for_roughness(r, n_levels: int):
    """Mip level to sample for roughness ``r`` in [0, 1] (clamped): ``r * (n_levels - 1)``."""
    return np.clip(r, 0.0, 1.0) * (n_levels - 1)
