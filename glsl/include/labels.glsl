#ifndef VKVOL_LABELS_GLSL
#define VKVOL_LABELS_GLSL

// Label maps and nearest sampling (docs/labels.md). Self-contained: every function takes the
// images and parameter groups it reads. A label is an integer read at the nearest voxel
// (texelFetch), never a blend of two labels; its colour and opacity come from the label table
// image, LABEL_TABLE_WIDTH labels per row, label k at texel (k % width, k / width), straight RGBA
// with opacity 0 for a hidden label.

#include "layout.glsl"
#include "sampling.glsl"

// Where labels come from: none, the volume itself, or the OVERLAY image (LabelSource).
layout(constant_id = SPEC_LABELS) const int LABELS = LABELS_NONE;
// The volume is sampled at the nearest voxel (always with LABELS_VOLUME).
layout(constant_id = SPEC_NEAREST) const bool NEAREST = false;

// The voxel whose cell holds index point p (voxel centres at integers), clamped to the volume as
// the sampler clamps to its edge.
ivec3 nearest_voxel(VolumeParams vol, vec3 p)
{
    return clamp(ivec3(floor(p + 0.5)), ivec3(0), vol.dims - 1);
}

// fetch_sample at the nearest voxel: w = the voxel's u (LABELS_VOLUME: its label, as the host maps
// texels to label values there, rounded to the integer the texel stores), xyz its stored gradient
// in the precomputed modes.
vec4 fetch_nearest(sampler3D volume_tex, sampler3D gradient_tex, VolumeParams vol, vec3 p)
{
    n_fetch += 1u;
    ivec3 q = nearest_voxel(vol, p);
    if (uses_precomputed()) {
        vec4 g = texelFetch(gradient_tex, q, 0);
        return vec4(g.xyz, g.w * vol.stored_scale + vol.stored_offset);
    }
    float u = texelFetch(volume_tex, q, 0).r * vol.value_scale + vol.value_offset;
    return vec4(0.0, 0.0, 0.0, LABELS == LABELS_VOLUME ? round(u) : u);
}

// The label of voxel q of a label image: the texel mapped back to the integer it stores.
float label_of_voxel(sampler3D label_tex, LabelParams lab, ivec3 q)
{
    n_fetch += 1u;
    return round(texelFetch(label_tex, q, 0).r * lab.texel_scale + lab.texel_offset);
}

// The label at index point p: its nearest voxel's.
float label_at(sampler3D label_tex, LabelParams lab, VolumeParams vol, vec3 p)
{
    return label_of_voxel(label_tex, lab, nearest_voxel(vol, p));
}

// The table's straight RGBA of a label (opacity per voxel length, 0 where hidden).
vec4 label_color(sampler2D table, LabelParams lab, float label)
{
    int k = clamp(int(label), 0, lab.count - 1);
    return texelFetch(table, ivec2(k % LABEL_TABLE_WIDTH, k / LABEL_TABLE_WIDTH), 0);
}

// Whether an overlay label may be visible: it lies in one of the host's intervals
// [lab.event_lo[i], lab.event_hi[i]] (a superset is harmless: the caller classifies it).
bool label_may_be_visible(LabelParams lab, float label)
{
    bool inside = false;
    for (int i = 0; i < MAX_EVENTS; ++i)
        inside = inside || (label >= lab.event_lo[i] && label <= lab.event_hi[i]);
    return inside;
}

// 1 where voxel q's label is visible (table opacity >= ALPHA_EPS), else 0; q clamped to the volume.
float label_visible(sampler3D label_tex, sampler2D table, LabelParams lab, ivec3 q, ivec3 last)
{
    float label = label_of_voxel(label_tex, lab, clamp(q, ivec3(0), last));
    return label_color(table, lab, label).a >= ALPHA_EPS ? 1.0 : 0.0;
}

// The gradient of the smoothed visibility m(p): m is the trilinear interpolation of the 0/1
// visibility of the voxels around p (a one-hot mask of the visible labels: the mask image that
// label_mask.comp writes, filtered by the sampler), differentiated by central differences one
// voxel apart, g_i = (m(p + e_i) - m(p - e_i)) / 2, per min-spacing world length as the
// estimators of gradients.glsl (toward the visible labels). Only the normal comes from it; colour
// and opacity stay the nearest voxel's. Six filtered fetches, as the value's central differences
// (reading the 32 voxels' labels and table entries here instead cost a translucent label frame
// twice its scalar peer).
vec3 label_gradient(sampler3D mask_tex, VolumeParams vol, vec3 p)
{
    n_fetch += 6u;
    vec3 g = vec3(texture(mask_tex, index_to_texture(vol, p + vec3(1, 0, 0))).r
                  - texture(mask_tex, index_to_texture(vol, p - vec3(1, 0, 0))).r,
                  texture(mask_tex, index_to_texture(vol, p + vec3(0, 1, 0))).r
                  - texture(mask_tex, index_to_texture(vol, p - vec3(0, 1, 0))).r,
                  texture(mask_tex, index_to_texture(vol, p + vec3(0, 0, 1))).r
                  - texture(mask_tex, index_to_texture(vol, p - vec3(0, 0, 1))).r);
    return 0.5 * g * (vec3(vol.min_spacing) / vol.spacing);
}

// The label layer over an intensity sample c (straight RGBA): label colour l with opacity
// k = opacity * l.a lies over c, a = k + (1 - k) c.a, rgb = (k l.rgb + (1 - k) c.a c.rgb) / a.
// Where no visible label is (k = 0) the sample is c, bit for bit.
vec4 overlay_over(vec4 c, vec4 l, float opacity)
{
    float k = opacity * l.a;
    if (k <= 0.0) return c;
    float a = k + (1.0 - k) * c.a;
    return vec4((k * l.rgb + (1.0 - k) * c.a * c.rgb) / a, a);
}

#endif
