"""The ray caster's side of a frame: its parameter and counter buffers, its descriptor set, the
output images (with their readback buffers), and the 1-texel dummies bound where a variant
reads nothing."""

from __future__ import annotations

import numpy as np

from ..contract import layout, modes
from ..scene.settings import RenderSettings


class Outputs:
    """Output images by name, the raycast bindings and their dummies, on one :class:`Device`."""

    def __init__(self, device, program):
        gpu, ctx = device.gpu, device.ctx
        self.device = device
        self.dset = gpu.DescriptorSet(program)
        # Read at every sample: device-local, rewritten inside each frame's command buffer.
        self.params = gpu.Buffer(ctx, layout.RENDER_PARAMS.dtype.itemsize, gpu.buffer_usage("storage"),
                                 location="device")
        self.counters = gpu.Buffer(ctx, 4 * layout.N_COUNTERS, gpu.buffer_usage("storage"))
        self._create_dummies()
        self.dummy_buffer = gpu.Buffer(ctx, 16, gpu.buffer_usage("storage"), location="device")
        self.outputs: dict[str, tuple] = {}  # name -> (image, readback buffer)

    def _create_dummies(self) -> None:
        """Bindings a variant does not read still need something bound: 1-texel dummies."""
        gpu, ctx, submitter = self.device.gpu, self.device.ctx, self.device.submitter
        self.dummy3d = gpu.Image(ctx, (1, 1, 1), "rgba8", gpu.SAMPLED, view="3d")
        self.dummy3d.upload(submitter, [np.zeros((1, 1, 1, 4), np.uint8)])
        self.dummy_storage = gpu.Image(ctx, (1, 1, 1), "rgba32f", gpu.STORAGE)
        gpu.prepare_storage(submitter, self.dummy_storage)
        self.dummy2d = gpu.Image(ctx, (1, 1, 1), "rgba8", gpu.SAMPLED)
        self.dummy2d.upload(submitter, [np.zeros((1, 1, 4), np.uint8)])
        self.dummy_cube = gpu.Image(ctx, (1, 1, 1), "rgba16f", gpu.SAMPLED, view="cube")
        self.dummy_cube.upload(submitter, [np.zeros((6, 1, 1, 4), np.float16)])

    def output(self, name: str, size: tuple[int, int]):
        """The output image ``name`` of ``size`` and its readback buffer (remade when the size changes)."""
        cur = self.outputs.get(name)
        if cur is not None and cur[0].extent[:2] == size:
            return cur
        if cur is not None:  # out of the table first: never handed out destroyed if what follows fails
            del self.outputs[name]
            cur[0].destroy()
            cur[1].destroy()
        self.outputs[name] = self.new_output(size)
        return self.outputs[name]

    def new_output(self, size: tuple[int, int]) -> tuple:
        """An RGBA32F storage image of ``size`` and its readback buffer (the caller owns both)."""
        gpu, ctx = self.device.gpu, self.device.ctx
        img = gpu.Image(ctx, (size[0], size[1], 1), "rgba32f", gpu.STORAGE)
        try:
            buf = gpu.Buffer(ctx, size[0] * size[1] * 16, gpu.buffer_usage("readback"))
        except BaseException:
            img.destroy()
            raise
        return img, buf

    def raycast_bindings(self, written: dict, gv, settings: RenderSettings, bricks) -> tuple[dict, list]:
        """Descriptor bindings of the raycast pass, from what the passes before it ``written``
        (a binding no pass wrote gets its dummy; BRICKS the renderer's ``bricks`` buffer), and its
        (image, readback) outputs."""
        sampler = self.device.sampler
        fmt = modes.gradient(settings.gradient).precomputed_format
        w, h = settings.size
        out = self.output("rgba", (w, h))
        images = [out] + ([self.output("nz", (w, h)), self.output("p", (w, h))] if settings.aov else [])
        storage = (self.dummy_storage,)
        env = written.get("env", (self.dummy_cube, self.dummy_cube))
        grad = written.get(f"gradient_{fmt}", self.dummy3d)
        tf2d = written.get("tf2d", self.dummy2d)
        channel_tf = written.get("channel_tf", self.dummy2d)
        lights = {f"LIGHT_VOLUME{i}": (written.get(f"light_volume{i}", self.dummy3d), sampler)
                  for i in range(layout.MAX_SHADOW_VOLUMES)}
        labels = {"LABEL_TABLE": (written.get("label_table", self.dummy2d), sampler),
                  "OVERLAY": (written.get("overlay", written.get("label_mask", self.dummy3d)), sampler)}
        return {**lights, **labels, "PARAMS": (self.params,), "VOLUME": (gv.image, sampler), "COUNTERS": (self.counters,),
                "SEGMENT_PREFIX": (self.dummy2d, sampler), "SEGMENT_STATE": storage,
                "GRADIENT": (grad, sampler), "TF": (written["tf"], sampler), "TF2D": (tf2d, sampler),
                "CHANNEL_TF": (channel_tf, sampler),
                "BRICKS": (written.get("bricks", written.get("majorants", bricks)),), "OUTPUT": (out[0],),
                "AOV_NZ": (images[1][0],) if settings.aov else storage, "AOV_P": (images[2][0],) if settings.aov else storage,
                "ENV_IRRADIANCE": (env[0], sampler), "ENV_REFLECTION": (env[1], sampler),
                "ENV_CDF": (written.get("env_cdf", self.dummy_buffer),),
                "ENV_LIGHT_VOLUMES": (written.get("env_light_volumes", self.dummy3d), sampler)}, images
