#version 450
#extension GL_GOOGLE_include_directive : require
// Empty-space skipping, step 1: the range of texel values of every BRICK_SIZE^3 brick with its
// apron (voxels b*B - 1 .. b*B + B + 1 on each axis, clamped to the volume), so that any
// trilinear read of a sample inside the brick, or within a voxel of it, interpolates values
// inside the range. Texels are read exactly as the ray caster's sampler sees them.
//
// Each voxel is read once: one invocation per brick reads only its own voxels and splits them,
// per axis, into three classes: local 0..1 (the high apron of the brick before), 2..B-2, and
// B-1 (the low apron of the brick after). The range of the voxels that brick b + e needs
// (e in {-1, 0, 1}^3; per axis e = -1 takes class 0, e = 0 every class, e = +1 class 2) is
// merged into that brick's slot with atomicMin/atomicMax on order-preserving integer images of
// the floats, so the result is the same whatever order invocations run in. The host fills the
// slots with (0xffffffff, 0) first and decodes them (vkvol.skipping.decode_ordered).
#include "layout.glsl"

layout(local_size_x = 4, local_size_y = 4, local_size_z = 4) in;

layout(std140, set = SET_MAIN, binding = BINDING_BM_PARAMS) readonly buffer ParamsBlock { BrickParams B; };
layout(set = SET_MAIN, binding = BINDING_BM_VOLUME) uniform sampler3D value_tex;
layout(std430, set = SET_MAIN, binding = BINDING_BM_OUT) buffer OutBlock { uvec2 range[]; };

// Floats in the order of their unsigned images: negatives flipped whole, positives sign-set.
uint ordered(float v)
{
    uint u = floatBitsToUint(v);
    return (u & 0x80000000u) != 0u ? ~u : (u | 0x80000000u);
}

int axis_class(int local)
{
    return local <= 1 ? 0 : (local == BRICK_SIZE - 1 ? 2 : 1);
}

void main()
{
    ivec3 b = ivec3(gl_GlobalInvocationID);
    if (any(greaterThanEqual(b, B.grid.xyz))) return;
    ivec3 lo = b * BRICK_SIZE;
    ivec3 hi = min(lo + BRICK_SIZE, B.dims.xyz) - 1;
    const float INF = uintBitsToFloat(0x7f800000u);
    vec2 cell[27];  // (min, max) of class (cz, cy, cx) at cz * 9 + cy * 3 + cx
    for (int i = 0; i < 27; ++i) cell[i] = vec2(INF, -INF);
    for (int z = lo.z; z <= hi.z; ++z) {
        int cz = axis_class(z - lo.z);
        for (int y = lo.y; y <= hi.y; ++y) {
            // One row in three spans of x (its classes), in registers; merged once per row.
            vec2 r[3] = vec2[3](vec2(INF, -INF), vec2(INF, -INF), vec2(INF, -INF));
            for (int x = lo.x; x <= min(lo.x + 1, hi.x); ++x) {
                float v = texelFetch(value_tex, ivec3(x, y, z), 0).r;
                r[0] = vec2(min(r[0].x, v), max(r[0].y, v));
            }
            for (int x = lo.x + 2; x <= min(lo.x + BRICK_SIZE - 2, hi.x); ++x) {
                float v = texelFetch(value_tex, ivec3(x, y, z), 0).r;
                r[1] = vec2(min(r[1].x, v), max(r[1].y, v));
            }
            if (lo.x + BRICK_SIZE - 1 <= hi.x) {
                float v = texelFetch(value_tex, ivec3(lo.x + BRICK_SIZE - 1, y, z), 0).r;
                r[2] = vec2(v, v);
            }
            int row = cz * 9 + axis_class(y - lo.y) * 3;
            for (int c = 0; c < 3; ++c)
                cell[row + c] = vec2(min(cell[row + c].x, r[c].x), max(cell[row + c].y, r[c].y));
        }
    }
    // Per axis, the classes that neighbour offset e takes: e = -1 -> class 0, 0 -> all, +1 -> 2.
    for (int ez = -1; ez <= 1; ++ez)
        for (int ey = -1; ey <= 1; ++ey)
            for (int ex = -1; ex <= 1; ++ex) {
                ivec3 t = b + ivec3(ex, ey, ez);
                if (any(lessThan(t, ivec3(0))) || any(greaterThanEqual(t, B.grid.xyz))) continue;
                vec2 r = vec2(INF, -INF);
                for (int cz = 0; cz < 3; ++cz) {
                    if ((ez == -1 && cz != 0) || (ez == 1 && cz != 2)) continue;
                    for (int cy = 0; cy < 3; ++cy) {
                        if ((ey == -1 && cy != 0) || (ey == 1 && cy != 2)) continue;
                        for (int cx = 0; cx < 3; ++cx) {
                            if ((ex == -1 && cx != 0) || (ex == 1 && cx != 2)) continue;
                            vec2 c = cell[cz * 9 + cy * 3 + cx];
                            r = vec2(min(r.x, c.x), max(r.y, c.y));
                        }
                    }
                }
                if (r.x > r.y) continue;  // no voxel of this brick lies in that apron
                uint slot = uint((t.z * B.grid.y + t.y) * B.grid.x + t.x);
                atomicMin(range[slot].x, ordered(r.x));
                atomicMax(range[slot].y, ordered(r.y));
            }
}
