#version 450
#extension GL_GOOGLE_include_directive : require
// Pre-computed gradients: one invocation per voxel, central differences of the value image at
// full float precision (neighbours clamped at the border, as clamp-to-edge sampling does).
// OUT_FORMAT is rgba8 (classic packing: rgb = (g/|g| + 1) / 2, a = value) or rgba16f
// (rgb = g unnormalized, a = value), or r16 with PACK_OCTAHEDRAL (the `encoded` mode: the unit
// direction as a 16-bit octahedral index, ENCODED_ZERO for a zero gradient; the value is not
// stored); tools/compile_shaders.py builds one SPIR-V per format.
#include "layout.glsl"
#ifdef PACK_OCTAHEDRAL
#include "octahedral.glsl"
#endif

layout(local_size_x = 4, local_size_y = 4, local_size_z = 4) in;

layout(std140, set = SET_MAIN, binding = BINDING_GP_PARAMS) readonly buffer ParamsBlock { PrecomputeParams G; };
layout(set = SET_MAIN, binding = BINDING_GP_VALUE) uniform sampler3D value_tex;
layout(set = SET_MAIN, binding = BINDING_GP_OUT, OUT_FORMAT) uniform writeonly image3D out_image;

// The stored value s = t * scale + offset, in [0, 1] for the RGBA8 alpha channel.
float stored(ivec3 i)
{
    ivec3 c = clamp(i, ivec3(0), G.dims.xyz - 1);
    return texelFetch(value_tex, c, 0).r * G.scale.w + G.offset.x;
}

void main()
{
    ivec3 i = ivec3(gl_GlobalInvocationID);
    if (any(greaterThanEqual(i, G.dims.xyz))) return;
    vec3 g = 0.5 * vec3(stored(i + ivec3(1, 0, 0)) - stored(i - ivec3(1, 0, 0)),
                        stored(i + ivec3(0, 1, 0)) - stored(i - ivec3(0, 1, 0)),
                        stored(i + ivec3(0, 0, 1)) - stored(i - ivec3(0, 0, 1))) * G.scale.xyz;
    float s = stored(i);
#if defined(PACK_OCTAHEDRAL)
    float m = length(g);
    imageStore(out_image, i, vec4(float(m > 0.0 ? octahedral_index(g / m) : ENCODED_ZERO) / 65535.0));
#elif defined(PACK_UNIT)
    float m = length(g);
    vec3 rgb = m > 0.0 ? (g / m + 1.0) * 0.5 : vec3(0.5);
    imageStore(out_image, i, vec4(rgb, s));
#else
    imageStore(out_image, i, vec4(g, s));
#endif
}
