#version 450
#extension GL_GOOGLE_include_directive : require
// Empty-space skipping, step 1: the range of texel values of every BRICK_SIZE^3 brick, with a
// one-voxel apron on every side (clamped to the volume), so that any trilinear read of a sample
// inside the brick, or within a voxel of it, interpolates values inside the range. One
// invocation per brick; texels are read exactly as the ray caster's sampler sees them.
#include "layout.glsl"

layout(local_size_x = 4, local_size_y = 4, local_size_z = 4) in;

layout(std140, set = SET_MAIN, binding = BINDING_BM_PARAMS) readonly buffer ParamsBlock { BrickParams B; };
layout(set = SET_MAIN, binding = BINDING_BM_VOLUME) uniform sampler3D value_tex;
layout(std430, set = SET_MAIN, binding = BINDING_BM_OUT) writeonly buffer OutBlock { vec2 range[]; };

void main()
{
    ivec3 b = ivec3(gl_GlobalInvocationID);
    if (any(greaterThanEqual(b, B.grid.xyz))) return;
    ivec3 lo = max(b * BRICK_SIZE - 1, ivec3(0));
    ivec3 hi = min(b * BRICK_SIZE + BRICK_SIZE + 1, B.dims.xyz - 1);
    float vmin = uintBitsToFloat(0x7f800000u);  // +inf
    float vmax = -vmin;
    for (int z = lo.z; z <= hi.z; ++z)
        for (int y = lo.y; y <= hi.y; ++y)
            for (int x = lo.x; x <= hi.x; ++x) {
                float v = texelFetch(value_tex, ivec3(x, y, z), 0).r;
                vmin = min(vmin, v);
                vmax = max(vmax, v);
            }
    range[(b.z * B.grid.y + b.y) * B.grid.x + b.x] = vec2(vmin, vmax);
}
