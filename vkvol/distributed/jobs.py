"""Frames as plain data: a scene (the keys of a scene file) per frame, expanded from scene files,
turntables and parameter sweeps, and rendered by a :class:`Session` (one Renderer, the last
volumes it loaded).

A job is a dict of scene keys, checked and converted as a scene file's are, with paths made
absolute on the client: a worker on another machine reads the same paths (a shared file
system), or a volume such as ``phantom:sphere:64``. A job renders the same image wherever it
runs, because a frame depends only on its scene (the jitter is seeded, lavapipe is
deterministic), so a cluster's frames equal a serial render's bit for bit.
"""

from __future__ import annotations

import argparse
import functools
import itertools
import json
import os
from collections import OrderedDict
from pathlib import Path

from ..config import scenefile
from ..config.arguments import (
    ALTERNATIVES, DEFAULT_AZIMUTH, effective_scene, is_path, load_volume, make_camera, multiscale_level,
    render_settings,
)
from ..config.parser import build_parser, scene_fields
from ..config.scenefile import convert_value, merge, to_json
from ..config.schema import FieldError
from ..errors import VkvolError
from ..rendering.renderer import Renderer
from ..sources.formats.omezarr import is_omezarr, read_multiscale
from ..version import __version__

#: The scene keys that say which volume to load: frames that agree on them share one Volume.
VOLUME_KEYS = ("volume", "spacing", "origin", "shape", "dtype", "endian", "frame")


@functools.lru_cache(maxsize=1)
def _defaults() -> dict:
    """Every scene key's default, as ``vkvol render`` with no flags has it."""
    args = build_parser().parse_args(["render"])
    return {k: getattr(args, k) for k in scene_fields()}


def _fields() -> dict:
    return scene_fields()


def normalize(scene, where: str = "scene") -> dict:
    """A scene's keys checked and converted as a scene file's are (``size=[64, 64]`` or
    ``"64x64"`` -> ``(64, 64)``), its paths absolute (relative to the current directory); None
    values dropped.

    Raises
    ------
    VkvolError
        An unknown key or a value the key does not take.
    """
    if not isinstance(scene, dict):
        raise VkvolError(f"{where} must be a dict of scene keys or a scene file, got {type(scene).__name__}")
    fields = _fields()
    out = {}
    for key, value in scene.items():
        field = fields.get(key)
        if field is None:
            raise VkvolError(f"{where}: unknown key {key!r}; keys are the render flags' long names with _ for -")
        if value is None:
            continue
        value = convert_value(field, field.to_value(value), where)
        if isinstance(value, str) and is_path(key, value):
            value = os.path.abspath(os.path.expanduser(value))
        out[key] = value
    return out


def load_scene(path) -> dict:
    """A scene file (.toml, .json, or an image vkvol wrote) as a normalized job."""
    scene = scenefile.load(path, _fields(), is_path=is_path)
    return {k: os.path.abspath(v) if isinstance(v, str) and is_path(k, v) else v for k, v in scene.items()}


def turntable(scene: dict, frames: int) -> list[dict]:
    """``frames`` copies of ``scene`` whose azimuth turns 360/frames degrees from one to the next,
    from the scene's azimuth (default 60), as ``vkvol render --turntable`` turns it."""
    if isinstance(frames, bool) or not isinstance(frames, int) or frames < 1:
        raise VkvolError(f"turntable frames must be a positive integer, got {frames!r}")
    if frames > 1 and ("camera_pos" in scene or "camera_target" in scene):
        raise VkvolError("a turntable turns the orbit camera: use azimuth/elevation/zoom, not "
                         "camera_pos/camera_target")
    a0 = scene.get("azimuth", DEFAULT_AZIMUTH)
    if frames == 1:
        return [dict(scene)]
    return [dict(scene, azimuth=a0 + 360.0 * k / frames) for k in range(frames)]


def parse_sweep(text: str) -> tuple[str, list]:
    """``KEY=V1;V2;V3`` (values as the flag takes them, e.g. ``range=0,1;0.2,0.8``) -> the key
    and its converted values."""
    key, sep, values = str(text).partition("=")
    key = key.strip().replace("-", "_")
    field = _fields().get(key)
    if not sep or field is None or not values.strip():
        raise VkvolError(f"--sweep {text!r}: expected KEY=V1;V2;... with KEY a scene key such as step, "
                         "azimuth or range")
    out = []
    for v in values.split(";"):
        try:
            out.append(field.from_text(v.strip()) if field.kind != "bool" else v.strip().lower() == "true")
        except FieldError as exc:
            raise VkvolError(f"--sweep {key}: {exc}") from None
    return key, out


def sweep(scene: dict, sweeps: list[tuple[str, list]]) -> list[dict]:
    """Every combination of the ``sweeps`` (key, values) applied over ``scene``, the last key
    varying fastest."""
    if not sweeps:
        return [dict(scene)]
    keys = [k for k, _ in sweeps]
    return [dict(scene, **dict(zip(keys, combo))) for combo in itertools.product(*(v for _, v in sweeps))]


def load_camera_path(path) -> list[dict]:
    """A camera path file: a JSON list of objects of scene keys (one per frame), checked."""
    try:
        frames = json.loads(Path(path).expanduser().read_text())
    except OSError as exc:
        raise VkvolError(f"camera path {path}: {exc.strerror or exc}") from None
    except ValueError as exc:
        raise VkvolError(f"camera path {path}: not JSON ({exc})") from None
    if not isinstance(frames, list) or not frames or not all(isinstance(f, dict) for f in frames):
        raise VkvolError(f"camera path {path}: must be a non-empty JSON list of objects of scene keys")
    return [normalize(f, f"camera path {path}, frame {k}") for k, f in enumerate(frames)]


def along(scene: dict, path: list[dict]) -> list[dict]:
    """``scene`` once per frame of a camera path, each frame's keys over it; a frame that sets
    camera_pos drops the scene's orbit keys (and the other way round), as a flag would."""
    out = []
    for frame in path:
        merged = merge({}, scene, frame, alternatives=ALTERNATIVES)
        out.append({k: v for k, v in merged.items() if v is not None})
    return out


def scene_args(scene: dict):
    """The argparse namespace ``vkvol render`` would have for ``scene`` (defaults below it)."""

    values = merge(_defaults(), scene, alternatives=ALTERNATIVES)
    # The render command's other attributes (not scene keys) as their defaults.
    extra = dict(validate=False, device=None, aov=None, strict=False)
    return argparse.Namespace(**{**extra, **values})


class Session:
    """One Renderer and the volumes it rendered last: what each Dask worker keeps between tasks
    (:class:`vkvol.distributed.RendererPlugin`), and what a serial batch uses in-process.

    A lost device closes the Renderer (see :class:`vkvol.Renderer`); the next job opens a new
    one, so a retried task can succeed on the same worker. ``opened`` and ``lost`` count both.

    Parameters
    ----------
    device, validation
        As :class:`vkvol.Renderer` takes them; the precision is each scene's (``precision``),
        as ``vkvol render --precision`` is.
    keep : int
        Volumes kept loaded (and resident on the device), most recently used first.
    """

    def __init__(self, device=None, validation=None, keep: int = 2):
        self.device, self.validation, self.keep = device, validation, keep
        self.renderer = None
        self.volumes: OrderedDict = OrderedDict()
        self.opened = self.lost = self.frames = 0
        self.level = None
        self.bricks: OrderedDict = OrderedDict()  # chunk key -> brick Volume (vkvol.distributed.chunked)

    def open(self, precision: str = "auto"):
        """The Renderer of ``precision``, opened (again, after a lost device) when needed."""
        r = self.renderer
        if r is not None and (r.ctx.closed or r.precision != precision):
            self.lost += bool(r.ctx.lost)
            self.volumes.clear()  # their images went with the device
            self.bricks.clear()
            r.close()
            self.renderer = r = None
        if r is None:
            r = self.renderer = Renderer(validation=self.validation, device=self.device, precision=precision)
            self.opened += 1
        return r

    def volume(self, args):
        """The Volume of a job's volume keys, loaded once while it stays among the last ``keep``;
        of an OME-Zarr image, the level that the job's camera and budget pick."""
        multiscale = isinstance(args.volume, str) and not args.volume.startswith("phantom:") and is_omezarr(args.volume)
        key = tuple(repr(getattr(args, k)) for k in VOLUME_KEYS)
        source = self.volumes.pop(key, None)
        if source is None:
            source = (read_multiscale(args.volume, spacing=args.spacing, origin=args.origin) if multiscale
                      else load_volume(args))
        self.volumes[key] = source
        while len(self.volumes) > self.keep:
            _, old = self.volumes.popitem(last=False)
            for vol in old.loaded() if hasattr(old, "levels") else [old]:
                if self.renderer is not None:
                    self.renderer.release(vol)
        if not multiscale:
            return source
        volume = multiscale_level(args, source)
        self.level = source.level_of(volume)
        return volume

    def render(self, job: dict):
        """Render one job (a normalized scene) to a :class:`vkvol.RenderResult` carrying the
        scene and version metadata ``vkvol render`` writes."""
        args = scene_args(job)
        renderer = self.open(args.precision)
        self.level = None
        volume = self.volume(args)
        settings = render_settings(args, volume)
        camera = make_camera(args, volume)
        result = renderer.render(volume, camera, settings)
        result.metadata.update({"vkvol:scene": to_json(effective_scene(args, _fields()), compact=True),
                                "vkvol:version": __version__})
        if self.level is not None:  # which level of a multiscale image the frame shows
            result.metadata["vkvol:level"] = str(self.level)
        self.frames += 1
        return result

    def stats(self) -> dict:
        return {"opened": self.opened, "lost": self.lost, "frames": self.frames}

    def close(self) -> None:
        self.volumes.clear()
        self.bricks.clear()
        if self.renderer is not None:
            self.renderer.close()
            self.renderer = None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


def output_names(pattern: str, jobs: list[tuple[str, int]]) -> list[str]:
    """The output file of each (scene name, frame) by ``pattern``'s ``{scene}``, ``{frame}`` and
    ``{index}`` fields (str.format, e.g. ``out/{scene}_{frame:03d}.png``); refuses a pattern
    that gives two frames one file."""
    names = []
    for index, (scene, frame) in enumerate(jobs):
        try:
            names.append(pattern.format(scene=scene, frame=frame, index=index))
        except (KeyError, IndexError, ValueError) as exc:
            raise VkvolError(f"output pattern {pattern!r}: {exc}; use the fields {{scene}}, {{frame}} "
                             "and {index}, e.g. out/{scene}_{frame:03d}.png") from None
    seen = {}
    for name, job in zip(names, jobs):
        if name in seen:
            raise VkvolError(f"output pattern {pattern!r} writes {name} for two frames; put {{frame}} "
                             "(and {scene} for several scenes) in it")
        seen[name] = job
    return names


def scene_name(path) -> str:
    return Path(path).stem
