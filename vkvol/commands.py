"""What the CLI's commands do, given parsed arguments: build the scene, render, write files."""

from __future__ import annotations

import platform
import sys
from importlib import metadata

import numpy as np

from . import __version__
from .errors import VkvolError
from .phantoms import NAMES as PHANTOM_NAMES
from .phantoms import phantom
from .renderer import Environment, Renderer, default_camera
from .scene import Camera, Iso, Light, Shading
from .volume import Volume

AOV_NAMES = {"normal": "N", "position": "P", "depth": "Z", "alpha": "A"}
# The default scene: the MRI head a little closer than the bounding-sphere framing.
DEFAULT_HEAD_ZOOM = 1.35


def load_volume(args) -> Volume:
    """The VOLUME argument: a file, ``phantom:NAME[:SIZE]``, or the default head."""
    spec = args.volume
    if spec is None or spec.startswith("phantom:"):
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
                         name=vol.name, analytic=None)
        return vol
    from .formats import load
    return load(spec, spacing=args.spacing, origin=args.origin, shape=args.shape, dtype=args.dtype,
                endian=args.endian, frame=args.frame)


def make_camera(args, volume: Volume) -> Camera:
    if args.camera_pos is not None or args.camera_target is not None:
        if args.azimuth is not None or args.elevation is not None or args.zoom is not None:
            raise VkvolError("give either --camera-pos/--camera-target or --azimuth/--elevation/--zoom")
        target = args.camera_target if args.camera_target is not None else tuple(volume.center)
        if args.camera_pos is None:
            raise VkvolError("--camera-target needs --camera-pos")
        return Camera(position=args.camera_pos, target=target, up=args.up or (0.0, 0.0, 1.0), fov=args.fov,
                      ortho_height=args.ortho)
    zoom = args.zoom if args.zoom is not None else (DEFAULT_HEAD_ZOOM if volume.name == "head" else 1.0)
    cam = default_camera(volume, azimuth=60.0 if args.azimuth is None else args.azimuth,
                         elevation=20.0 if args.elevation is None else args.elevation, zoom=zoom,
                         fov=args.fov, up=args.up or (0.0, 0.0, 1.0), ortho=args.ortho is not None)
    if args.ortho is not None:
        cam.ortho_height = float(args.ortho)
        cam.__post_init__()
    return cam


def make_lights(args) -> list[Light]:
    if args.lights == "none":
        if args.light or args.fill:
            raise VkvolError("--lights none cannot be combined with --light or --fill")
        return []
    lights = [Light.parse(s) for s in args.light] if args.light else [Light.headlight()]
    # The default scene (no volume, no lights given) adds the fill light: it looks better.
    if args.fill or (args.volume is None and not args.light):
        lights.append(Light.fill())
    return lights


def parse_pairs(text: str, what: str) -> np.ndarray:
    try:
        pts = [tuple(float(x) for x in item.split(":")) for item in text.split(",") if item.strip()]
        arr = np.asarray(pts, dtype=np.float64)
    except ValueError:
        raise VkvolError(f"{what} must look like 0:0,0.05:1, got {text!r}") from None
    if arr.ndim != 2 or arr.shape[1] != 2:
        raise VkvolError(f"{what} must be pairs M:F, got {text!r}")
    return arr


def render_kwargs(args, volume: Volume) -> dict:
    """Keyword arguments for Renderer.render from the scene flags."""
    from .transfer import resolve_tf
    shading = Shading(ka=args.ka, kd=args.kd, ks=args.ks, shininess=args.shininess, specular=args.specular,
                      two_sided=args.two_sided, gradient_threshold=args.gradient_threshold,
                      gradient_step=args.gradient_step)
    iso = [i for text in (args.iso or []) for i in Iso.parse_list(text)]
    env = None
    if args.env:
        from .envmap import load_environment
        if not args.env_size > 0 or args.env_size & (args.env_size - 1):
            raise VkvolError(f"--env-size must be a power of two, got {args.env_size}")
        env = Environment(load_environment(args.env, size=args.env_size), intensity=args.env_intensity,
                          rotate=args.env_rotate, up=args.env_up, blur=args.env_blur,
                          background=args.env_background,
                          emission=args.env_emission)
    elif args.env_background or args.env_emission:
        raise VkvolError("--env-background and --env-emission need --env")
    return dict(camera=make_camera(args, volume), tf=resolve_tf(args.tf or "default"), mode=args.mode,
                step=args.step, gradient=args.gradient, shading=shading, lights=make_lights(args), iso=iso,
                value_range=args.range, jitter=not args.no_jitter, seed=args.seed, ert=args.ert, env=env,
                gradient_of=args.gradient_of,
                gradient_opacity=parse_pairs(args.gradient_opacity, "--gradient-opacity")
                if args.gradient_opacity else None)


def render_command(args) -> int:
    from . import save
    from .imageio import check_output_path
    check_output_path(args.output)  # fail before minutes of rendering, not after
    aov_keys = []
    if args.aov:
        for name in args.aov.split(","):
            if name.strip() not in AOV_NAMES:
                raise VkvolError(f"--aov: unknown channel {name!r}; use normal, position, depth, alpha")
            aov_keys.append(AOV_NAMES[name.strip()])
        if not args.output.lower().endswith(".exr"):
            raise VkvolError("--aov needs an .exr output file")
    volume = load_volume(args)
    kwargs = render_kwargs(args, volume)
    with Renderer(validation=True if args.validate else None, precision=args.precision) as r:
        result = r.render(volume, size=args.size, aov=bool(aov_keys), background=args.background, **kwargs)
    aov = {k: v for k, v in result.aov.items() if k in aov_keys and k != "A"} if aov_keys else None
    save(args.output, result, aov=aov)
    print(f"wrote {args.output} ({args.size[0]}x{args.size[1]}, {result.wall_ms / 1e3:.2f} s, "
          f"{result.metadata.get('vkvol:device', '')})")
    return 0


def _version(dist: str) -> str:
    try:
        return metadata.version(dist)
    except metadata.PackageNotFoundError:
        return "not installed"


def info_command(args) -> int:
    from .formats import describe_formats
    from .gpu import Context
    with Context(validation=True if args.validate else None) as ctx:
        lim = ctx.limits
        print(f"device:            {ctx.device_name} ({ctx.device_type})")
        print(f"driver version:    {ctx.driver_version}  (Vulkan API {ctx.api_version})")
        print(f"max 3D image:      {ctx.max_image_dimension_3d} per axis")
        print(f"max 2D image:      {lim.maxImageDimension2D} per side")
        print(f"max workgroup:     {lim.maxComputeWorkGroupInvocations} invocations")
        print(f"device memory:     {ctx.device_local_heap_bytes() / 2**30:.1f} GiB (largest device-local heap)")
        print(f"timestamps:        {ctx.timestamp_bits} valid bits, {ctx.timestamp_period_ns:g} ns per tick")
    print(f"vkvol:             {__version__}")
    print(f"python:            {platform.python_version()} ({sys.executable})")
    for dist in ("numpy", "vulkan", "OpenImageIO", "pynrrd", "nibabel", "pydicom", "tifffile", "matplotlib"):
        print(f"{dist + ':':<19}{_version(dist)}")
    print("volume formats:")
    print(describe_formats())
    return 0
