#ifndef VKVOL_SAMPLING_GLSL
#define VKVOL_SAMPLING_GLSL

// Expects: sampler3D volume_tex, sampler3D gradient_tex, GRADIENT_MODE and the fetch counter
// n_fetch (uint) declared by the including shader; load_frame() called.
//
// Spaces: "index" space has voxel (x, y, z) centred at (x, y, z); texture coordinates are
// (index + 0.5) / dims; world = origin + spacing * index. "u" is the windowed value: the value
// mapped through the transfer-function window, 0 at its low end and 1 at its high end.

#include "frame.glsl"
#include "modes.glsl"

bool uses_precomputed()
{
    return GRADIENT_IS_PRECOMPUTED(GRADIENT_MODE);
}

vec3 index_to_texture(vec3 p)
{
    // A multiply by 1 / dims from the host: a division here made the head's frame 15 % slower.
    return (p + 0.5) * V.inv_dims;
}

// One fetch: xyz = stored gradient (precomputed modes only), w = u.
vec4 fetch_sample(vec3 p)
{
    n_fetch += 1u;
    if (uses_precomputed()) {
        vec4 g = texture(gradient_tex, index_to_texture(p));
        return vec4(g.xyz, g.w * V.stored_scale + V.stored_offset);
    }
    return vec4(0.0, 0.0, 0.0, texture(volume_tex, index_to_texture(p)).r * V.value_scale + V.value_offset);
}

float value_at(vec3 p)
{
    return fetch_sample(p).w;
}

#endif
