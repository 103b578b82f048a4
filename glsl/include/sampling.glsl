#ifndef VKVOL_SAMPLING_GLSL
#define VKVOL_SAMPLING_GLSL

// Expects: frame.glsl (load_frame() called), sampler3D volume_tex, sampler3D gradient_tex,
// GRADIENT_MODE, and the counters n_fetch (uint) declared by the including shader.
//
// Spaces: "index" space has voxel (x, y, z) centred at (x, y, z); texture coordinates are
// (index + 0.5) / dims; world = origin + spacing * index. "u" is the windowed value: the value
// mapped through the transfer-function window, 0 at its low end and 1 at its high end.

bool uses_precomputed()
{
    return GRADIENT_MODE == GRADIENT_PRECOMPUTED || GRADIENT_MODE == GRADIENT_PRECOMPUTED16;
}

vec3 index_to_texture(vec3 p)
{
    // A multiply by 1 / dims from the host: a division here made the head's frame 15 % slower.
    return (p + 0.5) * F.tex_scale;
}

// One fetch: xyz = stored gradient (precomputed modes only), w = u.
vec4 fetch_sample(vec3 p)
{
    n_fetch += 1u;
    if (uses_precomputed()) {
        vec4 g = texture(gradient_tex, index_to_texture(p));
        return vec4(g.xyz, g.w * F.value_map.z + F.value_map.w);
    }
    return vec4(0.0, 0.0, 0.0, texture(volume_tex, index_to_texture(p)).r * F.value_map.x + F.value_map.y);
}

float value_at(vec3 p)
{
    return fetch_sample(p).w;
}

#endif
