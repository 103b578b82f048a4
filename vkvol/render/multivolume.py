"""Several volumes in one scene, intermixed per sample along each ray (docs/multivolume.md).

A :class:`Scene` holds up to ``layout.MV_MAX_VOLUMES`` :class:`SceneVolume` entries, each a
:class:`~vkvol.sources.volume.Volume` with its own placement (an index -> world affine), transfer
function, window, opacity and material. ``Renderer.render_scene`` marches every ray in world
space over the union of the boxes (``glsl/multivolume.comp``); at each sample every volume whose
box holds it is classified and shaded, and the samples are mixed by their extinctions, so
translucent volumes interpenetrate and the order they are listed in does not matter.

This module holds the scene as data, the frame packing (pure numpy, :func:`pack_scene`), the
scene-file entries (:func:`check_entries`, :func:`scene_volume_of`) and the small executor the
renderer runs the frame with (:class:`MultiVolumeFrames`, which speaks to ``vkvol.gpu`` through
the renderer, never to Vulkan).
"""

from __future__ import annotations

import difflib
import os
import time
from dataclasses import dataclass, field

import numpy as np

from ..contract import layout, modes
from ..classify.classification import Classification
from ..errors import VkvolError
from ..frame.pack import fill_camera, fill_lighting, fill_volume, integer_power, row_stride
from ..scene.objects import Camera, Shading
from ..scene.settings import RenderSettings
from ..classify.skipping import event_intervals
from ..scene.screen import screen_rect
from ..classify.transfer import TransferFunction
from ..sources.volume import Volume

MAX_VOLUMES = layout.MV_MAX_VOLUMES
#: Render modes a multi-volume scene takes; the others refuse it in one line.
MODES = ("dvr", "mip")
#: Gradient modes it takes (the precomputed ones would need an image per volume, the directional
#: ones their own shading path).
GRADIENTS = ("none", "central", "forward", "backward", "central4")


def placement(origin=(0.0, 0.0, 0.0), spacing=(1.0, 1.0, 1.0), direction=None) -> np.ndarray:
    """The 4x4 index -> world affine of a grid: ``world = origin + direction @ (spacing * index)``.

    ``direction`` is the 3x3 matrix whose columns are the world directions of the index axes
    (ITK's Direction, NRRD's space directions without their lengths); default the identity.
    """
    m = np.eye(4)
    d = np.eye(3) if direction is None else np.asarray(direction, np.float64)
    m[:3, :3] = d * np.asarray(spacing, np.float64)[None, :]
    m[:3, 3] = origin
    return m


def _affine(value, what: str) -> np.ndarray:
    try:
        m = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise VkvolError(f"{what} must be a 4x4 (or 3x4) matrix of numbers, got {value!r}") from None
    if m.shape == (3, 4):
        m = np.vstack([m, [0.0, 0.0, 0.0, 1.0]])
    if m.shape != (4, 4) or not np.all(np.isfinite(m)):
        raise VkvolError(f"{what} must be a 4x4 (or 3x4) matrix of finite numbers, got shape {m.shape}")
    if not np.allclose(m[3], (0.0, 0.0, 0.0, 1.0)):
        raise VkvolError(f"{what}: the last row of an affine must be 0, 0, 0, 1")
    det = float(np.linalg.det(m[:3, :3]))
    if not abs(det) > 1e-12 * max(float(np.abs(m[:3, :3]).max()), 1e-300) ** 3:
        raise VkvolError(f"{what} is singular: its three axis columns must be independent")
    return m


@dataclass(frozen=True, eq=False)
class SceneVolume:
    """One volume of a :class:`Scene`, with what it alone decides.

    Parameters
    ----------
    volume : Volume
    tf : TransferFunction, optional
        Default: the render settings' TF.
    value_range : (lo, hi), optional
        The window in this volume's data units. Default: the TF's domain, else its data range.
    opacity : float
        Multiplies the TF's opacity (per voxel length), from 0 to 1: an overlay's own opacity.
    shading : Shading, optional
        This volume's material (ka, kd, ks, shininess, specular colour) and gradient step and
        gate; default the render settings'. The specular model, two-sidedness and the lights are
        the scene's.
    lit : bool
        Shade this volume's samples at its gradient (when the scene has lights and a gradient mode).
    index_to_world : 4x4 array, optional
        The placement: world = M @ (i, j, k, 1) for voxel index (i, j, k). Default: the volume's
        own ``origin`` and ``spacing`` (axis-aligned). Any invertible affine is taken (rotations,
        shears, flips).
    """

    volume: Volume
    tf: TransferFunction | None = None
    value_range: tuple | None = None
    opacity: float = 1.0
    shading: Shading | None = None
    lit: bool = True
    index_to_world: np.ndarray | None = None

    def __post_init__(self):
        if not isinstance(self.volume, Volume):
            raise VkvolError(f"a scene volume needs a vkvol.Volume, got {type(self.volume).__name__}")
        cls = Classification(tf=self.tf, value_range=self.value_range)  # checks the TF and the window
        object.__setattr__(self, "value_range", cls.value_range)
        try:
            opacity = float(self.opacity)
        except (TypeError, ValueError):
            raise VkvolError(f"volume '{self.volume.name}': opacity must be a number from 0 to 1, "
                             f"got {self.opacity!r}") from None
        if not 0.0 <= opacity <= 1.0:
            raise VkvolError(f"volume '{self.volume.name}': opacity must be from 0 to 1, got {opacity}")
        object.__setattr__(self, "opacity", opacity)
        if self.shading is not None and not isinstance(self.shading, Shading):
            raise VkvolError(f"volume '{self.volume.name}': shading must be a vkvol Shading")
        object.__setattr__(self, "lit", bool(self.lit))
        m = (placement(self.volume.origin, self.volume.spacing) if self.index_to_world is None
             else _affine(self.index_to_world, f"volume '{self.volume.name}': index_to_world"))
        object.__setattr__(self, "index_to_world", m)

    @property
    def name(self) -> str:
        return self.volume.name

    def corners(self) -> np.ndarray:
        """The 8 world corners of the box of voxel centres, (8, 3)."""
        hi = np.asarray(self.volume.dims, np.float64) - 1
        idx = np.array([[(0.0, hi[k])[i >> k & 1] for k in range(3)] for i in range(8)])
        return idx @ self.index_to_world[:3, :3].T + self.index_to_world[:3, 3]

    @property
    def voxel_lengths(self) -> np.ndarray:
        """World lengths of the voxel's three sides (the affine's column norms)."""
        return np.linalg.norm(self.index_to_world[:3, :3], axis=0)

    def classification(self, default_tf) -> Classification:
        return Classification(tf=self.tf if self.tf is not None else default_tf, value_range=self.value_range)


@dataclass(frozen=True, eq=False)
class Scene:
    """Volumes rendered together, intermixed per sample (``Renderer.render_scene``).

    Parameters
    ----------
    volumes : sequence of SceneVolume or Volume
        1 to ``MAX_VOLUMES`` (4); a plain Volume is a SceneVolume with the defaults.
    """

    volumes: tuple = field(default_factory=tuple)

    def __post_init__(self):
        vols = self.volumes
        if isinstance(vols, (Volume, SceneVolume)):
            vols = (vols,)
        try:
            vols = tuple(v if isinstance(v, SceneVolume) else SceneVolume(v) for v in vols)
        except TypeError:
            raise VkvolError("a scene's volumes must be a list of vkvol.SceneVolume or vkvol.Volume") from None
        if not vols:
            raise VkvolError("a scene needs at least one volume")
        if len(vols) > MAX_VOLUMES:
            raise VkvolError(f"a scene holds at most {MAX_VOLUMES} volumes, got {len(vols)}")
        object.__setattr__(self, "volumes", vols)

    # The union box, duck-typed as a Volume's for the camera helpers (default_camera, make_camera).
    name = "scene"

    @property
    def world_min(self) -> np.ndarray:
        return np.min([v.corners().min(axis=0) for v in self.volumes], axis=0)

    @property
    def world_max(self) -> np.ndarray:
        return np.max([v.corners().max(axis=0) for v in self.volumes], axis=0)

    @property
    def center(self) -> np.ndarray:
        return 0.5 * (self.world_min + self.world_max)


def as_scene(scene) -> Scene:
    """A Scene from a Scene, a SceneVolume / Volume or a list of them."""
    return scene if isinstance(scene, Scene) else Scene(scene)


def check_settings(s: RenderSettings) -> None:
    """Refuse, in one line, the render options a multi-volume scene does not take (yet)."""
    if s.mode not in MODES:
        raise VkvolError(f"multi-volume scenes render with mode {' or '.join(MODES)}, not {s.mode}")
    if s.gradient not in GRADIENTS:
        raise VkvolError(f"multi-volume scenes take gradient mode {', '.join(GRADIENTS)}, not {s.gradient}")
    c = s.classification
    refused = [(s.iso, "iso values"), (c.tf2d is not None, "a 2D transfer function"),
               (c.gradient_opacity is not None, "gradient-magnitude opacity"), (s.env is not None, "environment lighting"),
               (s.shadows != "none", "shadows"), (s.clip, "clipping planes"), (s.crop is not None, "a crop box"),
               (s.aov, "AOVs"), (s.count, "counters"), (s.phase is not None or s.scattering_blend is not None, "scattering"),
               (s.ao, "ambient occlusion"), (s.attenuation is not None, "attenuated MIP"),
               (s.gradient_of != "value", "gradients of opacity")]
    named = [what for cond, what in refused if cond]
    if named:
        raise VkvolError(f"multi-volume scenes do not take {', '.join(named)} yet; drop them or render one volume")


@dataclass
class SceneFrame:
    """One packed multi-volume frame: the MultiVolumeParams record, constants, TF rows, dispatch,
    and for empty-space skipping each volume's texel -> u map and opacity column."""

    params: np.ndarray
    constants: dict
    tf_rows: list
    rect: tuple
    groups: tuple
    windows: list
    metadata: dict
    bricks: list | None = None  # skipping: per volume, what skipping.brick_values needs besides its ranges


def pack_scene(scene: Scene, settings: RenderSettings, facts: list, camera: Camera, *, workgroup=(8, 8),
               cpu_device: bool = True) -> SceneFrame:
    """The parameters and constants of one multi-volume frame (pure numpy); ``facts`` are the
    volumes' :class:`~vkvol.frame.pack.VolumeFacts`, in the scene's order."""
    s = settings
    check_settings(s)
    p = layout.MULTIVOLUME_PARAMS.zeros()
    w, h = s.size
    fill_camera(p["camera"], camera, w / h)
    point_mask = fill_lighting(p["lighting"], s, camera)
    # One world step for every volume: the smallest voxel side of them all times the step factor.
    p["step"] = s.step * min(float(v.voxel_lengths.min()) for v in scene.volumes)
    p["ert"] = s.ert
    g = modes.gradient(s.gradient)
    lights = len(s.lights) > 0 and g.estimates_gradient
    tf_rows, windows, lit, shininess = [], [], 0, set()
    # Empty-space skipping (DVR): each volume's brick grid, all in one buffer (SceneFrame.bricks).
    skip = bool(s.skip_empty) and s.mode == "dvr"
    bricks, brick_count = [], 0
    for i, (sv, f) in enumerate(zip(scene.volumes, facts)):
        cls = sv.classification(s.classification.tf)
        lo, hi = cls.window(f.value_range)
        windows.append((lo, hi))
        rows = np.zeros((layout.TF_ROWS, layout.TF_WIDTH, 4), np.float32)
        rows[0] = cls.tf_table(layout.TF_WIDTH)
        rows[1, :, 0] = 1.0
        tf_rows.append(rows)
        rec = p["volumes"][i]
        rec["world_to_index"] = np.linalg.inv(sv.index_to_world).T  # GLSL mat4 is column-major
        fill_volume(rec["volume"], f, lo, 1.0 / (hi - lo))
        # Gradients in index units: the host turns them into world gradients with world_to_index.
        rec["volume"]["origin"], rec["volume"]["spacing"], rec["volume"]["min_spacing"] = 0.0, 1.0, 1.0
        rec["box_hi"] = np.asarray(f.dims, np.float64) - 1
        rec["opacity"] = sv.opacity
        rec["min_spacing"] = float(sv.voxel_lengths.min())
        sh = sv.shading if sv.shading is not None else s.shading
        rec["gradient"]["h"], rec["gradient"]["gate"] = sh.gradient_step, sh.gradient_threshold
        rec["ka"], rec["kd"], rec["ks"], rec["shininess"] = sh.ka, sh.kd, sh.ks, sh.shininess
        rec["specular_color"] = sh.specular_color
        # The fetch loop classifies only the u that may be visible (the bound raycast.comp uses).
        rec["event_lo"], rec["event_hi"] = event_intervals(np.minimum(rows[0, :, 3] * sv.opacity, 1.0), 4)
        shininess.add(float(sh.shininess))
        if lights and sv.lit:
            lit |= 1 << i
        if skip:
            rec["bricks"], rec["brick_offset"] = f.brick_grid, brick_count
            brick_count += int(np.prod(f.brick_grid))
            bricks.append({"u_scale": float(rec["volume"]["value_scale"]), "u_offset": float(rec["volume"]["value_offset"]),
                           "alpha": np.minimum(rows[0, :, 3] * sv.opacity, 1.0)})
    box = np.array([v.corners() for v in scene.volumes]).reshape(-1, 3)
    rect = screen_rect(camera, box.min(axis=0), box.max(axis=0), (w, h))
    groups = (max(-(-(rect[2] - rect[0]) // workgroup[0]), 1), max(-(-(rect[3] - rect[1]) // workgroup[1]), 1), 1)
    im = p["image"]
    im["size"], im["seed"], im["jitter"], im["rect"] = (w, h), int(s.seed) & 0x7FFFFFFF, 1 if s.jitter else 0, rect
    im["tile_rows"], im["tile_stride"] = groups[1], row_stride(groups[1], cpu_device)
    # SPECULAR_POWER raises by squaring only where every volume has the same whole shininess.
    power = integer_power(shininess.pop()) if len(shininess) == 1 else 0
    names = {"LOCAL_SIZE_X": workgroup[0], "LOCAL_SIZE_Y": workgroup[1], "RENDER_MODE": int(modes.render_mode(s.mode).enum),
             "GRADIENT_MODE": int(g.enum), "GRADIENT_OF": int(modes.GRADIENT_OF[s.gradient_of]),
             "SPECULAR_MODEL": int(layout.SpecularModel[s.shading.specular.upper()]), "SPECULAR_POWER": power,
             "LIGHT_COUNT": len(s.lights), "POINT_LIGHTS": point_mask, "MV_COUNT": len(scene.volumes), "MV_LIT": lit,
             "MV_SKIP": 1 if skip else 0}
    constants = {layout.spec_id(k): int(v) for k, v in names.items()}
    metadata = {"vkvol:mode": s.mode, "vkvol:gradient": g.name, "vkvol:step": repr(float(s.step)),
                "vkvol:volumes": str(len(scene.volumes)),
                "vkvol:windows": ";".join(f"{lo!r},{hi!r}" for lo, hi in windows)}
    return SceneFrame(p, constants, tf_rows, rect, groups, windows, metadata, bricks if skip else None)


def default_scene_camera(scene: Scene, **kwargs) -> Camera:
    """The orbit camera that frames the union of the volumes' boxes."""
    radius = 0.5 * float(np.linalg.norm(scene.world_max - scene.world_min))
    return Camera.orbit(scene.center, max(radius, 1e-6), **kwargs)


class MultiVolumeFrames:
    """What multi-volume frames need on one Renderer, made on its first such frame: the program,
    its descriptor set, a device-local parameter buffer and one TF image per volume slot. Each
    is created on the renderer's context, which destroys them with everything else it owns."""

    def __init__(self, renderer):
        gpu, ctx = renderer._gpu, renderer.ctx
        self.renderer = renderer
        self.program = renderer._helper_program("multivolume", layout.MULTIVOLUME, "multivolume.spv")
        self.dset = gpu.DescriptorSet(self.program)
        self.params = gpu.Buffer(ctx, layout.MULTIVOLUME_PARAMS.dtype.itemsize, gpu.buffer_usage("storage"),
                                 location="device")
        self.tfs = [gpu.Image(ctx, (layout.TF_WIDTH, layout.TF_ROWS, 1), "rgba32f", gpu.SAMPLED)
                    for _ in range(MAX_VOLUMES)]
        self._tf_bytes = [b""] * MAX_VOLUMES
        # Every volume's BRICKS entries, device-local, grown when a scene needs more room.
        self.bricks = gpu.Buffer(ctx, 8, gpu.buffer_usage("storage"), location="device")
        self._bricks_bytes = b""

    def _upload_bricks(self, frame: SceneFrame, gvs) -> None:
        """The MV_BRICKS buffer of this frame's volumes, TFs and windows (rewritten when they change)."""
        from ..frame.pack import Pass
        from ..classify.skipping import brick_values
        r = self.renderer
        parts = []
        for b, gv in zip(frame.bricks, gvs):
            ranges = r._run_brick_ranges(Pass("brick_ranges"), gv)["brick_ranges"]  # once per volume
            parts.append(brick_values(ranges, b["u_scale"], b["u_offset"], 0.0, b["alpha"]).reshape(-1, 2))
        raw = np.concatenate(parts).tobytes()
        if raw == self._bricks_bytes:
            return
        self._bricks_bytes = b""  # unknown until the upload succeeds
        if self.bricks.size < len(raw):  # the new buffer first: self.bricks is never a destroyed one
            gpu = r._gpu
            bigger = gpu.Buffer(r.ctx, len(raw), gpu.buffer_usage("storage"), location="device")
            self.bricks.destroy()
            self.bricks = bigger
        self.bricks.upload(r.submitter, raw)
        self._bricks_bytes = raw

    def render(self, scene, camera: Camera | None, settings: RenderSettings):
        """One frame (the caller holds the renderer's lock): a RenderResult."""
        from .renderer import RenderResult
        wall0 = time.perf_counter()
        r, gpu = self.renderer, self.renderer._gpu
        scene = as_scene(scene)
        check_settings(settings)
        gvs = [r.upload(sv.volume) for sv in scene.volumes]
        camera = camera or default_scene_camera(scene)
        frame = pack_scene(scene, settings, [gv.facts for gv in gvs], camera, workgroup=r.workgroup,
                           cpu_device=r.ctx.device_type == "cpu")
        for i, rows in enumerate(frame.tf_rows):
            raw = rows.tobytes()
            if raw != self._tf_bytes[i]:  # re-upload only when the slot's TF changed
                self._tf_bytes[i] = b""  # unknown until the upload succeeds
                self.tfs[i].upload(r.submitter, [rows])
                self._tf_bytes[i] = raw
        if frame.bricks is not None:
            self._upload_bricks(frame, gvs)
        w, h = settings.size
        out = r._output("rgba", (w, h))
        resources = {"MV_PARAMS": (self.params,), "MV_OUTPUT": (out[0],), "MV_BRICKS": (self.bricks,)}
        for i in range(MAX_VOLUMES):  # unused slots get the dummies: every binding needs something
            image = gvs[i].image if i < len(gvs) else r.dummy3d
            resources[f"MV_VOLUME{i}"] = (image, r.sampler)
            resources[f"MV_TF{i}"] = (self.tfs[i] if i < len(gvs) else r.dummy2d, r.sampler)
        pipeline = self.program.pipeline(frame.constants)
        self.dset.update(resources)
        whole = frame.rect == (0, 0, w, h)
        gpu.run_to_host(r.submitter, pipeline, self.dset, frame.groups, images=[out], timestamps=r.timestamps,
                        clear=None if whole else (0.0, 0.0, 0.0, 0.0),
                        updates=[(self.params, frame.params.tobytes())])
        t = r.timestamps.read_ns()
        rgba = out[1].read(np.float32, w * h * 4).reshape(h, w, 4)
        result = RenderResult(rgba=rgba, gpu_ms=(t[1] - t[0]) / 1e6, background=settings.background,
                              metadata={**frame.metadata, "vkvol:device": r.ctx.device_name})
        result.wall_ms = (time.perf_counter() - wall0) * 1e3
        return result


# ------------------------------------------------------------------------------------------------
# Scene files: the ``volumes`` list (vkvol/config/scenefile.py hands it here)
# ------------------------------------------------------------------------------------------------

#: The keys of one entry of a scene file's ``volumes`` list, and what each must be.
ENTRY_KEYS = {
    "file": "a volume file or phantom:NAME[:SIZE]",
    "name": "a string",
    "spacing": "a list of 3 positive numbers",
    "origin": "a list of 3 numbers",
    "direction": "a 3x3 list of lists (rows; its columns are the world directions of the index axes)",
    "affine": "a 4x4 list of lists, index -> world (instead of spacing, origin and direction)",
    "tf": "a transfer-function preset or a ParaView .json file",
    "cmap": "a matplotlib colour map name (instead of tf)",
    "opacity": "a number from 0 to 1 (multiplies the TF's opacity) or opacity points 'x:a,...'",
    "range": "a list [lo, hi] with lo < hi: the window in this volume's data units",
    "shade": "true or false",
    "ka": "a number >= 0", "kd": "a number >= 0", "ks": "a number >= 0", "shininess": "a number > 0",
}


def _is_num(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and np.isfinite(v)


def _matrix(v, rows: int, cols: int) -> bool:
    return (isinstance(v, list) and len(v) == rows
            and all(isinstance(r, list) and len(r) == cols and all(_is_num(x) for x in r) for r in v))


def _check_value(key: str, v) -> bool:
    if key in ("file", "name", "tf", "cmap"):
        return isinstance(v, str) and v != ""
    if key == "spacing":
        return isinstance(v, list) and len(v) == 3 and all(_is_num(x) and x > 0 for x in v)
    if key == "origin":
        return isinstance(v, list) and len(v) == 3 and all(_is_num(x) for x in v)
    if key == "direction":
        return _matrix(v, 3, 3)
    if key == "affine":
        return _matrix(v, 4, 4) or _matrix(v, 3, 4)
    if key == "opacity":
        return isinstance(v, str) or (_is_num(v) and 0 <= v <= 1)
    if key == "range":
        return isinstance(v, list) and len(v) == 2 and all(_is_num(x) for x in v) and v[0] < v[1]
    if key == "shade":
        return isinstance(v, bool)
    if key == "shininess":
        return _is_num(v) and v > 0
    return _is_num(v) and v >= 0  # ka, kd, ks


def entry_is_path(key: str, value: str) -> bool:
    """Whether an entry's value names a file (relative ones are relative to the scene file)."""
    if key == "file":
        return not value.startswith("phantom:")
    if key == "tf":
        from ..classify.presets import PRESETS
        return value.strip().lower() not in PRESETS
    return False


def check_entries(entries, where: str, folder=None) -> list[dict]:
    """A scene file's ``volumes`` list checked: 1 to MAX_VOLUMES tables of :data:`ENTRY_KEYS`,
    each with a ``file``; relative paths made relative to ``folder`` (the scene file's)."""
    if not isinstance(entries, list) or not all(isinstance(e, dict) for e in entries):
        raise VkvolError(f"{where}: key 'volumes' must be a list of tables, each with a 'file'")
    if not entries:
        raise VkvolError(f"{where}: key 'volumes' lists no volume")
    if len(entries) > MAX_VOLUMES:
        raise VkvolError(f"{where}: a scene holds at most {MAX_VOLUMES} volumes, 'volumes' lists {len(entries)}")
    out = []
    for n, entry in enumerate(entries, 1):
        here = f"{where}: volumes[{n}]"
        for key, value in entry.items():
            if key not in ENTRY_KEYS:
                close = difflib.get_close_matches(key, ENTRY_KEYS, n=1)
                hint = f"; did you mean '{close[0]}'?" if close else f"; keys are {', '.join(ENTRY_KEYS)}"
                raise VkvolError(f"{here}: unknown key '{key}'{hint}")
            if not _check_value(key, value):
                raise VkvolError(f"{here}: key '{key}' must be {ENTRY_KEYS[key]}, got {value!r}")
        if "file" not in entry:
            raise VkvolError(f"{here}: needs a 'file' (a volume file or phantom:NAME)")
        if "affine" in entry and any(k in entry for k in ("spacing", "origin", "direction")):
            raise VkvolError(f"{here}: give either 'affine' or 'spacing'/'origin'/'direction', not both")
        if "tf" in entry and "cmap" in entry:
            raise VkvolError(f"{here}: give either 'tf' or 'cmap', not both")
        entry = dict(entry)
        for key in ("file", "tf"):
            if key in entry and folder is not None and entry_is_path(key, entry[key]):
                entry[key] = os.path.join(str(folder), os.path.expanduser(entry[key]))
        out.append(entry)
    return out


def _load_entry_volume(entry: dict) -> Volume:
    spec = entry["file"]
    if spec.startswith("phantom:"):
        from ..sources.phantoms import NAMES, phantom
        parts = spec.split(":")
        name = parts[1] if len(parts) > 1 else ""
        if name not in NAMES:
            raise VkvolError(f"unknown phantom {name!r}; choose one of {', '.join(NAMES)}")
        try:
            size = int(parts[2]) if len(parts) > 2 else None
        except ValueError:
            raise VkvolError(f"phantom size must be an integer, got {parts[2]!r}") from None
        vol = phantom(name, size)
        if "spacing" in entry or "origin" in entry:
            vol = Volume(vol.data, spacing=entry.get("spacing", vol.spacing), origin=entry.get("origin", vol.origin),
                         name=vol.name)
    else:
        from ..sources.formats import load
        vol = load(spec, spacing=entry.get("spacing"), origin=entry.get("origin"))
    if "name" in entry:
        vol.name = entry["name"]
    return vol


def scene_volume_of(entry: dict, default_range=None, auto: bool = False) -> SceneVolume:
    """The SceneVolume of one checked entry: its file read, its TF resolved (``tf``, ``cmap``,
    ``opacity``), its placement made. Volumes without a ``range`` take ``default_range``, else
    with ``auto`` the histogram window of their own data."""
    from ..config.parsers import resolve_tf
    from ..classify.transfer import parse_opacity
    vol = _load_entry_volume(entry)
    opacity = entry.get("opacity", 1.0)
    points = parse_opacity(opacity) if isinstance(opacity, str) else None
    tf = None
    if "cmap" in entry:
        tf = TransferFunction.from_cmap(entry["cmap"], "0:0,1:1" if points is None else points)
    elif "tf" in entry or points is not None:
        tf = resolve_tf(entry.get("tf", "default"))
        if points is not None:
            if tf.domain is not None:  # opacity points are in window units; this TF's x in data units
                lo, hi = tf.domain
                points[:, 0] = lo + points[:, 0] * (hi - lo)
            tf = TransferFunction(tf.color_points, points, tf.domain, tf.color_space, tf.name)
    value_range = tuple(entry["range"]) if "range" in entry else default_range
    if value_range is None and auto:
        from ..classify.classification import auto_window
        value_range = auto_window(vol.data)
    shading = None
    if any(k in entry for k in ("ka", "kd", "ks", "shininess")):
        shading = Shading(**{k: entry[k] for k in ("ka", "kd", "ks", "shininess") if k in entry})
    m = None
    if "affine" in entry:
        m = entry["affine"]
    elif "direction" in entry:
        m = placement(vol.origin, vol.spacing, entry["direction"])
    return SceneVolume(vol, tf=tf, value_range=value_range, opacity=opacity if points is None else 1.0,
                       shading=shading, lit=entry.get("shade", True), index_to_world=m)


def describe_entries(entries: list[dict]) -> str:
    """What ``vkvol info`` prints of a scene's volumes: one block per volume."""
    lines = [f"scene volumes:     {len(entries)}"]
    for n, entry in enumerate(entries, 1):
        sv = scene_volume_of(entry)
        v = sv.volume
        lo, hi = sv.corners().min(axis=0), sv.corners().max(axis=0)
        tf = entry.get("tf") or entry.get("cmap") or "(the scene's)"
        lines.append(f"  {n}: {v.name} ({entry['file']})")
        lines.append(f"     dims {v.dims[0]}x{v.dims[1]}x{v.dims[2]} {v.data.dtype}, voxel "
                     + ", ".join(f"{x:g}" for x in sv.voxel_lengths))
        lines.append("     world box " + ", ".join(f"{a:g}..{b:g}" for a, b in zip(lo, hi))
                     + (" (affine)" if "affine" in entry or "direction" in entry else ""))
        window = entry.get("range")
        lines.append(f"     tf {tf}, window {'%g..%g' % tuple(window) if window else '(TF domain or data range)'}, "
                     f"opacity {entry.get('opacity', 1.0)}")
    return "\n".join(lines)
