"""The interactive viewer: a rendercanvas canvas showing a Renderer's frames as bitmaps.

Input arrives as rendercanvas events (the same dicts from a glfw window, a Qt widget, a
jupyter_rfb widget or, for scripts and tests, :meth:`Viewer.drag` / :meth:`Viewer.scroll` /
:meth:`Viewer.key` on any canvas); the handlers change the camera or the scene and ask the
canvas for a draw. rendercanvas keeps at most one draw pending and merges pointer moves and
wheel steps that arrive before it, so a draw renders the latest input and never falls more
than one frame behind.

Refinement: while a button is held, or for ``idle`` seconds after a wheel step, frames are
rendered at 1/``interaction_scale`` of the canvas size with the ray step multiplied by
``interaction_step`` (the canvas stretches the small bitmap); once the input is idle the
next draw renders the scene at full quality, which is ``vkvol render`` of :attr:`Viewer.scene`.
The path tracer refines by accumulating samples while idle (:mod:`vkvol.viewer.refine`).
"""

from __future__ import annotations

import math
import time
from pathlib import Path

import numpy as np

from ..errors import VkvolError
from ..rendering.renderer import Renderer
from ..rendering.result import save
from ..scene.objects import Camera
from ..util.imageio import check_output_path, encode_png
from ..version import __version__
from .canvas import BUTTONS, LEFT, MIDDLE, RIGHT, bitmap, canvas_class, canvas_loop, check_display, is_widget
from .notebook import viewer_widget
from .orbit import WHEEL_UNITS_PER_STEP, Orbit
from .refine import BATCH_S, Accumulation, batch_size, interaction_settings, progressive
from .state import ViewState, apply_options, default_args

KEYS_HELP = ("drag: orbit, right/middle drag: pan, wheel: zoom, r: reset, m: mode, g: gradient, "
             "t: TF preset, l: lights, e: environment, h: shadows, o: ambient occlusion, s: snapshot, "
             "q/Esc: close")


class Viewer:
    """Turn a volume with the mouse: orbit, pan, zoom, modes, refinement, snapshots.

    Parameters
    ----------
    volume : Volume, str or None
        A :class:`~vkvol.Volume`, a volume file, ``phantom:NAME[:SIZE]``, or None for the MRI
        head (as ``vkvol render`` takes its VOLUME).
    canvas : str or rendercanvas canvas
        ``"auto"`` (rendercanvas picks: a notebook widget in Jupyter, else a desktop window),
        ``"offscreen"`` (no window: scripts and tests), ``"glfw"``, ``"qt"``, ``"jupyter"``, or a
        canvas object made by the caller.
    scene : path, optional
        A ``.toml``/``.json`` scene file or a vkvol image; keyword options win over it.
    idle : float
        Seconds without wheel input after which the view refines.
    interaction_scale, interaction_step : int, float
        While interacting: render 1/scale of the size, with the ray step times ``step``.
    interaction_spp : int
        While interacting in ``pathtrace`` mode: samples per pixel (at most the scene's ``spp``).
    batch_s : float
        Path tracing while idle: seconds one batch of samples should take; the batch size is
        chosen from the cost measured so far.
    every : int, optional
        Path tracing while idle: samples per batch, fixed (instead of chosen from ``batch_s``).
    renderer : Renderer, optional
        Use this renderer (not closed by the viewer) instead of a new one.
    **options
        Scene keys of ``vkvol render`` with scene-file values: ``mode="iso"``,
        ``iso=["0.5"]``, ``tf="ct-bone"``, ``azimuth=30``, ``size=(256, 256)``, ``light=[...]``.

    Notes
    -----
    Controls, angles, factors and the refinement policy: docs/viewer.md.
    """

    def __init__(self, volume=None, *, canvas="auto", scene=None, idle: float = 0.3,
                 interaction_scale: int = 4, interaction_step: float = 2.0, interaction_spp: int = 1,
                 batch_s: float = BATCH_S, every: int | None = None, renderer=None,
                 title: str = "vkvol", _state: ViewState | None = None, **options):
        if not (isinstance(interaction_scale, int) and interaction_scale >= 1):
            raise VkvolError(f"interaction scale must be an integer >= 1, got {interaction_scale!r}")
        if not (math.isfinite(interaction_step) and interaction_step > 0):
            raise VkvolError(f"interaction step must be a positive number, got {interaction_step!r}")
        if isinstance(interaction_spp, bool) or not (isinstance(interaction_spp, int) and interaction_spp >= 1):
            raise VkvolError(f"interaction spp must be an integer >= 1, got {interaction_spp!r}")
        if not (isinstance(batch_s, (int, float)) and math.isfinite(batch_s) and batch_s > 0):
            raise VkvolError(f"batch seconds must be a positive number, got {batch_s!r}")
        if every is not None and (isinstance(every, bool) or not (isinstance(every, int) and every >= 1)):
            raise VkvolError(f"every must be an integer >= 1 or None, got {every!r}")
        self.state = _state if _state is not None else ViewState(volume, scene, options)
        self.idle = float(idle)
        self.interaction_scale = interaction_scale
        self.interaction_step = float(interaction_step)
        self.interaction_spp = interaction_spp
        self.batch_s = float(batch_s)
        self.every = every
        self._accum = None  # the path tracer's accumulation while idle (see refine.Accumulation)
        self._sample_cost: float | None = None  # seconds per sample per pixel, last measured
        self.samples_traced = 0  #: samples per pixel the idle path tracing has traced (all views)
        self._home = self.state.camera
        self._camera = self._home
        self._orbit: Orbit | None = None  # made on the first turn: until then the camera is exact
        self._drag = None  # (button, x0, y0, orbit at the press)
        self._wheel_until = 0.0
        self._last = None  # (RenderResult, quality)
        self._error: BaseException | None = None
        self._frame_times: list[float] = []
        self.stats: dict = {}
        self.on_frame: list = []  # callables(stats) after each frame (the notebook's status line)
        self._snapshots = 0
        self._title = title
        self._own_renderer = renderer is None
        if renderer is None:
            renderer = Renderer(precision=self.state.args.precision,
                                validation=True if getattr(self.state.args, "validate", False) else None)
        self.renderer = renderer
        try:
            self.renderer.upload(self.state.volume)  # once; every frame reuses it
            self._make_canvas(canvas)
        except BaseException:
            self.close()
            raise

    # -- canvas and events ---------------------------------------------------------------------

    def _make_canvas(self, canvas) -> None:
        w, h = self.state.settings.size
        if isinstance(canvas, str):
            cls = canvas_class(canvas)
            check_display(cls)
            try:
                canvas = cls(size=(w, h), title=self._title, update_mode="ondemand")
            except Exception as exc:  # the toolkit could not open a window (no display, no driver)
                raise VkvolError(f"cannot open a {canvas} canvas: {type(exc).__name__}: {exc}") from None
        elif not is_widget(canvas):  # a window the caller made: the view takes its size (a
            # notebook widget has none until the browser reports it, in a resize event)
            pw, ph = canvas.get_physical_size()
            if pw > 0 and ph > 0 and (pw, ph) != (w, h):
                self.state.change(size=(int(pw), int(ph)))
        self.canvas = canvas
        self._context = canvas.get_context("bitmap")
        for handler, kinds in ((self._on_pointer_down, ("pointer_down",)), (self._on_pointer_move, ("pointer_move",)),
                               (self._on_pointer_up, ("pointer_up",)), (self._on_wheel, ("wheel",)),
                               (self._on_key, ("key_down",)), (self._on_resize, ("resize",))):
            canvas.add_event_handler(handler, *kinds)
        canvas.request_draw(self._draw_frame)

    def _canvas_size(self) -> tuple[float, float]:
        w, h = self.canvas.get_logical_size()
        return max(float(w), 1.0), max(float(h), 1.0)

    def _set_orbit(self, orbit: Orbit) -> None:
        self._orbit = orbit
        self._camera = orbit.camera()

    def _current_orbit(self) -> Orbit:
        if self._orbit is None:
            self._orbit = Orbit.of(self._camera)
        return self._orbit

    def _restart(self) -> None:
        """Input arrived: the path tracer's accumulation (if any) starts again."""
        accum, self._accum = self._accum, None
        if accum is not None:
            accum.close()

    def _on_pointer_down(self, event) -> None:
        if event.get("button") in (LEFT, RIGHT, MIDDLE):
            self._restart()
            self._drag = (event["button"], float(event["x"]), float(event["y"]), self._current_orbit())
            self.canvas.request_draw()

    def _on_pointer_move(self, event) -> None:
        if self._drag is None:
            return
        button, x0, y0, start = self._drag
        dx, dy = float(event["x"]) - x0, float(event["y"]) - y0
        w, h = self._canvas_size()
        # From the press, not the last move: merged moves and dropped frames change nothing.
        self._set_orbit(start.rotated(dx, dy, w, h) if button == LEFT else start.panned(dx, dy, h))
        self._restart()
        self.canvas.request_draw()

    def _on_pointer_up(self, event) -> None:
        if self._drag is None:
            return
        self._on_pointer_move(event)
        self._drag = None
        self.canvas.request_draw()  # the refined frame

    def _on_wheel(self, event) -> None:
        steps = -float(event.get("dy", 0.0)) / WHEEL_UNITS_PER_STEP
        if steps == 0:
            return
        base = self._drag[3] if self._drag is not None else None
        self._set_orbit(self._current_orbit().zoomed(steps))
        if base is not None:  # zooming mid-drag: the drag continues from the zoomed view
            self._drag = (*self._drag[:3], base.zoomed(steps))
        self._wheel_until = time.perf_counter() + self.idle
        self._restart()
        self.canvas.request_draw()

    def _on_key(self, event) -> None:
        key = str(event.get("key", "")).lower()
        actions = {"r": self.reset, "m": self.state.next_mode, "g": self.state.next_gradient,
                   "t": self.state.next_tf, "l": self.state.next_lighting, "e": self.state.next_env,
                   "h": self.state.next_shadows, "o": self.state.toggle_ao,
                   "s": self._snapshot_key, "q": self.canvas.close, "escape": self.canvas.close}
        action = actions.get(key)
        if action is None:
            return
        if key != "s":
            self._restart()
        try:
            action()
        except VkvolError as exc:
            self.stats["message"] = str(exc)
        self.canvas.request_draw()

    def _on_resize(self, event) -> None:
        pw, ph = self.canvas.get_physical_size()
        if (pw, ph) != tuple(self.state.settings.size) and pw > 0 and ph > 0:
            self.state.change(size=(int(pw), int(ph)))
            self._restart()
            self.canvas.request_draw()

    def _snapshot_key(self) -> None:
        self.stats["message"] = f"wrote {self.snapshot_next()}"

    def snapshot_next(self):
        """Write a snapshot to the first free ``vkvol-view-NNN.png`` in the current folder
        (the ``s`` key, the notebook's button); returns its path."""
        while True:
            self._snapshots += 1
            path = Path(f"vkvol-view-{self._snapshots:03d}.png")
            if not path.exists():
                break
        self.snapshot(path)
        return path

    # -- drawing ---------------------------------------------------------------------------------

    @property
    def interacting(self) -> bool:
        """Whether input is in progress (a button held, or a wheel step within ``idle`` seconds)."""
        return self._drag is not None or time.perf_counter() < self._wheel_until

    def frame_settings(self, quality: str):
        settings = self.state.settings
        if quality == "full":
            return settings
        return interaction_settings(settings, self.interaction_scale, self.interaction_step, self.interaction_spp)

    def render(self, quality: str = "full"):
        """Render the current view (``"full"`` or ``"interaction"`` quality) and return the
        :class:`~vkvol.RenderResult`, without presenting it."""
        if quality not in ("full", "interaction"):
            raise VkvolError(f"quality must be full or interaction, got {quality!r}")
        accum = self._accum
        if (quality == "full" and accum is not None and accum.finished
                and accum.matches(self._camera, self.state.settings)):
            return accum.result  # the path tracer's finished accumulation: render()'s image
        return self.renderer.render(self.state.volume, self._camera, self.frame_settings(quality))

    def _draw_frame(self) -> None:
        try:
            quality = "interaction" if self.interacting else "full"
            t0 = time.perf_counter()
            if quality == "full" and progressive(self.state.settings):
                result = self._accumulate()
            else:
                self._restart()
                result = self.render(quality)
                if progressive(self.state.settings):
                    self._measured(result, float(result.metadata.get("vkvol:spp", 1)), time.perf_counter() - t0)
            self._context.set_bitmap(bitmap(result))
            self._last = (result, quality)
            self._count_frame(t0, result, quality)
            if quality == "interaction" and self._drag is None:
                self._refine_later()
            if self._accum is not None and not self._accum.finished:
                self._accumulate_later()
        except BaseException as exc:  # rendercanvas logs and swallows draw errors: keep it for draw()
            self._error = exc
            raise

    def _count_frame(self, t0: float, result, quality: str) -> None:
        now = time.perf_counter()
        self._frame_times = [t for t in self._frame_times if now - t < 1.0] + [now]
        h, w = result.rgba.shape[:2]
        ms = (now - t0) * 1e3
        fps = (len(self._frame_times) - 1) / (now - self._frame_times[0]) if len(self._frame_times) > 1 else 0.0
        self.stats.update(frame_ms=ms, render_ms=result.wall_ms, fps=fps, quality=quality, size=(w, h))
        title = f"{self._title}  {self.state.args.mode}  {w}x{h} {quality}  {ms:.0f} ms"
        if fps:
            title += f"  {fps:.1f} fps"
        if "vkvol:spp" in result.metadata:
            spp = int(result.metadata["vkvol:spp"])
            target = self._accum.spp if quality == "full" and self._accum is not None else spp
            self.stats.update(spp=spp, spp_target=target,
                              samples_per_s=self._accum.samples_per_s if quality == "full" and self._accum else None)
            title += f"  {spp}/{target} spp"
        else:
            for k in ("spp", "spp_target", "samples_per_s"):
                self.stats.pop(k, None)
        self.stats["title"] = title
        try:
            self.canvas.set_title(title)
        except Exception:  # a canvas without a title just keeps none
            pass
        for callback in self.on_frame:
            callback(self.stats)

    def _refine_later(self) -> None:
        """Ask for a draw once the wheel has been idle for ``idle`` seconds."""
        loop = canvas_loop(self.canvas)
        delay = max(self._wheel_until - time.perf_counter(), 0.0) + 1e-3
        if loop is not None:
            loop.call_later(delay, self._refine_if_idle)

    # -- the path tracer's accumulation --------------------------------------------------------------

    def _measured(self, result, samples: float, seconds: float) -> None:
        h, w = result.rgba.shape[:2]
        if samples > 0 and seconds > 0:
            self._sample_cost = seconds / (samples * w * h)

    def _batch_size(self, settings) -> int | None:
        return batch_size(settings, self.every, self.batch_s, self._sample_cost)

    def _accumulate(self):
        """One idle draw in pathtrace mode: the next batch of the view's accumulation (started
        anew when the camera or the settings changed), or its finished image again."""
        settings, camera = self.state.settings, self._camera
        accum = self._accum
        if accum is not None and not accum.matches(camera, settings):
            self._restart()
            accum = None
        if accum is None:
            every = self._batch_size(settings)
            # with no cost known yet, one sample measures it and the batch size is chosen after
            accum = self._accum = Accumulation(self.renderer, self.state.volume, camera, settings,
                                               every or 1, calibrating=every is None)
        if accum.finished:
            return accum.result
        t0 = time.perf_counter()
        try:
            result = accum.step()
        except BaseException:
            self._restart()
            raise
        self._measured(result, accum.last_batch, time.perf_counter() - t0)
        self.samples_traced += accum.last_batch
        if accum.calibrating and not accum.finished:
            every = self._batch_size(settings)
            if every > 1:  # restart with batches of the right size (this image is still shown)
                accum.close()
                self._accum = Accumulation(self.renderer, self.state.volume, camera, settings, every)
        return result

    def _accumulate_later(self) -> None:
        """Ask for the next batch's draw once this frame is presented (events first)."""
        loop = canvas_loop(self.canvas)
        if loop is not None:
            loop.call_later(0.0, self._accumulate_if_idle)

    def _accumulate_if_idle(self) -> None:
        if self._accum is not None and not self._accum.finished and not self.interacting:
            self.canvas.request_draw()

    def _refine_if_idle(self) -> None:
        if self._last is not None and self._last[1] == "interaction" and not self.interacting:
            self.canvas.request_draw()

    def _process_events(self) -> None:
        # rendercanvas dispatches submitted events from its scheduler just before a draw; the
        # offscreen canvas has no scheduler, so scripted input is dispatched here, through the
        # same path (merging included).
        self.canvas._process_events()

    def draw(self) -> np.ndarray:
        """Dispatch pending input, draw the canvas now and return the frame: linear,
        premultiplied float32 RGBA ``(h, w, 4)``, as :meth:`vkvol.Renderer.render` returns it
        (smaller while interacting)."""
        self._process_events()
        self._error = None
        self.canvas.force_draw()
        if self._error is not None:
            error, self._error = self._error, None
            raise error
        if self._last is None:
            raise VkvolError("the canvas did not draw (is it closed?)")
        return self._last[0].rgba

    @property
    def frame(self):
        """The :class:`~vkvol.RenderResult` last drawn, or None."""
        return None if self._last is None else self._last[0]

    # -- scripted input (the same events a window sends) -----------------------------------------

    def _submit(self, event_type: str, x: float, y: float, button: int, buttons: tuple, **extra) -> None:
        self.canvas.submit_event({"event_type": event_type, "x": float(x), "y": float(y), "button": button,
                                  "buttons": buttons, "modifiers": (), "ntouches": 0, "touches": {}, **extra})

    def drag(self, start_xy, end_xy, button: str = "left", steps: int = 4, release: bool = True) -> None:
        """Press ``button`` at ``start_xy`` (logical pixels, y down), move to ``end_xy`` in
        ``steps`` moves and release there (unless ``release`` is False: the drag goes on)."""
        if button not in BUTTONS:
            raise VkvolError(f"button must be left, right or middle, got {button!r}")
        b = BUTTONS[button]
        (x0, y0), (x1, y1) = (float(v) for v in start_xy), (float(v) for v in end_xy)
        self._submit("pointer_down", x0, y0, b, (b,))
        for k in range(1, max(int(steps), 1) + 1):
            t = k / max(int(steps), 1)
            self._submit("pointer_move", x0 + t * (x1 - x0), y0 + t * (y1 - y0), 0, (b,))
        if release:
            self._submit("pointer_up", x1, y1, b, ())
        self._process_events()

    def scroll(self, steps: float) -> None:
        """Turn the wheel by ``steps`` notches (positive: zoom in)."""
        w, h = self._canvas_size()
        self.canvas.submit_event({"event_type": "wheel", "dx": 0.0, "dy": -float(steps) * WHEEL_UNITS_PER_STEP,
                                  "x": w / 2, "y": h / 2, "buttons": (), "modifiers": ()})
        self._process_events()

    def key(self, key: str) -> None:
        """Press and release a key (``"r"``, ``"m"``, ...)."""
        for kind in ("key_down", "key_up"):
            self.canvas.submit_event({"event_type": kind, "key": key, "modifiers": ()})
        self._process_events()

    def wait_idle(self) -> None:
        """Wait until the input counts as idle (the next draw refines)."""
        time.sleep(max(self._wheel_until - time.perf_counter(), 0.0))

    # -- the view --------------------------------------------------------------------------------

    @property
    def camera(self):
        """The current :class:`~vkvol.Camera`."""
        return self._camera

    @camera.setter
    def camera(self, camera) -> None:
        if not isinstance(camera, Camera):
            raise VkvolError(f"camera must be a vkvol Camera, got {type(camera).__name__}")
        self._camera, self._orbit = camera, None
        self._restart()
        self.canvas.request_draw()

    @property
    def settings(self):
        """The full-quality :class:`~vkvol.RenderSettings`."""
        return self.state.settings

    def set(self, **options) -> None:
        """Change scene keys (``mode="mip"``, ``tf="ct-bone"``, ``range=(0.1, 0.9)``); nothing
        changes if the result is invalid (VkvolError)."""
        scratch = default_args()
        apply_options(scratch, options)  # checks each value by the schema
        self.state.change(**{k: getattr(scratch, k) for k in options})
        self.state.remember(options)
        self._restart()
        self.canvas.request_draw()

    def switch(self, key: str, choice) -> None:
        """Show ``choice`` for ``key``: ``mode``, ``gradient``, ``tf`` (a preset), ``lighting``
        (see :data:`vkvol.viewer.state.LIGHTINGS`) or ``env`` (None or a built-in); a mode that
        takes no iso values sets them aside until one that does comes back."""
        self.state.switch(key, choice)
        self._restart()
        self.canvas.request_draw()

    def reset(self) -> None:
        """Back to the initial camera."""
        self._camera, self._orbit = self._home, None
        self._restart()
        self.canvas.request_draw()

    @property
    def scene(self) -> str:
        """Scene-file text (TOML) that reproduces the current view with ``vkvol render --scene``."""
        return self.state.scene_text(self._camera, self.state.settings.size)

    def snapshot(self, path) -> None:
        """Render the current view at full quality and write it through :func:`vkvol.save`,
        with the scene in the image's metadata (``vkvol render --scene IMAGE`` reads it)."""
        check_output_path(path)
        result = self.render("full")
        save(path, result, metadata={"vkvol:scene": self.state.scene_json(self._camera, self.state.settings.size),
                                     "vkvol:version": __version__})

    # -- notebooks and lifetime -----------------------------------------------------------------

    @property
    def widget(self):
        """In a notebook (a jupyter_rfb canvas): the canvas under ipywidgets controls for the TF
        preset, the window, mode, gradient and environment, and a status line; else None."""
        if getattr(self, "_widget", None) is None and is_widget(self.canvas):
            self._widget = viewer_widget(self)
        return getattr(self, "_widget", None)

    def _repr_mimebundle_(self, **kwargs):
        widget = self.widget
        if widget is not None:
            return widget._repr_mimebundle_(**kwargs)
        return {"image/png": encode_png(self.render("full").rgba, background=self.state.settings.background)}

    def show(self) -> None:
        """Run the canvas's event loop until the window is closed (desktop canvases)."""
        loop = canvas_loop(self.canvas)
        if loop is None:
            raise VkvolError("this canvas has no event loop to run")
        loop.run()

    def close(self) -> None:
        if getattr(self, "_accum", None) is not None:
            self._restart()  # its images go back to the renderer before the renderer closes
        canvas = getattr(self, "canvas", None)
        if canvas is not None:
            try:
                canvas.close()
            except Exception:
                pass
        renderer, self.renderer = getattr(self, "renderer", None), None
        if renderer is not None and self._own_renderer:
            renderer.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

