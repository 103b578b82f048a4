"""The viewer in a notebook: its jupyter_rfb canvas under ipywidgets controls."""

from __future__ import annotations

from ..lighting.envmap import BUILTINS
from ..errors import VkvolError
from ..contract.modes import GRADIENTS, RENDER_MODES
from ..classify.presets import PRESETS
from .state import SHADOW_CYCLE

NO_ENV = "none"


def viewer_widget(viewer):
    """A VBox: dropdowns (TF preset, mode, gradient, environment), the window range slider and
    a snapshot button, a shadows dropdown and an ambient-occlusion checkbox, the canvas, and a
    status line (frame size, quality, time and rate, samples, or why the last choice was not
    applied)."""
    try:
        import ipywidgets as w  # the notebook extra
    except ImportError:
        raise VkvolError("the notebook controls need ipywidgets: pip install 'vkvol[notebook]'") from None
    state = viewer.state
    args = state.args
    status = w.Label(value="")

    def control(widget, apply):
        def changed(change):
            try:
                apply(change["new"])
            except VkvolError as exc:  # the scene does not take it: say so, keep the picture
                status.value = f"not applied: {exc}"
        widget.observe(changed, names="value")
        return widget

    tf_names = list(PRESETS)
    current_tf = args.tf if args.tf in PRESETS else ("default" if not (args.tf or args.cmap) else None)
    tf = control(w.Dropdown(options=tf_names if current_tf else [("(scene's)", None)] + tf_names,
                            value=current_tf, description="TF"),
                 lambda name: name is not None and viewer.switch("tf", name))
    modes = [m for m, info in RENDER_MODES.items() if not info.needs_iso or state.iso_given]
    mode = control(w.Dropdown(options=modes, value=args.mode, description="mode"),
                   lambda m: viewer.switch("mode", m))
    gradient = control(w.Dropdown(options=list(GRADIENTS), value=args.gradient, description="gradient"),
                       lambda g: viewer.switch("gradient", g))
    envs = [NO_ENV, *BUILTINS] + ([args.env] if args.env and args.env not in BUILTINS else [])
    env = control(w.Dropdown(options=envs, value=args.env or NO_ENV, description="environment"),
                  lambda e: viewer.switch("env", None if e == NO_ENV else e))
    shadows = control(w.Dropdown(options=list(SHADOW_CYCLE), value=args.shadows, description="shadows"),
                      lambda m: viewer.switch("shadows", m))
    ao = control(w.Checkbox(value=bool(args.ao), description="ambient occlusion", indent=False),
                 lambda on: viewer.switch("ao", bool(on)))
    lo, hi = (float(v) for v in state.volume.value_range)
    win = state.settings.classification.window((lo, hi))
    lo, hi = min(lo, win[0]), max(hi, win[1])
    window = control(w.FloatRangeSlider(value=win, min=lo, max=hi, step=(hi - lo) / 512 or 1.0,
                                        description="window", continuous_update=False, readout_format=".4g",
                                        layout=w.Layout(width="420px")),
                     lambda r: viewer.set(range=tuple(r)))

    snapshot = w.Button(description="snapshot", tooltip="write vkvol-view-NNN.png (with its scene) here")

    def snap(_):
        try:
            status.value = f"wrote {viewer.snapshot_next()}"
        except VkvolError as exc:
            status.value = f"no snapshot: {exc}"
    snapshot.on_click(snap)

    def on_frame(stats):
        status.value = stats.get("title", "")
    viewer.on_frame.append(on_frame)
    rows = [w.HBox([tf, mode]), w.HBox([gradient, env]), w.HBox([window, snapshot]), w.HBox([shadows, ao]),
            viewer.canvas, status]
    return w.VBox(rows)
