"""A frame as data: settings + volume facts + camera -> parameters, constants and passes.

:func:`pack_frame` is pure numpy (tested without a device). It returns a :class:`~vkvol.frame.facts.Frame`:
the ``RenderParams`` record for raycast.comp, its specialization constants, and an ordered list of
:class:`~vkvol.frame.facts.Pass` entries, each naming what it reads and writes. The renderer runs the
passes in order, one executor per pass name; a new pass (a light volume, an accumulation, a compositing
step) is a new entry here and a new executor there, not a branch inside ``render()``. Shadows, the
environment, the path tracer and scattering are packed by :mod:`vkvol.frame.lights`.

Resources named in ``reads``/``writes``: ``volume`` (the value image), ``gradient_rgba8`` /
``gradient_rgba16f`` (precomputed gradients), ``brick_ranges`` (per-brick texel range, kept on
the host), ``bricks`` (the BRICKS buffer), ``tf`` / ``tf2d`` (the classification textures),
``env`` (the environment cube maps), ``rgba`` / ``aov`` / ``counters`` (the outputs).
"""

from __future__ import annotations

import numpy as np

from ..contract import layout, modes
from ..contract.layout import SpecularModel
from ..errors import VkvolError
from ..scene.objects import Camera
from ..classify.channels import fill_channels, opacity_inputs
from ..scene.settings import RenderSettings
from ..classify.skipping import event_intervals
from ..scene.screen import screen_rect
from ..classify.labels import check_label_range, label_events
from ..sources.upload import Upload
from .facts import Frame, Pass, VolumeFacts
from .lights import (MAX_PT_OPACITY, env_light_volumes, fill_env, fill_env_occlusion, fill_path, fill_scatter,
                     fill_shadows)


def opacity_roots(step: float) -> int:
    """k when the step is exactly 2^-k voxels (k = 0..3), else -1 (see raycast.comp's correct_opacity)."""
    for k in range(4):
        if step == 2.0 ** -k:
            return k
    return -1


def integer_power(shininess: float) -> int:
    """The SPECULAR_POWER constant: the shininess when it is a whole number the shader can raise
    by squaring, else 0 (pow())."""
    s = float(shininess)
    return int(s) if s.is_integer() and 1 <= s <= layout.MAX_INT_SHININESS else 0


def row_stride(rows: int, cpu_device: bool) -> int:
    """The workgroup-row permutation stride (see raycast.comp). A CPU driver splits a dispatch
    into one contiguous run of workgroups per thread; a stride near 0.618 rows, coprime with
    the row count, gives every run rows from all over the image. GPUs keep neighbours."""
    if not cpu_device or rows < 3:
        return 1
    stride = max(int(round(rows * 0.618)), 1)
    while np.gcd(stride, rows) != 1:
        stride += 1
    return stride


def fill_volume(v, facts: VolumeFacts, lo: float, a: float) -> None:
    """A VolumeParams record: geometry and the texel -> u maps, u = (value - lo) * a."""
    v["origin"] = facts.origin
    v["spacing"] = facts.spacing
    v["min_spacing"] = min(facts.spacing)
    v["dims"] = facts.dims
    v["inv_dims"] = 1.0 / np.asarray(facts.dims, dtype=np.float64)
    up = facts.upload
    # u = (t * scale + offset - lo) * a;  for stored alpha s: t = (s - s_offset) / s_scale
    v["value_scale"] = up.scale * a
    v["value_offset"] = (up.offset - lo) * a
    v["stored_scale"] = up.scale * a / facts.s_scale
    v["stored_offset"] = (up.offset - lo) * a - up.scale * a * facts.s_offset / facts.s_scale


def fill_camera(c, camera: Camera, aspect: float) -> None:
    eye, right, up, forward = camera.rays_basis(aspect)
    c["eye"], c["right"], c["up"], c["forward"] = eye, right, up, forward
    c["orthographic"] = 1 if camera.orthographic else 0


def fill_lighting(li, s: RenderSettings, camera: Camera) -> int:
    """Material and lights; returns the POINT_LIGHTS mask."""
    sh = s.shading
    li["ka"], li["kd"], li["ks"], li["shininess"] = sh.ka, sh.kd, sh.ks, sh.shininess
    li["ambient"] = sh.ambient_color
    li["specular_color"] = sh.specular_color
    li["two_sided"] = 1 if sh.two_sided else 0
    mask = 0
    for k, light in enumerate(s.lights):
        vec, is_point = light.world_vector(camera)
        rec = li["lights"][k]
        rec["position"] = vec
        rec["is_point"] = 1 if is_point else 0
        rec["color"] = np.asarray(light.color) * light.intensity
        rec["attenuation"] = light.attenuation
        mask |= (1 << k) if is_point else 0
    return mask


def _fill_iso(iso_rec, s: RenderSettings, table: np.ndarray, lo: float, a: float) -> np.ndarray:
    """Iso values in u (float32, as the shader compares them) and their colours."""
    iso_u = np.zeros(layout.MAX_ISO, np.float32)
    for k, surface in enumerate(s.iso):
        iso_u[k] = (surface.value - lo) * a
        u = float(np.clip(iso_u[k], 0, 1))
        rgb = surface.color if surface.color is not None else [
            np.interp(u, np.linspace(0, 1, len(table)), table[:, c]) for c in range(3)]
        iso_rec["color"][k][:3] = rgb
        iso_rec["color"][k][3] = surface.opacity
    iso_rec["value"] = iso_u.reshape(-1, 4)
    return iso_u[:len(s.iso)]


def classify_tables(s: RenderSettings, facts: VolumeFacts, a: float):
    """The TF texture rows, the 2D TF table (or None), the opacity bound over u that decides
    events and empty bricks, the gradient-opacity row's end and the 2D TF's top magnitude."""
    c = s.classification
    table = c.tf_table(layout.TF_WIDTH)
    grad_table, grad_max = c.gradient_opacity_table(layout.TF_WIDTH)
    tf_rows = np.zeros((layout.TF_ROWS, layout.TF_WIDTH, 4), np.float32)
    tf_rows[0] = table
    tf_rows[1, :, 0] = 1.0 if grad_table is None else grad_table
    alpha, table2d, m_max = table[:, 3], None, 1.0
    if c.tf2d is not None:
        m_max = c.tf2d.m_max if c.tf2d.m_max is not None else facts.gradient_scale() * a
        table2d = c.tf2d.table(layout.TF2D_WIDTH, layout.TF2D_ROWS, m_max=m_max)
        # a bilinear lookup never exceeds its four texels: the largest opacity in any row
        alpha = table2d[..., 3].max(axis=0)
    return table, tf_rows, table2d, alpha, grad_max, m_max


def fill_clip(c, s: RenderSettings, facts: VolumeFacts) -> dict:
    """ClipParams: the planes and the crop box in index space (q, with world = origin + spacing q),
    and the CLIP_COUNT / CROP constants.

    A world plane n.x + d >= 0 is (n * spacing).q + (n.origin + d) >= 0 in index space (a
    normal is a covector), scaled there to a unit normal. An index crop x0:x1 keeps the voxels
    x0 .. x1 - 1, whose cells span [x0 - 0.5, x1 - 0.5].

    A plane that keeps every cell of the volume is left out (CLIP_COUNT counts the others), and so
    is a crop box around every cell, so a clip or crop that removes nothing renders with the
    unclipped pipeline and costs nothing (issue 15).
    """
    spacing = np.asarray(facts.spacing, np.float64)
    origin = np.asarray(facts.origin, np.float64)
    # the corners of the cells' box, [-0.5, n - 0.5] per axis: every sample lies inside it
    hi = np.asarray(facts.dims, np.float64) - 0.5
    corners = np.array([[(hi[0] if i & 1 else -0.5), (hi[1] if i & 2 else -0.5), (hi[2] if i & 4 else -0.5)]
                        for i in range(8)])
    count = 0
    for plane in s.clip:
        n = np.asarray(plane.normal, np.float64)
        ni, di = n * spacing, float(np.dot(n, origin) + plane.d)
        m = float(np.linalg.norm(ni))
        if np.all(corners @ (ni / m) + di / m > 0.0):
            continue  # the whole box is on the kept side
        c["planes"][count] = (*(ni / m), di / m)
        count += 1
    c["cap"] = 1 if s.clip_cap else 0
    crop = layout.Crop.NONE
    if s.crop is not None:
        lo, hi = np.array(s.crop, np.float64).T  # per axis x, y, z
        if s.crop_world:
            lo, hi = (lo - origin) / spacing, (hi - origin) / spacing
        else:
            lo, hi = lo - 0.5, hi - 0.5
        c["crop_lo"], c["crop_hi"] = lo, hi
        crop = layout.Crop.INVERT if s.crop_invert else layout.Crop.BOX
        box_hi = np.asarray(facts.dims, np.float64) - 0.5
        if crop == layout.Crop.BOX and np.all(lo <= -0.5) and np.all(hi >= box_hi):
            crop = layout.Crop.NONE  # a box around every cell removes nothing: the unclipped pipeline
    return {layout.spec_id("CLIP_COUNT"): count, layout.spec_id("CROP"): int(crop)}


def fill_labels(lp, s: RenderSettings, facts: VolumeFacts):
    """LabelParams for a label volume or an overlay (docs/labels.md); returns the label table image
    and each label's table opacity, or (None, None) without labels.

    The shader reads label k's straight RGBA at texel (k % LABEL_TABLE_WIDTH, k // width) and maps
    a label texel t back to round(t * texel_scale + texel_offset), exact for the R16 texels of
    8- and 16-bit data (upload.Upload).
    """
    source = s.label_source
    if source == "none":
        return None, None
    if source == "overlay":
        lf = VolumeFacts.of(s.overlay, Upload.choose(s.overlay.data, "auto", s.overlay.value_range))
        if tuple(lf.dims) != tuple(facts.dims):
            raise VkvolError(f"the overlay's grid {'x'.join(map(str, lf.dims))} differs from the volume's "
                             f"{'x'.join(map(str, facts.dims))}: an overlay is sampled at the same voxel indices")
        what = "the overlay"
    else:
        lf, what = facts, "the label volume"
    _, top = check_label_range(lf.value_range, what)
    image = s.label_table.image(top)
    count = image.shape[0] * image.shape[1]
    lp["texel_scale"], lp["texel_offset"] = lf.upload.scale, lf.upload.offset
    lp["count"] = count
    lp["overlay_opacity"] = s.overlay_opacity
    return image, image.reshape(count, 4)[:, 3]


def _dispatch(p, s: RenderSettings, facts: VolumeFacts, camera: Camera, workgroup, cpu_device: bool):
    """The pixel rectangle and workgroup counts of the ray-casting dispatch."""
    w, h = s.size
    rect = (0, 0, w, h)
    # AOVs (NaN where nothing is hit) and an environment background need every pixel.
    if not s.aov and not (s.env is not None and s.env.background):
        box_min = np.asarray(facts.origin, float)
        box_max = box_min + np.asarray(facts.spacing) * (np.asarray(facts.dims) - 1)
        rect = screen_rect(camera, box_min, box_max, (w, h))
    groups = (max(-(-(rect[2] - rect[0]) // workgroup[0]), 1), max(-(-(rect[3] - rect[1]) // workgroup[1]), 1), 1)
    im = p["image"]
    im["size"] = (w, h)
    im["seed"] = int(s.seed) & 0x7FFFFFFF
    im["jitter"] = 1 if s.jitter else 0
    im["rect"] = rect
    im["tile_rows"], im["tile_stride"] = groups[1], row_stride(groups[1], cpu_device)
    return rect, groups


def _brick_passes(p, s: RenderSettings, facts: VolumeFacts, g, rmode, table, alpha, iso_u, channel_rows,
                  label_alpha) -> list:
    """Empty-space skipping's passes: every channel's bricks on the host, or the brick ranges and
    the bricks of this classification."""
    march = p["march"]
    march["bricks"] = facts.brick_grid
    if facts.channels is not None:
        # Multi-channel bricks: every channel's range (vkvol.classify.channels.skip_bricks), on the host.
        return [Pass("channel_bricks", reads=("volume",), writes=("bricks",), args={
            "inputs": opacity_inputs(s, facts, p["channels"], table[:, 3], channel_rows)})]
    vol = p["volume"]
    # precomputed modes sample the stored value, quantized: widen each brick's u range by it
    return [Pass("brick_ranges", reads=("volume",), writes=("brick_ranges",)),
            Pass("bricks", reads=("brick_ranges", "tf"), writes=("bricks",), args={
                "u_scale": float(vol["value_scale"]), "u_offset": float(vol["value_offset"]),
                "margin": g.stored_quantum * abs(float(vol["stored_scale"])),
                "alpha": alpha if rmode.name == "dvr" else None, "iso_u": iso_u,
                # a label volume: bricks from its labels' visibility (u is the label there); an
                # overlay: bricks where the intensity or the overlay's visible labels are
                "labels": label_alpha if s.label_source == "volume" else None,
                "overlay": s.overlay, "overlay_alpha": label_alpha if s.label_source == "overlay" else None,
                "overlay_map": (float(p["labels"]["texel_scale"]), float(p["labels"]["texel_offset"]))})]


def _label_passes(p, s: RenderSettings, facts: VolumeFacts, label_image, label_alpha) -> list:
    """The label table, a label volume's shading mask and an overlay's volume (docs/labels.md)."""
    passes = []
    if label_image is not None:
        passes.append(Pass("labels", writes=("label_table",), args={"image": label_image}))
    if s.label_source == "volume" and (s.lights or s.env is not None) and s.gradient != "none":
        # the visibility mask the shading normals come from, remade when the visible set changes
        mp = layout.LABEL_MASK_PARAMS.zeros()
        mp["labels"] = p["labels"]
        mp["dims"][:3] = facts.dims
        passes.append(Pass("label_mask", reads=("volume", "label_table"), writes=("label_mask",), args={
            "params": mp.tobytes(), "key": (label_alpha >= layout.ALPHA_EPS).tobytes()}))
    if s.label_source == "overlay":
        passes.append(Pass("overlay", writes=("overlay",), args={"volume": s.overlay}))
    return passes


def _majorant_passes(p, s: RenderSettings, facts: VolumeFacts, table) -> list:
    """The path tracer's majorant per skipping brick: delta and ratio tracking take long steps
    through thin bricks and none in empty ones (vkvol/lighting/majorants.py)."""
    p["path"]["brick_majorants"] = 1
    p["march"]["bricks"] = facts.brick_grid
    vol = p["volume"]
    return [Pass("brick_ranges", reads=("volume",), writes=("brick_ranges",)),
            Pass("majorants", reads=("brick_ranges", "tf"), writes=("majorants",), args={
                "u_scale": float(vol["value_scale"]), "u_offset": float(vol["value_offset"]),
                "alpha": table[:, 3].astype(np.float32), "max_opacity": MAX_PT_OPACITY})]


def pack_frame(settings: RenderSettings, facts: VolumeFacts, camera: Camera, *, workgroup=(8, 8),
               cpu_device: bool = True) -> Frame:
    """The parameters, specialization constants and passes of one frame (pure numpy)."""
    s = settings
    rmode, g = modes.render_mode(s.mode), modes.gradient(s.gradient)
    lo, hi = s.classification.window(facts.value_range)
    if s.label_source == "volume":
        lo, hi = 0.0, 1.0  # u is the label value itself (labels.glsl rounds it)
    a = 1.0 / (hi - lo)  # u = (v - lo) * a
    table, tf_rows, table2d, alpha, grad_max, m_max = classify_tables(s, facts, a)
    p = layout.render_params()
    fill_camera(p["camera"], camera, s.size[0] / s.size[1])
    fill_volume(p["volume"], facts, lo, a)
    gr = p["gradient"]
    gr["h"], gr["gate"] = s.shading.gradient_step, s.shading.gradient_threshold
    gr["directional_scale"] = facts.gradient_scale() * a if g.directional else 1.0
    gr["opacity_max"], gr["stored_to_u"], gr["tf2d_max"] = grad_max, p["volume"]["stored_scale"], m_max
    point_mask = fill_lighting(p["lighting"], s, camera)
    iso_u = _fill_iso(p["iso"], s, table, lo, a)
    march = p["march"]
    march["step"], march["ert"] = s.step, s.ert
    if s.attenuation is not None:
        march["attenuation"], march["attenuation_origin"] = s.attenuation, lo * a
    march["event_lo"], march["event_hi"] = event_intervals(alpha, layout.MAX_EVENTS)
    label_image, label_alpha = fill_labels(p["labels"], s, facts)
    if s.label_source == "volume":  # the events are of label values, and so are the bricks
        march["event_lo"], march["event_hi"] = label_events(label_alpha, layout.MAX_EVENTS)
    elif s.label_source == "overlay":
        p["labels"]["event_lo"], p["labels"]["event_hi"] = label_events(label_alpha, layout.MAX_EVENTS)
    if s.env is not None:
        fill_env(p["env"], s.env)
    channel_constants, channel_rows = fill_channels(p["channels"], s, facts, table[:, 3])
    skip = bool(s.skip_empty) and rmode.skips
    tracing = rmode.name == "pathtrace"
    if tracing:
        fill_path(p["path"], s, table[:, 3])
    passes = [Pass("tf", writes=("tf",), args={"rows": tf_rows})]
    if table2d is not None:
        passes.append(Pass("tf2d", writes=("tf2d",), args={"table": table2d}))
    if channel_rows is not None:
        passes.append(Pass("channel_tf", writes=("channel_tf",), args={"rows": channel_rows}))
    if g.precomputed_format and not tracing:
        passes.append(Pass("gradients", reads=("volume",), writes=(f"gradient_{g.precomputed_format}",),
                           args={"format": g.precomputed_format}))
    if skip:
        passes.extend(_brick_passes(p, s, facts, g, rmode, table, alpha, iso_u, channel_rows, label_alpha))
    passes.extend(_label_passes(p, s, facts, label_image, label_alpha))
    env_sampling = tracing and s.env is not None and s.env_sampling == "mis"
    if tracing and s.skip_empty:
        passes.extend(_majorant_passes(p, s, facts, table))
    if s.env is not None:
        # the path tracer's environment sampling table (vkvol/lighting/envsample.py) comes with the cube maps
        passes.append(Pass("env", writes=("env", "env_cdf") if env_sampling else ("env",),
                           args={"env": s.env, "sampling": env_sampling}))
        if env_sampling:
            p["env_sample"]["size"] = s.env.cube.size
    shadow_rays, shadow_volumes, light_passes = fill_shadows(p, s, facts, camera, tf_rows)
    passes.extend(light_passes)
    env_volumes, env_passes = env_light_volumes(p, s, facts, camera, tf_rows) if not tracing else (0, [])
    passes.extend(env_passes)
    rect, groups = _dispatch(p, s, facts, camera, workgroup, cpu_device)
    constants = _constants(s, rmode, g, workgroup, point_mask, skip, int(np.count_nonzero(march["event_lo"] <= march["event_hi"])),
                           opacity_roots(float(march["step"])))
    constants.update(_light_and_cut_constants(p, s, facts, shadow_rays, shadow_volumes, channel_constants,
                                              env_sampling, env_volumes, tracing))
    outputs = ("rgba",) + (("aov",) if s.aov else ()) + (("counters",) if s.count else ())
    passes.append(Pass("pathtrace" if tracing else "raycast", reads=tuple(sorted({r for q in passes for r in q.writes})),
                       writes=outputs, args={"groups": groups, "rect": rect, "spp": s.spp}))
    return Frame(p, constants, passes, (lo, hi), _metadata(s, rmode, g, lo, hi))


def _metadata(s: RenderSettings, rmode, g, lo: float, hi: float) -> dict:
    """The image metadata a frame's settings write (``vkvol:mode``, ``vkvol:window``, ...)."""
    metadata = {"vkvol:mode": rmode.name, "vkvol:gradient": g.name, "vkvol:step": repr(float(s.step)),
                "vkvol:window": f"{lo!r},{hi!r}"}
    if s.shadows != "none":
        metadata["vkvol:shadows"] = s.shadows
    if s.label_source != "none":
        metadata["vkvol:labels"] = f"{s.label_source}: {s.label_table.name}"
    if s.sampling != "linear":
        metadata["vkvol:interpolation"] = s.sampling
    return metadata


def _constants(s: RenderSettings, rmode, g, workgroup, point_mask: int, skip: bool, events: int, roots: int) -> dict:
    names = {
        "LOCAL_SIZE_X": workgroup[0],
        "LOCAL_SIZE_Y": workgroup[1],
        "RENDER_MODE": int(rmode.enum),
        "GRADIENT_MODE": int(g.enum),
        "SPECULAR_MODEL": int(SpecularModel[s.shading.specular.upper()]),
        "LIGHT_COUNT": len(s.lights),
        "POINT_LIGHTS": point_mask,
        "AOV": 1 if s.aov else 0,
        "COUNT": 1 if s.count else 0,
        "GRADIENT_OF": int(modes.GRADIENT_OF[s.gradient_of]),
        "GRADIENT_OPACITY": 1 if s.classification.gradient_opacity is not None else 0,
        "ENV_LIGHTING": 1 if s.env is not None else 0,
        "ISO_COUNT": len(s.iso),
        "SKIP": 1 if skip else 0,
        "SPECULAR_POWER": integer_power(s.shading.shininess),
        "TF2D": 1 if s.classification.tf2d is not None else 0,
        "EVENT_COUNT": events,
        "OPACITY_ROOTS": roots,
    }
    return {layout.spec_id(k): int(v) for k, v in names.items()}


def _light_and_cut_constants(p, s: RenderSettings, facts: VolumeFacts, shadow_rays: int, shadow_volumes: int,
                             channel_constants: dict, env_sampling: bool, env_volumes: int, tracing: bool) -> dict:
    """The constants of shadows, scattering, clipping, labels, sampling, channels and environment
    occlusion; fills ScatterParams, ClipParams and EnvSampleParams' occlusion level."""
    constants = {layout.spec_id("SHADOW_RAYS"): shadow_rays, layout.spec_id("SHADOW_VOLUMES"): shadow_volumes}
    constants.update(fill_scatter(p["scatter"], s))
    constants.update(fill_clip(p["clip"], s, facts))
    constants[layout.spec_id("ATTENUATED_MIP")] = 1 if s.attenuation is not None else 0
    constants[layout.spec_id("LABELS")] = int(layout.LabelSource[s.label_source.upper()])
    if s.label_source == "volume":  # every slot tested: hiding a label must not need a new pipeline
        constants[layout.spec_id("EVENT_COUNT")] = layout.MAX_EVENTS
    constants[layout.spec_id("NEAREST")] = 1 if s.sampling == "nearest" else 0
    constants.update(channel_constants)
    constants[layout.spec_id("ENV_SAMPLING")] = 1 if env_sampling else 0
    constants[layout.spec_id("ENV_OCCLUSION")] = fill_env_occlusion(p["env_sample"], s) if not tracing else 0
    constants[layout.spec_id("ENV_OCCLUSION_VOLUMES")] = env_volumes
    return constants
