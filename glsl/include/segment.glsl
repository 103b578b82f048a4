#ifndef VKVOL_SEGMENT_GLSL
#define VKVOL_SEGMENT_GLSL

// Bricked volumes (docs/scaling.md, "Bricked volumes"): a dispatch renders the ray segments of
// one brick. Rays, clipping and the sample grid t_k = t0 + k step are those of the WHOLE volume
// (set up in its index space), so every brick sees the same t_k; a brick owns the samples whose
// t lies in [t_in, t_out) of its half-open interior box. Every brick computes the crossing of a
// shared plane from the same numbers (the whole volume's index space, the same ray), so the
// intervals of neighbouring bricks meet exactly: each sample belongs to exactly one brick.

#include "layout.glsl"

layout(constant_id = SPEC_SEGMENT) const bool SEGMENT = false;

// The ray's t interval inside the half-open box [lo, hi) (lo, hi may be +-3e38: unbounded): per
// axis [min, max) of the two plane crossings. A ray parallel to an axis is inside where
// lo <= o < hi (half-open too, so a ray lying in a shared plane belongs to one brick).
vec2 segment_interval(vec3 o, vec3 d, vec3 lo, vec3 hi)
{
    const float BIG = 3.0e38;
    vec2 r = vec2(-BIG, BIG);
    for (int i = 0; i < 3; ++i) {
        if (d[i] == 0.0) {
            if (!(o[i] >= lo[i] && o[i] < hi[i])) r = vec2(BIG, -BIG);
        } else {
            float inv = 1.0 / d[i];
            float a = (lo[i] - o[i]) * inv;
            float b = (hi[i] - o[i]) * inv;
            r.x = max(r.x, min(a, b));
            r.y = min(r.y, max(a, b));
        }
    }
    return r;
}

// The first k >= 0 with t0 + k step >= t, by the march's own formula for t_k (so a sample on
// the boundary goes where the march's comparison puts it).
uint segment_first(float t0, float step, float t)
{
    float kf = ceil((t - t0) / step);
    if (!(kf > 0.0)) return 0u;  // also NaN / -inf
    if (kf > 4.0e9) return 0xffffffffu;
    uint k = uint(kf);
    while (k > 0u && t0 + float(k - 1u) * step >= t) --k;
    while (k < 0xffffffffu && t0 + float(k) * step < t) ++k;
    return k;
}

#endif
