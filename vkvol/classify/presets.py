"""The built-in transfer functions: their points, what each is for, and the lookup by name.

:meth:`vkvol.classify.transfer.TransferFunction.preset` builds a TF from the spec :func:`lookup` returns.
"""

from __future__ import annotations

from typing import NamedTuple

from ..errors import VkvolError


class PresetSpec(NamedTuple):
    """A built-in TF: its points and what it is for."""

    description: str
    color: tuple
    opacity: tuple
    domain: tuple[float, float] | None = None
    color_space: str = "rgb"


_RAMP = ((0.0, 0.0), (1.0, 1.0))
_CT_DOMAIN = (-1024.0, 3071.0)  # air .. the top of 12-bit CT, in HU

#: Built-in transfer functions by name. Normalized ones (domain None) follow the window the
#: renderer picks from the data range or --range; CT ones are in Hounsfield units.
PRESETS: dict[str, PresetSpec] = {
    "default": PresetSpec(
        "the default scene's TF (the MRI head in normalized units): 3D Slicer's MR-Default colours "
        "(dark red, tan, ivory) with opacity rising from 0.08 to 0.38, so skin is translucent "
        "and the brain shows through",
        color=((0.0, 0.0, 0.0, 0.0), (0.0784, 0.168627, 0.0, 0.0),
               (0.1569, 0.403922, 0.145098, 0.0784314), (0.4706, 0.780392, 0.607843, 0.380392),
               (0.8627, 0.847059, 0.835294, 0.788235), (1.0, 0.8537, 0.8425, 0.7975)),
        opacity=((0.0, 0.0), (0.0784, 0.0), (0.1569, 0.15), (0.4706, 0.3), (0.8627, 0.375),
                 (1.0, 0.3804))),
    "grayscale": PresetSpec(
        "black to white, opacity a linear ramp 0 to 1",
        color=((0.0, 0.0, 0.0, 0.0), (1.0, 1.0, 1.0, 1.0)), opacity=_RAMP),
    "iso-like": PresetSpec(
        "benchmark scene: opacity 0 up to 0.45, 0.6 at 0.5, 0.9 from 0.55; grey 0.2 at 0, "
        "0.9 at 0.5, 1.0 at 1",
        color=((0.0, 0.2, 0.2, 0.2), (0.5, 0.9, 0.9, 0.9), (1.0, 1.0, 1.0, 1.0)),
        opacity=((0.0, 0.0), (0.45, 0.0), (0.5, 0.6), (0.55, 0.9), (1.0, 0.9))),
    "hot": PresetSpec(
        "black, red, yellow, white (matplotlib's hot), opacity a linear ramp",
        color=((0.0, 0.0416, 0.0, 0.0), (0.365, 1.0, 0.0, 0.0), (0.746, 1.0, 1.0, 0.0),
               (1.0, 1.0, 1.0, 1.0)),
        opacity=_RAMP),
    "cool-warm": PresetSpec(
        "ParaView's Cool to Warm diverging map (blue, grey-white, red), opacity a linear ramp",
        color=((0.0, 0.23137254902, 0.298039215686, 0.752941176471), (0.5, 0.865, 0.865, 0.865),
               (1.0, 0.705882352941, 0.0156862745098, 0.149019607843)),
        opacity=_RAMP, color_space="diverging"),
    "ct-bone": PresetSpec(
        "3D Slicer's CT-Bone (HU): soft tissue faint red, bone opaque ivory to white",
        color=((-3024.0, 0.0, 0.0, 0.0), (-16.4458, 0.729412, 0.254902, 0.301961),
               (641.385, 0.905882, 0.815686, 0.552941), (3071.0, 1.0, 1.0, 1.0)),
        opacity=((-3024.0, 0.0), (-16.4458, 0.0), (641.385, 0.715686), (3071.0, 0.705882)),
        domain=_CT_DOMAIN),
    "ct-skin": PresetSpec(
        "after 3D Slicer's CT-Skin (HU): an opaque skin-coloured body surface from -500 HU",
        color=((-3024.0, 0.0, 0.0, 0.0), (-1000.0, 0.62, 0.36, 0.18), (-500.0, 0.88, 0.60, 0.29),
               (3071.0, 0.83, 0.66, 1.0)),
        opacity=((-3024.0, 0.0), (-1000.0, 0.0), (-500.0, 1.0), (3071.0, 1.0)),
        domain=_CT_DOMAIN),
    "ct-soft-tissue": PresetSpec(
        "CT soft tissue (HU): faint yellow fat, translucent red muscle and organs, opaque "
        "ivory bone",
        color=((-1024.0, 0.0, 0.0, 0.0), (-100.0, 0.85, 0.75, 0.45), (20.0, 0.75, 0.3, 0.25),
               (80.0, 0.9, 0.45, 0.35), (400.0, 0.95, 0.92, 0.85), (3071.0, 1.0, 1.0, 1.0)),
        opacity=((-1024.0, 0.0), (-300.0, 0.0), (-100.0, 0.002), (20.0, 0.01), (80.0, 0.02),
                 (200.0, 0.05), (400.0, 0.5), (3071.0, 0.8)),
        domain=_CT_DOMAIN),
    "mr-default": PresetSpec(
        "3D Slicer's MR-Default with its 0..255 part stretched over the window: dark red to "
        "tan to white, opacity rising to 0.38",
        color=((0.0, 0.0, 0.0, 0.0), (0.0784, 0.168627, 0.0, 0.0),
               (0.1569, 0.403922, 0.145098, 0.0784314), (0.4706, 0.780392, 0.607843, 0.380392),
               (0.8627, 0.847059, 0.835294, 0.788235), (1.0, 0.8537, 0.8425, 0.7975)),
        opacity=((0.0, 0.0), (0.0784, 0.0), (0.1569, 0.15), (0.4706, 0.3), (0.8627, 0.375),
                 (1.0, 0.3804))),
    "viridis": PresetSpec(
        "matplotlib's viridis at 9 stops chosen for the least error (under 0.02 per channel; "
        "no matplotlib needed), opacity a linear ramp",
        color=((0.0, 0.267, 0.0049, 0.3294), (0.1255, 0.2788, 0.1755, 0.4834),
               (0.251, 0.2297, 0.3224, 0.5457), (0.3765, 0.1727, 0.4488, 0.5579),
               (0.5216, 0.1226, 0.5854, 0.5466), (0.6235, 0.1539, 0.6802, 0.5042),
               (0.7412, 0.3441, 0.78, 0.3974), (0.949, 0.866, 0.8899, 0.096),
               (1.0, 0.9932, 0.9062, 0.1439)),
        opacity=_RAMP),
}


def lookup(name: str) -> tuple[str, PresetSpec]:
    """The preset a name picks (case-insensitive, surrounding blanks ignored).

    Parameters
    ----------
    name : str
        A key of :data:`PRESETS` in any case.

    Returns
    -------
    (str, PresetSpec)
        The preset's key, lower case, and its spec.

    Raises
    ------
    VkvolError
        No preset has that name; the message lists them.
    """
    key = str(name).strip().lower()
    if key not in PRESETS:
        raise VkvolError(f"unknown transfer function preset '{name}'; choose one of: "
                         f"{', '.join(PRESETS)}")
    return key, PRESETS[key]
