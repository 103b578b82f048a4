#ifndef VKVOL_CLIP_GLSL
#define VKVOL_CLIP_GLSL

// Clipping planes and the crop box, applied to a ray's [t_near, t_far] before it is marched, so
// a clipped part costs no sample. Everything is in index space (the host transforms the world's
// planes and box there); the ray is o + t d.
#include "layout.glsl"
#include "raybox.glsl"

// The number of planes in ClipParams.planes that are used; their values are parameters, so a
// moved plane needs no new pipeline.
layout(constant_id = SPEC_CLIP_COUNT) const int CLIP_COUNT = 0;
// CROP_NONE, CROP_BOX (keep the box) or CROP_INVERT (keep all but the box).
layout(constant_id = SPEC_CROP) const int CROP = CROP_NONE;

// The interval t of the ray cut to every plane's kept half-space dot(n, p) + dd >= 0:
// with num = dot(n, o) + dd and den = dot(n, d) that is num + t den >= 0, so t >= -num / den
// for den > 0 (the ray enters the half-space there), t <= -num / den for den < 0, and for a
// ray parallel to the plane all of it or nothing. entry: the plane whose crossing is the
// interval's new start (it moved t.x), else -1.
vec2 clip_to_planes(ClipParams C, vec3 o, vec3 d, vec2 t, out int entry)
{
    entry = -1;
    for (int k = 0; k < CLIP_COUNT; ++k) {  // unrolled: CLIP_COUNT is a specialization constant
        vec4 pl = C.planes[k];
        float num = dot(pl.xyz, o) + pl.w;
        float den = dot(pl.xyz, d);
        if (den > 0.0) {
            float tk = -num / den;
            if (tk > t.x) {
                t.x = tk;
                entry = k;
            }
        } else if (den < 0.0) {
            t.y = min(t.y, -num / den);
        } else if (num < 0.0) {
            t.y = -3.0e38;  // parallel, on the clipped side
        }
    }
    return t;
}

// The crop box applied to the interval t: CROP_BOX keeps t within the box (one interval, in
// the first of the two returned); CROP_INVERT keeps what lies outside it, up to two intervals
// (before the box, after it). An empty interval has x > y.
void crop_intervals(ClipParams C, vec3 o, vec3 d, vec2 t, out vec2 first, out vec2 second)
{
    second = vec2(1.0, 0.0);
    if (CROP == CROP_NONE) {
        first = t;
        return;
    }
    vec2 c = intersect_box(o, d, C.crop_lo, C.crop_hi);
    if (CROP == CROP_BOX) {
        first = vec2(max(t.x, c.x), min(t.y, c.y));
    } else if (c.x > c.y) {  // the ray misses the box: all of it is kept
        first = t;
    } else {
        first = vec2(t.x, min(t.y, c.x));
        second = vec2(max(t.x, c.y), t.y);
    }
}

// Where the ray o + t d (t >= 0, from a kept point o) leaves the kept set of the planes and of a
// CROP_BOX box: both are convex, so the ray stays inside up to there (shadow rays end there:
// clipped material casts no shadow). An inverted crop's box is not skipped.
float kept_exit(ClipParams C, vec3 o, vec3 d)
{
    int entry;
    float t = clip_to_planes(C, o, d, vec2(0.0, 3.0e38), entry).y;
    if (CROP == CROP_BOX) t = min(t, intersect_box(o, d, C.crop_lo, C.crop_hi).y);
    return t;
}

// The world unit normal of plane k's cut face, pointing out of the kept material (toward the
// clipped side, so toward a viewer who sees the face): -n, where n (index space) maps to the
// world as n / spacing (a plane's normal is a covector).
vec3 clip_face_normal(ClipParams C, vec3 spacing, int k)
{
    return -normalize(C.planes[k].xyz / spacing);
}

#endif
