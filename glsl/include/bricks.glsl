#ifndef VKVOL_BRICKS_GLSL
#define VKVOL_BRICKS_GLSL

// Empty-space skipping walks the brick grid like a 3D DDA that may take several bricks at once:
// at a sample in an empty brick whose surrounding cube of bricks (radius bricks[i].y) is empty
// too, the ray jumps to the first sample past the cube's exit. Sample positions stay
// t0 + k * step, so whatever is sampled is exactly what a march without skipping samples there.
//
// Self-contained: it declares the BRICKS buffer it reads (a buffer cannot be a GLSL function
// argument); the grid counts come in through brick_walk().

#include "layout.glsl"

// One entry per BRICK_SIZE^3 brick, x fastest; see layout.py.
layout(std430, set = SET_MAIN, binding = BINDING_BRICKS) readonly buffer BrickBlock { vec2 bricks[]; };

// log2(BRICK_SIZE): brick indices are shifts of the (non-negative) integer voxel index.
const int BRICK_SHIFT = BRICK_SIZE == 4 ? 2 : (BRICK_SIZE == 8 ? 3 : (BRICK_SIZE == 16 ? 4 : 5));

// What a ray's jumps need, computed once per ray: an exit plane in brick units maps to a sample
// index k (of t0 + k * step) as plane * a - c, so a jump costs no division.
struct BrickWalk {
    vec3 side;    // 1 where d >= 0: the exit face is the brick's upper one
    vec3 a;       // BRICK_SIZE / (d * step), huge where d = 0 (that axis never limits)
    vec3 c;       // (o / d + t0) / step
    float k_end;  // t_end as a sample index
    ivec3 last;   // highest brick index
    ivec3 grid;   // brick counts x, y, z
};

BrickWalk brick_walk(vec3 o, vec3 d, ivec3 grid, float t0, float step, float t_end)
{
    BrickWalk w;
    vec3 inv_d = mix(1.0 / d, vec3(1.0e30), equal(d, vec3(0.0)));
    float inv_step = 1.0 / step;
    w.side = vec3(greaterThanEqual(d, vec3(0.0)));
    w.a = inv_d * (float(BRICK_SIZE) * inv_step);
    w.c = (o * inv_d + t0) * inv_step;
    w.k_end = (t_end - t0) * inv_step;
    w.last = grid - 1;
    w.grid = grid;
    return w;
}

// The brick holding index-space point p (p >= 0 inside the box, so truncation is floor; rounding
// may put p a hair past the last voxel).
ivec3 brick_of(BrickWalk w, vec3 p)
{
    return min(ivec3(p) >> BRICK_SHIFT, w.last);
}

// x: BRICK_OCCUPIED_VALUE, or (empty) a stand-in u; y: the radius of the empty cube around it.
vec2 brick_entry(BrickWalk w, ivec3 b)
{
    return bricks[(b.z * w.grid.y + b.y) * w.grid.x + b.x];
}

// The index of the last sample t0 + k * step (k >= k_now) before the ray leaves the cube of
// bricks b - r .. b + r, or before t_end; the march continues with the sample after it. Rounding
// may put that sample a hair past the cube's face: still inside the one-voxel apron of the
// bricks' value ranges, so it could not have contributed either.
uint last_sample_in(BrickWalk w, ivec3 b, float r, uint k_now)
{
    vec3 k = (vec3(b) + w.side * (2.0 * r + 1.0) - r) * w.a - w.c;
    return max(k_now, uint(max(min(min(k.x, k.y), min(k.z, w.k_end)), 0.0)));
}

#endif
