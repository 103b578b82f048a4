"""The viewer's rendercanvas glue: canvas classes by name, the display check, button numbers,
the event loop of a canvas, and the bitmap a frame is shown as."""

from __future__ import annotations

import importlib
import os
import sys

import numpy as np

from ..errors import VkvolError
from ..util.imageio import display_pixels

#: rendercanvas's button numbers (jupyter_rfb's convention).
LEFT, RIGHT, MIDDLE = 1, 2, 3
BUTTONS = {"left": LEFT, "right": RIGHT, "middle": MIDDLE}
CANVASES = ("auto", "offscreen", "glfw", "qt", "jupyter", "pyside6", "pyqt6", "pyqt5", "pyside2", "wx")


def canvas_class(name: str):
    """The rendercanvas class of a canvas name (rendercanvas and the toolkit: the view extra,
    imported by name only when a viewer is made)."""
    try:
        importlib.import_module("rendercanvas")
    except ImportError:
        raise VkvolError("the viewer needs rendercanvas: pip install 'vkvol[view]'") from None
    if name not in CANVASES:
        raise VkvolError(f"unknown canvas {name!r}; use one of {', '.join(CANVASES)} or a rendercanvas canvas")
    try:
        return importlib.import_module(f"rendercanvas.{name}").RenderCanvas
    except ImportError as exc:
        raise VkvolError(f"canvas {name!r} is not available: {exc}") from None


def check_display(cls) -> None:
    """A desktop window needs a display; without one glfw aborts the process (an assertion in
    libglfw), so say so first."""
    module = cls.__module__.rsplit(".", 1)[-1]
    windowless = module in ("offscreen", "jupyter", "anywidget", "stub", "http", "pyodide", "terminal")
    if (not windowless and sys.platform.startswith("linux")
            and not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))):
        raise VkvolError(f"a {module} window needs a desktop: neither DISPLAY nor WAYLAND_DISPLAY is set "
                         "(use canvas='offscreen' without one)")


def is_widget(canvas) -> bool:
    """Whether ``canvas`` is a notebook widget (a jupyter_rfb canvas)."""
    return hasattr(canvas, "_repr_mimebundle_") and hasattr(canvas, "send_frame")


def canvas_loop(canvas):
    """The event loop of the canvas's group, or None (the offscreen canvas has none)."""
    group = getattr(canvas, "_rc_canvas_group", None)
    return group.get_loop() if group is not None else None


def bitmap(result) -> np.ndarray:
    """The uint8 RGBA bitmap a canvas shows of a RenderResult: display pixels over its
    background, opaque."""
    rgb = display_pixels(result.rgba, background=result.background)
    out = np.empty(rgb.shape[:2] + (4,), np.uint8)
    out[..., :3], out[..., 3] = rgb, 255
    return out
