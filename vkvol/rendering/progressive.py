"""Images that refine: the path tracer's accumulation (batches of samples summed on the device,
the mean so far after each), and a multiscale volume rendered coarse first, then at the level
chosen for the view (:func:`render_progressive`)."""

from __future__ import annotations

import numpy as np

from ..contract import layout
from ..scene.framing import default_camera
from ..scene.settings import RenderSettings
from ..sources.multiscale import Multiscale
from .result import RenderResult


class Tracer:
    """The path tracer's dispatches (pathtrace.comp with the RAYCAST bindings) on one
    :class:`~vkvol.rendering.device.Device`, through the renderer's other parts."""

    def __init__(self, device, programs, outputs, executors, passes):
        self.device, self.programs, self.outputs = device, programs, outputs
        self.executors, self.passes = executors, passes
        self.trace_dset = None  # the path tracer's descriptor set, made on first use

    def trace(self, frame, gv, settings: RenderSettings, *, every: int, output, written=None):
        """Path-trace ``settings.spp`` samples in batches of ``every``, yielding a RenderResult of
        the mean so far after each. ``output`` names the renderer's own output image, or is an
        (image, readback) pair the caller owns. Each batch runs the frame's other passes again
        first (each keeps what it made while its inputs hold), so a render between batches cannot
        leave another TF bound. The caller holds the lock during each step."""
        d, out = self.device, self.outputs
        gpu = d.gpu
        *prepare, p = frame.passes
        program = self.programs.helper_program("pathtrace", layout.RAYCAST, "pathtrace.spv", dispatch_base=True)
        if self.trace_dset is None:
            self.trace_dset = gpu.DescriptorSet(program)
        pipeline = program.pipeline(frame.constants)
        w, h = settings.size
        done = 0
        while done < settings.spp:
            if written is None:
                written = self.passes.run(prepare, gv)
            resources, _ = out.raycast_bindings(written, gv, settings, self.executors.bricks)
            written = None
            image, readback = out.output(output, settings.size) if isinstance(output, str) else output
            resources["OUTPUT"] = (image,)
            n = min(every, settings.spp - done)
            self.trace_dset.update(resources)
            gpu.run_accumulate(d.submitter, pipeline, self.trace_dset, p.args["groups"], done, n, image=image,
                               readback=readback, clear=done == 0, timestamps=d.timestamps,
                               updates=[(out.params, frame.params.tobytes())])
            done += n
            t = d.timestamps.read_ns()
            rgba = readback.read(np.float32, w * h * 4).reshape(h, w, 4) / done
            yield RenderResult(rgba=rgba, gpu_ms=(t[1] - t[0]) / 1e6, background=settings.background,
                               metadata={**frame.metadata, "vkvol:spp": str(done), "vkvol:device": d.ctx.device_name})


def render_progressive(renderer, multiscale: Multiscale, camera=None, settings=None, *, level="auto",
                       memory_budget=None, size=None, **options):
    """Render the coarsest level first, then the chosen one (:meth:`Multiscale.choose`), yielding
    each :class:`vkvol.RenderResult` with ``metadata["vkvol:level"]``; one result when the
    chosen level is the coarsest. The coarse level's images are released before the chosen one
    is uploaded, so the two are never resident together (the budget holds for each).

    Parameters
    ----------
    renderer : vkvol.Renderer
    multiscale : Multiscale
    camera : Camera, optional
        Default: the orbit camera framing level 0.
    settings, size, **options
        As :meth:`vkvol.Renderer.render` takes them.
    level, memory_budget
        As :meth:`Multiscale.choose` takes them.
    """
    settings = renderer.settings(settings, size, options)
    coarse = len(multiscale) - 1
    camera = camera or default_camera(multiscale.volume(coarse))
    chosen = multiscale.choose(camera, settings.size, level, memory_budget, settings.gradient, renderer.precision)
    for n in ([coarse, chosen] if chosen != coarse else [chosen]):
        volume = multiscale.volume(n)
        result = renderer.render(volume, camera, settings)
        result.metadata["vkvol:level"] = str(n)
        if n != chosen:
            renderer.release(volume)
        yield result
