"""Data-parallel, sort-last rendering on Dask distributed: a dask array's chunks are the bricks.

Each chunk, with ghost voxels from its neighbours (``dask.array.overlap``, no padding on the
volume's faces: a brick's layout, :func:`vkvol.rendering.bricked.Placement.around`), is rendered where the
scheduler keeps it, on that worker's persistent Renderer, through the segment API
(:meth:`vkvol.Renderer.render_segment`): the ray segments inside the chunk's interior, from an
empty ray, to premultiplied RGBA. The client composites the partial images front to back in
:func:`vkvol.rendering.bricked.visibility_order` (:func:`vkvol.rendering.compositing.composite_segments`).

The result equals the one-image render with ``ert=1`` (no early ray termination: a segment
cannot know what lies in front of it); a render with ERT differs by at most the transmittance it
cut off (``1 - ert``). Only the ghost faces move between workers; each partial image is W x H x
32 bytes (RGBA and the projections' state), back to the client.
"""

from __future__ import annotations

import numpy as np

from ..config.arguments import make_camera, render_settings
from ..errors import VkvolError
from ..rendering import bricked, compositing
from ..rendering.result import RenderResult
from .cluster import register, require_distributed, worker_session
from .jobs import normalize, scene_args

#: Brick Volumes a worker keeps resident between frames (a turntable re-renders the same chunks).
KEEP_BRICKS = 64


class _Geometry:
    """What :func:`vkvol.config.arguments.make_camera` reads of a volume, without its data."""

    def __init__(self, whole, name: str):
        self.name = name
        self.world_min = np.asarray(whole.origin, np.float64)
        self.world_max = self.world_min + np.asarray(whole.spacing, np.float64) * (np.asarray(whole.dims) - 1)
        self.center = 0.5 * (self.world_min + self.world_max)


def _render_brick(block, key, placement, whole, camera, settings, precision):
    """A worker's task: one chunk's segment image (its brick Volume kept resident by ``key``)."""
    # distributed: the "cluster" extra (a task runs on a Dask worker, so it is installed)
    from distributed import get_worker
    session = worker_session()
    renderer = session.open(precision)  # a new renderer (lost device, other precision) drops the bricks
    volume = session.bricks.pop(key, None)
    if volume is None:
        volume = bricked.brick_volume(block, placement, whole, key)
    session.bricks[key] = volume
    while len(session.bricks) > KEEP_BRICKS:
        renderer.release(session.bricks.popitem(last=False)[1])
    segment = renderer.render_segment(volume, placement, whole, camera, settings)
    segment.placement = None
    segment.aov = {}
    return segment, get_worker().address


def render_chunked(client, data, scene=None, *, camera=None, retries: int = 2, register_plugin: bool = True,
                   device=None, validation=None):
    """Render a dask array chunked across a cluster's workers, sort-last.

    Parameters
    ----------
    client : distributed.Client
    data : dask.array.Array, shape (nz, ny, nx)
        The volume, indexed [z, y, x]; its chunks (at least the ghost width on every axis, see
        :func:`vkvol.rendering.bricked.ghost_voxels`) are the bricks. Persist it first
        (``client.persist``) so each chunk lives on one worker between frames.
    scene : dict or list of dict, optional
        Scene keys as :func:`render_many` takes them, without ``volume``; ``spacing`` and
        ``origin`` place the array in the world. ``ert`` is taken as 1 (see the module). A list
        renders one frame per scene (a turntable: :func:`vkvol.distributed.turntable`) in one
        graph, each chunk's ghosted block made once for all of them.
    camera : vkvol.Camera or list of them, optional
        Default: each scene's (the orbit camera of the flags, framing the whole volume).

    Returns
    -------
    vkvol.RenderResult, or a list of them for a list of scenes
        The composited image; ``metadata["vkvol:workers"]`` lists the worker that rendered each
        chunk (in ``numpy.ndindex`` order of the chunk grid, z slowest), ``"vkvol:order"`` the
        chunks' visibility order.

    Raises
    ------
    VkvolError
        A scene key that does not check, an unsupported setting (shadows, AO, path tracing,
        attenuated MIP, ``auto``), or chunks narrower than the ghost width.
    """
    require_distributed()
    # dask: the "scale" extra (dask.array), which a cluster's data comes in
    import dask
    import dask.array as da
    if not isinstance(data, da.Array) or data.ndim != 3:
        raise VkvolError("render_chunked needs a 3D dask array indexed [z, y, x]")
    many = isinstance(scene, (list, tuple))
    scenes = list(scene) if many else [scene or {}]
    cameras = list(camera) if isinstance(camera, (list, tuple)) else [camera] * len(scenes)
    if len(cameras) != len(scenes):
        raise VkvolError(f"{len(scenes)} scenes but {len(cameras)} cameras")
    jobs = _chunked_jobs(scenes)
    lo_hi = tuple(float(v) for v in client.compute([data.min(), data.max()], sync=True))
    frames = _frames(jobs, cameras, data, lo_hi)
    # One ghost width for every frame (the widest), so the ghosted blocks are shared.
    ghost = max(bricked.ghost_voxels(f[1]) for f in frames)
    small = [(axis, min(c)) for axis, c in zip("zyx", data.chunks) if len(c) > 1 and min(c) < ghost]
    if small:
        raise VkvolError(f"chunks of {small[0][1]} voxels along {small[0][0]} are narrower than the {ghost} ghost "
                         "voxels a brick needs: rechunk the array")
    depth = {a: (ghost if len(data.chunks[a]) > 1 else 0) for a in range(3)}
    blocks = da.overlap.overlap(data, depth=depth, boundary="none").to_delayed()
    placements, keys = _placements(data, blocks.shape, ghost)
    render = dask.delayed(_render_brick, pure=False)
    tasks = [render(blocks[index], key, placement, whole, cam, settings, precision)
             for whole, settings, cam, precision in frames for (index, placement), key in zip(placements, keys)]
    if register_plugin:
        register(client, device, validation)
    flat = client.gather(client.compute(tasks, retries=retries))
    n = len(placements)
    out = [_composite(flat[k * n:(k + 1) * n], placements, whole, settings, cam)
           for k, (whole, settings, cam, _) in enumerate(frames)]
    return out if many else out[0]


def _chunked_jobs(scenes: list) -> list[dict]:
    """The scenes as jobs with ``ert=1``, refusing the keys a chunked render cannot take."""
    jobs = [normalize(dict(s, ert=1.0), f"scene {k}") for k, s in enumerate(scenes)]
    for job in jobs:
        if "volume" in job:
            raise VkvolError("render_chunked renders the dask array it is given: drop the scene's volume key")
        if job.get("auto"):
            raise VkvolError("render_chunked takes a value window (range), not auto: auto reads the whole volume")
    return jobs


def _frames(jobs: list, cameras: list, data, lo_hi: tuple) -> list[tuple]:
    """Each frame's (whole volume, settings, camera, precision); ``lo_hi``: the array's value range."""
    nz, ny, nx = (int(n) for n in data.shape)
    frames = []
    for job, cam in zip(jobs, cameras):
        args = scene_args(job)
        whole = bricked.WholeVolume((nx, ny, nz), args.spacing or (1.0, 1.0, 1.0),
                                    args.origin or (0.0, 0.0, 0.0), lo_hi, np.dtype(data.dtype))
        geometry = _Geometry(whole, "chunked")
        settings = render_settings(args, geometry)
        bricked.check_settings(settings)
        frames.append((whole, settings, cam or make_camera(args, geometry), args.precision))
    return frames


def _placements(data, grid: tuple, ghost: int) -> tuple[list, list]:
    """Each chunk's (block index, brick placement) and the key its brick Volume is kept by."""
    nz, ny, nx = (int(n) for n in data.shape)
    cuts = [np.concatenate([[0], np.cumsum(c)]).astype(int) for c in data.chunks]  # z, y, x
    placements, keys = [], []
    for bz, by, bx in np.ndindex(*grid):
        lo_xyz = (cuts[2][bx], cuts[1][by], cuts[0][bz])
        hi_xyz = (cuts[2][bx + 1], cuts[1][by + 1], cuts[0][bz + 1])
        placements.append(((bz, by, bx), bricked.Placement.around((nx, ny, nz), lo_xyz, hi_xyz, ghost)))
        keys.append(f"{data.name}-{bz}-{by}-{bx}-g{ghost}")
    return placements, keys


def _composite(results: list, placements: list, whole, settings, cam) -> RenderResult:
    """One frame's image: its chunks' segments (with the workers that made them) composited front
    to back."""
    w, h = settings.size
    order = bricked.visibility_order([p for _, p in placements], cam, whole, aspect=w / h)
    rgba = compositing.composite_segments([results[i][0] for i in order])
    return RenderResult(rgba=rgba.astype(np.float32), background=settings.background,
                        gpu_ms=float(sum(results[i][0].gpu_ms for i in order)),
                        metadata={"vkvol:mode": settings.mode, "vkvol:chunks": str(len(order)),
                                  "vkvol:workers": ",".join(r[1] for r in results),
                                  "vkvol:order": ",".join(map(str, order))})
