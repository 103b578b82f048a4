#ifndef VKVOL_SAMPLING_GLSL
#define VKVOL_SAMPLING_GLSL

// Sampling the volume. Self-contained: every function takes the images and the VolumeParams it
// reads; the gradient mode is the specialization constant declared here.
//
// Spaces: "index" space has voxel (x, y, z) centred at (x, y, z); texture coordinates are
// (index + 0.5) / dims; world = origin + spacing * index. "u" is the windowed value: the value
// mapped through the transfer-function window, 0 at its low end and 1 at its high end.

#include "layout.glsl"
#include "modes.glsl"

layout(constant_id = SPEC_GRADIENT_MODE) const int GRADIENT_MODE = GRADIENT_NONE;

// Texture fetches made by this invocation; a COUNT variant sums them into its counters buffer.
uint n_fetch = 0u;

bool uses_precomputed()
{
    return GRADIENT_IS_PRECOMPUTED(GRADIENT_MODE);
}

vec3 index_to_texture(VolumeParams vol, vec3 p)
{
    // A multiply by 1 / dims from the host: a division here made the head's frame 15 % slower.
    return (p + 0.5) * vol.inv_dims;
}

// One fetch: xyz = stored gradient (precomputed modes only, from gradient_tex), w = u.
vec4 fetch_sample(sampler3D volume_tex, sampler3D gradient_tex, VolumeParams vol, vec3 p)
{
    n_fetch += 1u;
    if (uses_precomputed()) {
        vec4 g = texture(gradient_tex, index_to_texture(vol, p));
        return vec4(g.xyz, g.w * vol.stored_scale + vol.stored_offset);
    }
    return vec4(0.0, 0.0, 0.0, texture(volume_tex, index_to_texture(vol, p)).r * vol.value_scale + vol.value_offset);
}

// u from the full-precision value image whatever the mode: the precomputed modes march on the
// value stored beside their gradients (8 bits in RGBA8), and refine iso crossings on this one.
float exact_value_at(sampler3D volume_tex, VolumeParams vol, vec3 p)
{
    n_fetch += 1u;
    return texture(volume_tex, index_to_texture(vol, p)).r * vol.value_scale + vol.value_offset;
}

float value_at(sampler3D volume_tex, sampler3D gradient_tex, VolumeParams vol, vec3 p)
{
    return fetch_sample(volume_tex, gradient_tex, vol, p).w;
}

#endif
