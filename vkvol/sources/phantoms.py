"""Built-in volumes: analytic phantoms with known value and gradient, and the MRI head.

Analytic phantoms are sampled on ``size^3`` voxel centres spanning ``[-1, 1]^3`` in the
phantom's own coordinates ``q``, with spacing 1 and origin 0, so world = index and
``q = -1 + 2 * world / (size - 1)``. Each carries an :class:`AnalyticField` whose ``value`` and
``gradient`` take world positions, so tests and the benchmark can compare against exact normals.
"""

from __future__ import annotations

from dataclasses import dataclass
from importlib import resources
from typing import Callable

import numpy as np

from ..classify.labels import Label, LabelTable
from ..errors import VkvolError
from .volume import Volume

ML_FM = 6.0
ML_ALPHA = 0.25


@dataclass
class AnalyticField:
    """A phantom's field in world space: ``value(p)`` and ``gradient(p)`` for ``p`` (..., 3)."""

    size: int
    q_value: Callable[[np.ndarray], np.ndarray]
    q_gradient: Callable[[np.ndarray], np.ndarray]
    iso: float  # the iso value that makes the phantom's characteristic surface

    def _to_q(self, world) -> np.ndarray:
        return -1.0 + 2.0 * np.asarray(world, dtype=np.float64) / (self.size - 1)

    def value(self, world) -> np.ndarray:
        return self.q_value(self._to_q(world))

    def gradient(self, world) -> np.ndarray:
        """World-space gradient (chain rule: dq/dworld = 2 / (size - 1))."""
        return self.q_gradient(self._to_q(world)) * (2.0 / (self.size - 1))

    def normal(self, world) -> np.ndarray:
        """The renderer's normal convention: -grad / |grad| (out of larger values)."""
        g = self.gradient(world)
        return -g / np.linalg.norm(g, axis=-1, keepdims=True)


def _sphere_value(q):
    return 1.0 - np.linalg.norm(q, axis=-1)


def _sphere_gradient(q):
    r = np.linalg.norm(q, axis=-1, keepdims=True)
    return -q / np.where(r == 0, 1.0, r)


def _ml_value(q):
    x, y, z = q[..., 0], q[..., 1], q[..., 2]
    r = np.sqrt(x * x + y * y)
    return ((1.0 - np.sin(np.pi * z / 2.0) + ML_ALPHA * (1.0 + np.cos(2 * np.pi * ML_FM * np.cos(np.pi * r / 2.0))))
            / (2.0 * (1.0 + ML_ALPHA)))


def _ml_gradient(q):
    x, y, z = q[..., 0], q[..., 1], q[..., 2]
    r = np.sqrt(x * x + y * y)
    # d/dr of alpha * cos(2 pi fM cos(pi r / 2)) = alpha * sin(2 pi fM cos(pi r/2)) * 2 pi fM * sin(pi r/2) * pi/2
    dr = ML_ALPHA * np.sin(2 * np.pi * ML_FM * np.cos(np.pi * r / 2)) * 2 * np.pi * ML_FM * np.sin(np.pi * r / 2) * np.pi / 2
    safe = np.where(r == 0, 1.0, r)
    k = 1.0 / (2.0 * (1.0 + ML_ALPHA))
    gx = k * dr * x / safe
    gy = k * dr * y / safe
    gz = k * (-np.cos(np.pi * z / 2.0) * np.pi / 2.0)
    return np.stack([gx, gy, gz], axis=-1)


TORUS_R = 0.55
TORUS_TUBE = 0.25


def _torus_value(q):
    x, y, z = q[..., 0], q[..., 1], q[..., 2]
    ring = np.sqrt(x * x + y * y) - TORUS_R
    return 0.5 + TORUS_TUBE - np.sqrt(ring * ring + z * z)


def _torus_gradient(q):
    x, y, z = q[..., 0], q[..., 1], q[..., 2]
    rho = np.sqrt(x * x + y * y)
    ring = rho - TORUS_R
    d = np.sqrt(ring * ring + z * z)
    d = np.where(d == 0, 1.0, d)
    rho = np.where(rho == 0, 1.0, rho)
    return -np.stack([ring / d * x / rho, ring / d * y / rho, z / d], axis=-1)


ANALYTIC = {
    "sphere": (_sphere_value, _sphere_gradient, 0.5),
    "marschner-lobb": (_ml_value, _ml_gradient, 0.5),
    "torus": (_torus_value, _torus_gradient, 0.5),
}
NAMES = ("head", "sphere", "marschner-lobb", "torus", "labels", "cells")
DEFAULT = "head"
MAX_PHANTOM_SIZE = 1024


# The cells phantom: (centre in q, nucleus radius) of each cell; fixed, so its images are stable.
CELLS = (((-0.45, -0.35, -0.2), 0.17), ((0.35, -0.4, 0.15), 0.15), ((0.0, 0.35, -0.3), 0.18),
         ((-0.4, 0.45, 0.35), 0.14), ((0.45, 0.3, 0.4), 0.16), ((0.05, -0.05, 0.45), 0.13))
#: The membrane's radius over the nucleus's, and its half-thickness in q.
MEMBRANE_SCALE, MEMBRANE_HALF = 1.9, 0.035
CELLS_PEAK = 4000.0  # uint16 counts of a nucleus's centre and a membrane's middle (a 12-bit camera)


def cells(size: int = 64) -> Volume:
    """A two-channel fluorescence-microscopy-like phantom (uint16, ``[z, y, x, c]``): channel 0
    holds six nuclei (smooth balls, a DAPI-like stain), channel 1 each cell's membrane (a thin
    shell around its nucleus, a membrane dye). The two channels nearly never overlap."""
    q = np.linspace(-1.0, 1.0, size)
    z, y, x = np.meshgrid(q, q, q, indexing="ij")
    nuclei = np.zeros((size,) * 3)
    membranes = np.zeros((size,) * 3)
    for (cx, cy, cz), r in CELLS:
        d = np.sqrt((x - cx) ** 2 + (y - cy) ** 2 + (z - cz) ** 2)
        nuclei = np.maximum(nuclei, np.clip(1.0 - (d / r) ** 2, 0.0, 1.0))
        membranes = np.maximum(membranes, np.clip(1.0 - np.abs(d - MEMBRANE_SCALE * r) / MEMBRANE_HALF, 0.0, 1.0))
    data = np.stack([nuclei, membranes], axis=-1) * CELLS_PEAK + 100.0  # a camera's dark offset
    return Volume(np.round(data).astype(np.uint16), name="cells", channel_axis=3)


def analytic_field(name: str, size: int) -> AnalyticField:
    v, g, iso = ANALYTIC[name]
    return AnalyticField(size, v, g, iso)


def phantom(name: str = DEFAULT, size: int | None = None) -> Volume:
    """A built-in volume.

    Parameters
    ----------
    name : str
        ``head`` (the MRI scan shipped with vkvol; ``size`` ignored), ``sphere`` (distance
        field ``1 - |q|``: iso 0.5 is a sphere of radius 0.5), ``marschner-lobb`` (Marschner &
        Lobb 1994, fM = 6, alpha = 0.25), ``torus``, ``labels`` (a label map: see
        :func:`label_phantom`), or ``cells`` (two channels, see :func:`cells`).
    size : int
        Voxels per axis of an analytic phantom (default 64).
    """
    if name == "head":
        with resources.files("vkvol.data").joinpath("mri-head.npz").open("rb") as f:
            data = np.load(f)["volume"]
        # The scan is stored as sagittal slices ([x = left-right, y = superior->inferior,
        # z = anterior->posterior] in numpy [z, y, x] terms). Turn it (a proper rotation, so
        # nothing is mirrored) into x = left-right, y = posterior->anterior, z = inferior->superior,
        # so that world +z is up like every other built-in scene.
        data = np.ascontiguousarray(np.transpose(data, (1, 2, 0))[::-1, ::-1, :])
        return Volume(data, name="head")
    if name == "labels":
        return label_phantom(64 if size is None else int(size))
    if name == "cells":
        size = 64 if size is None else int(size)
        if not 8 <= size <= 512:
            raise VkvolError(f"the cells phantom's size must be between 8 and 512, got {size}")
        return cells(size)
    if name not in ANALYTIC:
        raise VkvolError(f"unknown phantom {name!r}; choose one of {', '.join(NAMES)}")
    size = 64 if size is None else int(size)
    if not 2 <= size <= MAX_PHANTOM_SIZE:
        raise VkvolError(f"phantom size must be between 2 and {MAX_PHANTOM_SIZE}, got {size}")
    field = analytic_field(name, size)
    idx = np.arange(size, dtype=np.float64)
    y, x = np.meshgrid(idx, idx, indexing="ij")
    data = np.empty((size, size, size), dtype=np.float32)
    for k in range(size):  # slice by slice: a 512^3 phantom must not need gigabytes of temporaries
        data[k] = field.value(np.stack([x, y, np.full_like(x, k)], axis=-1))
    return Volume(data, name=name, analytic=field)


# The label phantom's structures, in painting order (later ones overwrite earlier ones): label,
# name, sRGB colour, opacity, and the shape in q = [-1, 1]^3: ("ellipsoid", centre, radii) or
# ("rod", start, end, radius). A frog-like animal: a faint body, organs inside it, legs and eyes
# that reach out of it into the background (labels 20 and 3 touch label 0, the border where
# trilinear blending of 0 and 20 would invent a label 10).
LABEL_PHANTOM = (
    (1, "body", (0.55, 0.71, 0.43), 0.03, ("ellipsoid", (0.0, 0.0, 0.0), (0.8, 0.55, 0.4))),
    (5, "lung", (0.98, 0.6, 0.6), 1.0, ("ellipsoid", (0.1, 0.26, 0.05), (0.24, 0.12, 0.15))),
    (5, "lung", (0.98, 0.6, 0.6), 1.0, ("ellipsoid", (0.1, -0.26, 0.05), (0.24, 0.12, 0.15))),
    (4, "heart", (0.84, 0.15, 0.16), 1.0, ("ellipsoid", (0.3, 0.0, -0.08), (0.12, 0.12, 0.12))),
    (6, "liver", (0.55, 0.34, 0.29), 1.0, ("ellipsoid", (-0.1, 0.05, -0.15), (0.25, 0.22, 0.12))),
    (7, "stomach", (0.97, 0.71, 0.82), 1.0, ("ellipsoid", (-0.3, -0.2, -0.05), (0.15, 0.1, 0.1))),
    (2, "brain", (0.94, 0.86, 0.55), 1.0, ("ellipsoid", (0.6, 0.0, 0.12), (0.14, 0.12, 0.09))),
    (8, "spine", (0.95, 0.95, 0.92), 1.0, ("rod", (-0.7, 0.0, 0.24), (0.5, 0.0, 0.24), 0.06)),
    (3, "eye", (0.12, 0.47, 0.71), 1.0, ("ellipsoid", (0.62, 0.3, 0.3), (0.1, 0.1, 0.1))),
    (3, "eye", (0.12, 0.47, 0.71), 1.0, ("ellipsoid", (0.62, -0.3, 0.3), (0.1, 0.1, 0.1))),
    (20, "leg", (0.17, 0.63, 0.17), 1.0, ("rod", (-0.5, 0.35, -0.2), (-0.85, 0.85, -0.55), 0.09)),
    (20, "leg", (0.17, 0.63, 0.17), 1.0, ("rod", (-0.5, -0.35, -0.2), (-0.85, -0.85, -0.55), 0.09)),
    (20, "leg", (0.17, 0.63, 0.17), 1.0, ("rod", (0.35, 0.35, -0.2), (0.6, 0.75, -0.55), 0.07)),
    (20, "leg", (0.17, 0.63, 0.17), 1.0, ("rod", (0.35, -0.35, -0.2), (0.6, -0.75, -0.55), 0.07)),
)


def _inside(shape, q) -> np.ndarray:
    kind = shape[0]
    if kind == "ellipsoid":
        c, r = np.asarray(shape[1]), np.asarray(shape[2])
        return np.sum(((q - c) / r) ** 2, axis=-1) <= 1.0
    a, b, radius = np.asarray(shape[1]), np.asarray(shape[2]), shape[3]
    ab = b - a
    t = np.clip(((q - a) @ ab) / (ab @ ab), 0.0, 1.0)
    return np.linalg.norm(q - (a + t[..., None] * ab), axis=-1) <= radius


def label_phantom(size: int = 64) -> Volume:
    """A synthetic labelled scan (uint8, ``size^3``, labels 0-8 and 20; see :data:`LABEL_PHANTOM`
    and :func:`label_phantom_table` for its colour table), spacing 1 and origin 0 as the
    analytic phantoms."""
    if not 2 <= size <= MAX_PHANTOM_SIZE:
        raise VkvolError(f"phantom size must be between 2 and {MAX_PHANTOM_SIZE}, got {size}")
    idx = -1.0 + 2.0 * np.arange(size) / (size - 1)
    y, x = np.meshgrid(idx, idx, indexing="ij")
    data = np.zeros((size, size, size), np.uint8)
    for k in range(size):  # slice by slice, as phantom()
        q = np.stack([x, y, np.full_like(x, idx[k])], axis=-1)
        for label, _, _, _, shape in LABEL_PHANTOM:
            data[k][_inside(shape, q)] = label
    return Volume(data, name="labels")


def label_phantom_table():
    """The label phantom's colour table (a :class:`vkvol.classify.labels.LabelTable`): names, colours, a
    faint body."""
    seen = {}
    for label, name, color, opacity, _ in LABEL_PHANTOM:
        seen.setdefault(label, Label(label, name, color, opacity))
    return LabelTable((Label(0, "background", (0, 0, 0), 0.0),) + tuple(seen.values()), name="label phantom")


def head_segmentation(head: Volume | None = None) -> Volume:
    """A synthetic segmentation of the MRI head on its grid (uint8): in the half x < nx / 2, label 1
    where the scan is above its 80th percentile, label 2 above its 95th; 0 elsewhere. Thresholds
    of the scan itself, so the labels sit on the anatomy; one half, so the image shows both."""
    head = phantom("head") if head is None else head
    d = np.asarray(head.data)
    seg = np.zeros(d.shape, np.uint8)
    half = d.shape[2] // 2
    left = d[:, :, :half]
    seg[:, :, :half][left > np.percentile(d, 80)] = 1
    seg[:, :, :half][left > np.percentile(d, 95)] = 2
    return Volume(seg, spacing=head.spacing, origin=head.origin, name="head segmentation")
