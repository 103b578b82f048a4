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
#include "shadows.glsl"
#include "scattering.glsl"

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

// Environment occlusion (--shadows with --env): shadow-ray directions per shaded sample (0: off).
layout(constant_id = SPEC_ENV_OCCLUSION) const int ENV_OCCLUSION = 0;

const vec3 ENV_LUMINANCE = vec3(0.2126, 0.7152, 0.0722);

// The fraction of the irradiance E(n) = integral of L(w) max(<n, w>, 0) dw at index point p
// that the volume lets through: ENV_OCCLUSION directions w_k cosine-weighted over the
// hemisphere of the world normal n (a Fibonacci spiral, as local AO's), each a shadow ray from
// the bias to the volume's edge, weighted by the environment's luminance toward it at mip
// level lod: sum L_k T_k / sum L_k, which is 1 where nothing occludes and the cosine-weighted
// mean transmittance under a uniform environment.
float env_occlusion_rays(sampler3D volume_tex, sampler2D tf, VolumeParams vol, IsoParams iso, int iso_count,
                         bool tf_opacity, ShadowParams sh, samplerCube env, mat3 to_env, float lod, vec3 p, vec3 n)
{
    vec3 t1, t2;
    basis_of(n, t1, t2);
    float sum = 0.0, weight = 0.0;
    for (int k = 0; k < ENV_OCCLUSION; ++k) {
        float f = (float(k) + 0.5) / float(ENV_OCCLUSION);
        float z = sqrt(1.0 - f);
        float r = sqrt(f);
        float phi = float(k) * GOLDEN_ANGLE;
        vec3 w = r * cos(phi) * t1 + r * sin(phi) * t2 + z * n;  // world
        float lum = dot(textureLod(env, to_env * w, lod).rgb, ENV_LUMINANCE);
        if (lum <= 0.0) continue;
        vec3 d = normalize(w / vol.spacing);  // index space
        sum += lum * shadow_ray(volume_tex, tf, vol, iso, iso_count, tf_opacity, sh.step, sh.bias, p, d, 1.0e30);
        weight += lum;
    }
    return weight > 0.0 ? sum / weight : 1.0;
}

// Environment occlusion through light volumes (--shadows volume): directions read per shaded sample (0: off).
layout(constant_id = SPEC_ENV_OCCLUSION_VOLUMES) const int ENV_OCCLUSION_VOLUMES = 0;

// The same fraction from ENV_OCCLUSION_VOLUMES light volumes swept along fixed world directions
// w_k (es.volume_dirs, a Fibonacci sphere about the environment's up), stacked along z in one
// image: sum c_k max(<n, w_k>, 0) T_k / sum c_k max(<n, w_k>, 0), with c_k the environment's light
// from the cell of directions nearest w_k (its irradiance onto a plane facing w_k) and T_k light
// volume k read `offset` voxels toward w_k (ShadowParams.lookup_offset or surface_offset). 1 where
// the environment sends nothing onto n.
float env_occlusion_volumes(sampler3D volumes, EnvSampleParams es, VolumeParams vol, float offset, vec3 p, vec3 n)
{
    vec3 grid = vec3(es.volume_grid.xyz);
    float layers = float(es.volume_grid.w);
    float sum = 0.0, weight = 0.0;
    for (int k = 0; k < ENV_OCCLUSION_VOLUMES; ++k) {
        vec4 dir = es.volume_dirs[k];
        float w = dir.w * max(dot(n, dir.xyz), 0.0);
        if (w <= 0.0) continue;
        vec3 l = normalize(dir.xyz / vol.spacing);  // index space
        // light voxel j sits at index j * voxel; clamped to the grid so a read never blends layers
        vec3 q = clamp((p + offset * l) / es.volume_voxel, vec3(0.0), grid - 1.0);
        vec3 tc = vec3((q.xy + 0.5) / grid.xy, (q.z + 0.5 + float(k) * grid.z) / (grid.z * layers));
        sum += w * texture(volumes, tc).r;
        weight += w;
    }
    return weight > 0.0 ? sum / weight : 1.0;
}

// Veach's power heuristic (beta 2): the weight of the strategy of density a against one of b.
float power_heuristic(float a, float b)
{
    float a2 = a * a;
    return a2 > 0.0 ? a2 / (a2 + b * b) : 0.0;
}

#endif
