"""Why a render will show nothing, found before rendering (pure numpy, no device).

:func:`blank_reasons` reads the settings and a volume's facts and returns one sentence, in the
library's words, per cause of an image (or of one surface in it) that shows nothing:

* an iso value outside the data's range (a surface needs values on both sides of it);
* a constant volume, which has no surface and, classified, one opacity everywhere;
* a transfer function (1D or 2D, times the gradient-opacity curve) transparent, below
  ``layout.ALPHA_EPS``, over every value the window maps the data to;
* an iso surface of opacity 0;
* a volume with fewer than two voxels along an axis (below).

It reports only what is certain: a cause is listed when the renderer cannot draw anything for
it, whatever the camera (samples are trilinear blends of voxel values, so they stay within the
data's range; the comparisons allow the float rounding of the upload and of the shader). A DVR
image that shows iso surfaces is not blank because its transfer function is transparent, and an
iso value at the data's maximum is no cause (samples on a plateau of the maximum cross it).
``vkvol render`` prints the sentences as one ``vkvol: warning:`` line and still writes the image;
with ``--strict`` that line is the error (exit 2, nothing written).

Degenerate volumes are an error, not a warning. The volume's box is the hull of the voxel
centres (see :mod:`vkvol.sources.volume`), so a volume with one voxel along an axis (1x1x1, 2x1x1, a
single 256x256x1 slice) has a box of no thickness that no ray passes through. Drawing such a
volume as a slab one voxel thick would change that convention for one case; refusing it says
what to do instead (give it a second voxel along that axis, e.g. repeat the slice).
:func:`check_extent` raises :class:`~vkvol.errors.VkvolError` for it (the CLI calls it before
rendering, so ``vkvol render`` exits 2 with or without ``--strict``), and :func:`blank_reasons`
lists the same sentence for callers that only want to know.
"""

from __future__ import annotations

import numpy as np

from ..contract import layout, modes
from ..errors import VkvolError
from .pack import classify_tables  # the opacity bound over u that the frame's events use

_AXES = "xyz"


def _degenerate(dims) -> str | None:
    """The sentence for a box of no thickness, or None when every axis has 2 voxels or more."""
    flat = [_AXES[k] for k, n in enumerate(dims) if int(n) < 2]
    if not flat:
        return None
    shape = "x".join(str(int(n)) for n in dims)
    along = " and ".join(flat) if len(flat) < 3 else "x, y and z"
    return (f"the volume is {shape} voxels: its box (the hull of the voxel centres) has no thickness "
            f"along {along}, so no ray passes through it; a volume needs at least 2 voxels along each axis")


def check_extent(volume) -> None:
    """Refuse a volume whose box has no thickness (fewer than 2 voxels along an axis).

    Parameters
    ----------
    volume : Volume or VolumeFacts
        Anything with ``dims`` (x, y, z voxel counts).

    Raises
    ------
    VkvolError
        Along some axis the volume has a single voxel; the message says which and what to do.
    """
    reason = _degenerate(volume.dims)
    if reason is not None:
        raise VkvolError(f"{reason} (repeat a single slice, e.g. numpy.repeat(data, 2, axis=0), to give it "
                         "thickness)")


def _num(v: float) -> str:
    return f"{float(v):.6g}"


def _tolerance(facts) -> float:
    """Data units by which stored and interpolated values may stray outside the data's range:
    float32 (r32f) or float16 (r16f) rounding of the texels and the shader's float32 arithmetic."""
    lo, hi = (float(v) for v in facts.value_range)
    rel = 2.0 ** -10 if getattr(facts.upload, "fmt", "") == "r16f" else 2.0 ** -20
    return rel * max(hi - lo, abs(lo), abs(hi), 1e-30)


def _opacity_over(alpha: np.ndarray, u0: float, u1: float) -> float:
    """The largest opacity the shader's linear lookup in ``alpha`` (rows at u = i / (n - 1), u
    clamped to [0, 1]) gives for some u in [u0, u1]."""
    n = len(alpha)
    x0 = float(np.clip(u0, 0.0, 1.0)) * (n - 1)
    x1 = float(np.clip(u1, 0.0, 1.0)) * (n - 1)
    return float(np.max(alpha[int(np.floor(x0)):int(np.ceil(x1)) + 1]))


def _values(values) -> str:
    return " and ".join(_num(v) for v in values)


def _iso_reasons(s, vmin: float, vmax: float, tol: float, constant: bool) -> tuple[list[tuple[str, bool]], int]:
    """For the iso surfaces that cannot be drawn, (sentence without its ending, several
    surfaces?) pairs; and how many can be drawn."""
    if constant:  # every sample has the same value: none is on the other side of an iso value
        values = [float(iso.value) for iso in s.iso]
        many = len(values) > 1
        return ([(f"iso value{'s' if many else ''} {_values(values)} {'have' if many else 'has'} no surface "
                  f"in a constant volume (every voxel is {_num(vmin)})", many)] if values else []), 0
    above, below, clear = [], [], []
    for iso in s.iso:
        v = float(iso.value)
        if v > vmax + tol:
            above.append(v)
        elif v < vmin - tol:
            below.append(v)
        elif not float(iso.opacity) > 0:
            clear.append(v)
    out = []
    for values, words in ((above, f"above the data's maximum {_num(vmax)}"),
                          (below, f"below the data's minimum {_num(vmin)}")):
        if values:
            many = len(values) > 1
            out.append((f"iso value{'s' if many else ''} {_values(values)} {'are' if many else 'is'} {words}", many))
    if clear:
        many = len(clear) > 1
        out.append((f"iso surface{'s' if many else ''} at {_values(clear)} {'have' if many else 'has'} opacity 0",
                    many))
    return out, len(s.iso) - len(above) - len(below) - len(clear)


def _classification_reason(s, facts, rmode, lo: float, hi: float, vmin: float, vmax: float, tol: float,
                           constant: bool) -> str | None:
    """The sentence (without its ending) for a classification that makes every sample
    transparent, or None when some sample may be visible."""
    a = 1.0 / (hi - lo)
    _, _, table2d, alpha, _, _ = classify_tables(s, facts, a)
    c = s.classification
    what = "the transfer function"
    if rmode.name == "dvr":
        if table2d is not None:
            what = "the 2D transfer function"
        if c.gradient_opacity is not None and not np.max(c.gradient_opacity[:, 1]) > 0:
            return "the gradient-opacity curve is 0 at every gradient magnitude, so every sample is transparent"
    else:
        alpha = c.tf_table(layout.TF_WIDTH)[:, 3]  # MIP, MinIP and average classify with the 1D TF
    if not np.max(alpha) >= layout.ALPHA_EPS:
        return f"{what} is transparent everywhere (its opacity never reaches {layout.ALPHA_EPS:g})"
    u0, u1 = (vmin - tol - lo) * a, (vmax + tol - lo) * a
    if _opacity_over(alpha, u0, u1) >= layout.ALPHA_EPS:
        return None
    window = f"the window {_num(lo)} to {_num(hi)}"
    if constant:
        return (f"the volume is constant (every voxel is {_num(vmin)}) and {what} is transparent at that "
                f"value (u = {_num((vmin - lo) * a)} in {window})")
    return (f"{what} is transparent over the data's values {_num(vmin)} to {_num(vmax)} "
            f"(u {_num((vmin - lo) * a)} to {_num((vmax - lo) * a)} in {window})")


def blank_reasons(settings, facts) -> list[str]:
    """Why the image of ``settings`` on this volume will show nothing, one sentence per cause.

    Parameters
    ----------
    settings : RenderSettings
    facts : vkvol.frame.facts.VolumeFacts
        The volume's dims, value range and upload (``VolumeFacts.of(volume, upload)``).

    Returns
    -------
    list of str
        Empty when something may be drawn. Each sentence names the cause in the library's
        words and ends with ``nothing to show`` when the whole image stays empty, or with
        ``that surface is not drawn`` for an iso value that fails while something else shows,
        e.g. ``iso value 99999 is above the data's maximum 255: nothing to show``.
    """
    degenerate = _degenerate(facts.dims)
    if degenerate is not None:
        return [f"{degenerate}: nothing to show"]
    s = settings
    rmode = modes.render_mode(s.mode)
    vmin, vmax = (float(v) for v in facts.value_range)
    if s.label_source == "volume" and 0 <= vmin and vmax <= 65535:  # a label map: its table decides
        lo, hi = int(round(vmin)), int(round(vmax))
        if s.label_table.rgba(hi + 1)[lo:, 3].max() > 0:
            return []
        return [f"the label table hides every label from {lo} to {hi}: nothing to show"]
    constant = vmax <= vmin
    tol = _tolerance(facts)
    iso_out, iso_drawn = _iso_reasons(s, vmin, vmax, tol, constant)
    shows = iso_drawn > 0
    volume_out = None
    if rmode.name != "iso":
        lo, hi = s.classification.window(facts.value_range)
        volume_out = _classification_reason(s, facts, rmode, lo, hi, vmin, vmax, tol, constant)
        shows = shows or volume_out is None
    reasons = []
    for text, many in iso_out:
        ending = "nothing to show"
        if shows:
            ending = "those surfaces are not drawn" if many else "that surface is not drawn"
        reasons.append(f"{text}: {ending}")
    if volume_out is not None and not shows:
        reasons.append(f"{volume_out}: nothing to show")
    return reasons
