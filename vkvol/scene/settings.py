"""Every render option in one frozen object, validated once, in the library's words.

The CLI, scene files, the bench and the viewer all build a :class:`RenderSettings`;
``Renderer.render(volume, camera, settings)`` only binds, dispatches and reads back. Keyword
arguments to ``render`` are a convenience that builds one (:meth:`RenderSettings.build`).
Strings that name files or presets are resolved at the edge (CLI, scene file); here a
transfer function is a :class:`~vkvol.classify.transfer.TransferFunction` object.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import ClassVar

import numpy as np

from ..contract import layout, modes
from ..classify.channels import check_channels
from ..classify.classification import Classification
from ..classify.labels import LabelTable
from ..errors import VkvolError
from ..sources.volume import Volume
from .objects import Iso, Light, Plane, Shading

MAX_IMAGE_SIDE = 16384
MAX_AO_SAMPLES = 32
MAX_SPP = 1 << 20
MAX_BOUNCES = 1024
#: How the path tracer reaches the environment (RenderSettings.env_sampling).
ENV_SAMPLING = ("mis", "phase")
STEP_RANGE = (0.01, 64.0)  # voxels
# Brick interiors (RenderSettings.brick_size), voxels per axis.
MIN_BRICK_SIZE, MAX_BRICK_SIZE = 8, 4096


def parse_size(size) -> tuple[int, int]:
    """``(width, height)`` as positive integers up to MAX_IMAGE_SIDE."""
    try:
        w, h = (int(v) for v in size)
    except (TypeError, ValueError):
        raise VkvolError(f"image size must be two integers (width, height), got {size!r}") from None
    if not (0 < w <= MAX_IMAGE_SIDE and 0 < h <= MAX_IMAGE_SIDE):
        raise VkvolError(f"image size must be between 1 and {MAX_IMAGE_SIDE} pixels per side, got {w}x{h}")
    return w, h


def _finite(value, what: str) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise VkvolError(f"{what} must be a number, got {value!r}") from None
    if not np.isfinite(v):
        raise VkvolError(f"{what} must be finite, got {v}")
    return v


@dataclass(frozen=True)
class Environment:
    """Environment lighting for a render: a cube map plus how to apply it.

    ``cube`` is a :class:`vkvol.lighting.envmap.CubeMap` (environment space, +y up); ``up`` is the world
    direction that environment +y maps to (fixed in the world: turning the camera does not turn
    the sky); ``rotate`` turns the environment about it (degrees; positive angles turn it
    clockwise seen from above: with up +z, ``rotate=90`` moves what environment +x shows from
    world +x to world -y; tests/rendering/test_pinned.py pins the sense); ``blur`` in [0, 1] picks a
    reflection mip level; ``emission=True`` is the classic fragment program's form: the
    diffuse term is ``kd * E / pi`` without the TF colour (and the specular ``ks * L(r)`` as
    always), added to the lit colour, instead of ``kd * Md * E / pi``. ``irradiance`` picks how
    the diffuse term's irradiance cube is made from ``cube``: ``exact`` (direct cosine
    convolution, <= 1 % from brute force; about 0.04 s for a 128 cube, 0.06 s for 512) or ``sh``
    (order-2 spherical harmonics: 0.002 s / 0.05 s, but it rings around small bright sources;
    errors in README, "Environment lighting").
    """

    cube: object
    intensity: float = 1.0
    rotate: float = 0.0
    up: tuple = (0.0, 0.0, 1.0)
    blur: float = 0.0
    background: bool = False
    emission: bool = False
    irradiance: str = "exact"

    #: The irradiance methods (vkvol.lighting.irradiance.IRRADIANCE_METHODS; here so that the CLI schema need
    #: not import the cube-map module and OpenImageIO with it).
    IRRADIANCE: ClassVar[tuple] = ("exact", "sh")

    def __post_init__(self):
        if self.irradiance not in self.IRRADIANCE:
            raise VkvolError(f"environment irradiance must be one of {', '.join(self.IRRADIANCE)}, "
                             f"got {self.irradiance!r}")
        if _finite(self.intensity, "environment intensity") < 0:
            raise VkvolError(f"environment intensity must be >= 0, got {self.intensity}")
        if not 0.0 <= _finite(self.blur, "environment blur") <= 1.0:
            raise VkvolError(f"environment blur must be between 0 and 1, got {self.blur}")
        _finite(self.rotate, "environment rotation")
        up = np.asarray(self.up, dtype=np.float64)
        if up.shape != (3,) or not np.all(np.isfinite(up)) or not np.any(up):
            raise VkvolError(f"environment up must be a non-zero 3-vector, got {self.up!r}")


@dataclass(frozen=True, eq=False)
class RenderSettings:
    """Every option of one render, validated when made.

    Parameters
    ----------
    size : (width, height)
    mode : ``dvr``, ``mip``, ``minip``, ``average`` or ``iso`` (see :data:`vkvol.contract.modes.RENDER_MODES`)
    step : float
        Ray step in voxels (index-space length; opacity is corrected for it).
    gradient : str
        A gradient mode of :data:`vkvol.contract.modes.GRADIENTS`.
    gradient_of : ``value`` or ``opacity``
        The differentiated field (``opacity``: VTK's normals from the classified opacity).
    classification : Classification
        TF, 2D TF, gradient-opacity curve and window.
    shading : Shading
    lights : sequence of Light
        An empty sequence turns Blinn/Phong lights off.
    iso : sequence of Iso
        Iso surfaces (required for ``mode="iso"``; composited into DVR otherwise).
    jitter, seed : ray-start jitter from a per-pixel hash (deterministic for a seed).
    ert : float
        Early ray termination at this accumulated alpha, in (0, 1].
    aov : bool
        Also return normal, position, depth and alpha channels.
    env : Environment, optional
    count : bool
        Count rays, samples and fetches (slower; for the benchmark).
    background : 3 floats
        Linear RGB under the image when it is flattened (PNG, notebooks).
    skip_empty : bool
        Empty-space skipping (DVR and iso); the image is the same either way.
    shadows : ``none``, ``rays`` or ``volume`` (see :data:`vkvol.contract.modes.SHADOWS`)
        Each light's contribution at a shaded sample is multiplied by the transmittance toward
        it: the TF's opacity (DVR) and every iso surface crossed (its opacity) attenuate light.
    shadow_reach : float
        Shadow rays end after this fraction of the volume's diagonal (in voxels), in (0, 1]
        (VTK's GlobalIlluminationReach); light volumes always reach the volume's edge.
    shadow_step : float
        Shadow-ray step in voxels, and the longest sampling interval of a light-volume sweep.
    shadow_resolution : ``full``, ``half`` or ``quarter``
        Light-volume voxel size: 1, 2 or 4 volume voxels per side.
    phase : float, optional
        Henyey-Greenstein anisotropy g in [-1, 1]: lights shade samples by single scattering
        (kd * colour * T * 4 pi p_HG, no normal) instead of Blinn/Phong at the gradient's normal.
    scattering_blend : float, optional
        VTK's VolumetricScatteringBlending in [0, 2]: both models, mixed by the gradient's
        magnitude and the sample's opacity (0 surfaces only, 2 scattering only; the formula is in
        glsl/include/scattering.glsl and docs/shadows.md). ``phase`` defaults to 0 with it.
    ao : bool
        Local ambient occlusion: the ambient and environment terms are multiplied by the mean
        transmittance over ``ao_samples`` directions marched ``ao_radius`` voxels.
    spp, bounces, albedo : ``mode="pathtrace"``
        Samples per pixel; scattering events after the first a path may have; the
        single-scattering albedo (3 floats in [0, 1]; default the TF colour). The medium's
        extinction is ``-ln(1 - a)`` per voxel length for the TF's opacity ``a``; ``phase`` is
        its Henyey-Greenstein anisotropy (default 0).
    env_sampling : ``mis`` or ``phase``
        ``mode="pathtrace"`` with ``env``: ``mis`` (default) also draws a direction from the
        environment's luminance at every collision (next-event estimation) and weights it against
        the phase-sampled paths that leave the volume by multiple importance sampling;
        ``phase`` reaches the environment only by phase-sampled paths (docs/shadows.md).
    clip : sequence of Plane
        Up to ``layout.MAX_CLIP_PLANES`` world-space clipping planes; the points on the side each
        normal points to are kept. Rays are cut to the kept interval before they are marched.
    clip_cap : bool
        Shade the cut face where a plane cuts visible material, with the plane's normal
        (docs/clipping.md gives the rule); DVR and iso.
    crop : ((x0, x1), (y0, y1), (z0, z1)), optional
        A crop box. In index coordinates (the default) it keeps the voxels ``x0 .. x1 - 1`` (as
        ``data[z0:z1, y0:y1, x0:x1]``), i.e. their cells ``[x0 - 0.5, x1 - 0.5]``; with
        ``crop_world`` it is the world box ``[x0, x1] x [y0, y1] x [z0, z1]``.
    crop_world, crop_invert : bool
        The box is in world coordinates; keep everything but the box.
    attenuation : float, optional
        ``mode="mip"``: napari's attenuated MIP with attenuation K >= 0 (docs/clipping.md).
    interpolation : ``linear``, ``nearest`` or None
        How the volume is sampled: trilinearly, or at the nearest voxel (exact values). None
        (automatic, :attr:`sampling` says which): ``nearest`` for a label volume (``labels``
        without ``overlay``), else ``linear``.
    labels : LabelTable or ``"auto"``, optional
        The volume is a label map coloured by this categorical table (docs/labels.md); with
        ``overlay``, the table colours the overlay's labels instead. DVR only.
    overlay : Volume, optional
        A label volume on the same voxel grid, drawn over this intensity volume (default table
        ``auto``); sampled at the same index coordinates, at the nearest voxel.
    overlay_opacity : float
        The label layer's opacity over the intensity sample, 0..1 (times each label's opacity).
    channels : sequence of Channel
        A multi-channel volume's per-channel TF, window and weight (:class:`vkvol.classify.channels.Channel`;
        channels beyond the sequence, and None entries, take the defaults). docs/channels.md.
    rgba : bool
        A 3- or 4-channel volume's channels are its colour (RGB, with opacity from ``tf`` at the
        fourth channel or at the luminance), windowed by ``value_range`` (default 0 to the
        integer type's maximum, or 0..1).
    brick_size : int, optional
        Render the volume as bricks of at most this many voxels per axis (their interiors), each
        its own 3D image with ghost voxels (docs/scaling.md); volumes beyond one image's limits
        are bricked whatever this says. 8 to MAX_BRICK_SIZE.
    """

    size: tuple = (256, 256)
    mode: str = "dvr"
    step: float = 0.5
    gradient: str = "central"
    gradient_of: str = "value"
    classification: Classification = field(default_factory=Classification)
    shading: Shading = field(default_factory=Shading)
    lights: tuple = (Light("headlight"),)
    iso: tuple = ()
    jitter: bool = True
    seed: int = 0
    ert: float = 0.99
    aov: bool = False
    env: Environment | None = None
    count: bool = False
    background: tuple = (0.0, 0.0, 0.0)
    skip_empty: bool = True
    shadows: str = "none"
    shadow_reach: float = 1.0
    shadow_step: float = 1.0
    shadow_resolution: str = "full"
    phase: float | None = None
    scattering_blend: float | None = None
    ao: bool = False
    ao_radius: float = 4.0
    ao_samples: int = 8
    spp: int = 64
    bounces: int = 8
    albedo: tuple | None = None
    env_sampling: str = "mis"
    clip: tuple = ()
    clip_cap: bool = False
    crop: tuple | None = None
    crop_world: bool = False
    crop_invert: bool = False
    attenuation: float | None = None
    interpolation: str | None = None
    labels: object = None
    overlay: object = None
    overlay_opacity: float = 0.5
    channels: tuple = ()
    rgba: bool = False
    brick_size: int | None = None

    def __post_init__(self):
        set_ = object.__setattr__.__get__(self)  # frozen: normalize through the base setter
        set_("size", parse_size(self.size))
        set_("mode", modes.render_mode(self.mode).name)
        set_("gradient", modes.gradient(self.gradient).name)
        if str(self.gradient_of) not in modes.GRADIENT_OF:
            raise VkvolError(f"gradient-of must be value or opacity, got {self.gradient_of!r}")
        set_("gradient_of", str(self.gradient_of))
        set_("lights", tuple(self.lights))
        set_("iso", tuple(self.iso))
        step = _finite(self.step, "step")
        if not STEP_RANGE[0] <= step <= STEP_RANGE[1]:
            raise VkvolError(f"step must be between {STEP_RANGE[0]} and {STEP_RANGE[1]:g} voxels, got {self.step}")
        set_("step", step)
        if not 0 < _finite(self.ert, "early ray termination alpha") <= 1:
            raise VkvolError(f"early ray termination alpha must be in (0, 1], got {self.ert}")
        set_("background", tuple(float(v) for v in self.background))
        self._check_shadows(set_)
        self._check_clip(set_)
        self._check_labels(set_)
        set_("channels", check_channels(self.channels))
        set_("rgba", bool(self.rgba))
        self._check_types()
        self._check_combinations()

    def _check_shadows(self, set_) -> None:
        if str(self.shadows) not in modes.SHADOWS:
            raise VkvolError(f"shadows must be one of {', '.join(modes.SHADOWS)}, got {self.shadows!r}")
        set_("shadows", str(self.shadows))
        if str(self.shadow_resolution) not in modes.SHADOW_RESOLUTIONS:
            raise VkvolError(f"shadow resolution must be one of {', '.join(modes.SHADOW_RESOLUTIONS)}, "
                             f"got {self.shadow_resolution!r}")
        set_("shadow_resolution", str(self.shadow_resolution))
        reach = _finite(self.shadow_reach, "shadow reach")
        if not 0 < reach <= 1:
            raise VkvolError(f"shadow reach must be in (0, 1] (a fraction of the volume's diagonal), got {reach}")
        set_("shadow_reach", reach)
        step = _finite(self.shadow_step, "shadow step")
        if not STEP_RANGE[0] <= step <= STEP_RANGE[1]:
            raise VkvolError(f"shadow step must be between {STEP_RANGE[0]} and {STEP_RANGE[1]:g} voxels, got {step}")
        set_("shadow_step", step)
        if self.phase is not None:
            phase = _finite(self.phase, "phase anisotropy")
            if not -1 <= phase <= 1:
                raise VkvolError(f"phase anisotropy g must be between -1 and 1, got {phase}")
            set_("phase", phase)
        if self.scattering_blend is not None:
            blend = _finite(self.scattering_blend, "scattering blend")
            if not 0 <= blend <= 2:
                raise VkvolError(f"scattering blend must be between 0 and 2, got {blend}")
            set_("scattering_blend", blend)
        set_("ao", bool(self.ao))
        radius = _finite(self.ao_radius, "ambient occlusion radius")
        if not 0 < radius <= STEP_RANGE[1]:
            raise VkvolError(f"ambient occlusion radius must be > 0 and <= {STEP_RANGE[1]:g} voxels, got {radius}")
        set_("ao_radius", radius)
        if not isinstance(self.ao_samples, (int, np.integer)) or not 1 <= self.ao_samples <= MAX_AO_SAMPLES:
            raise VkvolError(f"ambient occlusion samples must be an integer from 1 to {MAX_AO_SAMPLES}, "
                             f"got {self.ao_samples!r}")
        set_("ao_samples", int(self.ao_samples))
        self._check_path(set_)
        self._check_bricks(set_)

    def _check_clip(self, set_) -> None:
        clip = tuple(self.clip) if not isinstance(self.clip, Plane) else (self.clip,)
        if any(not isinstance(x, Plane) for x in clip):
            raise VkvolError("clipping planes must be vkvol.Plane objects")
        if len(clip) > layout.MAX_CLIP_PLANES:
            raise VkvolError(f"at most {layout.MAX_CLIP_PLANES} clipping planes, got {len(clip)}")
        set_("clip", clip)
        for name in ("clip_cap", "crop_world", "crop_invert"):
            set_(name, bool(getattr(self, name)))
        if self.clip_cap and not clip:
            raise VkvolError("capping needs at least one clipping plane")
        if self.crop is not None:
            try:
                box = tuple((float(lo), float(hi)) for lo, hi in self.crop)
            except (TypeError, ValueError):
                raise VkvolError(f"crop box must be three (lo, hi) pairs, got {self.crop!r}") from None
            if len(box) != 3 or not all(np.isfinite(v) for r in box for v in r):
                raise VkvolError(f"crop box must be three (lo, hi) pairs of finite numbers, got {self.crop!r}")
            if any(lo >= hi for lo, hi in box):
                raise VkvolError(f"crop box must have lo < hi on every axis, got {self.crop!r}")
            set_("crop", box)
        elif self.crop_world or self.crop_invert:
            raise VkvolError("crop world / crop invert need a crop box")
        if self.attenuation is not None:
            k = _finite(self.attenuation, "attenuation")
            if k < 0:
                raise VkvolError(f"attenuation must be >= 0, got {k}")
            if self.mode != "mip":
                raise VkvolError(f"attenuation works with render mode mip, not {self.mode}")
            set_("attenuation", k)
        if (clip or self.crop is not None) and self.mode == "pathtrace":
            raise VkvolError("the path tracer does not clip or crop yet; drop the clipping planes and the crop box")

    @property
    def sampling(self) -> str:
        """The interpolation used: ``interpolation``, or when None ``nearest`` for a label volume."""
        if self.interpolation is not None:
            return self.interpolation
        return "nearest" if self.label_source == "volume" else "linear"

    @property
    def label_table(self):
        """The LabelTable that colours the labels: ``labels``, or ``auto`` for an overlay without one."""
        if self.labels is None and self.overlay is not None:
            return LabelTable.auto()
        return self.labels

    @property
    def label_source(self) -> str:
        """Where labels come from: ``none``, ``volume`` (a label map) or ``overlay``."""
        if self.overlay is not None:
            return "overlay"
        return "volume" if self.labels is not None else "none"

    def _check_labels(self, set_) -> None:
        if self.overlay is not None and not isinstance(self.overlay, Volume):
            raise VkvolError(f"overlay must be a vkvol Volume (a label volume), got {type(self.overlay).__name__}")
        labels = self.labels
        if isinstance(labels, str) and labels.strip().lower() == "auto":
            labels = LabelTable.auto()
        elif labels is not None and not isinstance(labels, LabelTable):
            raise VkvolError("labels must be 'auto' or a vkvol LabelTable (read a Slicer or ITK-SNAP file "
                             "with vkvol.LabelTable.read)")
        set_("labels", labels)
        if self.interpolation not in (None, "linear", "nearest"):
            raise VkvolError(f"interpolation must be linear or nearest, got {self.interpolation!r}")
        op = _finite(self.overlay_opacity, "overlay opacity")
        if not 0 <= op <= 1:
            raise VkvolError(f"overlay opacity must be from 0 to 1, got {op}")
        set_("overlay_opacity", op)
        if self.sampling == "nearest" and self.mode == "pathtrace":
            raise VkvolError("the path tracer samples the volume linearly; drop nearest interpolation")
        source = self.label_source
        if source == "none":
            return
        what = "a label volume" if source == "volume" else "an overlay"
        if source == "volume" and self.interpolation == "linear":
            raise VkvolError("a label volume is sampled at the nearest voxel: linear interpolation would "
                             "invent labels where two labels meet; drop interpolation linear")
        if self.mode != "dvr":
            raise VkvolError(f"{what} renders with mode dvr, not {self.mode}")
        g = modes.gradient(self.gradient)
        if source == "volume" and self.gradient not in ("none", "central"):
            raise VkvolError("a label volume's normals come from its smoothed label mask: use gradient "
                             f"central (or none for flat colours), not {self.gradient}")
        if g.directional:
            raise VkvolError(f"{what} needs a normal, and gradient mode {g.name} estimates none; use central")
        c = self.classification
        if (self.iso or c.tf2d is not None or c.gradient_opacity is not None or self.shadows != "none" or self.ao
                or self.phase is not None or self.scattering_blend is not None):
            raise VkvolError(f"{what} works with a 1D transfer function, lights and environment light; drop "
                             "iso values, the 2D TF, gradient opacity, shadows, ambient occlusion and scattering")
    def _check_bricks(self, set_) -> None:
        b = self.brick_size
        if b is None:
            return
        if isinstance(b, bool) or not isinstance(b, (int, np.integer)) or not MIN_BRICK_SIZE <= b <= MAX_BRICK_SIZE:
            raise VkvolError(f"brick size must be an integer from {MIN_BRICK_SIZE} to {MAX_BRICK_SIZE} voxels, got {b!r}")
        set_("brick_size", int(b))
        if self.mode == "pathtrace" or self.shadows != "none" or self.ao:
            raise VkvolError("bricked volumes render DVR, MIP, MinIP, average and iso without shadows or "
                             "ambient occlusion; drop the brick size, shadows, ao or the path tracer")
        if self.attenuation is not None:
            raise VkvolError("attenuated MIP does not render bricked yet; drop the brick size or the attenuation")

    def _check_path(self, set_) -> None:
        for name, hi in (("spp", MAX_SPP), ("bounces", MAX_BOUNCES)):
            value = getattr(self, name)
            lo = 1 if name == "spp" else 0
            if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or not lo <= value <= hi:
                raise VkvolError(f"{name} must be an integer from {lo} to {hi}, got {value!r}")
            set_(name, int(value))
        if self.albedo is not None:
            try:
                albedo = tuple(float(v) for v in self.albedo)
            except (TypeError, ValueError):
                raise VkvolError(f"albedo must be three numbers from 0 to 1, got {self.albedo!r}") from None
            if len(albedo) != 3 or not all(0 <= v <= 1 for v in albedo):
                raise VkvolError(f"albedo must be three numbers from 0 to 1, got {self.albedo!r}")
            set_("albedo", albedo)
        if str(self.env_sampling) not in ENV_SAMPLING:
            raise VkvolError(f"env sampling must be one of {', '.join(ENV_SAMPLING)}, got {self.env_sampling!r}")
        set_("env_sampling", str(self.env_sampling))

    def _check_types(self) -> None:
        checks = (("classification", Classification), ("shading", Shading))
        for name, cls in checks:
            if not isinstance(getattr(self, name), cls):
                raise VkvolError(f"{name} must be a vkvol {cls.__name__}, got {type(getattr(self, name)).__name__}")
        if any(not isinstance(x, Light) for x in self.lights):
            raise VkvolError("lights must be vkvol.Light objects")
        if any(not isinstance(x, Iso) for x in self.iso):
            raise VkvolError("iso values must be vkvol.Iso objects")
        if self.env is not None and not isinstance(self.env, Environment):
            raise VkvolError(f"env must be a vkvol Environment, got {type(self.env).__name__}")
        if len(self.lights) > layout.MAX_LIGHTS:
            raise VkvolError(f"at most {layout.MAX_LIGHTS} lights, got {len(self.lights)}")
        if len(self.iso) > layout.MAX_ISO:
            raise VkvolError(f"at most {layout.MAX_ISO} iso values, got {len(self.iso)}")

    def _check_combinations(self) -> None:
        rmode, g = modes.render_mode(self.mode), modes.gradient(self.gradient)
        if rmode.needs_iso and not self.iso:
            raise VkvolError(f"render mode {rmode.name} needs at least one iso value")
        if self.iso and not rmode.takes_iso:
            raise VkvolError(f"iso values work with render mode dvr or iso, not {rmode.name}")
        if self.gradient_of == "opacity" and g.precomputed_format:
            raise VkvolError("gradients of opacity cannot be precomputed (the stored gradients are the "
                             "value's); use gradient mode central, forward, backward, central4 or trilinear")
        if self.env is not None and g.directional:
            raise VkvolError(f"environment lighting needs a normal, and gradient mode {g.name} estimates "
                             "none; use central, forward, backward, central4, trilinear, precomputed or encoded")
        c = self.classification
        if c.gradient_opacity is not None and not g.estimates_gradient:
            raise VkvolError("gradient-magnitude opacity needs a gradient mode that estimates a gradient")
        if c.tf2d is not None:
            c.check_tf2d(rmode, g, self.gradient_of)
        if ((self.phase is not None and rmode.name != "pathtrace") or self.scattering_blend is not None
                or self.ao) and not rmode.composites:
            raise VkvolError(f"scattering and ambient occlusion need a shaded render mode (dvr or iso), not {rmode.name}")
        if self.scattering_blend is not None and not (g.estimates_gradient and g.magnitude):
            raise VkvolError("the scattering blend weighs by the gradient's magnitude: use gradient mode central, "
                             "forward, backward, central4, trilinear or precomputed16")
        if rmode.name == "pathtrace":
            if c.tf2d is not None or c.gradient_opacity is not None:
                raise VkvolError("the path tracer's medium comes from a 1D transfer function; drop the 2D TF "
                                 "or the gradient-magnitude opacity")
            if self.aov:
                raise VkvolError("the path tracer writes no AOVs yet")
        if self.shadows != "none" and not rmode.composites:
            raise VkvolError(f"shadows need a shaded render mode (dvr or iso), not {rmode.name}")
        if (self.shadows != "none" or self.ao) and (c.tf2d is not None or c.gradient_opacity is not None):
            # Light is attenuated by the 1D TF's opacity; a 2D TF's or gradient opacity's would need
            # a gradient at every shadow sample.
            raise VkvolError("shadows and ambient occlusion work with a 1D transfer function; drop the 2D TF or "
                             "the gradient-magnitude opacity, or the shadows")

    @classmethod
    def build(cls, base: "RenderSettings | None" = None, **options) -> "RenderSettings":
        """Settings from keyword options, over ``base`` (default: the defaults).

        Besides the fields, the classification's parts may be given flat: ``tf``, ``tf2d``,
        ``gradient_opacity`` and ``value_range`` (the window), as ``Renderer.render`` takes them.
        ``lights=None`` and ``iso=None`` mean the defaults.
        """
        base = base if base is not None else cls()
        parts = {k: options.pop(k) for k in Classification.PARTS if k in options}
        if parts:
            options["classification"] = base.classification.replace(**parts)
        for key in ("lights", "iso", "shading"):
            if key in options and options[key] is None:
                options.pop(key)
        unknown = set(options) - {f.name for f in dataclasses.fields(cls)}
        if unknown:
            raise VkvolError(f"unknown render option(s): {', '.join(sorted(unknown))}")
        return dataclasses.replace(base, **options)

    def replace(self, **options) -> "RenderSettings":
        """A copy with some options changed (the same keywords as :meth:`build`)."""
        return RenderSettings.build(self, **options)
