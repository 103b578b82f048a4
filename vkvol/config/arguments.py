"""Parsed arguments -> the objects a render takes: the volume (or the several volumes of a scene),
the camera, the lights, the TFs, the label table and the RenderSettings, in the library's words.
``vkvol render``, ``vkvol view``, the batch sessions and the benches build their scenes here."""

from __future__ import annotations

import dataclasses
import functools
import os
import sys

from ..classify.channels import channels_from_text, check_combination
from ..classify.classification import Classification, TransferFunction2D, auto_window
from ..classify.labels import LabelTable, parse_label_list
from ..classify.presets import PRESETS
from ..classify.transfer import TransferFunction, parse_opacity
from ..errors import VkvolError, one_line
from ..frame.diagnostics import blank_reasons, check_extent
from ..frame.facts import VolumeFacts
from ..lighting.envmap import BUILTINS
from ..lighting.envload import load_environment
from ..scene.volumes import Scene
from .entries import check_entries, entry_is_path, scene_volume_of
from ..scene.framing import default_camera
from ..scene.objects import Camera, Iso, Light, Plane, Shading, parse_crop
from ..scene.settings import Environment, RenderSettings
from ..sources import formats
from ..sources.formats.omezarr import is_omezarr, read_multiscale
from ..sources.multiscale import parse_level, parse_size
from ..sources.phantoms import NAMES as PHANTOM_NAMES
from ..sources.phantoms import phantom
from ..sources.upload import Upload
from ..sources.volume import Volume
from . import scenefile
from .parsers import parse_box, parse_pairs, resolve_tf
from .schema import RENDER

AOV_NAMES = {"normal": "N", "position": "P", "depth": "Z", "alpha": "A"}
# Keys that say one thing in different ways: a flag given on the command line for one side drops
# a scene file's keys of the other side, instead of clashing with them (see scenefile.merge).
ALTERNATIVES = (
    (("tf",), ("cmap",)),
    (("fov",), ("ortho",)),
    (("range",), ("auto",)),
    (("camera_pos", "camera_target"), ("azimuth", "elevation", "zoom")),
    (("lights",), ("light", "fill")),
    (("tf2d",), ("tf2d_box",)),
)
# The default scene: the MRI head a little closer than the bounding-sphere framing.
DEFAULT_HEAD_ZOOM = 1.35
DEFAULT_AZIMUTH = 60.0


def phantom_of(spec: str) -> Volume:
    """The volume of ``phantom:NAME[:SIZE]`` (``vkvol render`` and ``vkvol info`` take it)."""
    parts = spec.split(":")
    name = parts[1] if len(parts) > 1 else "head"
    if name not in PHANTOM_NAMES:
        raise VkvolError(f"unknown phantom {name!r}; choose one of {', '.join(PHANTOM_NAMES)}")
    size = None
    if len(parts) > 2:
        try:
            size = int(parts[2])
        except ValueError:
            raise VkvolError(f"phantom size must be an integer, got {parts[2]!r}") from None
    return phantom(name, size)


def load_volume(args) -> Volume:
    """The VOLUME argument: a file, ``phantom:NAME[:SIZE]``, or the default head."""
    spec = args.volume
    if spec is None or spec.startswith("phantom:"):
        if getattr(args, "level", None) is not None or getattr(args, "memory_budget", None) is not None:
            raise VkvolError("--level and --memory-budget choose a level of an OME-Zarr multiscale image; "
                             f"{spec or 'the default head'} is not one")
        vol = phantom_of(spec or "phantom:head")
        if args.spacing or args.origin:
            vol = Volume(vol.data, spacing=args.spacing or vol.spacing, origin=args.origin or vol.origin,
                         name=vol.name, analytic=None, channel_axis=vol.channel_axis)
        return vol
    if is_omezarr(spec):
        return multiscale_level(args)
    if getattr(args, "level", None) is not None or getattr(args, "memory_budget", None) is not None:
        raise VkvolError("--level and --memory-budget choose a level of an OME-Zarr multiscale image; "
                         f"{spec} is not one")
    return formats.load(spec, spacing=args.spacing, origin=args.origin, shape=args.shape, dtype=args.dtype,
                endian=args.endian, frame=args.frame)


def multiscale_level(args, ms=None) -> Volume:
    """The level of the OME-Zarr image ``args.volume`` (``ms``: it, read already) that --level and
    --memory-budget pick for the camera of the flags (framed on the coarsest level, cheap to read)."""
    if args.shape is not None or args.dtype is not None or args.endian != "little" or args.frame:
        raise VkvolError(f"{args.volume}: shape, dtype, endian and frame apply to other formats; an OME-Zarr "
                         "image records its own")
    level, budget = parse_level(args.level), None if args.memory_budget is None else parse_size(args.memory_budget)
    if ms is None:
        ms = read_multiscale(args.volume, spacing=args.spacing, origin=args.origin)
    camera = make_camera(args, ms.volume(len(ms) - 1))
    return ms.volume(ms.choose(camera, args.size, level, budget, args.gradient, args.precision))


def make_camera(args, volume: Volume, azimuth: float | None = None) -> Camera:
    """The camera of the flags; ``azimuth`` replaces --azimuth (a turntable's frames)."""
    azimuth = args.azimuth if azimuth is None else azimuth
    if args.camera_pos is not None or args.camera_target is not None:
        if azimuth is not None or args.elevation is not None or args.zoom is not None:
            raise VkvolError("give either --camera-pos/--camera-target or --azimuth/--elevation/--zoom")
        target = args.camera_target if args.camera_target is not None else tuple(volume.center)
        if args.camera_pos is None:
            raise VkvolError("--camera-target needs --camera-pos")
        return Camera(position=args.camera_pos, target=target, up=args.up or (0.0, 0.0, 1.0), fov=args.fov,
                      ortho_height=args.ortho)
    zoom = args.zoom if args.zoom is not None else (DEFAULT_HEAD_ZOOM if volume.name == "head" else 1.0)
    cam = default_camera(volume, azimuth=DEFAULT_AZIMUTH if azimuth is None else azimuth,
                         elevation=20.0 if args.elevation is None else args.elevation, zoom=zoom,
                         fov=args.fov, up=args.up or (0.0, 0.0, 1.0), ortho=args.ortho is not None)
    if args.ortho is not None:  # --ortho HEIGHT gives the view's height itself
        cam = dataclasses.replace(cam, ortho_height=float(args.ortho))
    return cam


def make_lights(args) -> list[Light]:
    if args.lights == "none":
        if args.light or args.fill:
            raise VkvolError("--lights none cannot be combined with --light or --fill")
        return []
    lights = [Light.parse(s) for s in args.light] if args.light else [Light.headlight()]
    # The default scene (no volume, no lights given) adds the fill light: it looks better.
    if args.fill or (args.volume is None and scene_entries(args) is None and not args.light):
        lights.append(Light.fill())
    return lights


def make_tf(args):
    """The TF of --tf or --cmap, with the opacity of --opacity when given."""
    if args.tf and args.cmap:
        raise VkvolError(f"both a transfer function ({args.tf}) and a colour map ({args.cmap}) are set; "
                         "a scene takes one of tf and cmap")
    opacity = parse_opacity(args.opacity) if args.opacity else None
    if args.cmap:
        return TransferFunction.from_cmap(args.cmap, "0:0,1:1" if opacity is None else opacity)
    tf = resolve_tf(args.tf or "default")
    if opacity is None:
        return tf
    if tf.domain is not None:  # --opacity is in window units; this TF's x is in data units
        lo, hi = tf.domain
        opacity[:, 0] = lo + opacity[:, 0] * (hi - lo)
    return TransferFunction(tf.color_points, opacity, tf.domain, tf.color_space, tf.name)


def make_tf2d(args):
    """The 2D TF of --tf2d or --tf2d-box (with --tf2d-max), or None."""
    if args.tf2d and args.tf2d_box:
        raise VkvolError("both --tf2d and --tf2d-box are set; a scene takes one of tf2d and tf2d_box")
    if args.tf2d:
        return TransferFunction2D.from_image(os.path.expanduser(args.tf2d), args.tf2d_max)
    if args.tf2d_box:
        return TransferFunction2D.from_boxes([parse_box(b) for b in args.tf2d_box], args.tf2d_max)
    if args.tf2d_max is not None:
        raise VkvolError("--tf2d-max needs --tf2d or --tf2d-box")
    return None


def value_range(args, volume: Volume):
    """--range, else with --auto the histogram's window, else None (the renderer's default)."""
    if args.range is None and args.auto:
        return auto_window(volume.data)
    return args.range


def _overlay(path: str):
    """The overlay volume of a file, loaded once per file version: the viewer rebuilds its settings
    at every change, and a new Volume would be uploaded again."""
    try:
        st = os.stat(path)
        key = (st.st_mtime_ns, st.st_size)
    except OSError:
        key = None  # formats.load says what is wrong
    return _load_overlay(path, key)


@functools.lru_cache(maxsize=2)
def _load_overlay(path: str, key):
    return formats.load(path)


def make_labels(args):
    """The label table (--labels, --label-hide, --label-show) and the overlay volume (--overlay)."""
    overlay = _overlay(os.path.abspath(os.path.expanduser(args.overlay))) if args.overlay else None
    if args.labels is None and overlay is None:
        if args.label_hide or args.label_show:
            raise VkvolError("--label-hide and --label-show need --labels or --overlay")
        return None, None
    table = LabelTable.resolve(os.path.expanduser(args.labels) if args.labels else "auto")
    if args.label_show:
        table = table.show(parse_label_list(args.label_show, "--label-show"))
    if args.label_hide:
        table = table.hide(parse_label_list(args.label_hide, "--label-hide"))
    return table, overlay


def render_settings(args, volume: Volume, aov: bool = False) -> RenderSettings:
    """The RenderSettings of the scene flags (validated there, in the library's words)."""
    shading = Shading(ka=args.ka, kd=args.kd, ks=args.ks, shininess=args.shininess, specular=args.specular,
                      two_sided=args.two_sided, gradient_threshold=args.gradient_threshold,
                      gradient_step=args.gradient_step)
    iso = [i for text in (args.iso or []) for i in Iso.parse_list(text)]
    env = None
    if args.env:
        if not args.env_size > 0 or args.env_size & (args.env_size - 1):
            raise VkvolError(f"--env-size must be a power of two, got {args.env_size}")
        env = Environment(load_environment(args.env, size=args.env_size), intensity=args.env_intensity,
                          rotate=args.env_rotate, up=args.env_up, blur=args.env_blur,
                          background=args.env_background,
                          emission=args.env_emission, irradiance=args.env_irradiance)
    elif args.env_background or args.env_emission:
        raise VkvolError("--env-background and --env-emission need --env")
    classification = Classification(
        tf=make_tf(args), tf2d=make_tf2d(args), value_range=value_range(args, volume),
        gradient_opacity=parse_pairs(args.gradient_opacity, "--gradient-opacity") if args.gradient_opacity else None)
    labels, overlay = make_labels(args)
    return RenderSettings(size=args.size, mode=args.mode, step=args.step, gradient=args.gradient,
                          gradient_of=args.gradient_of, classification=classification, shading=shading,
                          lights=make_lights(args), iso=iso, jitter=not args.no_jitter, seed=args.seed,
                          ert=args.ert, aov=aov, env=env, background=args.background, shadows=args.shadows,
                          shadow_reach=args.shadow_reach, shadow_step=args.shadow_step,
                          shadow_resolution=args.shadow_resolution, phase=args.phase,
                          scattering_blend=args.scattering_blend, ao=args.ao, ao_radius=args.ao_radius,
                          ao_samples=args.ao_samples, spp=args.spp, bounces=args.bounces, albedo=args.albedo,
                          env_sampling=args.env_sampling,
                          clip=[Plane.parse(t) for t in args.clip or []], clip_cap=args.clip_cap,
                          crop=parse_crop(args.crop) if args.crop else None, crop_world=args.crop_world,
                          crop_invert=args.crop_invert, attenuation=args.attenuation,
                          interpolation=args.interpolation, labels=labels, overlay=overlay,
                          overlay_opacity=args.overlay_opacity,
                          channels=_channels(args), rgba=args.rgba,
                          brick_size=args.brick_size)


def _channels(args) -> tuple:
    """The per-channel settings of --channel-tf, --channel-window and --channel-weight."""
    return channels_from_text(args.channel_tf, args.channel_window, args.channel_weight, resolve_tf)


def is_path(key: str, value: str) -> bool:
    """Whether a scene value names a file or folder: a field the schema marks as a path, unless
    the value is a phantom, preset or built-in name."""
    field = RENDER.get(key)
    if field is None or not field.path:
        return False
    if key == "volume":
        return not value.startswith("phantom:")
    if key == "tf":
        return value.strip().lower() not in PRESETS
    if key == "env":
        return value not in BUILTINS
    if key == "labels":
        return value.strip().lower() != "auto"
    return True


def apply_scene(args, fields: dict, given: set) -> None:
    """Set on ``args`` the settings of --scene, less those the command line ``given`` sets itself."""
    if not args.scene:
        return
    from_file = scenefile.load(args.scene, fields, is_path=is_path)
    # A scene's volumes list (vkvol.rendering.multivolume); a volume named on the command line replaces it.
    volumes = from_file.pop("volumes", None)
    if "volume" not in given:
        args.volumes = volumes
    defaults = {k: getattr(args, k) for k in fields if k not in given}
    flags = {k: getattr(args, k) for k in fields if k in given}
    for key, value in scenefile.merge(defaults, from_file, flags, alternatives=ALTERNATIVES).items():
        setattr(args, key, value)


def effective_scene(args, fields: dict) -> dict:
    """The settings this render uses, as a scene (paths made absolute, unset keys left out)."""
    scene = {}
    for key, field in fields.items():
        value = getattr(args, key)
        if isinstance(value, str) and is_path(key, value):
            value = os.path.abspath(os.path.expanduser(value))
        if value is not None:
            scene[key] = field.to_value(value)
    entries = scene_entries(args)
    if entries is not None:  # several volumes: the list replaces the one volume's keys
        for key in ("volume", "spacing", "origin"):
            scene.pop(key, None)
        scene["volumes"] = [{k: os.path.abspath(v) if k in ("file", "tf") and entry_is_path(k, v) else v
                             for k, v in e.items()} for e in entries]
    return scene


def scene_entries(args) -> list[dict] | None:
    """The volumes of a multi-volume render: a scene file's ``volumes`` list, or the VOLUME
    argument followed by each --add-volume; None for a one-volume render."""
    entries = getattr(args, "volumes", None)
    added = getattr(args, "add_volume", None)
    if not added:
        return entries
    if entries is None:
        first = {"file": args.volume or "phantom:head"}
        first.update({k: list(getattr(args, k)) for k in ("spacing", "origin") if getattr(args, k)})
        entries = [first]
    return check_entries(entries + [{"file": f} for f in added], "--add-volume")


def load_scene(args):
    """The vkvol.Scene of a multi-volume render (see :func:`scene_entries`)."""
    return Scene([scene_volume_of(e, default_range=args.range, auto=args.auto) for e in scene_entries(args)])


def warn_if_blank(args, settings: RenderSettings, volume: Volume) -> None:
    """Before rendering: refuse a volume whose box has no thickness, and say on stderr, in one
    ``vkvol: warning:`` line, why the image will show nothing (the causes joined by ``; ``: the
    CLI keeps to at most one line on stderr); with --strict that line is the error instead (exit
    2, nothing written). See :mod:`vkvol.frame.diagnostics`."""
    check_extent(volume)
    check_combination(settings, volume.channels)  # before any device work: one line, exit 2
    if volume.channels is not None:
        return  # the reasons read the scalar TF and window; a channel's are its own
    reasons = blank_reasons(settings, VolumeFacts.of(volume, Upload.choose(volume.data, args.precision)))
    if not reasons:
        return
    if args.strict:
        raise VkvolError(f"{'; '.join(reasons)} (--strict: no image written)")
    print(f"vkvol: warning: {one_line('; '.join(reasons))}", file=sys.stderr)
