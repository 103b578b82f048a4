"""``vkvol view``: the render command's flags and scene files, shown in an interactive window."""

from __future__ import annotations

import os
import sys

from ..config import arguments
from ..errors import VkvolError
from .interactive import KEYS_HELP, Viewer
from .state import ViewState


def _check_desktop() -> None:
    """A desktop window needs a display; without one the toolkits fail in their own words."""
    if sys.platform.startswith("linux") and not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
        raise VkvolError("vkvol view needs a desktop: neither DISPLAY nor WAYLAND_DISPLAY is set "
                         "(vkvol render writes images without one)")


def view_command(args, fields: dict, given: set) -> int:
    """Open the window, run its event loop until it is closed; ``fields`` are the scene keys,
    ``given`` the flags on the command line (they win over --scene)."""
    _check_desktop()
    state = ViewState(args=args, given=given)
    arguments.warn_if_blank(args, state.settings, state.volume)
    try:
        import rendercanvas  # noqa: F401  (the view extra)
    except ImportError:
        raise VkvolError("vkvol view needs rendercanvas and glfw: pip install 'vkvol[view]'") from None
    viewer = Viewer(canvas=args.canvas, _state=state, title="vkvol view")
    print(f"vkvol view: {KEYS_HELP}", file=sys.stderr)
    try:
        viewer.show()
    finally:
        viewer.close()
    return 0
