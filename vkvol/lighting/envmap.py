"""Cube maps for environment lighting: the Vulkan cube layout, lat-long <-> cube, crosses, the
built-in environments, reflection mips (numpy). Files are read by :mod:`vkvol.lighting.envload`,
irradiance is made by :mod:`vkvol.lighting.irradiance`.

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
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import VkvolError

FACE_NAMES = ("px", "nx", "py", "ny", "pz", "nz")
BUILTINS = ("sky", "studio", "white")

# Per face (Vulkan layer order): the major axis, the axis sc reads, the axis tc reads. The direction of
# face coordinates (sc, tc) in [-1, 1] is major + sc * s_axis + tc * t_axis (the table above, inverted).
FACE_AXES = np.array([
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


def unit(dirs) -> np.ndarray:
    """``(..., 3)`` directions scaled to unit length, float64 (a zero vector stays zero)."""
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
    major, s_axis, t_axis = (FACE_AXES[:, k, None, None, :] for k in range(3))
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
    s_axis, t_axis = FACE_AXES[face, 1], FACE_AXES[face, 2]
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
    return np.repeat(face_solid_angles(n)[None], 6, axis=0)


def face_solid_angles(n: int, rows: slice = slice(None)) -> np.ndarray:
    """:func:`texel_solid_angles` of one face (all faces hold the same), for some rows only."""
    e = np.linspace(-1.0, 1.0, n + 1)
    start, stop, _ = rows.indices(n)
    x, y = e[None, :], e[start:stop + 1, None]
    a = np.arctan2(x * y, np.sqrt(x * x + y * y + 1.0))
    return a[1:, 1:] - a[:-1, 1:] - a[1:, :-1] + a[:-1, :-1]


def face_unit_vectors(n: int, rows: slice = slice(None)) -> np.ndarray:
    """Face-local unit vectors ``(x, y, 1) / r`` through the texel centres of some rows of a face,
    ``(rows, n, 3)`` float64: ``x`` along columns (sc), ``y`` along rows (tc). The world direction
    of face ``f`` is ``u @ FACE_AXES[f][[1, 2, 0]]`` (rows s_axis, t_axis, major)."""
    c = (np.arange(n) + 0.5) / n * 2.0 - 1.0
    x, y = np.meshgrid(c, c[rows])
    r = np.sqrt(x * x + y * y + 1.0)
    return np.stack([x / r, y / r, 1.0 / r], axis=-1)


def as_rgb(img, what: str) -> np.ndarray:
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
    d = unit(dirs)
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
    rgb = as_rgb(img, "lat-long image")
    return CubeMap(_latlong_lookup(rgb, face_directions(check_size(size))))


def cube_to_latlong(cube: CubeMap, width: int) -> np.ndarray:
    """Resample a cube onto a ``(width // 2, width, 3)`` float32 lat-long image (bilinear)."""
    width = check_size(width)
    if width < 2 or width % 2:
        raise VkvolError(f"lat-long width must be an even number >= 2, got {width}")
    return cube.sample(latlong_directions(width, width // 2))


def check_size(size) -> int:
    """A face (or image) size as an int; VkvolError unless it is a positive integer."""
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
    rgb = as_rgb(img, "cross image")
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


def downsample(cube: CubeMap) -> CubeMap:
    """The cube at half the face size, each texel the mean of 2x2 (the face size must be even)."""
    m = cube.size // 2
    return CubeMap(cube.faces.reshape(6, m, 2, m, 2, 3).mean(axis=(2, 4)))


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
    size = check_size(size)
    if name == "white":
        return CubeMap(np.ones((6, size, size, 3), dtype=np.float32))
    if name not in BUILTINS:
        raise VkvolError(f"unknown built-in environment {name!r}; choose one of {', '.join(BUILTINS)}")
    radiance = _sky_radiance if name == "sky" else _studio_radiance
    return downsample(CubeMap(radiance(face_directions(2 * size))))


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
        mips.append(downsample(mips[-1]))
    return mips


def mip_level_for_roughness(r, n_levels: int):
    """Mip level to sample for roughness ``r`` in [0, 1] (clamped): ``r * (n_levels - 1)``."""
    return np.clip(r, 0.0, 1.0) * (n_levels - 1)
