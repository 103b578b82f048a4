"""The compute programs of a renderer: the pipeline cache on disk, the ray caster (raycast.spv and
the lean modules) and every pass's helper program, each created once."""

from __future__ import annotations

import os
from pathlib import Path

from ..contract import layout
from ..errors import DeviceError


def pipeline_cache_dir() -> Path | None:
    """Where compiled pipelines persist between processes: ``VKVOL_PIPELINE_CACHE`` names the
    folder (``0`` or empty turns the cache off); by default ``$XDG_CACHE_HOME/vkvol``, else
    ``~/.cache/vkvol``."""
    env = os.environ.get("VKVOL_PIPELINE_CACHE")
    if env is not None:
        return None if env.strip() in ("", "0") else Path(env)
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "vkvol"


class Programs:
    """The renderer's programs on one context, sharing one VkPipelineCache (saved by the renderer's
    close). ``program`` is raycast.spv; ``programs`` holds the helper programs and lean ray
    casters by key, as they are made; ``lean`` the lean ray casters by .spv name."""

    def __init__(self, gpu, ctx):
        self.gpu, self.ctx = gpu, ctx
        self.pipeline_cache = gpu.PipelineCache(ctx, pipeline_cache_dir())
        self.program = self._program(layout.RAYCAST, "raycast.spv")
        self.programs: dict[str, object] = {}
        self.lean = self._lean_programs()

    def _program(self, shader_layout, spv_name: str, dispatch_base: bool = False):
        return self.gpu.Program(self.ctx, shader_layout, spv_name, cache=self.pipeline_cache,
                                dispatch_base=dispatch_base)

    def _lean_programs(self) -> dict:
        """The lean ray casters by .spv name (layout.LEAN_MODULES), loaded (modules only, no
        pipeline) with raycast.spv so that all come from one build; a ``VKVOL_SPV_DIR`` build
        without them (an older tree's, tools/ab_shaders.py) has none and renders with its raycast.spv."""
        programs = {}
        for name in layout.LEAN_MODULES:
            try:
                programs[name] = self.helper_program(name, layout.RAYCAST, name)
            except DeviceError:
                if not os.environ.get("VKVOL_SPV_DIR"):
                    raise
        return programs

    def raycast_program(self, constants: dict):
        """The lean ray caster for these constants (layout.lean_module), else raycast.spv: a lean
        module's pipelines are two to six times faster to create on lavapipe, and render the same
        pixels. All have RAYCAST's set layout, so the renderer's raycast set binds to any."""
        return self.lean.get(layout.lean_module(constants), self.program)

    def helper_program(self, key: str, shader_layout, spv_name: str, dispatch_base: bool = False):
        """A pass's program, created on first use."""
        if key not in self.programs:
            self.programs[key] = self._program(shader_layout, spv_name, dispatch_base)
        return self.programs[key]
