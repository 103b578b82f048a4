"""Multi-channel volumes: each channel's transfer function, window and weight, and how a frame
packs them (plain numpy; the shader side is glsl/include/channels.glsl, docs/channels.md).

A multi-channel volume (``Volume(data, channel_axis=...)``, 1 to :data:`MAX_CHANNELS` channels)
is stored as one image with a component per channel, so a sample is one fetch. It is read in
one of two ways:

* **independent channels** (VTK's IndependentComponentsOn, the default): channel k has its own
  :class:`Channel` (TF, window, weight). Each is classified by its TF, and the sample is, in
  premultiplied terms, ``rgb = sum_k w_k a_k c_k`` and ``alpha = min(sum_k w_k a_k, 1)``:
  colours weighted by opacity and weight, opacity the weighted sum (VTK's rule). Where only one
  channel is visible the sample is that channel's own, so channels in disjoint regions render
  exactly as each alone.
* **dependent colour** (``RenderSettings.rgba``, VTK's IndependentComponentsOff): three or four
  channels are the RGB(A) colour; the opacity is the 1D TF's at the fourth component, or with
  three at the luminance (Rec. 709 weights).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..contract import layout
from ..errors import VkvolError
from .skipping import brick_values, empty_radius, event_intervals
from .transfer import TransferFunction, parse_opacity

MAX_CHANNELS = layout.MAX_CHANNELS

#: Colour names a channel's TF may be given as: that colour, with the opacity :data:`COLOR_RAMP`
#: (the look of a fluorescence channel). napari's and Fiji's channel colours.
CHANNEL_COLORS = {
    "green": (0.0, 1.0, 0.0), "magenta": (1.0, 0.0, 1.0), "cyan": (0.0, 1.0, 1.0), "yellow": (1.0, 1.0, 0.0),
    "red": (1.0, 0.0, 0.0), "blue": (0.0, 0.0, 1.0), "gray": (1.0, 1.0, 1.0), "white": (1.0, 1.0, 1.0),
    "orange": (1.0, 0.5, 0.0),
}
#: The colours of channels 0-3 when no TF is given (green and magenta first: the usual pair).
DEFAULT_COLORS = ("green", "magenta", "cyan", "yellow")
#: Linear Rec. 709 luminance weights: the opacity TF's input for three-component colour data.
LUMINANCE = (0.2126, 0.7152, 0.0722)
#: The opacity of a colour name's TF: clear over the bottom 5 % of the window, where a channel's
#: background and camera offset lie (so those bricks are skipped), then a ramp to 1.
COLOR_RAMP = "0:0,0.05:0,1:1"
#: A never-visible event interval (lo > hi).
_NEVER = (1.0e30, -1.0e30)


def color_tf(name: str, opacity=COLOR_RAMP) -> TransferFunction:
    """A TF of one colour of :data:`CHANNEL_COLORS` with the :data:`COLOR_RAMP` opacity (or
    ``opacity`` points: a ``x:a,...`` string or rows)."""
    key = str(name).strip().lower()
    if key not in CHANNEL_COLORS:
        raise VkvolError(f"unknown channel colour {name!r}; choose one of {', '.join(CHANNEL_COLORS)}")
    rgb = CHANNEL_COLORS[key]
    points = parse_opacity(opacity) if isinstance(opacity, str) else opacity
    return TransferFunction([[0.0, *rgb], [1.0, *rgb]], points, None, "rgb", key)


@dataclass(frozen=True)
class Channel:
    """How one channel of a multi-channel volume is classified.

    Parameters
    ----------
    tf : TransferFunction or str, optional
        The channel's colour and opacity; a name of :data:`CHANNEL_COLORS` is that colour with the
        :data:`COLOR_RAMP` opacity. Default: :data:`DEFAULT_COLORS` by channel index.
    window : (lo, hi), optional
        Data values that u = 0 and u = 1 stand for. Default: the TF's domain, else the channel's
        data range.
    weight : float
        Scales the channel's opacity (and so its share of the colour); 0 removes it. VTK's
        component weight. At least 0.
    """

    tf: TransferFunction | str | None = None
    window: tuple | None = None
    weight: float = 1.0

    def __post_init__(self):
        if isinstance(self.tf, str):
            object.__setattr__(self, "tf", color_tf(self.tf))
        if self.tf is not None and not isinstance(self.tf, TransferFunction):
            raise VkvolError(f"a channel's tf must be a vkvol.TransferFunction or a colour name, got "
                             f"{type(self.tf).__name__}")
        if self.window is not None:
            try:
                lo, hi = (float(v) for v in self.window)
            except (TypeError, ValueError):
                raise VkvolError(f"a channel window must be two numbers (lo, hi), got {self.window!r}") from None
            if not (np.isfinite(lo) and np.isfinite(hi) and lo < hi):
                raise VkvolError(f"a channel window must be finite with lo < hi, got {self.window!r}")
            object.__setattr__(self, "window", (lo, hi))
        try:
            weight = float(self.weight)
        except (TypeError, ValueError):
            raise VkvolError(f"a channel weight must be a number, got {self.weight!r}") from None
        if not np.isfinite(weight) or weight < 0:
            raise VkvolError(f"a channel weight must be a finite number >= 0, got {self.weight!r}")
        object.__setattr__(self, "weight", weight)

    def resolved_tf(self, k: int) -> TransferFunction:
        return self.tf if self.tf is not None else color_tf(DEFAULT_COLORS[k % len(DEFAULT_COLORS)])

    def resolved_window(self, k: int, data_range) -> tuple[float, float]:
        if self.window is not None:
            return self.window
        tf = self.resolved_tf(k)
        if tf.domain is not None:
            return tuple(float(v) for v in tf.domain)
        lo, hi = data_range
        return (lo, hi) if hi > lo else (lo, lo + 1.0)


def check_channels(channels) -> tuple:
    """``RenderSettings.channels`` as a tuple of :class:`Channel` (None entries: defaults)."""
    if channels is None:
        return ()
    if isinstance(channels, Channel):
        channels = (channels,)
    try:
        out = tuple(Channel() if c is None else c for c in channels)
    except TypeError:
        raise VkvolError(f"channels must be a sequence of vkvol.Channel, got {channels!r}") from None
    if any(not isinstance(c, Channel) for c in out):
        raise VkvolError("channels must be vkvol.Channel objects (or None for a channel's defaults)")
    if len(out) > MAX_CHANNELS:
        raise VkvolError(f"at most {MAX_CHANNELS} channels, got settings for {len(out)}")
    return out


def check_combination(s, n_channels: int | None) -> None:
    """Refuse, in the library's words, what a multi-channel frame cannot do; ``n_channels`` is the
    volume's count (None: a scalar volume)."""
    if n_channels is None:
        if s.channels:
            raise VkvolError(f"channel settings given for {len(s.channels)} channel(s), but the volume is a scalar "
                             "volume (make a multi-channel one with Volume(data, channel_axis=...))")
        if s.rgba:
            raise VkvolError("rgba colour needs a volume of 3 or 4 channels; this one is a scalar volume")
        return
    if len(s.channels) > n_channels:
        raise VkvolError(f"channel settings given for {len(s.channels)} channels, but the volume has {n_channels}")
    if s.rgba:
        if n_channels not in (3, 4):
            raise VkvolError(f"rgba colour needs a volume of 3 or 4 channels; this one has {n_channels}")
        if s.channels:
            raise VkvolError("rgba colour comes from the data: drop the per-channel settings (the opacity is "
                             "the transfer function's)")
    if s.mode not in ("dvr", "additive", "mip", "minip", "average"):
        raise VkvolError(f"multi-channel volumes render in mode dvr, mip, minip, average or additive, not {s.mode}")
    if s.attenuation is not None:
        raise VkvolError("attenuated MIP of a multi-channel volume is not done yet; drop the attenuation")
    if s.gradient not in ("central", "none"):
        raise VkvolError(f"multi-channel volumes are shaded by central differences of their channels: use gradient "
                         f"mode central or none, not {s.gradient}")
    c = s.classification
    unsupported = [name for name, on in (
        ("a 2D transfer function", c.tf2d is not None), ("gradient-magnitude opacity", c.gradient_opacity is not None),
        ("gradients of opacity", s.gradient_of != "value"), ("shadows", s.shadows != "none"),
        ("ambient occlusion", s.ao), ("capping", s.clip_cap),
        ("label tables", s.labels is not None), ("label overlays", s.overlay is not None),
        ("nearest sampling", s.interpolation == "nearest")) if on]
    if unsupported:
        raise VkvolError(f"multi-channel volumes do not take {', '.join(unsupported)} yet; drop "
                         + ("them" if len(unsupported) > 1 else "it"))


def _hull(alpha) -> tuple[float, float]:
    """One u interval outside which the opacity row is below ALPHA_EPS (skipping.event_intervals)."""
    lo, hi = event_intervals(np.asarray(alpha, np.float32), 4)
    used = lo <= hi
    if not used.any():
        return _NEVER
    return float(lo[used].min()), float(hi[used].max())


def fill_channels(rec, s, facts, tf_alpha) -> tuple[dict, np.ndarray | None]:
    """The ChannelParams record of a frame, its CHANNELS / DEPENDENT constants and the CHANNEL_TF
    rows (None for a scalar volume). ``tf_alpha`` is the 1D TF's opacity row (the dependent
    reading's opacity)."""
    n = facts.channels
    check_combination(s, n)
    constants = {layout.spec_id("CHANNELS"): 0, layout.spec_id("DEPENDENT"): 0}
    if n is None:
        return constants, None
    up = facts.upload
    rows = np.zeros((MAX_CHANNELS, layout.TF_WIDTH, 4), np.float32)
    scale, offset, weight = np.zeros(4), np.zeros(4), np.zeros(4)
    lo_e, hi_e = np.full(4, _NEVER[0]), np.full(4, _NEVER[1])
    if s.rgba:
        c = s.classification  # the window: --range, else a TF's own domain, else the type's
        lo, hi = c.value_range or (tuple(c.tf.domain) if c.tf.domain is not None else default_rgba_window(up))
        a = 1.0 / (hi - lo)
        scale[:], offset[:] = up.scale * a, (up.offset - lo) * a
        lo_e[0], hi_e[0] = _hull(tf_alpha)
        rec["luminance"][:3] = LUMINANCE
        constants[layout.spec_id("DEPENDENT")] = n
    else:
        for k in range(n):
            ch = s.channels[k] if k < len(s.channels) else Channel()
            lo, hi = ch.resolved_window(k, facts.channel_ranges[k])
            a = 1.0 / (hi - lo)
            scale[k], offset[k], weight[k] = up.scale * a, (up.offset - lo) * a, ch.weight
            rows[k] = ch.resolved_tf(k).table(layout.TF_WIDTH)
            if ch.weight > 0:
                lo_e[k], hi_e[k] = _hull(rows[k, :, 3])
        constants[layout.spec_id("CHANNELS")] = n
    rec["scale"], rec["offset"], rec["weight"] = scale, offset, weight
    rec["event_lo"], rec["event_hi"] = lo_e, hi_e
    return constants, rows


def opacity_inputs(s, facts, rec, tf_alpha, rows) -> list:
    """What decides each brick's visibility (``skip_bricks``): per opacity TF, the channel
    combination it reads (non-negative weights over the channels), the u map of that combination
    (u = v * scale + offset in data units) and the TF's opacity row."""
    up, n = facts.upload, facts.channels
    # the record's maps are of texels t = (v - up.offset) / up.scale; back to data units v
    scale = np.asarray(rec["scale"], np.float64) / up.scale
    offset = np.asarray(rec["offset"], np.float64) - scale * up.offset
    if s.rgba:
        w = np.zeros(n)
        if n == 4:
            w[3] = 1.0
        else:
            w[:3] = LUMINANCE
        return [(w, float(scale[0]), float(offset[0]), np.asarray(tf_alpha, np.float32))]
    out = []
    for k in range(n):
        if rec["weight"][k] > 0:
            w = np.zeros(n)
            w[k] = 1.0
            out.append((w, float(scale[k]), float(offset[k]), rows[k, :, 3].copy()))
    return out


def brick_ranges(data: np.ndarray) -> np.ndarray:
    """Per brick and channel, the min and max of the voxels a sample in it may read (the brick and
    a one-voxel apron, as brick_minmax.comp's contract; reference.brick_ranges per channel), in
    data units: shape (grid z, grid y, grid x, channels, 2). Separable: min and max over the
    window along z, then y, then x."""
    b = layout.BRICK_SIZE
    lo = hi = np.asarray(data)
    for axis in range(3):
        n = lo.shape[axis]
        grid = -(-n // b)
        los, his = [], []
        for i in range(grid):
            sl = [slice(None)] * lo.ndim
            sl[axis] = slice(max(i * b - 1, 0), min(i * b + b + 2, n))
            los.append(lo[tuple(sl)].min(axis=axis))
            his.append(hi[tuple(sl)].max(axis=axis))
        lo, hi = np.stack(los, axis=axis), np.stack(his, axis=axis)
    return np.stack([lo, hi], axis=-1).astype(np.float32)


def skip_bricks(ranges: np.ndarray, inputs) -> np.ndarray:
    """The BRICKS buffer of a multi-channel frame: a brick is occupied when any opacity input
    (``opacity_inputs``) may be visible over the range its channel combination takes there (a
    superset for a combination of several channels: the sum of their ranges)."""
    occupied = np.zeros(ranges.shape[:3], bool)
    r = ranges.astype(np.float64)
    for w, scale, offset, alpha in inputs:
        combined = np.stack([r[..., 0] @ w, r[..., 1] @ w], axis=-1)
        values = brick_values(combined, scale, offset, 0.0, alpha)
        occupied |= values[..., 0] >= layout.BRICK_OCCUPIED
    out = np.empty(ranges.shape[:3] + (2,), np.float32)
    out[..., 0] = np.where(occupied, layout.BRICK_OCCUPIED_VALUE, 0.0)
    out[..., 1] = empty_radius(~occupied)
    return out


def default_rgba_window(upload) -> tuple[float, float]:
    """The dependent colour's default window: 0 to the integer type's largest value (8-bit
    colour 0..255), or 0..1 for float data."""
    if upload.fmt.endswith("16"):  # integer data stored as UNORM: its value at texel 1
        return (0.0, float(upload.scale + upload.offset))
    return (0.0, 1.0)


def parse_channel_map(text: str, what: str) -> dict[int, str]:
    """``"0=green,1=magenta"`` -> ``{0: "green", 1: "magenta"}`` (the CLI's per-channel flags)."""
    out: dict[int, str] = {}
    for item in str(text).split(","):
        if not item.strip():
            continue
        key, sep, value = item.partition("=")
        try:
            k = int(key)
        except ValueError:
            k = -1
        if not sep or not value.strip() or not 0 <= k < MAX_CHANNELS:
            raise VkvolError(f"{what}: cannot read {item.strip()!r}; write CHANNEL=VALUE items with CHANNEL "
                             f"0 to {MAX_CHANNELS - 1}, e.g. 0=...,1=...")
        if k in out:
            raise VkvolError(f"{what}: channel {k} is given twice")
        out[k] = value.strip()
    return out


def channels_from_text(tf: str | None, window: str | None, weight: str | None, resolve_tf) -> tuple:
    """The Channels of the CLI's ``--channel-tf``, ``--channel-window`` and ``--channel-weight``
    (``resolve_tf`` turns a preset name or file into a TF; colour names are taken first)."""
    tfs = parse_channel_map(tf, "--channel-tf") if tf else {}
    windows = parse_channel_map(window, "--channel-window") if window else {}
    weights = parse_channel_map(weight, "--channel-weight") if weight else {}
    given = set(tfs) | set(windows) | set(weights)
    if not given:
        return ()
    out = []
    for k in range(max(given) + 1):
        t = tfs.get(k)
        if t is not None:
            t = color_tf(t) if t.lower() in CHANNEL_COLORS else resolve_tf(t)
        win = None
        if k in windows:
            parts = windows[k].split(":")
            try:
                win = tuple(float(v) for v in parts)
                if len(win) != 2:
                    raise ValueError
            except ValueError:
                raise VkvolError(f"--channel-window: channel {k}: write LO:HI, got {windows[k]!r}") from None
        w = 1.0
        if k in weights:
            try:
                w = float(weights[k])
            except ValueError:
                raise VkvolError(f"--channel-weight: channel {k}: write a number >= 0, got {weights[k]!r}") from None
        out.append(Channel(tf=t, window=win, weight=w))
    return tuple(out)


def describe(volume) -> str | None:
    """One line on a volume's channels (``vkvol info``), or None for a scalar volume."""
    n = volume.channels
    if n is None:
        return None
    ranges = ", ".join(f"{k}: {lo:g}..{hi:g}" for k, (lo, hi) in enumerate(volume.channel_ranges))
    return f"{n} ({ranges})"
