"""The light a frame packs besides the material and the lights' records: shadows (rays and the
light volumes swept per light, docs/shadows.md), the environment (its record, occlusion by rays
or by light volumes), the path tracer's medium, and scattering / ambient occlusion. Each packer
fills its part of the ``RenderParams`` record and returns its constants or passes; pure numpy."""

from __future__ import annotations

import numpy as np

from ..contract import layout, modes
from ..lighting.envmap import face_directions, reflection_mip_count, reflection_mips, texel_solid_angles
from ..lighting.envsample import LUMINANCE
from ..scene.objects import Camera
from ..scene.settings import RenderSettings
from ..util.math3d import world_to_env
from .facts import Pass, VolumeFacts


def fill_env(e, env) -> None:
    """EnvParams: the environment's rotation, intensity, reflection mip level and switches."""
    n_mips = reflection_mip_count(env.cube)
    m = np.eye(4)
    m[:3, :3] = world_to_env(env.up, env.rotate)
    e["world_to_env"] = m.T  # GLSL mat4 is column-major
    e["intensity"] = env.intensity
    e["mip_level"] = float(np.clip(env.blur, 0, 1)) * (n_mips - 1)
    e["mip_count"] = n_mips
    e["emission"] = 1 if env.emission else 0
    e["background"] = 1 if env.background else 0


#: Slices a light-volume voxel reads back over (LightSweepParams.lookback): the sweep's sideways
#: blur falls with it (docs/shadows.md), its fetches grow with it.
LIGHT_LOOKBACK = 4

#: Voxels toward the light before material attenuates it (ShadowParams.bias).
SHADOW_BIAS = 1.0


def light_grid(dims, voxel: int) -> tuple[int, int, int]:
    """Light-volume voxel counts: light voxel j sits at volume index j * voxel, the last at or
    beyond the volume's far face."""
    return tuple(-(-(int(d) - 1) // voxel) + 1 for d in dims)


def _point_sweep_axis(position_index, dims) -> int | None:
    """The grid axis along which a point light (index-space position) lies outside the volume's
    box by the largest share of the box's extent, or None when it is inside the slab of every
    axis (no slice order then runs away from it)."""
    p = np.asarray(position_index, np.float64)
    hi = np.asarray(dims, np.float64) - 1
    outside = np.maximum(-p, p - hi) / np.maximum(hi, 1.0)  # > 0 beyond a face, as a share of the extent
    axis = int(np.argmax(outside))
    return axis if outside[axis] > 0 else None


def _light_sweep(s: RenderSettings, facts: VolumeFacts, vol_rec, iso_rec, vec_world, is_point: bool, voxel: int,
                 grid, tf_rows, layer_offset: int = 0) -> dict | None:
    """The light_volume.comp parameters and constants of one light's sweep: a directional light
    (``vec_world`` toward it), or a point light (``vec_world`` its position) outside the box along
    some axis, swept away from it with each voxel's own direction toward it. None: a point light
    with no such axis (shadow rays then)."""
    spacing = np.asarray(facts.spacing, np.float64)
    rec = layout.LIGHT_SWEEP_PARAMS.zeros()
    if is_point:
        position = (np.asarray(vec_world, np.float64) - np.asarray(facts.origin, np.float64)) / spacing
        axis = _point_sweep_axis(position, facts.dims)
        if axis is None:
            return None
        rec["toward"][:3] = position  # the shader takes each voxel's direction toward it
        from_top = position[axis] > 0
        seg = float(voxel)  # the longest sampling interval is set per voxel from its direction
    else:
        toward = np.asarray(vec_world, np.float64) / spacing
        toward /= np.linalg.norm(toward)
        axis = int(np.argmax(np.abs(toward)))
        rec["toward"][:3] = toward
        from_top = toward[axis] > 0
        seg = voxel / abs(toward[axis])  # voxels between consecutive slices along the light
    rec["volume"] = vol_rec
    rec["iso"] = iso_rec
    rec["grid"][:3], rec["grid"][3] = grid, axis
    rec["toward"][3] = voxel
    # x: the segment between slices (directional); y: the longest sampling interval; z: the sweep
    # starts at the last slice; w: 1 for a point light (its segments are per voxel).
    rec["segment"] = (seg, s.shadow_step, 1.0 if from_top else 0.0, 1.0 if is_point else 0.0)
    rec["lookback"] = LIGHT_LOOKBACK
    rec["layer_offset"] = layer_offset
    constants = {layout.spec_id("ISO_COUNT"): len(s.iso),
                 layout.spec_id("TF_OPACITY"): 1 if s.mode == "dvr" else 0}
    plane = [g for k, g in enumerate(grid) if k != axis]
    groups = (-(-plane[0] // 8), -(-plane[1] // 8), 1)
    params = rec.tobytes()
    key = (params, tuple(sorted(constants.items())), tf_rows[0].tobytes() if s.mode == "dvr" else b"")
    return {"params": params, "constants": constants, "grid": tuple(grid), "groups": groups,
            "slices": int(grid[axis]), "key": key}


def fill_shadows(p, s: RenderSettings, facts: VolumeFacts, camera: Camera, tf_rows) -> tuple[int, int, list]:
    """ShadowParams; the SHADOW_RAYS and SHADOW_VOLUMES masks and the light-volume passes.
    ``volume`` gives each of the first MAX_SHADOW_VOLUMES lights a light volume: directional
    lights, and point lights outside the volume's box along some axis (swept away from them);
    point lights inside every axis's slab and later lights get shadow rays."""
    sh = p["shadow"]
    sh["bias"] = SHADOW_BIAS  # ambient occlusion's rays start there too
    if s.shadows == "none":
        return 0, 0, []
    dims = np.asarray(facts.dims, np.float64)
    sh["reach"] = s.shadow_reach * float(np.linalg.norm(dims - 1))
    sh["step"] = s.shadow_step
    voxel = modes.SHADOW_RESOLUTIONS[s.shadow_resolution]
    grid = light_grid(facts.dims, voxel)
    sh["tex_scale"] = 1.0 / (voxel * np.asarray(grid, np.float64))
    sh["tex_offset"] = 0.5 / np.asarray(grid, np.float64)
    # Material within SHADOW_BIAS voxels of a shaded sample does not shadow it: in DVR the sample
    # that makes a surface lies a fraction of a voxel inside the TF's ramp, and without a bias
    # the rest of that ramp would put every opaque surface in its own shadow. Light volumes are
    # read as far toward the light, and an iso hit a light voxel further: the eight light voxels
    # a lookup blends then lie on the lit side of the surface (except at grazing light), where
    # for DVR that extra voxel doubled the error against shadow rays (docs/shadows.md).
    sh["lookup_offset"] = SHADOW_BIAS
    sh["surface_offset"] = SHADOW_BIAS + voxel
    rays = volumes = 0
    passes = []
    for i, light in enumerate(s.lights):
        vec, is_point = light.world_vector(camera)
        args = None
        if s.shadows == "volume" and i < layout.MAX_SHADOW_VOLUMES:
            args = _light_sweep(s, facts, p["volume"], p["iso"], vec, is_point, voxel, grid, tf_rows)
        if args is not None:
            volumes |= 1 << i
            passes.append(Pass("light_volume", reads=("volume", "tf"), writes=(f"light_volume{i}",),
                               args={"slot": i, **args}))
        else:
            rays |= 1 << i
    return rays, volumes, passes


#: The path tracer caps TF opacity here (extinction -ln(1 - a) stays finite: 6.9 per voxel).
MAX_PT_OPACITY = 0.999


def fill_path(pt, s: RenderSettings, alpha) -> None:
    """PathParams: the medium's albedo and majorant, the phase function and the bounces."""
    pt["tf_albedo"] = 1 if s.albedo is None else 0
    pt["albedo"] = s.albedo if s.albedo is not None else (0.0, 0.0, 0.0)
    pt["g"] = s.phase if s.phase is not None else 0.0
    pt["max_opacity"] = MAX_PT_OPACITY
    # classify() interpolates linearly between table entries, so no u exceeds the largest one.
    a_max = min(float(np.max(alpha)), MAX_PT_OPACITY)
    pt["majorant"] = max(-np.log1p(-a_max), 1e-6)
    pt["bounces"] = s.bounces


#: Environment occlusion's shadow-ray directions per shaded sample (ENV_OCCLUSION): the
#: cosine-weighted mean of exp(-tau / cos) over 16 spiral directions is within 0.3 % of its
#: integral 2 E3(tau) for tau 0.25-1 (docs/shadows.md).
ENV_OCCLUSION_DIRECTIONS = 16


def env_volume_directions(env, k: int = layout.MAX_ENV_VOLUMES) -> np.ndarray:
    """Environment occlusion's light-volume directions: ``(k, 4)``, xyz unit world directions on a
    Fibonacci sphere about the environment's up (z_j = 1 - (2 j + 1) / k: equal areas, a pole
    on up so a floor under the sky gets directions symmetric about its normal), w the
    environment's light from each direction's cell (the directions of a 16x16-per-face copy of
    the cube nearest it: the sum of luminance x solid angle)."""
    up = np.asarray(env.up, np.float64)
    up /= np.linalg.norm(up)
    a = np.array([1.0, 0.0, 0.0]) if abs(up[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    t1 = np.cross(up, a)
    t1 /= np.linalg.norm(t1)
    t2 = np.cross(up, t1)
    j = np.arange(k)
    z = 1.0 - (2.0 * j + 1.0) / k
    r = np.sqrt(np.maximum(1.0 - z * z, 0.0))
    phi = j * 2.39996322972865
    dirs = z[:, None] * up + r[:, None] * (np.cos(phi)[:, None] * t1 + np.sin(phi)[:, None] * t2)
    mips = reflection_mips(env.cube)
    small = next((m for m in mips if m.size <= 16), mips[-1])
    texel_dirs = face_directions(small.size).reshape(-1, 3)
    light = (np.maximum(small.faces.astype(np.float64) @ LUMINANCE, 0.0) * texel_solid_angles(small.size)).ravel()
    to_env = world_to_env(env.up, env.rotate)
    nearest = np.argmax(texel_dirs @ (dirs @ to_env.T).T, axis=1)
    out = np.zeros((k, 4))
    out[:, :3] = dirs
    out[:, 3] = np.bincount(nearest, weights=light, minlength=k) * env.intensity
    return out


def env_light_volumes(p, s: RenderSettings, facts: VolumeFacts, camera: Camera, tf_rows) -> tuple[int, list]:
    """--shadows volume with an environment: the ENV_OCCLUSION_VOLUMES constant, the stacked grid
    in EnvSampleParams, and the pass that sweeps one light volume per direction."""
    if s.env is None or s.shadows != "volume":
        return 0, []
    es = p["env_sample"]
    voxel = modes.SHADOW_RESOLUTIONS[s.shadow_resolution]
    grid = light_grid(facts.dims, voxel)
    dirs = env_volume_directions(s.env)
    k = len(dirs)
    es["volume_voxel"] = voxel
    es["volume_grid"] = (*grid, k)
    es["volume_dirs"][:k] = dirs
    sweeps = [_light_sweep(s, facts, p["volume"], p["iso"], d[:3], False, voxel, grid, tf_rows, layer_offset=j * grid[2])
              for j, d in enumerate(dirs)]
    args = {"sweeps": sweeps, "grid": (grid[0], grid[1], grid[2] * k), "key": tuple(w["key"] for w in sweeps)}
    return k, [Pass("env_light_volumes", reads=("volume", "tf"), writes=("env_light_volumes",), args=args)]


def fill_env_occlusion(es, s: RenderSettings) -> int:
    """The ENV_OCCLUSION constant (shadow rays), and the mip level of the reflection cube whose
    radiance weighs each direction: a texel of about the 2 pi / K steradians a direction stands for."""
    if s.env is None or s.shadows != "rays":
        return 0
    k = ENV_OCCLUSION_DIRECTIONS
    texels = np.sqrt(k / 3.0)  # 6 n^2 texels of 2 pi / k steradians cover 4 pi
    es["occlusion_lod"] = float(np.clip(np.log2(s.env.cube.size / texels), 0, reflection_mip_count(s.env.cube) - 1))
    return k


#: Samples per ambient-occlusion direction (ScatterParams.ao_step = ao_radius / AO_STEPS).
AO_STEPS = 4


def fill_scatter(sc, s: RenderSettings) -> dict:
    """ScatterParams and the SCATTERING / AO_SAMPLES constants."""
    if s.scattering_blend is not None:
        model = layout.Scattering.BLEND
    elif s.phase is not None:
        model = layout.Scattering.PHASE
    else:
        model = layout.Scattering.SURFACE
    sc["phase_g"] = s.phase if s.phase is not None else 0.0
    sc["blend"] = s.scattering_blend if s.scattering_blend is not None else 0.0
    sc["ao_radius"] = s.ao_radius
    sc["ao_step"] = s.ao_radius / AO_STEPS
    return {layout.spec_id("SCATTERING"): int(model), layout.spec_id("AO_SAMPLES"): s.ao_samples if s.ao else 0}
