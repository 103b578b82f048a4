"""How a view refines: the settings of an interaction frame, and the path tracer's idle
accumulation (batches of samples, sized from the measured cost of one).

The path tracer (``mode="pathtrace"``) refines by accumulating: interaction frames take
``interaction_spp`` samples per pixel at the reduced size; once idle, each draw adds one batch of
samples (:meth:`vkvol.Renderer.render_progressive`, ``every`` samples a batch, chosen from the
measured cost so that a batch takes about ``batch_s`` seconds), presents the mean so far and asks
for the next draw, until the scene's ``spp``. The result is ``vkvol render`` of the scene, since
samples are numbered and added in the same order whatever the batching. Input between two
batches is dispatched before the next draw, which restarts the accumulation.
"""

from __future__ import annotations

import time

from ..contract.modes import RENDER_MODES, SHADOW_RESOLUTIONS
from ..scene.settings import STEP_RANGE

#: A path-tracing batch's seconds when no ``batch_s`` is given (short enough to answer input,
#: long enough that the per-batch readback is a small part of it).
BATCH_S = 0.2


def progressive(settings) -> bool:
    """Whether the mode's image accumulates over batches of samples (the path tracer)."""
    return RENDER_MODES[settings.mode].progressive


def sweeps_every_view(settings) -> bool:
    """Whether a light volume is swept again whenever the camera moves: volume shadows and a
    directional light in camera space (a headlight)."""
    return settings.shadows == "volume" and any(
        light.kind != "point" and light.space == "camera" for light in settings.lights)


def interaction_settings(settings, scale: int, step_factor: float, spp: int):
    """The settings of a frame while interacting: 1/``scale`` of the size, the ray step times
    ``step_factor``, ``spp`` samples per pixel for the path tracer."""
    w, h = settings.size
    step = min(settings.step * step_factor, STEP_RANGE[1])
    extra = {"spp": min(spp, settings.spp)} if progressive(settings) else {}
    if sweeps_every_view(settings):
        # a light that turns with the camera has its light volume swept again at every view:
        # while interacting, sweep it at quarter resolution (about 1/4 of the frame, against
        # 9/10 at full); a world-fixed light's volume is swept once and kept, so it stays full
        extra["shadow_resolution"] = max(("quarter", settings.shadow_resolution), key=SHADOW_RESOLUTIONS.get)
    return settings.replace(size=(max(1, -(-w // scale)), max(1, -(-h // scale))), step=step, **extra)


def batch_size(settings, every: int | None, batch_s: float, sample_cost: float | None) -> int | None:
    """Samples per batch for ``settings``: ``every`` if given, else ``batch_s`` over the
    measured cost of a sample (seconds per sample per pixel; None: no cost measured yet)."""
    if every is not None:
        return min(every, settings.spp)
    if sample_cost is None:
        return None
    w, h = settings.size
    return int(min(max(round(batch_s / (sample_cost * w * h)), 1), settings.spp))


class Accumulation:
    """One view's path-traced samples, added batch by batch while the input is idle.

    Wraps :meth:`vkvol.Renderer.render_progressive` for one camera and settings; :meth:`close`
    gives its images back to the renderer.
    """

    def __init__(self, renderer, volume, camera, settings, every: int, calibrating: bool = False):
        self.camera, self.settings, self.every = camera, settings, int(every)
        self.spp = settings.spp
        self.calibrating = calibrating  # a first batch of one sample, to measure its cost
        self._steps = renderer.render_progressive(volume, camera, settings, every=self.every)
        self.result = None
        self.done = 0
        self.last_batch = 0
        self.seconds = 0.0  # wall time of the batches so far

    def matches(self, camera, settings) -> bool:
        # identity: every change of the view makes a new camera or settings object
        return camera is self.camera and settings is self.settings

    @property
    def finished(self) -> bool:
        return self.done >= self.spp

    @property
    def samples_per_s(self) -> float | None:
        """Samples per pixel per second over the batches so far."""
        return self.done / self.seconds if self.seconds > 0 else None

    def step(self):
        t0 = time.perf_counter()
        result = next(self._steps)
        self.seconds += time.perf_counter() - t0
        done = int(result.metadata["vkvol:spp"])
        self.last_batch, self.done, self.result = done - self.done, done, result
        if self.finished:
            self.close()
        return result

    def close(self) -> None:
        steps, self._steps = self._steps, None
        if steps is not None:
            steps.close()
