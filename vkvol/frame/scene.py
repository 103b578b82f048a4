"""The frame of a multi-volume scene (docs/multivolume.md), pure numpy: a :class:`SceneFrame`
holds the MultiVolumeParams record, the specialization constants, each volume's TF rows and the
dispatch that ``glsl/multivolume.comp`` runs (:class:`vkvol.rendering.multivolume.MultiVolumeFrames`
runs it); :func:`check_settings` refuses, in one line, what such a scene does not take."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..contract import layout, modes
from ..errors import VkvolError
from ..scene.objects import Camera
from ..scene.settings import RenderSettings
from ..scene.volumes import GRADIENTS, MODES, Scene
from ..classify.skipping import event_intervals
from ..scene.screen import screen_rect
from .pack import fill_camera, fill_lighting, fill_volume, integer_power, row_stride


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
    volumes' :class:`~vkvol.frame.facts.VolumeFacts`, in the scene's order."""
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
