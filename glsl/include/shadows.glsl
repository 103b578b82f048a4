#ifndef VKVOL_SHADOWS_GLSL
#define VKVOL_SHADOWS_GLSL

// Volumetric shadows: the transmittance between a point and a light, the factor each light's
// contribution at a shaded sample is multiplied by. What attenuates light is what the image
// shows: the transfer function's opacity (DVR; per voxel length, as the view rays take it) and
// every iso surface crossed (its opacity, once per crossing).
//
// Two ways, chosen per light by specialization constants:
// - a shadow ray from the sample toward the light (shadow_ray), the reference;
// - a light volume (light_volume.comp sweeps it away from a directional light), read once.
//
// Self-contained: images and parameter groups come in as arguments.

#include "layout.glsl"
#include "raybox.glsl"
#include "sampling.glsl"
#include "transfer.glsl"

// Bit i: light i is shadowed by shadow rays / through light volume i.
layout(constant_id = SPEC_SHADOW_RAYS) const int SHADOW_RAYS = 0;
layout(constant_id = SPEC_SHADOW_VOLUMES) const int SHADOW_VOLUMES = 0;
const bool SHADOWS = (SHADOW_RAYS | SHADOW_VOLUMES) != 0;

// Below this transmittance a shadow ray stops: what is left changes no 8-bit or 16-bit pixel.
const float SHADOW_OPAQUE = 1.0e-4;

// (1 - a)^len: what a segment of len voxels of per-voxel opacity a lets through.
float segment_transmittance(float a, float len)
{
    return pow(max(1.0 - a, 0.0), len);
}

// What crossing from u0 to u1 lets through: 1 - alpha for each of the iso_count surfaces between.
float iso_transmittance(IsoParams iso, int iso_count, float u0, float u1)
{
    float t = 1.0;
    for (int k = 0; k < iso_count; ++k) {  // iso_count is a specialization constant at the call
        float value = iso.value[k / 4][k % 4];
        if ((u0 < value) != (u1 < value)) t *= 1.0 - iso.color[k].a;
    }
    return t;
}

// The transmittance from index point p along the unit index-space direction l between bias and
// t_max voxels: samples at p + (bias + (k + 1/2) step) l each stand for a segment of one step and
// let (1 - a)^step through (tf_opacity); consecutive samples on either side of an iso value
// cross its surface.
float shadow_ray(sampler3D volume_tex, sampler2D tf, VolumeParams vol, IsoParams iso, int iso_count, bool tf_opacity,
                 float step, float bias, vec3 p, vec3 l, float t_max)
{
    float t_exit = intersect_box(p, l, vec3(0.0), vec3(vol.dims - 1)).y;
    t_max = min(t_max, t_exit);
    float trans = 1.0;
    float u_prev = 0.0;
    for (uint k = 0u; ; ++k) {
        float t = bias + (float(k) + 0.5) * step;
        if (t > t_max) break;
        float u = exact_value_at(volume_tex, vol, p + t * l);
        if (tf_opacity) trans *= segment_transmittance(classify(tf, u).a, step);
        if (iso_count > 0 && k > 0u) trans *= iso_transmittance(iso, iso_count, u_prev, u);
        u_prev = u;
        if (trans < SHADOW_OPAQUE) return 0.0;
    }
    return trans;
}

// The light volume's transmittance at index point p, read `offset` voxels toward the light
// (ShadowParams.lookup_offset or surface_offset).
float light_volume_at(sampler3D light_tex, ShadowParams sh, float offset, vec3 p, vec3 l)
{
    return texture(light_tex, (p + offset * l) * sh.tex_scale + sh.tex_offset).r;
}

#endif
