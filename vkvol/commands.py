"""What the CLI's commands do, given parsed arguments: build the scene, render, write files."""

from __future__ import annotations

import dataclasses
import os
import platform
import re
import sys
import time
import uuid
from importlib import metadata
from pathlib import Path

import numpy as np

from . import __version__
from .errors import VkvolError
from .phantoms import NAMES as PHANTOM_NAMES
from .phantoms import phantom
from .renderer import Environment, Renderer, default_camera
from .scene import Camera, Iso, Light, Shading
from .volume import Volume

AOV_NAMES = {"normal": "N", "position": "P", "depth": "Z", "alpha": "A"}
VIDEO_EXTENSIONS = (".mp4", ".gif")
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
# A frame-number pattern in an output file name: %d, %3d or %03d.
_FRAME_NUMBER = re.compile(r"%\d*d")
# The default scene: the MRI head a little closer than the bounding-sphere framing.
DEFAULT_HEAD_ZOOM = 1.35
DEFAULT_AZIMUTH = 60.0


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


def make_tf(args):
    """The TF of --tf or --cmap, with the opacity of --opacity when given."""
    from .transfer import TransferFunction, parse_opacity, resolve_tf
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
    from .transfer import TransferFunction2D, parse_box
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
        from .transfer import auto_window
        return auto_window(volume.data)
    return args.range


def render_kwargs(args, volume: Volume) -> dict:
    """Keyword arguments for Renderer.render from the scene flags."""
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
    return dict(camera=make_camera(args, volume), tf=make_tf(args), mode=args.mode,
                step=args.step, gradient=args.gradient, shading=shading, lights=make_lights(args), iso=iso,
                value_range=value_range(args, volume), jitter=not args.no_jitter, seed=args.seed,
                ert=args.ert, env=env, gradient_of=args.gradient_of, tf2d=make_tf2d(args),
                gradient_opacity=parse_pairs(args.gradient_opacity, "--gradient-opacity")
                if args.gradient_opacity else None)


def _is_path(key: str, value: str) -> bool:
    """Whether a scene value names a file or folder (not a phantom, preset or built-in name)."""
    if key == "volume":
        return not value.startswith("phantom:")
    if key == "tf":
        from .transfer import PRESETS
        return value.strip().lower() not in PRESETS
    if key == "tf2d":
        return True
    if key == "env":
        from .envmap import BUILTINS
        return value not in BUILTINS
    return False


def apply_scene(args, fields: dict, given: set) -> None:
    """Set on ``args`` the settings of --scene, less those the command line ``given`` sets itself."""
    from .scenefile import load, merge
    if not args.scene:
        return
    from_file = load(args.scene, fields, is_path=_is_path)
    defaults = {k: getattr(args, k) for k in fields if k not in given}
    flags = {k: getattr(args, k) for k in fields if k in given}
    for key, value in merge(defaults, from_file, flags, alternatives=ALTERNATIVES).items():
        setattr(args, key, value)


def effective_scene(args, fields: dict) -> dict:
    """The settings this render uses, as a scene (paths made absolute, unset keys left out)."""
    scene = {}
    for key in fields:
        value = getattr(args, key)
        if isinstance(value, str) and _is_path(key, value):
            value = os.path.abspath(os.path.expanduser(value))
        if value is not None:
            scene[key] = list(value) if isinstance(value, tuple) else value
    return scene


class ImageFrames:
    """Frames as image files, each written atomically (by :func:`vkvol.save`).

    ``output`` is a file name, or a pattern whose file name holds one ``%d``/``%03d`` that the
    frame number (from 0) replaces; more than one frame needs the pattern.
    """

    def __init__(self, output: str, frames: int, aov_keys: list[str]):
        from .imageio import check_output_path
        self.output, self.aov_keys = output, aov_keys
        name = Path(output).name.replace("%%", "")
        self.numbered = len(_FRAME_NUMBER.findall(name)) == 1 and name.count("%") == 1
        if "%" in str(Path(output).parent) or ("%" in name and not self.numbered):
            raise VkvolError(f"output {output}: a frame-number pattern is one %d or %03d in the file "
                             "name, e.g. frames/head_%03d.png")
        if frames > 1 and not self.numbered:
            raise VkvolError(f"--turntable {frames} writes {frames} images: give -o a pattern with the "
                             f"frame number, e.g. frames/head_%03d.png, or an .mp4/.gif file (got {output})")
        check_output_path(self.path(0))  # fail before minutes of rendering, not after
        self.written: list[str] = []

    def path(self, k: int) -> str:
        return self.output % k if self.numbered else self.output

    def add(self, result, metadata: dict) -> None:
        from . import save
        path = self.path(len(self.written))
        aov = {k: v for k, v in result.aov.items() if k in self.aov_keys and k != "A"} if self.aov_keys else None
        save(path, result, aov=aov, metadata=metadata)
        self.written.append(path)

    def close(self) -> None:
        """Nothing to finish: every frame was complete when written."""

    def abort(self) -> None:
        """Nothing to undo: the frames written so far are complete files."""

    def describe(self) -> str:
        if len(self.written) == 1:
            return self.written[0]
        return f"{len(self.written)} frames {self.written[0]} .. {self.written[-1]}"


def _display_pixels(result) -> np.ndarray:
    """8-bit sRGB RGB of a frame over its background, as a PNG of it would hold."""
    from .imageio import _flatten, srgb_encode
    return np.round(srgb_encode(_flatten(result.rgba, result.background)) * 255.0).astype(np.uint8)


class VideoFile:
    """Frames as one .mp4 (imageio + imageio-ffmpeg) or .gif (OpenImageIO, else imageio) file.

    Written to a temporary file beside ``path`` that replaces ``path`` when complete, so an
    interrupted render leaves no partial video. Videos carry no vkvol metadata.
    """

    def __init__(self, path: str, frames: int, fps: float, size: tuple[int, int]):
        self.path, self.frames, self.fps = Path(path), frames, fps
        ext = self.path.suffix.lower()
        if not (np.isfinite(fps) and fps > 0):
            raise VkvolError(f"--fps must be a positive number, got {fps:g}")
        if not self.path.parent.is_dir():
            raise VkvolError(f"cannot write {path}: directory {self.path.parent} does not exist; create it first")
        if self.path.is_dir():
            raise VkvolError(f"cannot write {path}: it is a directory")
        if not os.access(self.path.parent, os.W_OK):
            raise VkvolError(f"cannot write {path}: directory {self.path.parent} is not writable")
        self.use_oiio = ext == ".gif" and _oiio_writes_gif()
        if not self.use_oiio:
            _require_imageio(path, ffmpeg=ext == ".mp4")
        if ext == ".mp4" and (size[0] % 2 or size[1] % 2):
            raise VkvolError(f"cannot write {path}: H.264 video needs an even width and height, got "
                             f"{size[0]}x{size[1]}")
        # Beside the target (an atomic rename), dot-prefixed, with the extension the writers go by.
        self.tmp = self.path.parent / f".{self.path.stem}.{uuid.uuid4().hex[:12]}.tmp{self.path.suffix}"
        self.writer = None
        self.count = 0

    def add(self, result, metadata: dict) -> None:
        pixels = _display_pixels(result)
        if self.use_oiio:
            self._add_oiio(pixels)
        else:
            if self.writer is None:
                import imageio.v2 as iio
                if self.path.suffix.lower() == ".mp4":
                    # macro_block_size 2: keep even sizes as they are (the default rescales to 16s)
                    self.writer = iio.get_writer(self.tmp, format="FFMPEG", fps=self.fps, codec="libx264",
                                                 pixelformat="yuv420p", macro_block_size=2)
                else:
                    self.writer = iio.get_writer(self.tmp, mode="I", duration=1000.0 / self.fps, loop=0)
            self.writer.append_data(pixels)
        self.count += 1

    def _add_oiio(self, pixels: np.ndarray) -> None:
        import OpenImageIO as oiio
        h, w = pixels.shape[:2]
        spec = oiio.ImageSpec(w, h, 3, oiio.UINT8)
        spec.attribute("FramesPerSecond", oiio.TypeRational, (round(self.fps * 1000), 1000))
        spec.attribute("gif:LoopCount", 0)  # loop forever
        if self.writer is None:
            self.writer = oiio.ImageOutput.create(str(self.tmp))
            ok = self.writer.open(str(self.tmp), [spec] * self.frames)
        else:
            ok = self.writer.open(str(self.tmp), spec, "AppendSubimage")
        if not ok or not self.writer.write_image(pixels):
            raise VkvolError(f"cannot write {self.path}: {self.writer.geterror() or oiio.geterror()}")

    def close(self) -> None:
        writer, self.writer = self.writer, None
        if writer is not None:
            writer.close()
        try:
            os.replace(self.tmp, self.path)
        except OSError as exc:
            self.abort()
            raise VkvolError(f"cannot write {self.path}: {exc.strerror or exc}") from None

    def abort(self) -> None:
        writer, self.writer = self.writer, None
        if writer is not None:
            try:
                writer.close()
            except Exception:
                pass  # the file is being thrown away; the error that brought us here is the one to report
        self.tmp.unlink(missing_ok=True)

    def describe(self) -> str:
        return f"{self.path}, {self.count} frames at {self.fps:g} fps"


def _oiio_writes_gif() -> bool:
    import OpenImageIO as oiio
    return oiio.ImageOutput.create("x.gif") is not None


def _require_imageio(path, ffmpeg: bool) -> None:
    try:
        import imageio.v2  # noqa: F401
        if ffmpeg:
            import imageio_ffmpeg  # noqa: F401
    except ImportError:
        raise VkvolError(f"writing {path} needs imageio{' and imageio-ffmpeg' if ffmpeg else ''}: "
                         "pip install 'vkvol[video]'") from None


def open_output(args, frames: int, aov_keys: list[str]):
    """The frames' destination for -o, checked before anything is rendered."""
    if Path(args.output).suffix.lower() in VIDEO_EXTENSIONS:
        return VideoFile(args.output, frames, args.fps, args.size)
    return ImageFrames(args.output, frames, aov_keys)


def _progress(frames: int, setting: bool | None):
    """A tqdm bar over the frames on stderr: shown after a second (``setting`` None), from the
    start (True) or never (False); a single frame has nothing to show progress on."""
    from tqdm import tqdm
    return tqdm(total=frames, desc="vkvol render", unit="frame", file=sys.stderr,
                disable=frames == 1 or setting is False, delay=0.0 if setting else 1.0)


def render_command(args, fields: dict, given: set) -> int:
    """``vkvol render``: ``fields`` are the scene keys, ``given`` the flags on the command line."""
    from .scenefile import check_writable
    from .scenefile import save as save_scene
    from .scenefile import to_json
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
    volume = load_volume(args)
    kwargs = render_kwargs(args, volume)
    scene = effective_scene(args, fields)
    azimuth0 = DEFAULT_AZIMUTH if args.azimuth is None else args.azimuth
    t0 = time.perf_counter()
    try:
        with Renderer(validation=True if args.validate else None, precision=args.precision) as r, \
                _progress(frames, args.progress) as bar:
            for k in range(frames):
                frame_scene = scene
                if frames > 1:
                    # One volume upload and one pipeline for all frames: only the camera moves.
                    frame_scene = dict(scene, azimuth=azimuth0 + 360.0 * k / frames)
                    kwargs["camera"] = make_camera(args, volume, azimuth=frame_scene["azimuth"])
                result = r.render(volume, size=args.size, aov=bool(aov_keys), background=args.background,
                                  **kwargs)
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
