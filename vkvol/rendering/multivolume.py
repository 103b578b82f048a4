"""Several volumes in one scene, intermixed per sample along each ray (docs/multivolume.md).

The scene is data in :mod:`vkvol.scene.volumes`, its frame is packed by :mod:`vkvol.frame.scene`
(pure numpy) and a scene file's ``volumes`` list is read by :mod:`vkvol.config.entries`. This
module holds the small executor the renderer runs the frame with (:class:`MultiVolumeFrames`,
which speaks to ``vkvol.gpu`` through the renderer, never to Vulkan).
"""

from __future__ import annotations

import time

import numpy as np

from ..classify.skipping import brick_values
from ..contract import layout
from ..frame.facts import Pass
from ..frame.scene import SceneFrame, check_settings, default_scene_camera, pack_scene
from ..scene.objects import Camera
from ..scene.settings import RenderSettings
from ..scene.volumes import MAX_VOLUMES, as_scene
from .result import RenderResult


class MultiVolumeFrames:
    """What multi-volume frames need on one Renderer, made on its first such frame: the program,
    its descriptor set, a device-local parameter buffer and one TF image per volume slot. Each
    is created on the renderer's context, which destroys them with everything else it owns."""

    def __init__(self, renderer):
        gpu, ctx = renderer.gpu, renderer.ctx
        self.renderer = renderer
        self.program = renderer.programs.helper_program("multivolume", layout.MULTIVOLUME, "multivolume.spv")
        self.dset = gpu.DescriptorSet(self.program)
        self.params = gpu.Buffer(ctx, layout.MULTIVOLUME_PARAMS.dtype.itemsize, gpu.buffer_usage("storage"),
                                 location="device")
        self.tfs = [gpu.Image(ctx, (layout.TF_WIDTH, layout.TF_ROWS, 1), "rgba32f", gpu.SAMPLED)
                    for _ in range(MAX_VOLUMES)]
        self._tf_bytes = [b""] * MAX_VOLUMES
        # Every volume's BRICKS entries, device-local, grown when a scene needs more room.
        self.bricks = gpu.Buffer(ctx, 8, gpu.buffer_usage("storage"), location="device")
        self._bricks_bytes = b""

    def _upload_bricks(self, frame: SceneFrame, gvs) -> None:
        """The MV_BRICKS buffer of this frame's volumes, TFs and windows (rewritten when they change)."""
        r = self.renderer
        parts = []
        for b, gv in zip(frame.bricks, gvs):
            ranges = r.executors.run_brick_ranges(Pass("brick_ranges"), gv)["brick_ranges"]  # once per volume
            parts.append(brick_values(ranges, b["u_scale"], b["u_offset"], 0.0, b["alpha"]).reshape(-1, 2))
        raw = np.concatenate(parts).tobytes()
        if raw == self._bricks_bytes:
            return
        self._bricks_bytes = b""  # unknown until the upload succeeds
        if self.bricks.size < len(raw):  # the new buffer first: self.bricks is never a destroyed one
            gpu = r.gpu
            bigger = gpu.Buffer(r.ctx, len(raw), gpu.buffer_usage("storage"), location="device")
            self.bricks.destroy()
            self.bricks = bigger
        self.bricks.upload(r.submitter, raw)
        self._bricks_bytes = raw

    def render(self, scene, camera: Camera | None, settings: RenderSettings):
        """One frame (the caller holds the renderer's lock): a RenderResult."""
        wall0 = time.perf_counter()
        r, gpu = self.renderer, self.renderer.gpu
        scene = as_scene(scene)
        check_settings(settings)
        gvs = [r.upload(sv.volume) for sv in scene.volumes]
        camera = camera or default_scene_camera(scene)
        frame = pack_scene(scene, settings, [gv.facts for gv in gvs], camera, workgroup=r.workgroup,
                           cpu_device=r.ctx.device_type == "cpu")
        for i, rows in enumerate(frame.tf_rows):
            raw = rows.tobytes()
            if raw != self._tf_bytes[i]:  # re-upload only when the slot's TF changed
                self._tf_bytes[i] = b""  # unknown until the upload succeeds
                self.tfs[i].upload(r.submitter, [rows])
                self._tf_bytes[i] = raw
        if frame.bricks is not None:
            self._upload_bricks(frame, gvs)
        w, h = settings.size
        out = r.outputs.output("rgba", (w, h))
        resources = {"MV_PARAMS": (self.params,), "MV_OUTPUT": (out[0],), "MV_BRICKS": (self.bricks,)}
        for i in range(MAX_VOLUMES):  # unused slots get the dummies: every binding needs something
            image = gvs[i].image if i < len(gvs) else r.outputs.dummy3d
            resources[f"MV_VOLUME{i}"] = (image, r.sampler)
            resources[f"MV_TF{i}"] = (self.tfs[i] if i < len(gvs) else r.outputs.dummy2d, r.sampler)
        pipeline = self.program.pipeline(frame.constants)
        self.dset.update(resources)
        whole = frame.rect == (0, 0, w, h)
        gpu.run_to_host(r.submitter, pipeline, self.dset, frame.groups, images=[out], timestamps=r.timestamps,
                        clear=None if whole else (0.0, 0.0, 0.0, 0.0),
                        updates=[(self.params, frame.params.tobytes())])
        t = r.timestamps.read_ns()
        rgba = out[1].read(np.float32, w * h * 4).reshape(h, w, 4)
        result = RenderResult(rgba=rgba, gpu_ms=(t[1] - t[0]) / 1e6, background=settings.background,
                              metadata={**frame.metadata, "vkvol:device": r.ctx.device_name})
        result.wall_ms = (time.perf_counter() - wall0) * 1e3
        return result
