"""What every part of a :class:`~vkvol.rendering.renderer.Renderer` speaks to the GPU through."""

from __future__ import annotations


class Device:
    """One Vulkan context and the few objects every part uses on it: the ``gpu`` module, the
    command submitter, the timestamp pair, the linear sampler, and the renderer's workgroup and
    precision. The context destroys them with everything else it owns."""

    def __init__(self, gpu, ctx, workgroup: tuple[int, int], precision: str):
        self.gpu = gpu
        self.ctx = ctx
        self.workgroup = workgroup
        self.precision = precision
        self.submitter = gpu.Submitter(ctx)
        self.timestamps = gpu.Timestamps(ctx, 2)
        self.sampler = gpu.Sampler(ctx, linear=True, max_lod=16.0)

    @property
    def cpu(self) -> bool:
        """Whether the device is a CPU (lavapipe): frames pack their tiles for it."""
        return self.ctx.device_type == "cpu"
