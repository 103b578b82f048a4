"""Bricked volumes: a volume split into bricks with ghost voxels, each its own 3D image (plain numpy).

A brick owns an *interior* (voxels ``lo .. hi - 1`` of the whole volume per axis) and is stored
with up to ``ghost`` voxels more on every side that has a neighbour (none beyond the whole
volume's faces, where the image's clamp-to-edge then reads what the whole image would). The
ray caster renders one brick's **ray segments** per dispatch (``SEGMENT``, segment.glsl): rays,
clipping and the sample grid are the whole volume's, and the brick takes the samples whose t
lies in its half-open interior box, whose planes sit at voxel boundaries (``lo - 0.5``).

This module plans bricks (:func:`plan`, :func:`ghost_voxels`), orders them front to back
(:func:`visibility_order`) and describes one brick for the segment API
(:class:`Placement`, :class:`WholeVolume`, :func:`brick_volume`); the renderer runs them
(:meth:`vkvol.Renderer.render_segment`, and :meth:`vkvol.Renderer.render` for bricked volumes),
:mod:`vkvol.rendering.compositing` composites independent segments. docs/scaling.md, "Bricked volumes".
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..contract import modes
from ..errors import VkvolError
from ..frame.facts import VolumeFacts
from ..scene.objects import Camera, Iso
from ..scene.settings import RenderSettings
from ..sources.upload import gradient_scale as scale_of
from ..sources.volume import Volume

#: Interior voxels per axis of the bricks of a volume that does not fit one 3D image (when no
#: brick size is given): 512^3 uint8 bricks are 256 MiB of R16 texels each.
AUTO_BRICK_SIZE = 512

#: A plane "at infinity": the interior box of a brick on the whole volume's face is unbounded there.
UNBOUNDED = 3.0e38


def check_settings(settings) -> None:
    """Refuse, in one line, what bricked volumes do not render (shadows, AO, the path tracer,
    attenuated MIP)."""
    s = settings
    if s.mode == "pathtrace" or s.shadows != "none" or s.ao:
        raise VkvolError("bricked volumes render DVR, MIP, MinIP, average and iso without shadows or "
                         "ambient occlusion; drop the brick size, shadows, ao or the path tracer")
    if s.attenuation is not None:
        raise VkvolError("attenuated MIP does not render bricked yet; drop the brick size or the attenuation")
    if s.mode == "additive":
        raise VkvolError("additive projection does not render bricked yet; drop the brick size or use mode mip")
    if s.label_source != "none" or s.sampling == "nearest" or s.channels or s.rgba:
        raise VkvolError("label maps, overlays, nearest sampling and multi-channel volumes do not render "
                         "bricked yet; drop the brick size or those options")


def ghost_voxels(settings) -> int:
    """Ghost voxels a brick needs on each inner face for ``settings``.

    A sample a brick owns lies in its interior cells, within 0.5 voxel of an interior voxel. From
    there the reads reach ``r`` voxels: the widest gradient stencil of the ten modes is
    central4's 2h (forward, backward, central and the directional modes reach h, per axis; the
    precomputed modes read a gradient image whose voxels are central differences of their
    neighbours: 1); iso crossings refine between the sample before and one after (up to 2 steps
    back: REFINE_EXACT widens the bracket a step each way), and the hit is then shaded with the
    stencil. A read at x blends voxels floor(x) and floor(x) + 1, so each side needs
    ceil(r + 0.5) voxels beyond the interior (tests/rendering/test_bricked.py: one fewer shows for
    central4), and one more keeps float rounding inside.
    """
    h = float(settings.shading.gradient_step)
    reach = max(2.0 * h, 1.0)
    if settings.iso:
        reach += 2.0 * float(settings.step)
    return int(math.ceil(reach + 0.5)) + 1


def default_ghost() -> int:
    """The ghost voxels bricks are made with unless settings need more: enough for the default
    settings with iso values too, so switching between DVR and iso keeps the bricks resident."""
    return ghost_voxels(RenderSettings(mode="iso", iso=(Iso(0.5),)))


@dataclass(frozen=True)
class Placement:
    """Where one brick (a sub-volume with its ghost voxels) sits in the whole volume.

    All triples are x, y, z voxel indices of the whole volume.

    Parameters
    ----------
    dims : (nx, ny, nz)
        The whole volume's voxel counts.
    lo, hi : (x, y, z)
        The brick's interior: voxels ``lo .. hi - 1`` per axis. The interiors of a volume's
        bricks must tile it (no gaps, no overlaps).
    offset : (x, y, z)
        The whole-volume index of the brick array's voxel ``[0, 0, 0]`` (``lo - ghost``, or 0 at
        the whole volume's low face).
    shape : (nx, ny, nz)
        The brick array's voxel counts, ghosts included (its numpy shape is ``shape[::-1]``).
    """

    dims: tuple
    lo: tuple
    hi: tuple
    offset: tuple
    shape: tuple

    def __post_init__(self):
        for name in ("dims", "lo", "hi", "offset", "shape"):
            v = getattr(self, name)
            try:
                t = tuple(int(x) for x in v)
            except (TypeError, ValueError):
                raise VkvolError(f"placement {name} must be three integers, got {v!r}") from None
            if len(t) != 3:
                raise VkvolError(f"placement {name} must be three integers, got {v!r}")
            object.__setattr__(self, name, t)
        for a in range(3):
            d, lo, hi, off, n = self.dims[a], self.lo[a], self.hi[a], self.offset[a], self.shape[a]
            if not (0 <= off <= lo < hi <= off + n <= d):
                raise VkvolError(f"placement axis {'xyz'[a]}: need 0 <= offset <= lo < hi <= offset + shape "
                                 f"<= dims, got offset {off}, lo {lo}, hi {hi}, shape {n}, dims {d}")

    @classmethod
    def around(cls, dims, lo, hi, ghost: int) -> "Placement":
        """The placement of interior ``lo .. hi - 1`` with ``ghost`` voxels on each inner face."""
        dims, lo, hi = (tuple(int(x) for x in v) for v in (dims, lo, hi))
        offset = tuple(max(lo[a] - ghost, 0) for a in range(3))
        end = tuple(min(hi[a] + ghost, dims[a]) for a in range(3))
        return cls(dims, lo, hi, offset, tuple(end[a] - offset[a] for a in range(3)))

    @property
    def slices(self) -> tuple:
        """``data[z0:z1, y0:y1, x0:x1]`` of the whole array that this brick holds, ghosts included."""
        return tuple(slice(self.offset[a], self.offset[a] + self.shape[a]) for a in (2, 1, 0))

    def planes(self) -> tuple[np.ndarray, np.ndarray]:
        """The interior box [lo, hi) in whole index space: the voxel boundaries ``lo - 0.5`` and
        ``hi - 0.5``, unbounded on the whole volume's faces (so samples beyond them are owned)."""
        lo = np.array([self.lo[a] - 0.5 if self.lo[a] > 0 else -UNBOUNDED for a in range(3)])
        hi = np.array([self.hi[a] - 0.5 if self.hi[a] < self.dims[a] else UNBOUNDED for a in range(3)])
        return lo, hi


@dataclass(frozen=True)
class WholeVolume:
    """What a brick's render needs to know of the whole volume.

    Parameters
    ----------
    dims : (nx, ny, nz)
    spacing, origin : 3 floats each
        As :class:`vkvol.Volume`'s (origin: the world centre of the whole volume's voxel 0, 0, 0).
    value_range : (lo, hi)
        The whole volume's data range: the default window, and the precomputed-gradient scale.
    dtype : numpy dtype
        The data's dtype (every brick's).
    gradient_scale : float, optional
        The whole volume's 99th-percentile |grad v| (:func:`vkvol.sources.upload.gradient_scale`): needed
        by the directional gradient modes and a 2D TF without ``m_max``; None refuses those.
    """

    dims: tuple
    spacing: tuple
    origin: tuple
    value_range: tuple
    dtype: object
    gradient_scale: float | None = None

    @classmethod
    def of(cls, volume: Volume, gradient_scale: bool = False) -> "WholeVolume":
        """The facts of ``volume`` (its gradient scale too when asked: one pass over samples)."""
        return cls(volume.dims, volume.spacing, volume.origin, volume.value_range, np.dtype(volume.data.dtype),
                   scale_of(volume) if gradient_scale else None)


class LazyBrick:
    """One brick of a lazy array (zarr, dask) that stays lazy: ``brick[z0:z1]`` reads only those
    slices of the brick from the source, so uploading a brick never loads more than a slab."""

    def __init__(self, source, placement: "Placement"):
        self.source = source
        self.slices = placement.slices
        self.shape = tuple(int(s.stop - s.start) for s in self.slices)
        self.dtype = source.dtype
        self.ndim = 3

    def __getitem__(self, key):
        if isinstance(key, tuple):
            key, rest = key[0], key[1:]
        else:
            rest = ()
        if not isinstance(key, slice) or key.step not in (None, 1) or rest:
            raise TypeError("a LazyBrick is read in slabs of z-slices: brick[z0:z1]")
        z0, z1, _ = key.indices(self.shape[0])
        zs = self.slices[0]
        return self.source[zs.start + z0:zs.start + max(z1, z0), self.slices[1], self.slices[2]]


def brick_volume(data, placement: Placement, whole: WholeVolume, name: str = "brick") -> Volume:
    """A :class:`Volume` of one brick's array (ghosts included) placed in the world where it lies
    in the whole volume, with the whole volume's value range. Keep it to keep the brick resident
    on a renderer between frames."""
    shape = tuple(int(s) for s in np.shape(data))
    if shape != tuple(placement.shape[::-1]):
        raise VkvolError(f"brick data has shape {shape}, its placement says {tuple(placement.shape[::-1])} (z, y, x)")
    if tuple(placement.dims) != tuple(int(d) for d in whole.dims):
        raise VkvolError(f"placement dims {placement.dims} differ from the whole volume's {tuple(whole.dims)}")
    origin = np.asarray(whole.origin, np.float64) + np.asarray(whole.spacing, np.float64) * np.asarray(placement.offset)
    return Volume(data, spacing=whole.spacing, origin=tuple(origin), name=name,
                  _range=tuple(float(v) for v in whole.value_range))


def plan(dims, brick_size: int, ghost: int) -> list[Placement]:
    """The bricks of a volume of ``dims`` (x, y, z): interiors of ``brick_size`` voxels per axis
    (the last of each axis shorter), x fastest."""
    dims = tuple(int(d) for d in dims)
    b = int(brick_size)
    cuts = [list(range(0, d, b)) + [d] for d in dims]
    out = []
    for z0, z1 in zip(cuts[2][:-1], cuts[2][1:]):
        for y0, y1 in zip(cuts[1][:-1], cuts[1][1:]):
            for x0, x1 in zip(cuts[0][:-1], cuts[0][1:]):
                out.append(Placement.around(dims, (x0, y0, z0), (x1, y1, z1), ghost))
    return out


def visibility_order(placements, camera, whole: WholeVolume, aspect: float = 1.0) -> list[int]:
    """Indices of ``placements`` front to back for ``camera``: an order in which every brick comes
    after every brick in front of it on any ray.

    The interiors must form a rectilinear grid (cuts per axis). Along a ray each coordinate moves
    monotonically away from the eye, so the brick index per axis moves away from the eye's
    cell and the sum over axes of ``|cell - eye cell|`` strictly grows along every ray: sorting
    by it is a valid order for all rays at once (bricks with equal sums share no ray). For an
    orthographic camera the eye is at infinity: the sum of ``cell * sign(direction)``.
    """
    spacing = np.asarray(whole.spacing, np.float64)
    eye, _, _, forward = camera.rays_basis(aspect)
    cuts = [sorted({p.lo[a] for p in placements}) for a in range(3)]
    cell = np.array([[cuts[a].index(p.lo[a]) for a in range(3)] for p in placements])
    if camera.orthographic:
        d = np.asarray(forward, np.float64) / spacing
        key = (cell * np.sign(d)).sum(axis=1)
    else:
        e = (np.asarray(eye, np.float64) - np.asarray(whole.origin, np.float64)) / spacing
        # the eye's cell per axis: how many interior boundaries (lo - 0.5, lo > 0) lie at or below it
        eye_cell = np.array([sum(1 for c in cuts[a][1:] if c - 0.5 <= e[a]) for a in range(3)])
        key = np.abs(cell - eye_cell).sum(axis=1)
    return [int(i) for i in np.argsort(key, kind="stable")]


def brick_box(placement: Placement, whole: WholeVolume) -> tuple[np.ndarray, np.ndarray]:
    """The world box of the samples a brick owns: its interior cells within the whole volume's box
    of voxel centres (for the pixels whose rays may meet it)."""
    lo = np.maximum(np.asarray(placement.lo, np.float64) - 0.5, 0.0)
    hi = np.minimum(np.asarray(placement.hi, np.float64) - 0.5, np.asarray(whole.dims, np.float64) - 1)
    origin, spacing = np.asarray(whole.origin, np.float64), np.asarray(whole.spacing, np.float64)
    return origin + spacing * lo, origin + spacing * hi


def auto_brick_size(dims, limit: int, ghost: int) -> int:
    """The interior size of a volume that does not fit one image: AUTO_BRICK_SIZE, less where the
    device's 3D image limit could not hold a brick and its ghosts."""
    return max(8, min(AUTO_BRICK_SIZE, int(limit) - 2 * ghost))


def segment_params(seg, placement: Placement, whole: WholeVolume, *, use_prefix: bool, finish: bool, rows: int) -> None:
    """Fill a layout.SEGMENT_PARAMS record for one brick's dispatch."""
    lo, hi = placement.planes()
    seg["origin"] = whole.origin
    seg["dims"] = whole.dims
    seg["lo"], seg["hi"] = lo, hi
    seg["use_prefix"] = 1 if use_prefix else 0
    seg["finish"] = 1 if finish else 0
    seg["rows"] = int(rows)
    seg["offset"] = placement.offset


def whole_facts(whole: WholeVolume, upload, settings):
    """The :class:`vkvol.frame.facts.VolumeFacts` of the whole volume for packing a brick's frame; refuses
    in words what needs a gradient scale ``whole`` lacks."""
    lo, hi = (float(v) for v in whole.value_range)
    t_lo, t_hi = upload.texel_of(lo), upload.texel_of(hi)
    s_scale = 1.0 / (t_hi - t_lo) if t_hi > t_lo else 1.0
    tf2d = settings.classification.tf2d
    if whole.gradient_scale is None and (modes.gradient(settings.gradient).directional
                                         or (tf2d is not None and tf2d.m_max is None)):
        raise VkvolError("directional gradient modes and a 2D TF without m_max need the whole volume's "
                         "gradient scale: WholeVolume.of(volume, gradient_scale=True)")
    return VolumeFacts(tuple(int(d) for d in whole.dims), tuple(float(v) for v in whole.spacing),
                       tuple(float(v) for v in whole.origin), (lo, hi), upload, s_scale, -t_lo * s_scale,
                       None, None if whole.gradient_scale is None else float(whole.gradient_scale))


def whole_camera(whole: WholeVolume):
    """The default orbit camera of the whole volume (as :func:`vkvol.scene.framing.default_camera`)."""
    lo = np.asarray(whole.origin, np.float64)
    hi = lo + np.asarray(whole.spacing, np.float64) * (np.asarray(whole.dims, np.float64) - 1)
    return Camera.orbit(0.5 * (lo + hi), max(0.5 * float(np.linalg.norm(hi - lo)), 1e-6))
