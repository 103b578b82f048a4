"""What the CLI's commands do, given parsed arguments: build the scene (:mod:`vkvol.config.arguments`),
render, write files."""

from __future__ import annotations

import os
import platform
import sys
import time
from importlib import metadata

from tqdm import tqdm

from ..classify.labels import LabelTable, label_counts
from ..config import scenefile
from ..config.arguments import (
    AOV_NAMES, DEFAULT_AZIMUTH, apply_scene, effective_scene, is_path, load_scene, load_volume, make_camera,
    phantom_of,
    render_settings, scene_entries, warn_if_blank,
)
from ..config.scenefile import check_writable, to_json
from ..config.scenefile import save as save_scene
from ..config.schema import scene_fields
from ..errors import VkvolError
from ..config.entries import check_entries, describe_entries
from ..frame.scene import check_settings
from ..rendering.renderer import Renderer
from ..sources import formats
from ..sources.formats import describe, describe_formats
from ..sources.formats.omezarr import is_omezarr, read_multiscale
from . import video
from ..version import __version__


def open_output(args, frames: int, aov_keys: list[str]):
    """The frames' destination for -o, checked before anything is rendered."""
    return video.open_output(args.output, frames, aov_keys, fps=args.fps, size=args.size)



# Seconds a run of several frames goes before its progress bar shows (without --progress).
PROGRESS_DELAY_S = 1.0


def _progress(frames: int, setting: bool | None):
    """A tqdm bar over the frames on stderr: shown after PROGRESS_DELAY_S (``setting`` None), from
    the start (True) or never (False); a single frame has nothing to show progress on."""
    return tqdm(total=frames, desc="vkvol render", unit="frame", file=sys.stderr,
                disable=frames == 1 or setting is False, delay=0.0 if setting else PROGRESS_DELAY_S)


def render_command(args, fields: dict, given: set) -> int:
    """``vkvol render``: ``fields`` are the scene keys, ``given`` the flags on the command line."""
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
    else:  # several volumes (vkvol.rendering.multivolume): the camera frames the union of their boxes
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
    if str(path).startswith("phantom:"):  # as `vkvol render` takes them (issue 25)
        return describe(phantom_of(str(path)))
    if not is_omezarr(path):
        return describe(path)
    ms = read_multiscale(path)
    coarse = describe(ms.volume(len(ms) - 1)).splitlines()
    head = [f"{'volume:':<14}{ms.name} (OME-Zarr, {len(ms)} levels; the lines below the table are "
            "of the coarsest level)"]
    return "\n".join(head + ["levels:"] + ["  " + line for line in ms.describe().splitlines()] + coarse[1:])


def info_command(args) -> int:
    volume_file = getattr(args, "volume_file", None)
    # Read the file before printing anything, so a bad one gives just the error line (exit 2).
    if volume_file is not None and str(volume_file).lower().endswith((".toml", ".json")):
        description = describe_scene(volume_file)  # a scene file: its volumes
    else:
        description = None if volume_file is None else describe_volume_file(volume_file)
    spec = getattr(args, "labels", None)
    labels = None if spec is None else describe_labels(spec, volume_file)
    # gpu loads libvulkan: only a command that uses the device imports it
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
    table = LabelTable.resolve(os.path.expanduser(spec))
    counts = None
    lines = []
    if volume_file is not None:
        counts = label_counts(formats.load(volume_file).data)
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
    scene = scenefile.load(path, scene_fields(), is_path=is_path)
    entries = scene.get("volumes")
    if entries is None:
        one = {"file": scene.get("volume") or "phantom:head"}
        one.update({k: list(scene[k]) for k in ("spacing", "origin", "range") if scene.get(k) is not None})
        entries = check_entries([one], f"scene file {path}")
    return describe_entries(entries)


def batch_command(args) -> int:
    """``vkvol batch``: scene files (with the flags' overrides) expanded by --turntable and
    --sweep into frames, rendered serially or on a Dask cluster, each written as it arrives."""
    # vkvol.distributed loads the distributed package (the "cluster" extra) as it is imported,
    # most of a second: only vkvol batch pays for it
    from ..distributed import jobs as batch_jobs
    from ..distributed.cluster import connect, local_client, render_many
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
