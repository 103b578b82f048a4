#ifndef VKVOL_ENVSAMPLE_GLSL
#define VKVOL_ENVSAMPLE_GLSL

// Importance sampling of the environment cube map (vkvol/envsample.py builds the table and
// mirrors these functions in numpy). A direction is drawn with probability proportional to the
// luminance times the solid angle of each texel: a row r of the 6 n face rows from the row CDF,
// a texel j of it from that row's CDF, then a point uniform on the texel's square of the face
// plane at distance 1. Its density over solid angle:
//   pdf(w) = P(r) P(j | r) n^2 / 4 * len^3,   len = |major + sc s_axis + tc t_axis| = 1 / |w_major|
// (a plane area dA at distance len under the angle whose cosine is 1 / len is dw = dA / len^3).
// Directions are in environment space, faces in the Vulkan order +X, -X, +Y, -Y, +Z, -Z with the
// (sc, tc) axes of vkvol/envmap.py's table.
//
// Self-contained: it declares the ENV_CDF buffer it reads (a buffer cannot be a GLSL argument)
// and the ENV_SAMPLING constant; the face size comes in as EnvSampleParams, random numbers as
// arguments.

#include "layout.glsl"

// Environment next-event estimation in the path tracer, combined with escapes by MIS.
layout(constant_id = SPEC_ENV_SAMPLING) const bool ENV_SAMPLING = false;

// 6 n row CDF entries, then 6 n rows of n texel CDF entries (the last of each 1).
layout(std430, set = SET_MAIN, binding = BINDING_ENV_CDF) readonly buffer EnvCdfBlock { float env_cdf[]; };

const vec3 ENV_FACE_MAJOR[6] = vec3[6](vec3(1, 0, 0), vec3(-1, 0, 0), vec3(0, 1, 0), vec3(0, -1, 0),
                                       vec3(0, 0, 1), vec3(0, 0, -1));
const vec3 ENV_FACE_S[6] = vec3[6](vec3(0, 0, -1), vec3(0, 0, 1), vec3(1, 0, 0), vec3(1, 0, 0),
                                   vec3(1, 0, 0), vec3(-1, 0, 0));
const vec3 ENV_FACE_T[6] = vec3[6](vec3(0, -1, 0), vec3(0, -1, 0), vec3(0, 0, 1), vec3(0, 0, -1),
                                   vec3(0, -1, 0), vec3(0, -1, 0));

// The first k in [lo, hi) with env_cdf[k] > u (hi - 1 when none: u rounds to 1).
int env_search(int lo, int hi, float u)
{
    int a = lo, b = hi - 1;
    while (a < b) {
        int m = (a + b) >> 1;
        if (env_cdf[m] > u) b = m; else a = m + 1;
    }
    return a;
}

// The probability of entry k of the CDF that starts at base.
float env_step(int base, int k)
{
    return env_cdf[base + k] - (k > 0 ? env_cdf[base + k - 1] : 0.0);
}

// The density over solid angle of env_sample() at unit environment direction w. The face is the
// largest component's, ties to x, then y (as vkvol/envmap.py's direction_to_face_st).
float env_pdf(EnvSampleParams es, vec3 w)
{
    int n = es.size;
    vec3 a = abs(w);
    int face;
    float ma;
    if (a.x >= a.y && a.x >= a.z) {
        face = w.x < 0.0 ? 1 : 0;
        ma = a.x;
    } else if (a.y >= a.z) {
        face = w.y < 0.0 ? 3 : 2;
        ma = a.y;
    } else {
        face = w.z < 0.0 ? 5 : 4;
        ma = a.z;
    }
    float s = 0.5 * dot(w, ENV_FACE_S[face]) / ma + 0.5;
    float t = 0.5 * dot(w, ENV_FACE_T[face]) / ma + 0.5;
    int j = clamp(int(s * float(n)), 0, n - 1);
    int i = clamp(int(t * float(n)), 0, n - 1);
    int r = face * n + i;
    return env_step(0, r) * env_step(6 * n + r * n, j) * float(n * n) * 0.25 / (ma * ma * ma);
}

// A unit environment direction for uniform numbers u (row, texel, point in the texel) and its
// density over solid angle.
vec3 env_sample(EnvSampleParams es, vec4 u, out float pdf)
{
    int n = es.size;
    int r = env_search(0, 6 * n, u.x);
    int base = 6 * n + r * n;
    int j = env_search(base, base + n, u.y) - base;
    int face = r / n;
    int i = r - face * n;
    float sc = -1.0 + 2.0 * (float(j) + u.z) / float(n);
    float tc = -1.0 + 2.0 * (float(i) + u.w) / float(n);
    vec3 d = ENV_FACE_MAJOR[face] + sc * ENV_FACE_S[face] + tc * ENV_FACE_T[face];
    float len = length(d);
    pdf = env_step(0, r) * env_step(base, j) * float(n * n) * 0.25 * len * len * len;
    return d / len;
}

// Veach's power heuristic (beta 2): the weight of the strategy of density a against one of b.
float power_heuristic(float a, float b)
{
    float a2 = a * a;
    return a2 > 0.0 ? a2 / (a2 + b * b) : 0.0;
}

#endif
