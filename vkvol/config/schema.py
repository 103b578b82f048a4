"""The render settings' schema: every ``vkvol render`` setting declared once.

Each :class:`Field` says what one setting is: its name (the scene-file key and the argparse
destination), its kind and element type, default, allowed range or choices, help text, flag
spelling, whether its value may name a file, and whether it belongs in a scene file. The CLI
(:mod:`vkvol.cli`) generates its flags from :data:`RENDER_FIELDS`, and :mod:`vkvol.config.scenefile`
reads, checks and writes scene files by the same records, so the two cannot drift apart.

Checking a value raises :class:`FieldError`, whose message says what the value must be without
naming who gave it (``must be a number greater than 0 and less than 180, got 0``); the caller
puts the flag (``argument --fov: ...``) or the scene key (``key 'fov' ...``) in front.

This module knows nothing of argparse.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from ..contract.modes import GRADIENT_OF, GRADIENTS, RENDER_MODES, SHADOW_RESOLUTIONS, SHADOWS, SPECULAR_MODELS
from ..classify.channels import CHANNEL_COLORS
from ..contract.layout import MAX_CLIP_PLANES
from ..scene.settings import (
    MAX_BRICK_SIZE,
    MIN_BRICK_SIZE,
    MAX_AO_SAMPLES,
    MAX_BOUNCES,
    MAX_IMAGE_SIDE,
    MAX_SPP,
    STEP_RANGE,
    ENV_SAMPLING,
    Environment,
)  # the library's limits, written once

#: A field's kinds: a switch, one number or string, a fixed-length tuple of numbers
#: (``count`` of ``element``, written with ``sep``), or a repeatable list of strings.
KINDS = ("bool", "int", "float", "str", "numbers", "strings")


# Every float setting reaches the GPU as a float32, often through a square or a reciprocal
# (distances, 1/tan(fov/2), 1/spacing): magnitudes outside this band overflow there or in numpy.
MAGNITUDE = (1e-18, 1e18)


class FieldError(ValueError):
    """A value a field does not take; the message is what it must be, and what it got."""


@dataclass(frozen=True)
class Range:
    """Allowed numbers: ``lo``/``hi`` bounds (None: unbounded), each closed unless ``*_open``."""

    lo: float | None = None
    hi: float | None = None
    lo_open: bool = False
    hi_open: bool = False

    def __contains__(self, v) -> bool:
        if self.lo is not None and (v <= self.lo if self.lo_open else v < self.lo):
            return False
        return not (self.hi is not None and (v >= self.hi if self.hi_open else v > self.hi))

    def describe(self) -> str:
        """``from 0 to 1``, ``> 0 and <= 1``, ``>= 1`` ... ('' if unbounded)."""
        lo, hi = _num(self.lo), _num(self.hi)
        if self.lo is not None and self.hi is not None and not (self.lo_open or self.hi_open):
            return f"from {lo} to {hi}"
        parts = []
        if self.lo is not None:
            parts.append(f"> {lo}" if self.lo_open else f">= {lo}")
        if self.hi is not None:
            parts.append(f"< {hi}" if self.hi_open else f"<= {hi}")
        return " and ".join(parts)


def _num(v) -> str:
    return "" if v is None else f"{v:g}"


POSITIVE = Range(0, None, lo_open=True)
NON_NEGATIVE = Range(0, None)
UNIT = Range(0, 1)


@dataclass(frozen=True)
class Field:
    """One render setting.

    ``name`` is the scene key and the parsed-argument attribute; ``flags`` the option strings
    (empty: the positional argument); ``off_flag`` the switch that sets a ``bool`` field to
    False (``off_help`` its help). ``range`` bounds every number (each element of a ``numbers``
    field); floats must be finite and within :data:`MAGNITUDE`. ``path``: a string value may name a file or folder (relative ones in a scene file
    are relative to it). ``scene``: the setting is part of a scene (not where or how to write).
    ``group`` and ``exclusive`` arrange the help and say which flags exclude each other;
    ``signed`` values may begin with ``-`` (a negative number), which the CLI must not take
    for a flag.
    """

    name: str
    kind: str
    help: str = ""
    default: Any = None
    flags: tuple[str, ...] | None = None
    off_flag: str | None = None
    off_help: str = ""
    element: type = float
    count: int = 0
    sep: str = ","
    range: Range | None = None
    choices: tuple[str, ...] | None = None
    metavar: str | None = None
    path: bool = False
    scene: bool = True
    group: str = ""
    exclusive: str | None = None
    signed: bool | None = None

    def __post_init__(self):
        if self.kind not in KINDS:
            raise ValueError(f"field {self.name}: kind must be one of {', '.join(KINDS)}, got {self.kind!r}")
        if self.flags is None:  # the usual spelling: --camera-pos for camera_pos
            object.__setattr__(self, "flags", ("--" + self.name.replace("_", "-"),))
        if self.signed is None:
            object.__setattr__(self, "signed", self.kind in ("int", "float", "numbers"))
        if self.kind == "bool" and self.default is None and self.off_flag is None:
            object.__setattr__(self, "default", False)  # a plain switch is off unless given

    @property
    def flag(self) -> str:
        """The long option string (``--camera-pos``), or the name of a positional argument."""
        return self.flags[-1] if self.flags else self.name

    @property
    def takes_value(self) -> bool:
        """Whether the flag reads the next argument (all but switches)."""
        return self.kind != "bool"

    def describe(self, in_file: bool = False) -> str:
        """What a value must be, in words: ``a number from 0 to 1``, ``one of dvr, mip``;
        ``in_file``: as a scene file writes it (lists rather than comma-separated text)."""
        if self.kind == "bool":
            return "true or false"
        if self.kind == "strings":
            return "a string or a list of strings" if in_file else "a string"
        if self.kind == "str":
            return "one of " + ", ".join(self.choices) if self.choices else "a string"
        integer = self.element is int or self.kind == "int"
        bound = f" {self.range.describe()}" if self.range else ""
        if self.kind in ("int", "float"):
            return f"{'an integer' if integer else 'a number'}{bound}"
        if self.sep == "x":
            sides = f" with both sides{bound}" if bound else ""
            return (f"[width, height] or 'WxH'{sides}, e.g. [512, 512]" if in_file
                    else f"WxH{sides}, e.g. 512x512")
        words = "integers" if integer else "numbers"
        each = f", each{bound}" if bound else ""
        return (f"a list of {self.count} {words}{each}" if in_file
                else f"{self.count} comma-separated {words}{each}")

    def _bad(self, got, in_file: bool = False, why: str = "") -> FieldError:
        return FieldError(f"must be {self.describe(in_file)}, got {got!r}{why}")

    def _checked(self, values: list, got, in_file: bool) -> list:
        """``values`` if each is finite (floats) and in range; else FieldError naming ``got``."""
        tiny, huge = MAGNITUDE
        for v in values:
            if isinstance(v, float) and not math.isfinite(v):
                raise self._bad(got, in_file, " (not a finite number)")
            if self.range is not None and v not in self.range:
                raise self._bad(got, in_file)
            if isinstance(v, float) and not (v == 0 or tiny <= abs(v) <= huge):
                raise self._bad(got, in_file, f" (vkvol takes 0 or magnitudes from {tiny:g} to {huge:g})")
        return values

    def from_text(self, text: str, in_file: bool = False):
        """The value of the flag's text (``-127,500,400``, ``512x512``, ``0.5``, ``magma``).

        Raises
        ------
        FieldError
            The text is not a value of this field.
        """
        text = str(text)
        if self.kind in ("str", "strings"):
            if self.choices is not None and text not in self.choices:
                raise self._bad(text, in_file)
            return text
        if self.kind == "bool":
            raise self._bad(text, in_file)
        element = int if self.kind == "int" else self.element
        parts = text.strip().lower().split(self.sep) if self.kind == "numbers" else [text.strip()]
        try:
            values = [element(p) for p in parts]
        except ValueError:
            raise self._bad(text, in_file) from None
        if self.kind == "numbers" and len(values) != self.count:
            raise self._bad(text, in_file)
        values = self._checked(values, text, in_file)
        return tuple(values) if self.kind == "numbers" else values[0]

    def from_value(self, value):
        """A scene file's native value (TOML/JSON) as the parsed flag would hold it.

        Numbers lists and repeatable lists also accept the flag's own text
        (``size = "512x512"``), and repeatable lists numbers (``iso = [0.5]``).

        Raises
        ------
        FieldError
            The value is of the wrong type or out of range.
        """
        if self.kind == "bool":
            if not isinstance(value, bool):
                raise self._bad(value, True)
            return value
        if self.kind in ("int", "float"):
            element = int if self.kind == "int" else float
            if not _is_number(value, element):
                raise self._bad(value, True)
            return self._checked(self._convert([value], element, value), value, True)[0]
        if self.kind == "strings":
            items = [value] if isinstance(value, str) else value
            if not isinstance(items, list) or not all(isinstance(v, str) or _is_number(v) for v in items):
                raise self._bad(value, True)
            return [self.from_text(v if isinstance(v, str) else repr(v), True) for v in items]
        if isinstance(value, str):
            return self.from_text(value, True)
        if self.kind == "numbers":
            if (not isinstance(value, list) or len(value) != self.count
                    or not all(_is_number(v, self.element) for v in value)):
                raise self._bad(value, True)
            return tuple(self._checked(self._convert(value, self.element, value), value, True))
        raise self._bad(value, True)

    def _convert(self, values, element, got) -> list:
        try:
            return [element(v) for v in values]
        except OverflowError:  # a JSON integer too large for a float
            raise self._bad(got, True, " (too large)") from None

    def to_value(self, value):
        """The setting as a scene file holds it: tuples become lists; None stays None."""
        return list(value) if isinstance(value, tuple) else value


def _is_number(value, element=float) -> bool:
    """A JSON/TOML number of ``element``'s kind (an int is a float too; a bool is neither)."""
    if isinstance(value, bool):
        return False
    return isinstance(value, int) or (element is float and isinstance(value, float))


def _vec3(name, help, metavar="X,Y,Z", **kw) -> Field:
    return Field(name, "numbers", help, count=3, metavar=metavar, **kw)


#: Every ``vkvol render`` setting, in the order ``--help`` shows them.
RENDER_FIELDS: tuple[Field, ...] = (
    # output: where and how to write; none of these is part of a scene but size and background
    Field("output", "str", "output .png/.exr/.tif (default vkvol.png); with --turntable a pattern such as "
          "frames/f_%03d.png, or .mp4/.gif", default="vkvol.png", flags=("-o", "--output"),
          scene=False, group="output"),
    Field("size", "numbers", f"WxH, 1 to {MAX_IMAGE_SIDE} per side (default 512x512)", default=(512, 512),
          element=int, count=2, sep="x", range=Range(1, MAX_IMAGE_SIDE), metavar="WxH", group="output"),
    _vec3("background", "linear background colour for PNG/TIFF/video (default black)",
          metavar="R,G,B", default=(0.0, 0.0, 0.0), range=NON_NEGATIVE, group="output"),
    Field("aov", "str", "extra EXR channels: any of normal,position,depth,alpha", scene=False, group="output"),
    Field("turntable", "int", "N frames, the camera's azimuth turning 360/N degrees from one to the next",
          range=Range(1, None), metavar="N", scene=False, group="output"),
    Field("fps", "float", "frames per second of .mp4/.gif (default 24)", default=24.0, range=POSITIVE,
          scene=False, group="output"),
    Field("progress", "bool", "turntable progress bar on stderr: always / never (default: once it runs "
          "longer than a second)", off_flag="--no-progress", scene=False, group="output"),
    Field("strict", "bool", "refuse to write an image that will show nothing (an iso value outside the "
          "data, a transfer function transparent over it): exit 2 instead of warning", scene=False,
          group="output"),
    Field("scene", "str", "read settings from a .toml/.json scene file or a vkvol image; flags win",
          metavar="FILE", path=True, scene=False, group="output"),
    Field("save_scene", "str", "write the effective settings to OUT.toml or OUT.json", metavar="OUT",
          path=True, scene=False, group="output"),

    # volume
    Field("volume", "str", "volume file (.npy/.npz/.nrrd/.nii/.vti/.raw/.tif or a DICOM folder) or "
          "phantom:NAME[:SIZE] (head, sphere, marschner-lobb, torus, labels, cells: two channels); default: the MRI head",
          flags=(), path=True, group="volume"),
    Field("add_volume", "strings", "repeatable: another volume file or phantom:NAME rendered with VOLUME in one "
          "scene, intermixed per sample (docs/multivolume.md; a scene file's 'volumes' list gives each its own "
          "placement, TF, window and opacity)", metavar="FILE", path=True, scene=False, group="volume"),
    _vec3("spacing", "voxel spacing (overrides the file)", metavar="SX,SY,SZ", range=POSITIVE, group="volume"),
    _vec3("origin", "world position of voxel 0,0,0", group="volume"),
    _vec3("shape", "raw files: voxel counts", element=int, range=Range(1, None), group="volume"),
    Field("dtype", "str", "raw files: voxel type, e.g. uint16", group="volume"),
    Field("endian", "str", "raw files: byte order", default="little", choices=("little", "big"), group="volume"),
    Field("frame", "int", "4D NIfTI: which volume (from 0)", default=0, range=NON_NEGATIVE, group="volume"),
    Field("level", "str", "OME-Zarr multiscale: the level to render, auto (default: the one whose voxels "
          "best match the pixels) or N (0 the finest)", metavar="auto|N", group="volume"),
    Field("memory_budget", "str", "OME-Zarr multiscale: device memory the volume may take, e.g. 1GiB or "
          "512MiB: the finest level at or coarser than --level that fits", metavar="SIZE", group="volume"),

    # classification
    Field("mode", "str", ", ".join(f"{m.name}: {m.doc}" for m in RENDER_MODES.values()) + " (default dvr)",
          default="dvr", choices=tuple(RENDER_MODES), group="classification"),
    Field("tf", "str", "transfer-function preset or ParaView JSON file (default: default)", path=True,
          group="classification", exclusive="colors"),
    Field("cmap", "str", "colours from a matplotlib colour map, e.g. viridis, magma, bone (needs matplotlib); "
          "opacity from --opacity, default a ramp 0:0,1:1", metavar="NAME", group="classification",
          exclusive="colors"),
    Field("opacity", "str", "opacity points x:a (x in the window, 0..1), e.g. 0:0,0.3:0,0.5:0.8,1:1; "
          "replaces the opacity of --tf or --cmap", metavar="X:A,...", group="classification"),
    Field("tf2d", "str", "2D transfer function over (value, gradient magnitude) painted as an RGBA image: "
          "columns the window 0..1 left to right, rows |grad u| from 0 at the bottom to --tf2d-max at the "
          "top; colour sRGB-decoded for 8/16-bit files, alpha (opacity per voxel) as stored; replaces --tf "
          "for DVR samples", metavar="FILE.png|FILE.exr", path=True, group="classification", exclusive="tf2d"),
    Field("tf2d_box", "strings", "repeatable: a 2D transfer function of boxes over u (window 0..1) and "
          "|grad u| (window widths per voxel), later boxes over earlier ones, e.g. 0,1,0.05,10:1,0.9,0.8,0.3 "
          "keeps only edges", metavar="U0,U1,M0,M1:R,G,B,A", group="classification", exclusive="tf2d"),
    Field("tf2d_max", "float", "|grad u| of the top row of --tf2d / the table of --tf2d-box (default: the "
          "99th percentile of the volume's |grad u|)", metavar="M", range=POSITIVE, group="classification"),
    Field("range", "numbers", "value window the TF spans (default: the TF's domain, else the data range)",
          count=2, metavar="LO,HI", group="classification"),
    Field("auto", "bool", "window from the histogram: from the Otsu threshold between background and "
          "material to the data maximum, so the background is clear and the TF spans the material; "
          "--range wins over it", group="classification"),
    Field("step", "float", f"ray step in voxels, {STEP_RANGE[0]} to {STEP_RANGE[1]:g} (default 0.5)", default=0.5,
          range=Range(*STEP_RANGE),
          group="classification"),
    Field("iso", "strings", "iso value(s) in data units; repeatable; V1,V2 or V:r,g,b,a",
          metavar="V[:r,g,b[,a]]", signed=True, group="classification"),
    Field("ert", "float", "early ray termination alpha, > 0 and <= 1 (default 0.99)",
          default=0.99, range=Range(0, 1, lo_open=True), group="classification"),
    Field("seed", "int", "jitter seed (default 0)", default=0, group="classification"),
    Field("attenuation", "float", "--mode mip: napari's attenuated MIP with attenuation K >= 0 (each value "
          "is scaled by exp(-K (sum - 1) / step), sum the clamped window values met so far)", metavar="K",
          range=NON_NEGATIVE, group="classification"),
    Field("no_jitter", "bool", "no ray-start jitter: each ray's samples sit at the middle of each step "
          "segment (j = 0.5) instead of at a random offset per pixel", group="classification"),

    # channels (multi-channel volumes: vkvol.classify.channels, docs/channels.md)
    Field("channel_tf", "str", "a multi-channel volume's TF per channel: CHANNEL=NAME items, NAME a colour ("
          + ", ".join(CHANNEL_COLORS) + ": that colour with an opacity ramp), a preset or a ParaView .json file, "
          "e.g. 0=green,1=magenta (default: green, magenta, cyan, yellow)", metavar="C=TF,...", group="channels"),
    Field("channel_window", "str", "value window per channel, e.g. 0=100:2000,1=0:500 (default: each channel's "
          "data range)", metavar="C=LO:HI,...", signed=True, group="channels"),
    Field("channel_weight", "str", "weight per channel, >= 0 (scales its opacity; 0 hides it), e.g. 0=1,1=0.5 "
          "(default 1)", metavar="C=W,...", group="channels"),
    Field("rgba", "bool", "a 3- or 4-channel volume's channels are its RGB(A) colour; the opacity is --tf's at the "
          "4th channel (or the luminance), the window --range (default 0 to the integer maximum, or 0..1)",
          group="channels"),

    # clipping
    Field("clip", "strings", f"repeatable, up to {MAX_CLIP_PLANES}: a world clipping plane keeping the points p with "
          "n.p + d >= 0 (the side the normal points to)", metavar="NX,NY,NZ,D", signed=True, group="clipping"),
    Field("clip_cap", "bool", "shade the faces the clipping planes cut out of visible material with the plane's "
          "normal (DVR, iso)", group="clipping"),
    Field("crop", "str", "crop box: index ranges x0:x1,y0:y1,z0:z1 keep the voxels x0..x1-1 (as data[z0:z1, "
          "y0:y1, x0:x1]); with --crop-world a box in world coordinates", metavar="X0:X1,Y0:Y1,Z0:Z1",
          signed=True, group="clipping"),
    Field("crop_world", "bool", "the --crop box is in world coordinates", group="clipping"),
    Field("crop_invert", "bool", "keep everything but the --crop box", group="clipping"),

    # label maps (docs/labels.md)
    Field("labels", "str", "the volume is a label map coloured by this table: a 3D Slicer colour table or an "
          "ITK-SNAP label description file, or auto (a colour cycle, label 0 transparent); with --overlay it "
          "colours the overlay's labels", metavar="TABLE|auto", path=True, group="labels"),
    Field("label_hide", "str", "labels to hide, e.g. 3,5 or 10-12", metavar="L,...", group="labels"),
    Field("label_show", "str", "show only these labels, e.g. 4,20", metavar="L,...", group="labels"),
    Field("interpolation", "str", "sample the volume trilinearly or at the nearest voxel (default: nearest for "
          "--labels, else linear)", choices=("linear", "nearest"), group="labels"),
    Field("overlay", "str", "a label volume on the same voxel grid drawn over the volume (segmentation over "
          "CT/MRI; colours from --labels, default auto)", metavar="LABELS.nrrd", path=True, group="labels"),
    Field("overlay_opacity", "float", "the overlay's opacity over the volume, 0..1 (default 0.5)", default=0.5,
          range=UNIT, metavar="A", group="labels"),

    # camera
    Field("azimuth", "float", "orbit azimuth in degrees (default 60)", metavar="DEG", group="camera"),
    Field("elevation", "float", "orbit elevation in degrees (default 20)", metavar="DEG", group="camera"),
    Field("zoom", "float", "orbit zoom (>1 is closer)", range=POSITIVE, group="camera"),
    _vec3("camera_pos", "camera position in world units (instead of the orbit)", group="camera"),
    _vec3("camera_target", "point the camera looks at (default: the volume's centre; needs --camera-pos)",
          group="camera"),
    _vec3("up", "camera up (default 0,0,1)", group="camera"),
    Field("fov", "float", "vertical field of view in degrees, between 0 and 180 (default 30)", default=30.0,
          range=Range(0, 180, lo_open=True, hi_open=True), metavar="DEG", group="camera", exclusive="projection"),
    Field("ortho", "float", "orthographic with this world height", metavar="HEIGHT", range=POSITIVE,
          group="camera", exclusive="projection"),

    # shading
    Field("gradient", "str", "gradient estimation (default central)", default="central", choices=tuple(GRADIENTS),
          group="shading"),
    Field("gradient_step", "float", "difference step h in voxels (default 1)", default=1.0, range=POSITIVE,
          metavar="H", group="shading"),
    Field("gradient_threshold", "float", "|grad| below which samples stay unlit (windowed units per voxel; "
          "default 0.001)", default=1e-3, range=NON_NEGATIVE, metavar="G", group="shading"),
    Field("gradient_of", "str", "differentiate the value or the classified opacity (default value)",
          default="value", choices=tuple(GRADIENT_OF), group="shading"),
    Field("gradient_opacity", "str", "modulate opacity by a piecewise-linear g(|grad|), e.g. 0:0,0.05:1",
          metavar="M:F,...", group="shading"),
    Field("ka", "float", "ambient coefficient (default 0.1)", default=0.1, range=NON_NEGATIVE, group="shading"),
    Field("kd", "float", "diffuse coefficient (default 0.7)", default=0.7, range=NON_NEGATIVE, group="shading"),
    Field("ks", "float", "specular coefficient (default 0.2)", default=0.2, range=NON_NEGATIVE, group="shading"),
    Field("shininess", "float", "specular exponent (default 32)", default=32.0, range=POSITIVE, group="shading"),
    Field("specular", "str", "specular model (default blinn)", default="blinn", choices=SPECULAR_MODELS,
          group="shading"),
    Field("light", "strings", "repeatable: headlight[:I] | directional:dx,dy,dz[:I][:r,g,b][:camera] | "
          "point:x,y,z[:I][:att=c,l,q] (default: one headlight)", metavar="SPEC", group="shading"),
    Field("lights", "str", "no Blinn/Phong lights (environment only)", choices=("none",), group="shading"),
    Field("fill", "bool", "add a dim fill light from the upper left", group="shading"),
    Field("two_sided", "bool", "turn each normal toward the viewer, so both faces of a surface are lit "
          "(default)", default=True, off_flag="--one-sided",
          off_help="keep normals as the gradient gives them: faces turned away from the viewer stay dark",
          group="shading"),

    # shadows
    Field("shadows", "str", "; ".join(f"{m.name}: {m.doc}" for m in SHADOWS.values()) + " (default none)",
          default="none", choices=tuple(SHADOWS), group="shadows"),
    Field("shadow_reach", "float", "shadow rays end after this fraction of the volume's diagonal, > 0 and "
          "<= 1 (default 1)", default=1.0, range=Range(0, 1, lo_open=True), metavar="F", group="shadows"),
    Field("shadow_step", "float", f"shadow-ray step in voxels, {STEP_RANGE[0]} to {STEP_RANGE[1]:g} (default 1)",
          default=1.0, range=Range(*STEP_RANGE), metavar="VOXELS", group="shadows"),
    Field("shadow_resolution", "str", "light-volume voxels of 1, 2 or 4 volume voxels (default full)",
          default="full", choices=tuple(SHADOW_RESOLUTIONS), group="shadows"),
    Field("phase", "float", "single scattering with a Henyey-Greenstein phase function of anisotropy G "
          "(-1..1, > 0 forward) instead of Blinn/Phong at the gradient's normal", range=Range(-1, 1), metavar="G",
          group="shadows"),
    Field("scattering_blend", "float", "blend Blinn/Phong and scattering by gradient magnitude and opacity, as "
          "VTK's VolumetricScatteringBlending: 0 surfaces only .. 2 scattering only", range=Range(0, 2),
          metavar="B", group="shadows"),
    Field("ao", "bool", "local ambient occlusion of the ambient and environment terms", group="shadows"),
    Field("ao_radius", "float", "ambient occlusion radius in voxels (default 4)", default=4.0,
          range=Range(0, STEP_RANGE[1], lo_open=True), metavar="VOXELS", group="shadows"),
    Field("ao_samples", "int", f"ambient occlusion directions, 1 to {MAX_AO_SAMPLES} (default 8)", default=8,
          range=Range(1, MAX_AO_SAMPLES), metavar="N", group="shadows"),
    # path tracing (--mode pathtrace): its own group in --help, not the shadows'
    Field("spp", "int", "--mode pathtrace: samples per pixel (default 64)", default=64, range=Range(1, MAX_SPP),
          metavar="N", group="path tracing"),
    Field("bounces", "int", "--mode pathtrace: scattering events after the first a path may have (default 8)",
          default=8, range=Range(0, MAX_BOUNCES), metavar="N", group="path tracing"),
    _vec3("albedo", "--mode pathtrace: single-scattering albedo, 0..1 each (default: the TF colour)",
          metavar="R,G,B", range=UNIT, group="path tracing"),
    Field("env_sampling", "str", "--mode pathtrace with --env: mis: environment light sampled by its luminance "
          "at every collision too, combined with escaping paths by multiple importance sampling; phase: only "
          "phase-sampled paths that leave the volume (default mis)", default="mis", choices=ENV_SAMPLING,
          group="path tracing"),

    # environment
    Field("env", "str", "environment: sky, studio, white, a lat-long/cross image or a folder of faces",
          path=True, group="environment"),
    Field("env_intensity", "float", "environment light scale, >= 0 (default 1)", default=1.0,
          range=NON_NEGATIVE, group="environment"),
    Field("env_rotate", "float", "degrees about the up axis (default 0)", default=0.0, metavar="DEG",
          group="environment"),
    _vec3("env_up", "world direction of the environment's up (default 0,0,1)", default=(0.0, 0.0, 1.0),
          group="environment"),
    Field("env_blur", "float", "reflection roughness from 0 to 1 (mip level; default 0)", default=0.0,
          range=UNIT, group="environment"),
    Field("env_background", "bool", "show the environment behind the volume", group="environment"),
    Field("env_emission", "bool", "add environment light as emission onto the TF colour (classic) instead of "
          "lighting the material", group="environment"),
    Field("env_irradiance", "str", "diffuse environment light: exact (cosine convolution) or sh (order-2 "
          "spherical harmonics, faster, rings around bright spots; default exact)", default="exact",
          choices=Environment.IRRADIANCE, group="environment"),
    Field("env_size", "int", "cube face size for loaded environments, a power of two up to 4096 (default 128)",
          default=128, range=Range(1, 4096), metavar="N", group="environment"),

    # device
    Field("validate", "bool", "run with the Vulkan validation layer", scene=False, group="device"),
    Field("device", "str", "Vulkan device: its index in `vkvol info`, or a name substring (default "
          "VKVOL_DEVICE, else the best GPU)", scene=False, metavar="N", group="device"),
    Field("brick_size", "int", f"render the volume as bricks of N voxels per axis, each its own 3D image with "
          f"ghost voxels ({MIN_BRICK_SIZE} to {MAX_BRICK_SIZE}; volumes beyond one image are bricked anyway; "
          "docs/scaling.md)", metavar="N", range=Range(MIN_BRICK_SIZE, MAX_BRICK_SIZE), group="device"),
    Field("precision", "str", "half: float volumes as R16F (faster on a CPU, less precise)", default="auto",
          choices=("auto", "half"), group="device"),
)

#: The fields by name.
RENDER: dict[str, Field] = {f.name: f for f in RENDER_FIELDS}

# A scene lists what to render (the volume first) before how large an image to make of it.
_IMAGE_KEYS = ("size", "background")


def scene_fields() -> dict[str, Field]:
    """The keys of a scene file: the render settings that describe the picture, not where or how
    it is written; what to render before the image's size and background."""
    fields = [f for f in RENDER_FIELDS if f.scene]
    return {f.name: f for f in sorted(fields, key=lambda f: f.name in _IMAGE_KEYS)}


#: ``vkvol batch``'s own settings (where frames go and where they are rendered); its scene
#: overrides are the scene fields above, less the volume (each scene names its own).
BATCH_FIELDS: tuple[Field, ...] = (
    Field("output", "str", "output pattern: {scene} (the scene file's name), {frame} (the frame of "
          "--turntable/--sweep, from 0) and {index} (the job's number), e.g. out/{scene}_{frame:03d}.png "
          "(default {scene}.png, or {scene}_{frame:03d}.png for several frames a scene)",
          flags=("-o", "--output"), metavar="PATTERN", scene=False, group="batch"),
    Field("workers", "int", "render on a local Dask cluster of N worker processes, one Vulkan device "
          "context and one thread each (needs vkvol[cluster])", metavar="N", range=Range(1, 256),
          scene=False, group="batch", exclusive="cluster"),
    Field("scheduler", "str", "render on the Dask cluster of this scheduler, e.g. tcp://HOST:8786 "
          "(default: serially in this process)", metavar="ADDRESS", scene=False, group="batch",
          exclusive="cluster"),
    Field("turntable", "int", "N frames of each scene, the azimuth turning 360/N degrees from one to the next",
          range=Range(1, None), metavar="N", scene=False, group="batch"),
    Field("sweep", "strings", "repeatable: render each scene for each value of a scene key, e.g. "
          "step=0.25;0.5;1 (several: every combination)", metavar="KEY=V1;V2;...", scene=False,
          group="batch"),
    Field("camera_path", "str", "a .json list of frames, each an object of scene keys applied over each "
          "scene, e.g. [{\"azimuth\": 0, \"zoom\": 1}, {\"camera_pos\": [0, -300, 50]}]", metavar="FILE.json",
          path=True, scene=False, group="batch"),
    Field("retries", "int", "times a failed frame is tried again on the cluster (default 2)", default=2,
          range=Range(0, 100), scene=False, group="batch"),
    Field("progress", "bool", "progress bar on stderr: always / never (default: on a terminal, once it runs "
          "longer than a second)", off_flag="--no-progress", scene=False, group="batch"),
    Field("validate", "bool", "run with the Vulkan validation layer", scene=False, group="device"),
    Field("device", "str", "Vulkan device of each worker: an index in `vkvol info`, or a name substring "
          "(default VKVOL_DEVICE, else the best GPU)", scene=False, metavar="N", group="device"),
)
