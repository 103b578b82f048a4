"""The single source of truth for everything that crosses the host/shader boundary.

Every std140 struct, descriptor binding, set index, specialization-constant id and shader enum is
written here once (by the rules of :mod:`~vkvol.contract.std140` and :mod:`~vkvol.contract.descriptors`).
``tools/compile_shaders.py`` emits ``glsl/include/layout.glsl`` from this module (:mod:`vkvol.contract.glsl`),
the host packs uniform buffers through the numpy dtypes computed here, and
``tests/contract/test_layout.py`` checks the compiled SPIR-V's ``Offset``, ``Binding``, ``DescriptorSet``
and ``SpecId`` decorations against it. Nothing else in vkvol may spell a binding number.
"""

from __future__ import annotations

from enum import IntEnum

import numpy as np

from .descriptors import Binding, Kind, ShaderLayout
from .std140 import Field, Struct

MAX_LIGHTS = 8
MAX_ISO = 8
# Light volumes (--shadows volume): at most this many lights have one; RAYCAST binds each.
MAX_SHADOW_VOLUMES = 4
# Environment occlusion with --shadows volume: light volumes along at most this many fixed directions,
# stacked along z in the ENV_LIGHT_VOLUMES image.
MAX_ENV_VOLUMES = 16
# The u intervals of the TF that may be visible (RenderParams.march.event_lo/hi).
MAX_EVENTS = 4

LIGHT = Struct("Light", [
    Field("position", "vec3", doc="directional: the unit vector toward the light; point: world position"),
    Field("is_point", "int", doc="1 for a point light (the shader takes the kind from POINT_LIGHTS, "
                                 "which the host builds from this)"),
    Field("color", "vec3", doc="colour * intensity"),
    Field("attenuation", "vec3", doc="point lights: 1 / (x + y d + z d^2)"),
], doc="One light in world space (the host resolves headlights and camera-space lights).")

CAMERA_PARAMS = Struct("CameraParams", [
    Field("eye", "vec3", doc="world camera position (orthographic: the centre of the image plane)"),
    Field("orthographic", "int", doc="1 for an orthographic camera"),
    Field("right", "vec3", doc="world, scaled to the half-width of the view at distance 1 (ortho: half-width)"),
    Field("up", "vec3", doc="world, scaled to the half-height likewise"),
    Field("forward", "vec3", doc="world unit view direction"),
], doc="The camera's rays in world space.")

VOLUME_PARAMS = Struct("VolumeParams", [
    Field("origin", "vec3", doc="world position of the centre of voxel (0, 0, 0)"),
    Field("min_spacing", "float", doc="the smallest voxel spacing: the world length of one gradient unit"),
    Field("spacing", "vec3", doc="voxel spacing per axis"),
    Field("dims", "ivec3", doc="voxel counts x, y, z"),
    Field("inv_dims", "vec3", doc="1 / dims: texture coordinate = (index + 0.5) * inv_dims, a multiply per "
                                  "fetch where a division costs more on CPU devices"),
    Field("value_scale", "float", doc="u = t * value_scale + value_offset for a value texel t"),
    Field("value_offset", "float"),
    Field("stored_scale", "float", doc="u = s * stored_scale + stored_offset for a stored alpha s "
                                       "(the precomputed gradient images' value)"),
    Field("stored_offset", "float"),
], doc="The volume's geometry and the texel -> u maps (u: the windowed value, 0..1 over the window).")

IMAGE_PARAMS = Struct("ImageParams", [
    Field("size", "ivec2", doc="image width, height"),
    Field("seed", "int", doc="jitter seed"),
    Field("jitter", "int", doc="1: per-pixel jitter of the ray start; 0: samples at segment middles"),
    Field("rect", "ivec4", doc="pixels [x0, x1) x [y0, y1) the dispatch covers: x0, y0, x1, y1"),
    Field("tile_rows", "int", doc="workgroup rows of the dispatch"),
    Field("tile_stride", "int", doc="dispatch row r renders row r * tile_stride % tile_rows"),
], doc="The image and the dispatch that covers it.")

MARCH_PARAMS = Struct("MarchParams", [
    Field("event_lo", "vec4", doc="u intervals [lo, hi] outside which the TF opacity is below ALPHA_EPS"),
    Field("event_hi", "vec4", doc="(up to MAX_EVENTS; empty ones have lo > hi)"),
    Field("bricks", "ivec3", doc="brick-grid counts x, y, z (empty-space skipping)"),
    Field("step", "float", doc="ray step in voxels"),
    Field("ert", "float", doc="early ray termination at this accumulated alpha"),
    Field("attenuation", "float", doc="attenuated MIP (ATTENUATED_MIP): napari's attenuation K"),
    Field("attenuation_origin", "float", doc="lo / (hi - lo) of the window: u + it is the data value over "
                                             "the window's width (napari attenuates the value, not u)"),
], doc="How rays are sampled and what they may skip.")

GRADIENT_PARAMS = Struct("GradientParams", [
    Field("h", "float", doc="difference step in voxels"),
    Field("gate", "float", doc="|grad u| below which a sample is left unlit"),
    Field("directional_scale", "float", doc="divisor of the directional modes' derivatives"),
    Field("opacity_max", "float", doc="|grad u| at the end of the gradient-opacity row"),
    Field("stored_to_u", "float", doc="RGBA16F stored gradient -> u gradient"),
    Field("tf2d_max", "float", doc="|grad u| of the 2D TF's top row"),
], doc="Gradient estimation and what reads the gradient's magnitude.")

LIGHTING_PARAMS = Struct("LightingParams", [
    Field("ka", "float"),
    Field("kd", "float"),
    Field("ks", "float"),
    Field("shininess", "float"),
    Field("ambient", "vec3", doc="ambient light colour Ia"),
    Field("two_sided", "int", doc="1: normals turned toward the viewer"),
    Field("specular_color", "vec3", doc="Ms"),
    Field("lights", LIGHT, count=MAX_LIGHTS, doc="the first LIGHT_COUNT are set"),
], doc="Blinn/Phong material and lights.")

ISO_PARAMS = Struct("IsoParams", [
    Field("value", "vec4", count=MAX_ISO // 4, doc="iso values in window units u, 4 per vec4 (std140 "
                                                   "strides a float array to 16 bytes)"),
    Field("color", "vec4", count=MAX_ISO, doc="straight rgb + opacity of each iso value"),
], doc="Isosurfaces.")

ENV_PARAMS = Struct("EnvParams", [
    Field("world_to_env", "mat4", doc="rotation of world directions into environment space (+y up)"),
    Field("intensity", "float"),
    Field("mip_level", "float", doc="the reflection map's mip level (blur)"),
    Field("mip_count", "float"),
    Field("emission", "int", doc="1: the terms are added as emission (the classic form)"),
    Field("background", "int", doc="1: the environment is shown behind the volume"),
], doc="Environment lighting.")

SHADOW_PARAMS = Struct("ShadowParams", [
    Field("tex_scale", "vec3", doc="light-volume texture coordinate = index * tex_scale + tex_offset"),
    Field("reach", "float", doc="longest shadow ray, in voxels"),
    Field("tex_offset", "vec3"),
    Field("step", "float", doc="shadow-ray step in voxels"),
    Field("bias", "float", doc="shadow rays start this many voxels toward the light (an opaque "
                               "surface does not shadow the samples just inside it)"),
    Field("lookup_offset", "float", doc="DVR samples read light volumes this many voxels toward the light"),
    Field("surface_offset", "float", doc="iso hits read light volumes this many voxels toward the light: "
                                         "a light voxel further, so interpolation does not bring the "
                                         "surface's own crossing into its lighting"),
], doc="Shadows: transmittance toward each light, by shadow rays or from light volumes.")

SCATTER_PARAMS = Struct("ScatterParams", [
    Field("phase_g", "float", doc="Henyey-Greenstein anisotropy g (-1..1; > 0 forward)"),
    Field("blend", "float", doc="VTK's VolumetricScatteringBlending b in [0, 2] (SCATTER_BLEND)"),
    Field("ao_radius", "float", doc="local ambient occlusion: voxels marched in each direction"),
    Field("ao_step", "float", doc="its step in voxels"),
], doc="Single scattering (phase function, blend with surface shading) and local ambient occlusion.")

# Clipping planes (RenderSettings.clip): the first CLIP_COUNT of ClipParams.planes are used.
MAX_CLIP_PLANES = 6

CLIP_PARAMS = Struct("ClipParams", [
    Field("planes", "vec4", count=MAX_CLIP_PLANES, doc="index space (n, d): the kept points p have "
                                                     "dot(n, p) + d >= 0; n is a unit vector there"),
    Field("crop_lo", "vec3", doc="crop box (CROP), index space: its low corner"),
    Field("cap", "int", doc="1: where a ray enters the kept set through a plane inside visible material, "
                            "that face is shaded with the plane's normal (clip.glsl)"),
    Field("crop_hi", "vec3", doc="its high corner"),
], doc="Clipping planes and the crop box: every ray is cut to the kept interval(s) before it is marched.")

# Label maps (docs/labels.md): the label table image holds LABEL_TABLE_WIDTH labels per row, label
# k at texel (k % LABEL_TABLE_WIDTH, k / LABEL_TABLE_WIDTH); labels are integers 0..MAX_LABEL.
LABEL_TABLE_WIDTH = 256
MAX_LABEL = 65535

LABEL_PARAMS = Struct("LabelParams", [
    Field("event_lo", "vec4", doc="LABELS_OVERLAY: label intervals [lo, hi] outside which no overlay label is "
                                  "visible (MAX_EVENTS; empty ones have lo > hi)"),
    Field("event_hi", "vec4"),
    Field("texel_scale", "float", doc="label = round(t * texel_scale + texel_offset) for a texel t of the "
                                      "label volume"),
    Field("texel_offset", "float"),
    Field("count", "int", doc="labels in the table image (0 .. count - 1); larger labels read the last"),
    Field("overlay_opacity", "float", doc="LABELS_OVERLAY: the label layer's opacity over the intensity sample"),
], doc="Label maps: the categorical table and the overlay (labels.glsl).")

LABEL_MASK_PARAMS = Struct("LabelMaskParams", [
    Field("labels", LABEL_PARAMS),
    Field("dims", "ivec4", doc="voxel counts x, y, z of the label volume"),
], doc="label_mask.comp: the 0/1 visibility of every voxel's label.")

PATH_PARAMS = Struct("PathParams", [
    Field("albedo", "vec3", doc="single-scattering albedo where tf_albedo is 0"),
    Field("tf_albedo", "int", doc="1: the albedo is the TF colour"),
    Field("g", "float", doc="Henyey-Greenstein anisotropy"),
    Field("majorant", "float", doc="the largest extinction of the TF, per voxel (delta and ratio tracking)"),
    Field("max_opacity", "float", doc="TF opacity is capped here, so extinction stays finite"),
    Field("bounces", "int", doc="scattering events after the first that a path may have"),
    Field("brick_majorants", "int", doc="1: delta and ratio tracking walk the brick grid (MarchParams.bricks), "
                                        "each brick with its own majorant (BRICKS holds one float per brick)"),
], doc="pathtrace.comp: the medium and the paths.")

# Multi-channel volumes (vkvol.classify.channels): at most this many channels, one component each of the
# value image, classified each by its own TF row of the CHANNEL_TF image.
MAX_CHANNELS = 4

CHANNEL_PARAMS = Struct("ChannelParams", [
    Field("scale", "vec4", doc="u_k = t_k * scale[k] + offset[k] for component k of a value texel t (its "
                               "window); 0 for channels the volume lacks"),
    Field("offset", "vec4"),
    Field("weight", "vec4", doc="channel weight (opacity and colour scale, VTK's component weight); 0 unused"),
    Field("event_lo", "vec4", doc="per channel: the u interval [lo, hi] outside which its TF opacity is below "
                                  "ALPHA_EPS (lo > hi: never visible)"),
    Field("event_hi", "vec4"),
    Field("luminance", "vec4", doc="DEPENDENT == 3: the weights of r, g, b whose sum is the u of the opacity TF"),
], doc="Multi-channel volumes: independent channels (CHANNELS) or dependent RGB(A) colour (DEPENDENT).")
ENV_SAMPLE_PARAMS = Struct("EnvSampleParams", [
    Field("size", "int", doc="face size n of the cube the ENV_CDF table was built from (vkvol/lighting/envsample.py)"),
    Field("occlusion_lod", "float", doc="environment occlusion: the reflection cube's mip level whose radiance "
                                        "weighs each direction (a texel about the solid angle a direction stands for)"),
    Field("volume_voxel", "float", doc="environment light volumes: light voxel size in volume voxels"),
    Field("volume_grid", "ivec4", doc="their grid x, y, z (each direction's); w: the directions, stacked along z"),
    Field("volume_dirs", "vec4", count=MAX_ENV_VOLUMES, doc="xyz: unit world direction toward the environment "
                                                            "of each; w: the environment's light from its cell"),
], doc="Sampling the environment: the path tracer's table (ENV_SAMPLING), environment occlusion's "
       "directions (ENV_OCCLUSION).")
SEGMENT_PARAMS = Struct("SegmentParams", [
    Field("origin", "vec3", doc="SEGMENT: world position of the WHOLE volume's voxel (0, 0, 0); rays, clipping and "
                                "the t grid are set up in the whole volume's index space"),
    Field("use_prefix", "int", doc="1: start from the composited prefix in SEGMENT_PREFIX (chained bricks); "
                                   "0: from an empty ray (an independent segment)"),
    Field("dims", "vec3", doc="the whole volume's voxel counts x, y, z"),
    Field("finish", "int", doc="1: the last segment of the frame (the environment background is added)"),
    Field("lo", "vec3", doc="the brick's interior, whole index space: samples at t in [t_in, t_out) of the "
                            "half-open box [lo, hi) are this segment's (+-3e38: unbounded)"),
    Field("rows", "int", doc="image height: SEGMENT_PREFIX row y + rows holds the prefix's state"),
    Field("hi", "vec3"),
    Field("offset", "vec3", doc="whole index of the brick image's voxel (0, 0, 0), integers: samples at "
                                "whole index p are fetched at p - offset, exactly"),
], doc="Bricked volumes (segment.glsl): one brick's ray segments of the whole volume's rays.")

RENDER_PARAMS = Struct("RenderParams", [
    Field("camera", CAMERA_PARAMS),
    Field("volume", VOLUME_PARAMS),
    Field("image", IMAGE_PARAMS),
    Field("march", MARCH_PARAMS),
    Field("gradient", GRADIENT_PARAMS),
    Field("lighting", LIGHTING_PARAMS),
    Field("iso", ISO_PARAMS),
    Field("env", ENV_PARAMS),
    Field("shadow", SHADOW_PARAMS),
    Field("scatter", SCATTER_PARAMS),
    Field("path", PATH_PARAMS),
    Field("clip", CLIP_PARAMS),
    Field("labels", LABEL_PARAMS),
    Field("channels", CHANNEL_PARAMS),
    Field("env_sample", ENV_SAMPLE_PARAMS),
    Field("segment", SEGMENT_PARAMS),
], doc="Everything one frame of raycast.comp needs, grouped by concept; one readonly storage buffer.")

ORACLE_PARAMS = Struct("OracleParams", [
    Field("volume", VOLUME_PARAMS),
    Field("gradient", GRADIENT_PARAMS),
    Field("count", "int", doc="number of points"),
], doc="gradient_probe.comp: the gradient estimators at given points.")

PRECOMPUTE_PARAMS = Struct("PrecomputeParams", [
    Field("dims", "ivec4", doc="voxel counts x, y, z"),
    Field("scale", "vec4", doc="xyz: min spacing / spacing per axis; w: t -> stored alpha scale"),
    Field("offset", "vec4", doc="x: t -> stored alpha offset"),
], doc="precompute_gradients.comp: central differences of the value image.")

BRICK_PARAMS = Struct("BrickParams", [
    Field("dims", "ivec4", doc="voxel counts x, y, z of the volume"),
    Field("grid", "ivec4", doc="brick counts x, y, z"),
], doc="brick_minmax.comp: per-brick value range for empty-space skipping.")

LIGHT_SWEEP_PARAMS = Struct("LightSweepParams", [
    Field("volume", VOLUME_PARAMS),
    Field("iso", ISO_PARAMS),
    Field("grid", "ivec4", doc="light-volume voxel counts x, y, z; w: the sweep axis (0, 1, 2)"),
    Field("toward", "vec4", doc="xyz: unit index-space direction toward the light (a point light: its "
                                "index-space position); w: light voxel size in voxels"),
    Field("segment", "vec4", doc="x: segment length in voxels between slices (directional); y: the longest "
                                 "sampling interval along a path, voxels; z: 1 when the light lies "
                                 "toward +axis (the sweep starts at the last slice); w: 1 for a point light"),
    Field("lookback", "int", doc="slices toward the light a voxel reads back over (fewer near the first)"),
    Field("layer_offset", "int", doc="z offset of this grid in the output image (environment light volumes "
                                     "stack one grid per direction along z)"),
], doc="light_volume.comp: one slice of a light volume's sweep away from a light.")

PROBE_PARAMS = Struct("ProbeParams", [
    Field("dims", "ivec4", doc="voxel counts of the probed image; w = fetches per invocation"),
    Field("frame", "ivec4", doc="invocation grid width, height"),
], doc="fetch_probe.comp: raw trilinear fetch throughput.")

# multivolume.comp (several volumes in one scene, intermixed per sample; docs/multivolume.md).
MV_MAX_VOLUMES = 4

MV_VOLUME = Struct("MultiVolumeItem", [
    Field("world_to_index", "mat4", doc="world point -> this volume's index space (voxel centres at integers)"),
    Field("volume", VOLUME_PARAMS, doc="dims and the texel -> u maps; spacing 1 and min_spacing 1, so the "
                                       "gradient estimators return index-space gradients"),
    Field("gradient", GRADIENT_PARAMS, doc="h and gate of this volume's shading"),
    Field("box_hi", "vec3", doc="dims - 1: the index box [0, box_hi] of voxel centres"),
    Field("opacity", "float", doc="multiplies the TF opacity (an overlay's own opacity)"),
    Field("specular_color", "vec3", doc="this volume's material: Ms"),
    Field("min_spacing", "float", doc="world length of the volume's shortest voxel side: the gate is on "
                                      "|grad u| per that length, as raycast.comp's"),
    Field("ka", "float"),
    Field("kd", "float"),
    Field("ks", "float"),
    Field("shininess", "float"),
    Field("event_lo", "vec4", doc="u intervals [lo, hi] outside which its opacity (TF times opacity) is "
                                  "below ALPHA_EPS, as MarchParams' (empty ones have lo > hi)"),
    Field("event_hi", "vec4"),
    Field("bricks", "ivec3", doc="its brick-grid counts x, y, z (MV_SKIP)"),
    Field("brick_offset", "int", doc="where its bricks start in the MV_BRICKS buffer (x fastest, as BRICKS)"),
], doc="One volume of a multi-volume scene: placement, value maps, material.")

MULTIVOLUME_PARAMS = Struct("MultiVolumeParams", [
    Field("camera", CAMERA_PARAMS),
    Field("image", IMAGE_PARAMS),
    Field("lighting", LIGHTING_PARAMS, doc="the lights, ambient and two_sided; each volume's own material "
                                           "replaces ka, kd, ks, shininess, specular_color"),
    Field("step", "float", doc="world ray step: the smallest voxel of all volumes times the step factor"),
    Field("ert", "float", doc="early ray termination at this accumulated alpha"),
    Field("volumes", MV_VOLUME, count=MV_MAX_VOLUMES, doc="the first MV_COUNT are set"),
], doc="Everything one frame of multivolume.comp needs.")

STRUCTS = [LIGHT, CAMERA_PARAMS, VOLUME_PARAMS, IMAGE_PARAMS, MARCH_PARAMS, GRADIENT_PARAMS, LIGHTING_PARAMS,
           ISO_PARAMS, ENV_PARAMS, SHADOW_PARAMS, SCATTER_PARAMS, PATH_PARAMS, CLIP_PARAMS, LABEL_PARAMS, LABEL_MASK_PARAMS, CHANNEL_PARAMS, ENV_SAMPLE_PARAMS, SEGMENT_PARAMS, RENDER_PARAMS, ORACLE_PARAMS, PRECOMPUTE_PARAMS, BRICK_PARAMS,
           LIGHT_SWEEP_PARAMS, PROBE_PARAMS]
STRUCTS += [MV_VOLUME, MULTIVOLUME_PARAMS]

# --------------------------------------------------------------------------------------------
# Enums shared with the shaders
# --------------------------------------------------------------------------------------------


class RenderMode(IntEnum):
    DVR = 0
    MIP = 1
    MINIP = 2
    AVERAGE = 3
    ISO = 4
    PATHTRACE = 5  # pathtrace.comp (its own shader, the RAYCAST bindings)
    ADDITIVE = 6   # vispy/napari's additive projection (channels.glsl)


class GradientMode(IntEnum):
    NONE = 0
    CENTRAL = 1
    FORWARD = 2
    BACKWARD = 3
    CENTRAL4 = 4
    PRECOMPUTED = 5
    PRECOMPUTED16 = 6
    DIRECTIONAL_FORWARD = 7
    DIRECTIONAL_BACKWARD = 8
    DIRECTIONAL_CENTRAL = 9
    TRILINEAR = 10
    ENCODED = 11


class SpecularModel(IntEnum):
    BLINN = 0
    PHONG = 1


class Scattering(IntEnum):
    """How lights shade a sample: Blinn/Phong at the gradient's normal, the phase function, or both
    blended (scattering.glsl)."""
    SURFACE = 0
    PHASE = 1
    BLEND = 2


class GradientOf(IntEnum):
    VALUE = 0
    OPACITY = 1


class Crop(IntEnum):
    """What the crop box keeps (the CROP constant): nothing is cropped, the box, or all but the box."""
    NONE = 0
    BOX = 1
    INVERT = 2


class LabelSource(IntEnum):
    """Which image holds labels (the LABELS constant): none, the volume itself (a label map), or
    the OVERLAY image over an intensity volume."""
    NONE = 0
    VOLUME = 1
    OVERLAY = 2


class Counter(IntEnum):
    """Slots of the counters buffer a counting pipeline fills (see ``SPEC_COUNT``)."""
    RAYS = 0
    SAMPLES = 1
    SHADED = 2
    FETCHES = 3
    SHADED_FETCHES = 4


N_COUNTERS = 8

ENUMS = {"RENDER": RenderMode, "GRADIENT": GradientMode, "SPECULAR": SpecularModel, "SCATTER": Scattering,
         "GRADIENT_OF": GradientOf, "COUNTER": Counter, "CROP": Crop,
         "LABELS": LabelSource}

# --------------------------------------------------------------------------------------------
# Descriptor bindings and specialization constants
# --------------------------------------------------------------------------------------------

SET_MAIN = 0

# Per-frame parameters are std140 *readonly storage* buffers, not uniform buffers: Mesa 22.3's
# lavapipe (Debian 12) "inlines" uniform-buffer values that steer control flow by recompiling
# the shader at every dispatch, and never frees the copies (about 0.4 MB and a recompile per
# frame of raycast.comp, measured). Storage buffers are never inlined. Kind.UNIFORM stays for
# completeness.


RAYCAST = ShaderLayout("raycast", (
    Binding("PARAMS", 0, Kind.STORAGE_BUFFER),
    Binding("VOLUME", 1, Kind.SAMPLED),
    Binding("GRADIENT", 2, Kind.SAMPLED),
    Binding("TF", 3, Kind.SAMPLED),
    Binding("OUTPUT", 4, Kind.STORAGE_IMAGE),
    Binding("AOV_NZ", 5, Kind.STORAGE_IMAGE),
    Binding("AOV_P", 6, Kind.STORAGE_IMAGE),
    Binding("COUNTERS", 7, Kind.STORAGE_BUFFER),
    Binding("ENV_IRRADIANCE", 8, Kind.SAMPLED),
    Binding("ENV_REFLECTION", 9, Kind.SAMPLED),
    Binding("BRICKS", 10, Kind.STORAGE_BUFFER),
    Binding("TF2D", 11, Kind.SAMPLED),
    # Light volumes of lights 0..MAX_SHADOW_VOLUMES-1 (--shadows volume), each its own image.
    Binding("LIGHT_VOLUME0", 12, Kind.SAMPLED),
    Binding("LIGHT_VOLUME1", 13, Kind.SAMPLED),
    Binding("LIGHT_VOLUME2", 14, Kind.SAMPLED),
    Binding("LIGHT_VOLUME3", 15, Kind.SAMPLED),
    # Label maps (labels.glsl): the label table (RGBA per label); the overlay's label volume
    # (LABELS_OVERLAY) or a label volume's visibility mask (LABELS_VOLUME, label_mask.comp).
    Binding("LABEL_TABLE", 18, Kind.SAMPLED),
    Binding("OVERLAY", 19, Kind.SAMPLED),
    # Multi-channel volumes: the channels' TF rows (MAX_CHANNELS x TF_WIDTH, RGBA).
    Binding("CHANNEL_TF", 20, Kind.SAMPLED),
    # The environment's sampling table (vkvol/lighting/envsample.py): rows, then texels of each row.
    Binding("ENV_CDF", 16, Kind.STORAGE_BUFFER),
    # Environment occlusion's light volumes (--shadows volume with an environment), stacked along z.
    Binding("ENV_LIGHT_VOLUMES", 17, Kind.SAMPLED),
    # Bricked volumes (SEGMENT): the composited prefix, rgba in rows 0..h-1 and the ray's state
    # in rows h..2h-1; and the state this segment leaves (iso hits, or a projection's running value).
    Binding("SEGMENT_PREFIX", 24, Kind.SAMPLED),
    Binding("SEGMENT_STATE", 25, Kind.STORAGE_IMAGE),
))

LIGHT_SWEEP = ShaderLayout("light_volume", (
    Binding("LS_PARAMS", 0, Kind.STORAGE_BUFFER),
    Binding("LS_VOLUME", 1, Kind.SAMPLED),
    Binding("LS_TF", 2, Kind.SAMPLED),
    Binding("LS_OUT", 3, Kind.STORAGE_IMAGE),
))

PRECOMPUTE = ShaderLayout("precompute", (
    Binding("GP_PARAMS", 0, Kind.STORAGE_BUFFER),
    Binding("GP_VALUE", 1, Kind.SAMPLED),
    Binding("GP_OUT", 2, Kind.STORAGE_IMAGE),
))

BRICK_MINMAX = ShaderLayout("brick_minmax", (
    Binding("BM_PARAMS", 0, Kind.STORAGE_BUFFER),
    Binding("BM_VOLUME", 1, Kind.SAMPLED),
    Binding("BM_OUT", 2, Kind.STORAGE_BUFFER),
))

PROBE = ShaderLayout("probe", (
    Binding("PR_PARAMS", 0, Kind.STORAGE_BUFFER),
    Binding("PR_VOLUME", 1, Kind.SAMPLED),
    Binding("PR_OUT", 2, Kind.STORAGE_BUFFER),
))

GRADIENT_ORACLE = ShaderLayout("gradient_probe", (
    Binding("GO_PARAMS", 0, Kind.STORAGE_BUFFER),
    Binding("GO_VOLUME", 1, Kind.SAMPLED),
    Binding("GO_GRADIENT", 2, Kind.SAMPLED),
    Binding("GO_TF", 3, Kind.SAMPLED),
    Binding("GO_POINTS", 4, Kind.STORAGE_BUFFER),
    Binding("GO_RESULTS", 5, Kind.STORAGE_BUFFER),
))

LABEL_MASK = ShaderLayout("label_mask", (
    Binding("LM_PARAMS", 0, Kind.STORAGE_BUFFER),
    Binding("LM_LABELS", 1, Kind.SAMPLED),
    Binding("LM_TABLE", 2, Kind.SAMPLED),
    Binding("LM_OUT", 3, Kind.STORAGE_IMAGE),
))

# multivolume.comp: each volume's value image and TF image, picked by the unrolled volume index.
MULTIVOLUME = ShaderLayout("multivolume", (
    Binding("MV_PARAMS", 0, Kind.STORAGE_BUFFER),
    Binding("MV_OUTPUT", 1, Kind.STORAGE_IMAGE),
    *(Binding(f"MV_VOLUME{i}", 2 + i, Kind.SAMPLED) for i in range(MV_MAX_VOLUMES)),
    *(Binding(f"MV_TF{i}", 2 + MV_MAX_VOLUMES + i, Kind.SAMPLED) for i in range(MV_MAX_VOLUMES)),
    # Every volume's BRICKS entries one after the other (MultiVolumeItem.brick_offset), at RAYCAST's
    # BRICKS binding: bricks.glsl declares that buffer, and multivolume.comp includes it for its walk.
    Binding("MV_BRICKS", RAYCAST["BRICKS"].binding, Kind.STORAGE_BUFFER),
))

SHADER_LAYOUTS = [RAYCAST, PRECOMPUTE, BRICK_MINMAX, PROBE, GRADIENT_ORACLE, LIGHT_SWEEP, LABEL_MASK, MULTIVOLUME]

# name -> (constant_id, default). Defaults here are the GLSL defaults as well.
SPEC = {
    "LOCAL_SIZE_X": (0, 8),
    "LOCAL_SIZE_Y": (1, 8),
    "RENDER_MODE": (2, int(RenderMode.DVR)),
    "GRADIENT_MODE": (3, int(GradientMode.NONE)),
    "SPECULAR_MODEL": (4, int(SpecularModel.BLINN)),
    "LIGHT_COUNT": (5, 1),       # Blinn/Phong lights, 0..MAX_LIGHTS (0: no lights)
    "AOV": (6, 0),               # write the normal/position/depth images
    "COUNT": (7, 0),             # count rays, samples and fetches into the counters buffer
    "GRADIENT_OF": (8, int(GradientOf.VALUE)),
    "GRADIENT_OPACITY": (9, 0),  # modulate opacity by g(|grad f|) (TF image row 1)
    "ENV_LIGHTING": (10, 0),     # irradiance + reflection cube maps
    "ISO_COUNT": (11, 0),        # the number of iso values, 0..MAX_ISO
    "SKIP": (12, 0),             # empty-space skipping through the BRICKS grid (DVR and iso)
    "SPECULAR_POWER": (13, 0),   # integer shininess 1..MAX_INT_SHININESS, raised by squaring; 0: pow()
    "TF2D": (14, 0),             # DVR samples classified by (u, |grad u|) through the TF2D image
    "EVENT_COUNT": (15, 4),      # used march.event_lo/hi intervals, 0..MAX_EVENTS (the fetch loop tests only those)
    "OPACITY_ROOTS": (16, -1),   # step = 2^-k voxels, k = 0..3: opacity correction by k square roots; -1: pow()
    "POINT_LIGHTS": (17, 0),     # bit i set: light i is a point light (else directional)
    "SHADOW_RAYS": (18, 0),      # bit i set: light i is shadowed by a shadow ray from each shaded sample
    "SHADOW_VOLUMES": (19, 0),   # bit i set: light i is shadowed through light volume i (i < MAX_SHADOW_VOLUMES)
    "TF_OPACITY": (20, 1),       # light_volume.comp: the TF's opacity attenuates (DVR), not only iso surfaces
    "SCATTERING": (21, int(Scattering.SURFACE)),  # Blinn/Phong, phase function, or the two blended
    "AO_SAMPLES": (22, 0),       # local ambient occlusion directions (0: off)
    "CLIP_COUNT": (23, 0),       # clipping planes used, 0..MAX_CLIP_PLANES (their values are parameters)
    "CROP": (24, int(Crop.NONE)),  # a Crop: the crop box's corners are parameters
    "ATTENUATED_MIP": (25, 0),   # MIP of napari's attenuated values (MarchParams.attenuation)
    "LABELS": (30, int(LabelSource.NONE)),  # a LabelSource: where labels come from (labels.glsl)
    "NEAREST": (31, 0),          # the volume is sampled at the nearest voxel (texelFetch), not trilinearly
    "CHANNELS": (34, 0),         # independent channels of a multi-channel volume, 0..MAX_CHANNELS (0: scalar)
    "DEPENDENT": (35, 0),        # 3 or 4: the volume's components are its RGB(A) colour (0: not)
    "ENV_SAMPLING": (26, 0),     # pathtrace: environment next-event estimation (ENV_CDF) + MIS with escapes
    "ENV_OCCLUSION": (27, 0),    # shadows + env: shadow-ray directions attenuating the environment's diffuse term (0: off)
    "ENV_OCCLUSION_VOLUMES": (28, 0),  # --shadows volume + env: environment light volumes read per shaded sample (0: off)
    "SEGMENT": (46, 0),          # one brick's ray segments of a bricked volume (SegmentParams, segment.glsl)
}

SPEC.update({
    "MV_COUNT": (38, 1),  # multivolume.comp: the volumes of the scene, 1..MV_MAX_VOLUMES
    "MV_LIT": (39, 0),    # multivolume.comp: bit i set: volume i is shaded at its gradient
    "MV_SKIP": (40, 0),   # multivolume.comp: DVR samples in empty bricks of their volume are not fetched
})

# Constants of light_volume.comp alone; every other one belongs to raycast.comp (tests/contract/test_layout.py).
LIGHT_SWEEP_ONLY_SPEC = ("TF_OPACITY",)
# Constants of multivolume.comp alone (it also reads some of raycast.comp's: tests/rendering/test_multivolume.py).
MULTIVOLUME_ONLY_SPEC = ("MV_COUNT", "MV_LIT", "MV_SKIP")
# The lean ray casters: raycast.comp's SPIR-V with some constants frozen into plain constants and
# the code they switch off removed (tools/compile_shaders.py). lavapipe translates a whole module
# to NIR at every pipeline creation, before specialization drops dead code, so a smaller module is
# a faster first pixel (docs/performance.md, time to first pixel). LEAN_SPEC: frozen at their
# defaults in every lean module, every feature switch but the render mode, gradient mode,
# directional lights, iso values, skipping and the march's own (step, events).
LEAN_SPEC = ("AOV", "COUNT", "GRADIENT_OF", "GRADIENT_OPACITY", "ENV_LIGHTING", "TF2D", "POINT_LIGHTS",
             "SHADOW_RAYS", "SHADOW_VOLUMES", "SCATTERING", "AO_SAMPLES", "CLIP_COUNT", "CROP", "ATTENUATED_MIP",
             "LABELS", "NEAREST", "CHANNELS", "DEPENDENT", "ENV_SAMPLING", "ENV_OCCLUSION", "ENV_OCCLUSION_VOLUMES",
             "SEGMENT")
_LEAN_DEFAULTS = {name: SPEC[name][1] for name in LEAN_SPEC}
# spv name -> the constants frozen in it (name -> value), most specific first. The default
# gradient mode gets its own module: the other modes' estimators are half of what remains.
LEAN_MODULES = {
    "raycast_lean_central.spv": {**_LEAN_DEFAULTS, "GRADIENT_MODE": int(GradientMode.CENTRAL)},
    "raycast_lean.spv": dict(_LEAN_DEFAULTS),
}


def lean_module(constants: dict[int, int]) -> str | None:
    """The first of LEAN_MODULES whose frozen values ``constants`` (id -> value, absent: the
    default) all have, so that it renders the frame as raycast.spv would; None: raycast.spv."""
    for name, frozen in LEAN_MODULES.items():
        if all(int(constants.get(SPEC[k][0], SPEC[k][1])) == v for k, v in frozen.items()):
            return name
    return None

MAX_INT_SHININESS = 256

# The TF texture: row 0 holds the RGBA transfer function, row 1 the gradient-opacity curve (in r).
TF_WIDTH = 256
TF_ROWS = 2
# The 2D TF texture: TF2D_WIDTH columns over u in [0, 1], TF2D_ROWS rows over |grad u| in
# [0, GradientParams.tf2d_max], row 0 at |grad u| = 0.
TF2D_WIDTH = 256
TF2D_ROWS = 64

# A DVR sample whose classified opacity is below this costs one fetch and nothing else; the host
# uses the same bound to find empty bricks and the u intervals that need classifying.
ALPHA_EPS = 1e-5

# Empty-space skipping: bricks of BRICK_SIZE^3 voxels. Brick b covers index space
# [b, b + 1) * BRICK_SIZE; its value range includes a one-voxel apron on every side, so every
# trilinear read of a sample inside the brick (or within a voxel of it) lies in that range.
BRICK_SIZE = 8  # a power of two, 4 to 32 (bricks.glsl shifts by its log2); docs/performance.md
# The BRICKS buffer holds a vec2 per brick (x fastest). x: BRICK_OCCUPIED_VALUE where a DVR or
# iso sample in the brick may add to the image, else a u on the same side of every iso value as
# all of the brick's samples (any value below BRICK_OCCUPIED). y (empty bricks): the radius r of
# the cube of bricks b - r .. b + r around it that are all empty, so a ray may cross it at once.
BRICK_OCCUPIED = 1.0e38
BRICK_OCCUPIED_VALUE = 3.0e38


def spec_id(name: str) -> int:
    return SPEC[name][0]


def render_params() -> np.ndarray:
    return RENDER_PARAMS.zeros()
