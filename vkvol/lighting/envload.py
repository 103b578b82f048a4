"""Environments from files: a folder of six faces, a cross, a lat-long image, or a built-in
name (:func:`load_environment`); the cube layout and the conversions are :mod:`vkvol.lighting.envmap`'s."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..errors import VkvolError
from ..util.imageio import read_image
from .envmap import (BUILTINS, FACE_NAMES, CubeMap, as_rgb, builtin_environment, check_size, cross_to_cube,
                     downsample, face_directions, latlong_to_cube)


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
        face = as_rgb(read_image(matches[0]), f"face {matches[0]}")
        if face.shape[0] != face.shape[1]:
            raise VkvolError(f"cube face {matches[0]} is {face.shape[1]}x{face.shape[0]}; faces must be square")
        if faces and face.shape != faces[0].shape:
            raise VkvolError(f"cube face {matches[0]} is {face.shape[1]}x{face.shape[0]} but "
                             f"px is {faces[0].shape[1]}x{faces[0].shape[0]}; all faces must be the same size")
        faces.append(face)
    return CubeMap(np.stack(faces))


def _resize(cube: CubeMap, size: int) -> CubeMap:
    """Box-halve while at least twice too large (no aliasing), then bilinear to the exact size."""
    while cube.size >= 2 * size and cube.size % 2 == 0:
        cube = downsample(cube)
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
    size = check_size(size)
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
