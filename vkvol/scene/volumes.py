"""Several volumes in one scene, as data (docs/multivolume.md).

A :class:`Scene` holds up to ``layout.MV_MAX_VOLUMES`` :class:`SceneVolume` entries, each a
:class:`~vkvol.sources.volume.Volume` with its own placement (an index -> world affine), transfer
function, window, opacity and material. ``Renderer.render_scene`` marches every ray in world
space over the union of the boxes (``glsl/multivolume.comp``); at each sample every volume whose
box holds it is classified and shaded, and the samples are mixed by their extinctions, so
translucent volumes interpenetrate and the order they are listed in does not matter.

The frame of such a scene is packed by :mod:`vkvol.frame.scene`, a scene file's ``volumes``
list read by :mod:`vkvol.config.entries`, and the frame run by
:class:`vkvol.rendering.multivolume.MultiVolumeFrames`.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..contract import layout
from ..classify.classification import Classification
from ..errors import VkvolError
from .objects import Shading
from ..classify.transfer import TransferFunction
from ..sources.volume import Volume

MAX_VOLUMES = layout.MV_MAX_VOLUMES
#: Render modes a multi-volume scene takes; the others refuse it in one line.
MODES = ("dvr", "mip")
#: Gradient modes it takes (the precomputed ones would need an image per volume, the directional
#: ones their own shading path).
GRADIENTS = ("none", "central", "forward", "backward", "central4")


def placement(origin=(0.0, 0.0, 0.0), spacing=(1.0, 1.0, 1.0), direction=None) -> np.ndarray:
    """The 4x4 index -> world affine of a grid: ``world = origin + direction @ (spacing * index)``.

    ``direction`` is the 3x3 matrix whose columns are the world directions of the index axes
    (ITK's Direction, NRRD's space directions without their lengths); default the identity.
    """
    m = np.eye(4)
    d = np.eye(3) if direction is None else np.asarray(direction, np.float64)
    m[:3, :3] = d * np.asarray(spacing, np.float64)[None, :]
    m[:3, 3] = origin
    return m


def _affine(value, what: str) -> np.ndarray:
    try:
        m = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise VkvolError(f"{what} must be a 4x4 (or 3x4) matrix of numbers, got {value!r}") from None
    if m.shape == (3, 4):
        m = np.vstack([m, [0.0, 0.0, 0.0, 1.0]])
    if m.shape != (4, 4) or not np.all(np.isfinite(m)):
        raise VkvolError(f"{what} must be a 4x4 (or 3x4) matrix of finite numbers, got shape {m.shape}")
    if not np.allclose(m[3], (0.0, 0.0, 0.0, 1.0)):
        raise VkvolError(f"{what}: the last row of an affine must be 0, 0, 0, 1")
    det = float(np.linalg.det(m[:3, :3]))
    if not abs(det) > 1e-12 * max(float(np.abs(m[:3, :3]).max()), 1e-300) ** 3:
        raise VkvolError(f"{what} is singular: its three axis columns must be independent")
    return m


@dataclass(frozen=True, eq=False)
class SceneVolume:
    """One volume of a :class:`Scene`, with what it alone decides.

    Parameters
    ----------
    volume : Volume
    tf : TransferFunction, optional
        Default: the render settings' TF.
    value_range : (lo, hi), optional
        The window in this volume's data units. Default: the TF's domain, else its data range.
    opacity : float
        Multiplies the TF's opacity (per voxel length), from 0 to 1: an overlay's own opacity.
    shading : Shading, optional
        This volume's material (ka, kd, ks, shininess, specular colour) and gradient step and
        gate; default the render settings'. The specular model, two-sidedness and the lights are
        the scene's.
    lit : bool
        Shade this volume's samples at its gradient (when the scene has lights and a gradient mode).
    index_to_world : 4x4 array, optional
        The placement: world = M @ (i, j, k, 1) for voxel index (i, j, k). Default: the volume's
        own ``origin`` and ``spacing`` (axis-aligned). Any invertible affine is taken (rotations,
        shears, flips).
    """

    volume: Volume
    tf: TransferFunction | None = None
    value_range: tuple | None = None
    opacity: float = 1.0
    shading: Shading | None = None
    lit: bool = True
    index_to_world: np.ndarray | None = None

    def __post_init__(self):
        if not isinstance(self.volume, Volume):
            raise VkvolError(f"a scene volume needs a vkvol.Volume, got {type(self.volume).__name__}")
        cls = Classification(tf=self.tf, value_range=self.value_range)  # checks the TF and the window
        object.__setattr__(self, "value_range", cls.value_range)
        try:
            opacity = float(self.opacity)
        except (TypeError, ValueError):
            raise VkvolError(f"volume '{self.volume.name}': opacity must be a number from 0 to 1, "
                             f"got {self.opacity!r}") from None
        if not 0.0 <= opacity <= 1.0:
            raise VkvolError(f"volume '{self.volume.name}': opacity must be from 0 to 1, got {opacity}")
        object.__setattr__(self, "opacity", opacity)
        if self.shading is not None and not isinstance(self.shading, Shading):
            raise VkvolError(f"volume '{self.volume.name}': shading must be a vkvol Shading")
        object.__setattr__(self, "lit", bool(self.lit))
        m = (placement(self.volume.origin, self.volume.spacing) if self.index_to_world is None
             else _affine(self.index_to_world, f"volume '{self.volume.name}': index_to_world"))
        object.__setattr__(self, "index_to_world", m)

    @property
    def name(self) -> str:
        return self.volume.name

    def corners(self) -> np.ndarray:
        """The 8 world corners of the box of voxel centres, (8, 3)."""
        hi = np.asarray(self.volume.dims, np.float64) - 1
        idx = np.array([[(0.0, hi[k])[i >> k & 1] for k in range(3)] for i in range(8)])
        return idx @ self.index_to_world[:3, :3].T + self.index_to_world[:3, 3]

    @property
    def voxel_lengths(self) -> np.ndarray:
        """World lengths of the voxel's three sides (the affine's column norms)."""
        return np.linalg.norm(self.index_to_world[:3, :3], axis=0)

    def classification(self, default_tf) -> Classification:
        return Classification(tf=self.tf if self.tf is not None else default_tf, value_range=self.value_range)


@dataclass(frozen=True, eq=False)
class Scene:
    """Volumes rendered together, intermixed per sample (``Renderer.render_scene``).

    Parameters
    ----------
    volumes : sequence of SceneVolume or Volume
        1 to ``MAX_VOLUMES`` (4); a plain Volume is a SceneVolume with the defaults.
    """

    volumes: tuple = field(default_factory=tuple)

    def __post_init__(self):
        vols = self.volumes
        if isinstance(vols, (Volume, SceneVolume)):
            vols = (vols,)
        try:
            vols = tuple(v if isinstance(v, SceneVolume) else SceneVolume(v) for v in vols)
        except TypeError:
            raise VkvolError("a scene's volumes must be a list of vkvol.SceneVolume or vkvol.Volume") from None
        if not vols:
            raise VkvolError("a scene needs at least one volume")
        if len(vols) > MAX_VOLUMES:
            raise VkvolError(f"a scene holds at most {MAX_VOLUMES} volumes, got {len(vols)}")
        object.__setattr__(self, "volumes", vols)

    # The union box, duck-typed as a Volume's for the camera helpers (default_camera, make_camera).
    name = "scene"

    @property
    def world_min(self) -> np.ndarray:
        return np.min([v.corners().min(axis=0) for v in self.volumes], axis=0)

    @property
    def world_max(self) -> np.ndarray:
        return np.max([v.corners().max(axis=0) for v in self.volumes], axis=0)

    @property
    def center(self) -> np.ndarray:
        return 0.5 * (self.world_min + self.world_max)


def as_scene(scene) -> Scene:
    """A Scene from a Scene, a SceneVolume / Volume or a list of them."""
    return scene if isinstance(scene, Scene) else Scene(scene)
