"""What the CLI's commands do, given parsed arguments: build the scene, render, write files."""

from __future__ import annotations

import dataclasses
import functools
import os
import platform
import sys
import time
from importlib import metadata

from .. import __version__
from . import video
from ..classify.classification import Classification
from ..config.parsers import parse_pairs
from ..errors import VkvolError
from ..sources.phantoms import NAMES as PHANTOM_NAMES
from ..sources.phantoms import phantom
from ..render.renderer import Renderer, default_camera
from ..scene.objects import Camera, Iso, Light, Plane, Shading, parse_crop
from ..scene.settings import Environment, RenderSettings
from ..sources.volume import Volume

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


def load_volume(args) -> Volume:
    """The VOLUME argument: a file, ``phantom:NAME[:SIZE]``, or the default head."""
    spec = args.volume
    if spec is None or spec.startswith("phantom:"):
        if getattr(args, "level", None) is not None or getattr(args, "memory_budget", None) is not None:
            raise VkvolError("--level and --memory-budget choose a level of an OME-Zarr multiscale image; "
                             f"{spec or 'the default head'} is not one")
        parts = (spec or "phantom:head").split(":")
        name = parts[1] if len(parts) > 1 else "head"
        if name not in PHANTOM_NAMES:
            raise VkvolError(f"unknown phantom {name!r}; choose one of {', '.join(PHANTOM_NAMES)}")
        size = None
        if len(parts) > 2:
            try:
                size = int(parts[2])
            except ValueError:
                raise VkvolError(f"phantom size must be an integer, got {parts[2]!r}") from None
        vol = phantom(name, size)
        if args.spacing or args.origin:
            vol = Volume(vol.data, spacing=args.spacing or vol.spacing, origin=args.origin or vol.origin,
                         name=vol.name, analytic=None, channel_axis=vol.channel_axis)
        return vol
    from ..sources.formats import load
    from ..sources.formats.omezarr import is_omezarr
    if is_omezarr(spec):
        return multiscale_level(args)
    if getattr(args, "level", None) is not None or getattr(args, "memory_budget", None) is not None:
        raise VkvolError("--level and --memory-budget choose a level of an OME-Zarr multiscale image; "
                         f"{spec} is not one")
    return load(spec, spacing=args.spacing, origin=args.origin, shape=args.shape, dtype=args.dtype,
                endian=args.endian, frame=args.frame)


def multiscale_level(args, ms=None) -> Volume:
    """The level of the OME-Zarr image ``args.volume`` (``ms``: it, read already) that --level and
    --memory-budget pick for the camera of the flags (framed on the coarsest level, cheap to read)."""
    from ..sources.formats.omezarr import read_multiscale
    from ..sources.multiscale import parse_level, parse_size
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
    from ..config.parsers import resolve_tf
    from ..classify.transfer import TransferFunction, parse_opacity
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
    from ..classify.classification import TransferFunction2D
    from ..config.parsers import parse_box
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
        from ..classify.classification import auto_window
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
    from ..sources.formats import load
    return load(path)


def make_labels(args):
    """The label table (--labels, --label-hide, --label-show) and the overlay volume (--overlay)."""
    from ..classify.labels import LabelTable, parse_label_list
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
        from ..lighting.envload import load_environment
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
    from ..classify.channels import channels_from_text
    from ..config.parsers import resolve_tf
    return channels_from_text(args.channel_tf, args.channel_window, args.channel_weight, resolve_tf)


def is_path(key: str, value: str) -> bool:
    """Whether a scene value names a file or folder: a field the schema marks as a path, unless
    the value is a phantom, preset or built-in name."""
    from ..config.schema import RENDER
    field = RENDER.get(key)
    if field is None or not field.path:
        return False
    if key == "volume":
        return not value.startswith("phantom:")
    if key == "tf":
        from ..classify.presets import PRESETS
        return value.strip().lower() not in PRESETS
    if key == "env":
        from ..lighting.envmap import BUILTINS
        return value not in BUILTINS
    if key == "labels":
        return value.strip().lower() != "auto"
    return True


def apply_scene(args, fields: dict, given: set) -> None:
    """Set on ``args`` the settings of --scene, less those the command line ``given`` sets itself."""
    from ..config.scenefile import load, merge
    if not args.scene:
        return
    from_file = load(args.scene, fields, is_path=is_path)
    # A scene's volumes list (vkvol.render.multivolume); a volume named on the command line replaces it.
    volumes = from_file.pop("volumes", None)
    if "volume" not in given:
        args.volumes = volumes
    defaults = {k: getattr(args, k) for k in fields if k not in given}
    flags = {k: getattr(args, k) for k in fields if k in given}
    for key, value in merge(defaults, from_file, flags, alternatives=ALTERNATIVES).items():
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
        from ..config.entries import entry_is_path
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
    from ..config.entries import check_entries
    return check_entries(entries + [{"file": f} for f in added], "--add-volume")


def load_scene(args):
    """The vkvol.Scene of a multi-volume render (see :func:`scene_entries`)."""
    from ..config.entries import scene_volume_of
    from ..scene.volumes import Scene
    return Scene([scene_volume_of(e, default_range=args.range, auto=args.auto) for e in scene_entries(args)])


def open_output(args, frames: int, aov_keys: list[str]):
    """The frames' destination for -o, checked before anything is rendered."""
    return video.open_output(args.output, frames, aov_keys, fps=args.fps, size=args.size)


def warn_if_blank(args, settings: RenderSettings, volume: Volume) -> None:
    """Before rendering: refuse a volume whose box has no thickness, and say on stderr, in one
    ``vkvol: warning:`` line, why the image will show nothing (the causes joined by ``; ``: the
    CLI keeps to at most one line on stderr); with --strict that line is the error instead (exit
    2, nothing written). See :mod:`vkvol.frame.diagnostics`."""
    from .main import one_line
    from ..classify.channels import check_combination
    from ..frame.diagnostics import blank_reasons, check_extent
    from ..frame.facts import VolumeFacts
    from ..sources.upload import Upload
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


# Seconds a run of several frames goes before its progress bar shows (without --progress).
PROGRESS_DELAY_S = 1.0


def _progress(frames: int, setting: bool | None):
    """A tqdm bar over the frames on stderr: shown after PROGRESS_DELAY_S (``setting`` None), from
    the start (True) or never (False); a single frame has nothing to show progress on."""
    from tqdm import tqdm
    return tqdm(total=frames, desc="vkvol render", unit="frame", file=sys.stderr,
                disable=frames == 1 or setting is False, delay=0.0 if setting else PROGRESS_DELAY_S)


def render_command(args, fields: dict, given: set) -> int:
    """``vkvol render``: ``fields`` are the scene keys, ``given`` the flags on the command line."""
    from ..config.scenefile import check_writable
    from ..config.scenefile import save as save_scene
    from ..config.scenefile import to_json
    apply_scene(args, fields, given)
    if args.save_scene:
        check_writable(args.save_scene)
    aov_keys = []
    if args.aov:
        for name in args.aov.split(","):
            if name.strip() not in AOV_NAMES:
                raise VkvolError(f"--aov: unknown channel {name!r}; use normal, position, depth, alpha")
            aov_keys.append(AOV_NAMES[name.strip()])
        if not args.output.lower().endswith(".exr"):
            raise VkvolError("--aov needs an .exr output file")
    frames = args.turntable or 1
    if frames > 1 and (args.camera_pos is not None or args.camera_target is not None):
        raise VkvolError("--turntable turns the orbit camera: use --azimuth/--elevation/--zoom, "
                         "not --camera-pos/--camera-target")
    output = open_output(args, frames, aov_keys)
    if scene_entries(args) is None:
        volume = load_volume(args)
        settings = render_settings(args, volume, aov=bool(aov_keys))
        warn_if_blank(args, settings, volume)

        def draw(r, camera):
            return r.render(volume, camera, settings)
    else:  # several volumes (vkvol.render.multivolume): the camera frames the union of their boxes
        from ..frame.scene import check_settings
        volume = load_scene(args)
        settings = render_settings(args, volume.volumes[0].volume, aov=bool(aov_keys))
        check_settings(settings)

        def draw(r, camera):
            return r.render_scene(volume, camera, settings)
    camera = make_camera(args, volume)
    scene = effective_scene(args, fields)
    azimuth0 = DEFAULT_AZIMUTH if args.azimuth is None else args.azimuth
    t0 = time.perf_counter()
    try:
        with Renderer(validation=True if args.validate else None, device=args.device,
                      precision=args.precision) as r, \
                _progress(frames, args.progress) as bar:
            for k in range(frames):
                frame_scene = scene
                if frames > 1:
                    # One volume upload and one pipeline for all frames: only the camera moves.
                    frame_scene = dict(scene, azimuth=azimuth0 + 360.0 * k / frames)
                    camera = make_camera(args, volume, azimuth=frame_scene["azimuth"])
                result = draw(r, camera)
                output.add(result, {"vkvol:scene": to_json(frame_scene, compact=True),
                                    "vkvol:version": __version__})
                if k == 0 and args.save_scene:  # the scene rendered: it is worth keeping
                    save_scene(args.save_scene, scene)
                bar.update()
            device = result.metadata.get("vkvol:device", "")
        output.close()
    except BaseException:
        output.abort()
        raise
    print(f"wrote {output.describe()} ({args.size[0]}x{args.size[1]}, {time.perf_counter() - t0:.2f} s, "
          f"{device})")
    return 0


def _version(dist: str) -> str:
    try:
        return metadata.version(dist)
    except metadata.PackageNotFoundError:
        return "not installed"


def describe_volume_file(path) -> str:
    """What ``vkvol info FILE`` prints of a volume file; for an OME-Zarr multiscale image its
    levels (dims, spacing, bytes), and the rest read from the coarsest level only."""
    from ..sources.formats import describe
    from ..sources.formats.omezarr import is_omezarr, read_multiscale
    if not is_omezarr(path):
        return describe(path)
    ms = read_multiscale(path)
    coarse = describe(ms.volume(len(ms) - 1)).splitlines()
    head = [f"{'volume:':<14}{ms.name} (OME-Zarr, {len(ms)} levels; the lines below the table are "
            "of the coarsest level)"]
    return "\n".join(head + ["levels:"] + ["  " + line for line in ms.describe().splitlines()] + coarse[1:])


def info_command(args) -> int:
    from ..sources.formats import describe_formats
    volume_file = getattr(args, "volume_file", None)
    # Read the file before printing anything, so a bad one gives just the error line (exit 2).
    if volume_file is not None and str(volume_file).lower().endswith((".toml", ".json")):
        description = describe_scene(volume_file)  # a scene file: its volumes
    else:
        description = None if volume_file is None else describe_volume_file(volume_file)
    spec = getattr(args, "labels", None)
    labels = None if spec is None else describe_labels(spec, volume_file)
    from ..gpu import Context
    with Context(validation=True if args.validate else None, device=args.device) as ctx:
        print(f"device:            {ctx.device_name} ({ctx.device_type})")
        for i, (name, kind) in enumerate(ctx.devices):  # the indices --device and VKVOL_DEVICE take
            print(f"{'devices:' if i == 0 else '':<19}{i}: {name} ({kind})"
                  + ("  <- used" if i == ctx.device_index else ""))
        print(f"driver version:    {ctx.driver_version}  (Vulkan API {ctx.api_version})")
        print(f"driver:            {ctx.driver_info or 'unknown'}")
        print(f"max 3D image:      {ctx.max_image_dimension_3d} per axis")
        print(f"max 2D image:      {ctx.max_image_dimension_2d} per side")
        print(f"max workgroup:     {ctx.max_compute_workgroup_invocations} invocations")
        print(f"device memory:     {ctx.device_local_heap_bytes() / 2**30:.1f} GiB (largest device-local heap)")
        print(f"timestamps:        {ctx.timestamp_bits} valid bits, {ctx.timestamp_period_ns:g} ns per tick")
    print(f"vkvol:             {__version__}")
    print(f"python:            {platform.python_version()} ({sys.executable})")
    for dist in ("numpy", "vulkan", "OpenImageIO", "pynrrd", "nibabel", "pydicom", "tifffile", "matplotlib",
                 "zarr", "dask"):
        print(f"{dist + ':':<19}{_version(dist)}")
    print("volume formats:")
    print(describe_formats())
    if description is not None and description.startswith("scene volumes:"):
        print(description)
    elif description is not None:
        print("volume file:")
        print("\n".join("  " + line for line in description.splitlines()))
    if labels is not None:
        print("\n".join(labels))
    return 0


def describe_labels(spec: str, volume_file: str | None) -> list[str]:
    """``vkvol info --labels TABLE|auto [FILE]``: the table, and with a volume file the labels it
    holds and their voxel counts."""
    from ..classify.labels import LabelTable, label_counts
    table = LabelTable.resolve(os.path.expanduser(spec))
    counts = None
    lines = []
    if volume_file is not None:
        from ..sources.formats import load
        counts = label_counts(load(volume_file).data)
        present = sorted(counts)
        missing = [v for v in present if v != 0 and not table.listed(v)] if table.labels else []
        lines.append(f"labels:            {len(present)} labels in the volume ({present[0]}..{present[-1]}), "
                     f"{sum(1 for v in present if table.is_visible(v))} shown; table {table.name}: "
                     f"{len(table.labels)} listed" + (f", {len(missing)} in the volume but not the table"
                                                      if missing else ""))
    else:
        lines.append(f"labels:            table {table.name}: {len(table.labels)} listed"
                     + (" (auto: every label in the colour cycle, 0 transparent)" if not table.labels else ""))
    lines.append("  label  name                          colour   opac.  shown" + ("      voxels" if counts else ""))
    lines.extend("  " + line for line in table.describe(counts).splitlines())
    return lines


def describe_scene(path) -> str:
    """What ``vkvol info SCENE`` prints of a scene file: each of its volumes (one for a scene
    with a single ``volume``)."""
    from ..config.entries import check_entries, describe_entries
    from ..config.scenefile import load
    from ..config.schema import scene_fields
    scene = load(path, scene_fields(), is_path=is_path)
    entries = scene.get("volumes")
    if entries is None:
        one = {"file": scene.get("volume") or "phantom:head"}
        one.update({k: list(scene[k]) for k in ("spacing", "origin", "range") if scene.get(k) is not None})
        entries = check_entries([one], f"scene file {path}")
    return describe_entries(entries)


def batch_command(args) -> int:
    """``vkvol batch``: scene files (with the flags' overrides) expanded by --turntable and
    --sweep into frames, rendered serially or on a Dask cluster, each written as it arrives."""
    from ..distributed import jobs as batch_jobs
    from ..distributed.cluster import connect, local_client, render_many
    from ..config.schema import scene_fields
    overrides = {k: getattr(args, k) for k in scene_fields() if k != "volume" and hasattr(args, k)}
    sweeps = [batch_jobs.parse_sweep(text) for text in args.sweep or []]
    if args.camera_path and args.turntable:
        raise VkvolError("give either --turntable or --camera-path: both set the camera of every frame")
    camera_path = batch_jobs.load_camera_path(args.camera_path) if args.camera_path else None
    frames, names = [], []
    for path in args.scenes:
        scene = dict(batch_jobs.load_scene(path), **overrides)
        expanded = [f for s in batch_jobs.sweep(scene, sweeps)
                    for f in (batch_jobs.along(s, camera_path) if camera_path else batch_jobs.turntable(s, args.turntable or 1))]
        frames += expanded
        names += [(batch_jobs.scene_name(path), k) for k in range(len(expanded))]
    if len({n for n, _ in names}) < len(args.scenes):
        raise VkvolError("two scene files have the same name; {scene} in the output pattern would not tell "
                         "them apart: rename one")
    pattern = args.output or ("{scene}.png" if len(frames) == len(args.scenes) else "{scene}_{frame:03d}.png")
    outputs = batch_jobs.output_names(pattern, names)
    t0 = time.perf_counter()
    client = None
    try:
        if args.workers:
            client = local_client(args.workers)
        elif args.scheduler:
            client = connect(args.scheduler)
        render_many(client, frames, outputs, retries=args.retries, progress=args.progress,
                    device=args.device, validation=True if args.validate else None)
    finally:
        if client is not None:
            cluster = client.cluster if args.workers else None
            client.close()
            if cluster is not None:
                cluster.close()
    where = (f"{args.workers} local worker{'s' if args.workers > 1 else ''}" if args.workers else args.scheduler if args.scheduler
             else "this process")
    print(f"wrote {len(outputs)} frames {outputs[0]} .. {outputs[-1]} ({time.perf_counter() - t0:.2f} s, {where})"
          if len(outputs) > 1 else f"wrote {outputs[0]} ({time.perf_counter() - t0:.2f} s, {where})")
    return 0
