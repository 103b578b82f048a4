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

// Bilinear interpolation of a 2x2 face: corners a(0, 0), b(1, 0), c(0, 1), d(1, 1) at fractions f.
float bilerp(float a, float b, float c, float d, vec2 f)
{
    return mix(mix(a, b, f.x), mix(c, d, f.x), f.y);
}

// The gradient of the smoothed visibility m(p): m is the trilinear interpolation of the 0/1
// visibility of the voxels around p (a one-hot mask of the visible labels), differentiated by
// central differences one voxel apart, g_i = (m(p + e_i) - m(p - e_i)) / 2, per min-spacing world
// length as the estimators of gradients.glsl (toward the visible labels). Only the normal comes
// from it; colour and opacity stay the nearest voxel's. m(p +- e_i) read the 2x2x2 cell around p
// and a 2x2 face beyond it on each side of each axis: 32 voxels. Written out in straight lines:
// lavapipe ran the same sums as loops over indexed private arrays an order of magnitude slower.
vec3 label_gradient(sampler3D label_tex, sampler2D table, LabelParams lab, VolumeParams vol, vec3 p)
{
    ivec3 b = ivec3(floor(p));
    vec3 f = p - vec3(b);
    ivec3 n = vol.dims - 1;
#define VIS(x, y, z) label_visible(label_tex, table, lab, b + ivec3(x, y, z), n)
    // the cell, c_xyz
    float c000 = VIS(0, 0, 0), c100 = VIS(1, 0, 0), c010 = VIS(0, 1, 0), c110 = VIS(1, 1, 0);
    float c001 = VIS(0, 0, 1), c101 = VIS(1, 0, 1), c011 = VIS(0, 1, 1), c111 = VIS(1, 1, 1);
    // beyond it along x (x = -1, 2), y and z, each a 2x2 face
    float xm = bilerp(VIS(-1, 0, 0), VIS(-1, 1, 0), VIS(-1, 0, 1), VIS(-1, 1, 1), f.yz);
    float xp = bilerp(VIS(2, 0, 0), VIS(2, 1, 0), VIS(2, 0, 1), VIS(2, 1, 1), f.yz);
    float ym = bilerp(VIS(0, -1, 0), VIS(1, -1, 0), VIS(0, -1, 1), VIS(1, -1, 1), f.xz);
    float yp = bilerp(VIS(0, 2, 0), VIS(1, 2, 0), VIS(0, 2, 1), VIS(1, 2, 1), f.xz);
    float zm = bilerp(VIS(0, 0, -1), VIS(1, 0, -1), VIS(0, 1, -1), VIS(1, 1, -1), f.xy);
    float zp = bilerp(VIS(0, 0, 2), VIS(1, 0, 2), VIS(0, 1, 2), VIS(1, 1, 2), f.xy);
#undef VIS
    // m(p +- e_a) = mix of the two slices it lies between
    float x0 = bilerp(c000, c010, c001, c011, f.yz), x1 = bilerp(c100, c110, c101, c111, f.yz);
    float y0 = bilerp(c000, c100, c001, c101, f.xz), y1 = bilerp(c010, c110, c011, c111, f.xz);
    float z0 = bilerp(c000, c100, c010, c110, f.xy), z1 = bilerp(c001, c101, c011, c111, f.xy);
    vec3 g = 0.5 * vec3(mix(x1, xp, f.x) - mix(xm, x0, f.x),
                        mix(y1, yp, f.y) - mix(ym, y0, f.y),
                        mix(z1, zp, f.z) - mix(zm, z0, f.z));
    return g * (vec3(vol.min_spacing) / vol.spacing);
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
