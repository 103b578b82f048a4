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

struct BrickWalk {
    vec3 inv_d;  // 1 / d, with a huge positive value where d = 0 (that axis never limits)
    vec3 side;   // 1 where d >= 0: the exit face is the brick's upper one
    ivec3 last;  // highest brick index
    ivec3 grid;  // brick counts x, y, z
};

BrickWalk brick_walk(vec3 d, ivec3 grid)
{
    BrickWalk w;
    w.inv_d = mix(1.0 / d, vec3(1.0e30), equal(d, vec3(0.0)));
    w.side = vec3(greaterThanEqual(d, vec3(0.0)));
    w.last = grid - 1;
    w.grid = grid;
    return w;
}

// The brick holding index-space point p (p >= 0 inside the box, so truncation is floor; rounding
// may put p a hair past the last voxel).
ivec3 brick_of(BrickWalk w, vec3 p)
{
    return min(ivec3(p) / BRICK_SIZE, w.last);
}

// x: BRICK_OCCUPIED_VALUE, or (empty) a stand-in u; y: the radius of the empty cube around it.
vec2 brick_entry(BrickWalk w, ivec3 b)
{
    return bricks[(b.z * w.grid.y + b.y) * w.grid.x + b.x];
}

// The index of the last sample t0 + k * step (k >= k_now) before the ray o + t d leaves the cube
// of bricks b - r .. b + r, or before t_end; the march continues with the sample after it.
uint last_sample_in(BrickWalk w, ivec3 b, float r, vec3 o, float t0, float step, float t_end, uint k_now)
{
    vec3 t = ((vec3(b) + w.side * (2.0 * r + 1.0) - r) * float(BRICK_SIZE) - o) * w.inv_d;
    float t_exit = min(min(t.x, t.y), min(t.z, t_end));
    return max(k_now, uint(max(t_exit - t0, 0.0) / step));
}

#endif
