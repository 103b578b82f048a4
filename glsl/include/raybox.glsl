#ifndef VKVOL_RAYBOX_GLSL
#define VKVOL_RAYBOX_GLSL

// Slab test of the ray o + t d against the closed axis-aligned box [bmin, bmax].
// Returns (t_near, t_far); the ray misses when t_near > t_far. A direction component of zero
// would give 0 * inf = NaN for a ray lying in a face plane (an orthographic ray through a row
// of voxel centres on the boundary), so such slabs are handled apart: no constraint inside
// (boundary included), a miss outside.
vec2 intersect_box(vec3 o, vec3 d, vec3 bmin, vec3 bmax)
{
    const float BIG = 3.0e38;
    vec3 inv = 1.0 / d;
    vec3 t0 = (bmin - o) * inv;
    vec3 t1 = (bmax - o) * inv;
    vec3 tmin = min(t0, t1);
    vec3 tmax = max(t0, t1);
    bvec3 parallel = equal(d, vec3(0.0));
    bvec3 outside = bvec3(uvec3(lessThan(o, bmin)) | uvec3(greaterThan(o, bmax)));
    for (int i = 0; i < 3; ++i) {
        if (parallel[i]) {
            tmin[i] = outside[i] ? BIG : -BIG;
            tmax[i] = outside[i] ? -BIG : BIG;
        }
    }
    return vec2(max(max(tmin.x, tmin.y), tmin.z), min(min(tmax.x, tmax.y), tmax.z));
}

#endif
