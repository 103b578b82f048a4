"""Bricked and segmented rendering (vkvol.rendering.bricked, docs/scaling.md): raycast.comp with
SEGMENT dispatched once per brick, chained front to back through a composited prefix (one
frame of a volume beyond one 3D image), or each brick from an empty ray (the segment API of
sort-last rendering)."""

from __future__ import annotations

import numpy as np

from ..contract import layout
from ..errors import VkvolError
from ..frame.diagnostics import check_extent
from ..frame.facts import VolumeFacts
from ..frame.pack import fill_volume, pack_frame, row_stride
from ..scene.objects import Camera
from ..scene.screen import screen_rect
from ..scene.settings import RenderSettings
from ..sources.upload import Upload
from ..sources.volume import Volume
from . import bricked
from .bricked import brick_box, segment_params
from .compositing import Segment
from .result import RenderResult


class _Accumulated:
    """What the segments of one frame add up to on the host: the prefix (RGBA rows over state
    rows), the AOVs of the first surface, the counters, the GPU time, and (unchained) each
    segment."""

    def __init__(self, settings: RenderSettings, projection: bool, chained: bool, table):
        w, h = settings.size
        self.settings, self.projection, self.chained, self.table = settings, projection, chained, table
        # the prefix so far: RGBA rows over state rows (a projection's start: +-3e38 or 0, no samples)
        self.prefix = np.zeros((2 * h, w, 4), np.float32)
        if projection:
            self.prefix[h:, :, 0] = {"mip": -3.0e38, "minip": 3.0e38}.get(settings.mode, 0.0)
        self.nz = np.full((h, w, 4), np.nan, np.float32)
        self.nz[..., 3] = np.inf
        self.pos = np.full((h, w, 4), np.nan, np.float32)
        self.pos[..., 3] = 0.0
        self.gpu_ms, self.counts, self.outs = 0.0, None, []

    def take(self, images, state, counters, t, rect, placement) -> None:
        """Read one segment's dispatch back and add it."""
        settings, projection, chained, prefix = self.settings, self.projection, self.chained, self.prefix
        w, h = settings.size
        self.gpu_ms += (t[1] - t[0]) / 1e6
        rgba = images[0][1].read(np.float32, w * h * 4).reshape(h, w, 4)
        st = state[1].read(np.float32, w * h * 4).reshape(h, w, 4)
        ys, xs = slice(rect[1], rect[3]), slice(rect[0], rect[2])
        if settings.aov:
            nz_n = images[1][1].read(np.float32, w * h * 4).reshape(h, w, 4)
            pos_n = images[2][1].read(np.float32, w * h * 4).reshape(h, w, 4)
            if projection or not chained:  # a projection's AOVs are the running state's
                take = np.zeros((h, w), bool)
                take[ys, xs] = True
            else:  # DVR / iso: the first surface in visibility order
                take = (self.pos[..., 3] != 1.0) & (pos_n[..., 3] == 1.0)
            if not chained:  # this segment's own, NaN where its rays cannot meet the brick
                self.nz, self.pos = self.nz.copy(), self.pos.copy()
            self.nz[take], self.pos[take] = nz_n[take], pos_n[take]
        if settings.count:
            c = counters.read(np.uint32, layout.N_COUNTERS).astype(np.int64)
            self.counts = c if self.counts is None else self.counts + c
        if not chained:
            nz, pos = self.nz, self.pos
            aov = {}
            if settings.aov:
                aov = {"N": nz[..., :3].copy(), "P": pos[..., :3].copy(), "Z": nz[..., 3].copy()}
            if projection:  # rays that cannot meet the brick: no samples
                outside = np.ones((h, w), bool)
                outside[ys, xs] = False
                st[outside] = prefix[h:][outside]
            self.outs.append(Segment(settings.mode, rgba, st, self.table, placement, aov, (t[1] - t[0]) / 1e6))
        else:  # outside the rectangle the prefix stands
            prefix[:h][ys, xs] = rgba[ys, xs]
            prefix[h:][ys, xs] = st[ys, xs]

    def result(self, frame, device_name: str, bricks: int) -> RenderResult:
        """The chained frame's RenderResult."""
        settings, nz, pos = self.settings, self.nz, self.pos
        h = settings.size[1]
        rgba = self.prefix[:h]
        result = RenderResult(rgba=rgba, gpu_ms=self.gpu_ms, background=settings.background,
                              metadata={**frame.metadata, "vkvol:device": device_name,
                                        "vkvol:bricks": str(bricks)})
        if settings.aov:
            result.aov = {"N": nz[..., :3].copy(), "P": pos[..., :3].copy(), "Z": nz[..., 3].copy(),
                          "A": rgba[..., 3].copy()}
        if settings.count:
            result.counters = {k.name.lower(): int(self.counts[k]) for k in layout.Counter}
        return result


class Segments:
    """Bricked frames and segments on one :class:`~vkvol.rendering.device.Device`, through the
    renderer's other parts; keeps the prefix image a chained frame uploads."""

    def __init__(self, device, programs, resident, outputs, executors, passes):
        self.device, self.programs, self.resident = device, programs, resident
        self.outputs, self.executors, self.passes = outputs, executors, passes
        self.segment_prefix = None

    def render_bricked(self, volume: Volume, camera: Camera, settings: RenderSettings, size: int) -> RenderResult:
        """Render ``volume`` brick by brick front to back, each dispatch continuing the composited
        prefix of the bricks before it (so early ray termination and iso hits carry over)."""
        d = self.device
        if not isinstance(volume, Volume):
            raise VkvolError("render() needs a vkvol.Volume")
        bricked.check_settings(settings)
        if volume.channel_axis is not None:
            raise VkvolError("multi-channel volumes do not render bricked yet; drop the brick size")
        check_extent(volume)
        ghost = max(bricked.ghost_voxels(settings), bricked.default_ghost())
        whole = bricked.WholeVolume(volume.dims, volume.spacing, volume.origin, volume.value_range, volume.data.dtype)
        upload = Upload.choose(volume.data, d.precision, volume.value_range)
        facts = VolumeFacts.of(volume, upload)  # the whole volume's: its gradient scale on demand
        frame = pack_frame(settings, facts, camera, workgroup=d.workgroup, cpu_device=d.cpu)
        parts = self.resident.bricks_of(volume, whole, size, ghost)
        w, h = settings.size
        order = bricked.visibility_order([pl for pl, _ in parts], camera, whole, w / h)
        return self.run_segments(frame, settings, whole, [parts[i] for i in order], camera, chained=True)

    def render_segment(self, volume, placement, whole, camera: Camera | None, settings: RenderSettings):
        """:meth:`vkvol.Renderer.render_segment` with its settings built: one compositing.Segment."""
        d = self.device
        bricked.check_settings(settings)
        if not isinstance(placement, bricked.Placement) or not isinstance(whole, bricked.WholeVolume):
            raise VkvolError("render_segment needs a vkvol.rendering.bricked.Placement and a vkvol.rendering.bricked.WholeVolume")
        if not isinstance(volume, Volume):
            volume = bricked.brick_volume(volume, placement, whole)
        elif tuple(volume.dims) != tuple(placement.shape):
            raise VkvolError(f"brick volume has {volume.dims} voxels, its placement says {placement.shape}")
        if np.dtype(volume.data.dtype) != np.dtype(whole.dtype):
            raise VkvolError(f"brick data is {volume.data.dtype}, the whole volume {np.dtype(whole.dtype)}")
        upload = Upload.choose(volume.data, d.precision, whole.value_range)
        facts = bricked.whole_facts(whole, upload, settings)
        camera = camera or bricked.whole_camera(whole)
        frame = pack_frame(settings, facts, camera, workgroup=d.workgroup, cpu_device=d.cpu)
        return self.run_segments(frame, settings, whole, [(placement, volume)], camera, chained=False)[0]

    def run_segments(self, frame, settings: RenderSettings, whole, parts, camera: Camera, *, chained: bool):
        """Dispatch raycast.comp with SEGMENT once per (placement, brick Volume) of ``parts``, over
        the pixels whose rays may meet the brick. ``chained``: in visibility order, each
        continuing the prefix (RGBA and state) the ones before left, kept on the host and uploaded
        as SEGMENT_PREFIX; returns the frame's RenderResult. Else each from an empty ray; returns
        a compositing.Segment per part."""
        ctx = self.device.ctx
        *prepare, raycast = frame.passes
        w, h = settings.size
        constants = dict(frame.constants)
        constants[layout.spec_id("SEGMENT")] = 1
        pipeline = self.programs.program.pipeline(constants)
        projection = settings.mode not in ("dvr", "iso")
        table = settings.classification.tf_table(layout.TF_WIDTH) if projection else None
        if chained and 2 * h > ctx.max_image_dimension_2d:
            raise VkvolError(f"bricked renders keep their prefix in an image of twice the height: at most "
                             f"{ctx.max_image_dimension_2d // 2} pixels high on this device, got {h}")
        acc = _Accumulated(settings, projection, chained, table)
        if chained:  # every brick of the volume: uploaded together (source slabs read once)
            self.resident.upload_bricks(parts)
        for n, (placement, bvol) in enumerate(parts):
            last = chained and n == len(parts) - 1
            gv = self.resident.upload(bvol)
            params, rect, groups = self._brick_params(frame, settings, whole, placement, gv, camera,
                                                      chained=chained, last=last)
            written = self.passes.run(prepare, gv)
            images, state, t = self._dispatch(pipeline, written, gv, settings, params, rect, groups,
                                              acc.prefix if chained else None)
            acc.take(images, state, self.outputs.counters, t, rect, placement)
        if not chained:
            return acc.outs
        return acc.result(frame, ctx.device_name, len(parts))

    def _brick_params(self, frame, settings: RenderSettings, whole, placement, gv, camera: Camera, *,
                      chained: bool, last: bool):
        """The frame's parameters for one brick's dispatch, its pixel rectangle and its groups."""
        w, h = settings.size
        wg = self.device.workgroup
        lo, hi = frame.window
        a = 1.0 / (hi - lo)
        skip = frame.constants.get(layout.spec_id("SKIP"), 0) != 0
        x0, y0, x1, y1 = frame.passes[-1].args["rect"]
        record = np.array([frame.params])  # a copy of the frame's parameters for this brick
        params = record[0]
        fill_volume(params["volume"], gv.facts, lo, a)
        if skip:
            params["march"]["bricks"] = gv.facts.brick_grid
        if not chained:
            params["march"]["ert"] = 2.0  # no early ray termination inside an independent segment
        segment_params(params["segment"], placement, whole, use_prefix=chained, finish=last, rows=h)
        # only the rays that may meet the brick (the last one adds the background everywhere)
        if last and settings.env is not None and settings.env.background:
            rect = (0, 0, w, h)
        else:
            bx0, by0, bx1, by1 = screen_rect(camera, *brick_box(placement, whole), (w, h))
            rect = (max(bx0, x0), max(by0, y0), min(bx1, x1), min(by1, y1))
            rect = (rect[0], rect[1], max(rect[2], rect[0]), max(rect[3], rect[1]))
        groups = (max(-(-(rect[2] - rect[0]) // wg[0]), 1), max(-(-(rect[3] - rect[1]) // wg[1]), 1), 1)
        params["image"]["rect"] = rect
        params["image"]["tile_rows"], params["image"]["tile_stride"] = groups[1], row_stride(groups[1], self.device.cpu)
        return params, rect, groups

    def _dispatch(self, pipeline, written, gv, settings: RenderSettings, params, rect, groups, prefix):
        """Bind and run one brick's dispatch (``prefix``: the chained prefix to upload, else None);
        its (image, readback) outputs, its state output and its timestamps."""
        d, out = self.device, self.outputs
        gpu = d.gpu
        w, h = settings.size
        resources, images = out.raycast_bindings(written, gv, settings, self.executors.bricks)
        state = out.output("segment_state", (w, h))
        resources["SEGMENT_STATE"] = (state[0],)
        if prefix is not None:
            if self.segment_prefix is None or tuple(self.segment_prefix.extent[:2]) != (w, 2 * h):
                if self.segment_prefix is not None:
                    old, self.segment_prefix = self.segment_prefix, None
                    old.destroy()
                self.segment_prefix = gpu.Image(d.ctx, (w, 2 * h, 1), "rgba32f", gpu.SAMPLED)
            self.segment_prefix.upload(d.submitter, [prefix])
            resources["SEGMENT_PREFIX"] = (self.segment_prefix, d.sampler)
        if settings.count:
            out.counters.fill_zero()
        out.dset.update(resources)
        gpu.run_to_host(d.submitter, pipeline, out.dset, groups, images=images + [state],
                        buffers=[out.counters] if settings.count else [], timestamps=d.timestamps,
                        clear=None if rect == (0, 0, w, h) else (0.0, 0.0, 0.0, 0.0),
                        updates=[(out.params, params.tobytes())])
        return images, state, d.timestamps.read_ns()
