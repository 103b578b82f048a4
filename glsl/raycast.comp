#version 450
#extension GL_GOOGLE_include_directive : require
// The ray caster: one invocation per pixel. Rays are marched in index space (voxel centres at
// integer coordinates) with a fixed step in voxels; every variant is a specialization constant.
#include "layout.glsl"

layout(local_size_x_id = SPEC_LOCAL_SIZE_X, local_size_y_id = SPEC_LOCAL_SIZE_Y) in;

layout(constant_id = SPEC_RENDER_MODE) const int RENDER_MODE = RENDER_DVR;
// GRADIENT_MODE, GRADIENT_OF, SPECULAR_MODEL, SPECULAR_POWER, LIGHT_COUNT and POINT_LIGHTS are
// declared by the includes that read them (sampling, gradients, shading).
layout(constant_id = SPEC_AOV) const bool AOV = false;
layout(constant_id = SPEC_COUNT) const bool COUNT = false;
layout(constant_id = SPEC_GRADIENT_OPACITY) const bool GRADIENT_OPACITY = false;
layout(constant_id = SPEC_ENV_LIGHTING) const bool ENV_LIGHTING = false;
// The number of iso values (0: none): the crossing test in the fetch loop compares only those.
layout(constant_id = SPEC_ISO_COUNT) const int ISO_COUNT = 0;
const bool ISO = ISO_COUNT > 0;
layout(constant_id = SPEC_SKIP) const bool SKIP = false;
layout(constant_id = SPEC_TF2D) const bool TF2D = false;
// The number of u intervals in P.march.event_lo/hi that may be visible (used from slot 0 on).
layout(constant_id = SPEC_EVENT_COUNT) const int EVENT_COUNT = 4;
// The step is 2^-OPACITY_ROOTS voxels (0..3), or any other length (-1); see correct_opacity.
layout(constant_id = SPEC_OPACITY_ROOTS) const int OPACITY_ROOTS = -1;
// MIP of napari's attenuated values (march_project). CLIP_COUNT and CROP are clip.glsl's.
layout(constant_id = SPEC_ATTENUATED_MIP) const bool ATTENUATED_MIP = false;

layout(std140, set = SET_MAIN, binding = BINDING_PARAMS) readonly buffer ParamsBlock { RenderParams P; };
layout(set = SET_MAIN, binding = BINDING_VOLUME) uniform sampler3D volume_tex;
layout(set = SET_MAIN, binding = BINDING_GRADIENT) uniform sampler3D gradient_tex;
layout(set = SET_MAIN, binding = BINDING_TF) uniform sampler2D tf_tex;
layout(set = SET_MAIN, binding = BINDING_OUTPUT, rgba32f) uniform writeonly image2D out_image;
layout(set = SET_MAIN, binding = BINDING_AOV_NZ, rgba32f) uniform writeonly image2D aov_nz_image;
layout(set = SET_MAIN, binding = BINDING_AOV_P, rgba32f) uniform writeonly image2D aov_p_image;
layout(std430, set = SET_MAIN, binding = BINDING_COUNTERS) buffer CounterBlock { uint counters[N_COUNTERS]; };
layout(set = SET_MAIN, binding = BINDING_ENV_IRRADIANCE) uniform samplerCube env_irradiance;
layout(set = SET_MAIN, binding = BINDING_ENV_REFLECTION) uniform samplerCube env_reflection;
layout(set = SET_MAIN, binding = BINDING_TF2D) uniform sampler2D tf2d_tex;
layout(set = SET_MAIN, binding = BINDING_LIGHT_VOLUME0) uniform sampler3D light_volume0;
layout(set = SET_MAIN, binding = BINDING_LIGHT_VOLUME1) uniform sampler3D light_volume1;
layout(set = SET_MAIN, binding = BINDING_LIGHT_VOLUME2) uniform sampler3D light_volume2;
layout(set = SET_MAIN, binding = BINDING_LIGHT_VOLUME3) uniform sampler3D light_volume3;
layout(set = SET_MAIN, binding = BINDING_SEGMENT_PREFIX) uniform sampler2D segment_prefix;
layout(set = SET_MAIN, binding = BINDING_SEGMENT_STATE, rgba32f) uniform writeonly image2D segment_state;

// Halvings of an iso crossing's bracket before its final linear interpolation (refine_crossing).
const int ISO_BISECTIONS = 5;
// REFINE_EXACT (below) fetches the bracket's ends from the full-precision value image first, so
// it halves the bracket fewer times: 3 halvings and the interpolation put the sphere's hits
// within 1e-3 voxel of the surface at 5 fetches instead of 7 (tests/test_shading.py).
const int ISO_BISECTIONS_EXACT = 3;
// What refine_crossing returns when the full-precision value does not cross after all.
const float NO_CROSSING = -3.0e38;

// Per-invocation counts, summed into the counters buffer once per ray (COUNT only); the
// fetches are counted by sampling.glsl (n_fetch).
uint n_samples = 0u;
uint n_shaded = 0u;
uint n_shaded_fetch = 0u;

#include "raybox.glsl"
#include "hash.glsl"
#include "sampling.glsl"
#include "transfer.glsl"
#include "transfer2d.glsl"
#include "gradients.glsl"
#include "shading.glsl"
#include "envmap.glsl"
#include "bricks.glsl"
#include "shadows.glsl"
#include "scattering.glsl"
#include "clip.glsl"
#include "segment.glsl"

// SEGMENT: this brick's samples k in [seg_k0, seg_k1) of the march about to run (set by
// segment_range), and the iso values the ray has hit in each of its two spans so far.
uint seg_k0 = 0u;
uint seg_k1 = 0xffffffffu;
uint seg_hits[2] = uint[2](0u, 0u);
int seg_span = 0;

// Private copies of the parameter groups the loops read, made once per invocation by
// load_params() at the top of main(): reading a storage buffer inside the loops costs lavapipe
// more than the arithmetic around it (docs/performance.md, changes 11 and 15). They keep the
// names layout.py gives the groups, and the includes take them as arguments.
VolumeParams V;    // P.volume
GradientParams G;  // P.gradient
MarchParams M;     // P.march
LightingParams S;  // P.lighting, the first LIGHT_COUNT lights
EnvParams E;       // P.env (ENV_LIGHTING only)
ShadowParams Sh;   // P.shadow (SHADOWS or AO only)
ScatterParams Sc;  // P.scatter
ClipParams C;      // P.clip (CLIP_COUNT > 0 or CROP only)
mat3 env_to_env;   // its rotation, world -> environment

void load_params()
{
    V = P.volume;
    G = P.gradient;
    M = P.march;
    for (int i = 0; i < LIGHT_COUNT; ++i)
        S.lights[i] = P.lighting.lights[i];
    S.ka = P.lighting.ka;
    S.kd = P.lighting.kd;
    S.ks = P.lighting.ks;
    S.shininess = P.lighting.shininess;
    S.ambient = P.lighting.ambient;
    S.two_sided = P.lighting.two_sided;
    S.specular_color = P.lighting.specular_color;
    if (ENV_LIGHTING) {
        E = P.env;
        env_to_env = mat3(E.world_to_env);
    }
    if (SHADOWS || AO_SAMPLES > 0) Sh = P.shadow;
    if (SCATTERING != SCATTER_SURFACE || AO_SAMPLES > 0) Sc = P.scatter;
    if (CLIP_COUNT > 0 || CROP != CROP_NONE) C = P.clip;
}

// This shader's images bound to the includes' arguments.
vec4 sample_at(vec3 p)
{
    return fetch_sample(volume_tex, gradient_tex, V, p);
}

vec3 gradient_at(vec3 p, vec4 s)
{
    return estimate_gradient(volume_tex, gradient_tex, tf_tex, V, G, p, s);
}

// The first sample that makes a surface (iso hit, or DVR alpha passing 0.5) fills the AOVs.
bool aov_done = false;
vec3 aov_normal;
vec3 aov_position;
float aov_depth;

vec3 index_to_world(vec3 p)
{
    return V.origin + V.spacing * p;
}

vec3 normal_for_aov(vec3 p, vec4 s, vec3 g, bool have_g)
{
    if (!have_g) g = gradient_central(volume_tex, gradient_tex, tf_tex, V, G, p, s);
    float m = length(g);
    return m > 0.0 ? -g / m : vec3(0.0);
}

// The AOVs of a surface at index point p with world unit normal n.
void record_aov_at(vec3 p, vec3 n)
{
    aov_done = true;
    aov_normal = n;
    aov_position = index_to_world(p);
    aov_depth = length(aov_position - P.camera.eye);
    if (P.camera.orthographic != 0)  // distance from the image plane
        aov_depth = dot(aov_position - P.camera.eye, P.camera.forward);
}

void record_aov(vec3 p, vec4 s, vec3 g, bool have_g)
{
    if (!AOV || aov_done) return;
    aov_done = true;
    aov_normal = normal_for_aov(p, s, g, have_g);
    aov_position = index_to_world(p);
    aov_depth = length(aov_position - P.camera.eye);
    if (P.camera.orthographic != 0)  // distance from the image plane
        aov_depth = dot(aov_position - P.camera.eye, P.camera.forward);
}

// The transmittance from index point p toward light i, whose world direction at p is l_world;
// surface: p is an iso hit (light volumes are read a light voxel further toward the light).
float transmittance(int i, vec3 p, vec3 l_world, bool surface)
{
    vec3 l = normalize(l_world / V.spacing);  // index space: a world direction d becomes d / spacing
    if ((SHADOW_VOLUMES & (1 << i)) != 0) {
        // A sampler array would need descriptor indexing: the four bindings are picked by the
        // unrolled light index, a constant.
        float offset = surface ? Sh.surface_offset : Sh.lookup_offset;
        if (i == 0) return light_volume_at(light_volume0, Sh, offset, p, l);
        if (i == 1) return light_volume_at(light_volume1, Sh, offset, p, l);
        if (i == 2) return light_volume_at(light_volume2, Sh, offset, p, l);
        return light_volume_at(light_volume3, Sh, offset, p, l);
    }
    if ((SHADOW_RAYS & (1 << i)) != 0) {
        float t_max = Sh.reach;
        if ((POINT_LIGHTS & (1 << i)) != 0)
            t_max = min(t_max, length((S.lights[i].position - V.origin) / V.spacing - p));
        if (CLIP_COUNT > 0 || CROP == CROP_BOX) t_max = min(t_max, kept_exit(C, p, l));
        return shadow_ray(volume_tex, tf_tex, V, P.iso, ISO_COUNT, RENDER_MODE == RENDER_DVR, Sh.step, Sh.bias, p, l, t_max);
    }
    return 1.0;
}

// Blinn/Phong at a unit normal, each light's terms times its transmittance; ao multiplies the
// ambient term.
vec3 shade_lit(vec3 base, vec3 n, vec3 p, vec3 pw, vec3 v, bool surface, float ao)
{
    if (!SHADOWS && AO_SAMPLES == 0) return shade_normal(S, base, n, pw, v);
    vec3 color = S.ka * base * S.ambient * ao;
    for (int i = 0; i < LIGHT_COUNT; ++i) {
        vec3 l, lc;
        light_at(S, i, pw, l, lc);
        if (dot(n, l) > 0.0) color += transmittance(i, p, l, surface) * light_term(S, base, n, l, lc, v);
    }
    return color;
}

// The directional modes' shading, each light's terms times its transmittance.
vec3 shade_lit_directional(vec3 base, vec3 p, vec4 s, vec3 pw, vec3 v, bool surface, float ao)
{
    if (!SHADOWS && AO_SAMPLES == 0) return shade_directional(volume_tex, gradient_tex, tf_tex, V, G, S, base, p, s, pw, v);
    vec3 color = S.ka * base * S.ambient * ao;
    float ndv = directional_ndv(volume_tex, gradient_tex, tf_tex, V, G, S, p, s, v);
    for (int i = 0; i < LIGHT_COUNT; ++i) {
        vec3 l, lc;
        light_at(S, i, pw, l, lc);
        vec3 term = directional_light_term(volume_tex, gradient_tex, tf_tex, V, G, S, base, p, s, v, ndv, l, lc);
        if (any(greaterThan(term, vec3(0.0)))) color += transmittance(i, p, l, surface) * term;
    }
    return color;
}

// Single scattering (scattering.glsl): kd * base * colour * T * 4 pi p_HG per light, no normal.
vec3 shade_scattered(vec3 base, vec3 p, vec3 pw, vec3 v, bool surface, float ao)
{
    vec3 color = S.ka * base * S.ambient * ao;
    for (int i = 0; i < LIGHT_COUNT; ++i) {
        vec3 l, lc;
        light_at(S, i, pw, l, lc);
        color += (S.kd * hg_phase4pi(Sc.phase_g, dot(-l, v)) * transmittance(i, p, l, surface)) * base * lc;
    }
    return color;
}

// Local ambient occlusion at p: over the hemisphere of the normal n when there is one.
float occlusion(vec3 p, vec3 n, bool have_n)
{
    if (AO_SAMPLES == 0) return 1.0;
    return ambient_occlusion(volume_tex, tf_tex, V, P.iso, ISO_COUNT, RENDER_MODE == RENDER_DVR, Sc, Sh.bias, p, n, have_n);
}

// Shades a sample of base colour `base`; `alpha` may be modulated by gradient opacity.
// Returns the lit colour. A gradient the caller already estimated comes in g with have_g true
// (the 2D TF's) and is reused; otherwise g receives the gradient when one is estimated.
// surface: the sample is an iso hit.
vec3 shade(vec3 base, inout float alpha, vec3 p, vec4 s, vec3 v, inout vec3 g, inout bool have_g, bool surface)
{
    bool lit = LIGHTING || ENV_LIGHTING;
    const bool SCATTERS = SCATTERING != SCATTER_SURFACE;  // the phase function takes part
    const bool SURFACES = SCATTERING != SCATTER_PHASE;    // Blinn/Phong at a normal takes part
    if (!SCATTERS && (GRADIENT_MODE == GRADIENT_NONE || !(lit || GRADIENT_OPACITY))) return base;
    uint fetch_before = n_fetch - 1u;  // the sample's own fetch counts toward its shading cost
    n_shaded += 1u;
    vec3 pw = index_to_world(p);
    vec3 color = base;
    float m = 0.0;
    if (directional_mode()) {
        if (LIGHTING && SURFACES) color = shade_lit_directional(base, p, s, pw, v, surface, occlusion(p, v, false));
    } else if (GRADIENT_MODE != GRADIENT_NONE && (SURFACES || GRADIENT_OPACITY)) {
        if (!have_g) {
            g = gradient_at(p, s);
            have_g = true;
        }
        m = length(g);
        if (GRADIENT_OPACITY) alpha *= gradient_opacity(tf_tex, G.opacity_max, m);
        // RGBA8 gradients keep no magnitude: only an all-zero gradient (stored as 0.5) is gated.
        float gate = GRADIENT_MODE == GRADIENT_PRECOMPUTED ? 0.5 : G.gate;
        if (SURFACES && lit && m > gate) {
            vec3 n = -g / m;
            if (S.two_sided != 0 && dot(n, v) < 0.0) n = -n;
            float ao = occlusion(p, n, true);
            color = LIGHTING ? shade_lit(base, n, p, pw, v, surface, ao) : vec3(0.0);
            if (ENV_LIGHTING) color += ao * env_light(env_irradiance, env_reflection, E, env_to_env, S, base, n, v);
        }
    }
    if (SCATTERS) {
        vec3 scattered = shade_scattered(base, p, pw, v, surface, occlusion(p, v, false));
        color = SCATTERING == SCATTER_PHASE ? scattered
                                            : max(mix(color, scattered, scattering_coefficient(Sc.blend, m, alpha)), 0.0);
    }
    n_shaded_fetch += n_fetch - fetch_before;
    return color;
}

// Opacity of one voxel length corrected for the march's step: 1 - (1 - a)^step. The host sets
// OPACITY_ROOTS from that same step: for 1/2, 1/4 or 1/8 voxel the power is that many square
// roots (correctly rounded, and on lavapipe far cheaper than pow()'s exp2/log2 pair), and only
// other steps read `step`.
float correct_opacity(float a, float step)
{
    float t = max(1.0 - a, 0.0);
    if (OPACITY_ROOTS < 0) return 1.0 - pow(t, step);
    for (int i = 0; i < OPACITY_ROOTS; ++i) t = sqrt(t);
    return 1.0 - t;
}

// Front-to-back "over": acc is premultiplied, (rgb, a) straight.
void composite(inout vec4 acc, vec3 rgb, float a)
{
    acc.rgb += (1.0 - acc.a) * a * rgb;
    acc.a += (1.0 - acc.a) * a;
}

float iso_value(int k)
{
    return P.iso.value[k / 4][k % 4];
}

// RGBA8 precomputed gradients store the value in 8 bits: iso crossings found on it are up to
// 0.2 voxel off the surface. The full-precision value image is resident, so that mode refines
// its crossings on it (the march itself stays one RGBA8 fetch per sample). RGBA16F's 11 bits
// put hits within 0.03 voxel already, and it keeps refining on its own value: the second image
// costs lavapipe about a third of an RGBA8 iso frame (docs/performance.md).
const bool REFINE_EXACT = GRADIENT_MODE == GRADIENT_PRECOMPUTED;

// The u iso crossings are refined on.
float refine_value(vec3 p)
{
    return REFINE_EXACT ? exact_value_at(volume_tex, V, p) : sample_at(p).w;
}

// The crossing of iso value `iso` between t0 (value u0) and t1 (value u1, on the other side)
// along the ray: ISO_BISECTIONS halvings of the bracket, then the root of the straight line
// through its ends. u0 may be a stand-in after an empty-space jump (right side of iso, not the
// value); the estimate stays inside the final bracket either way. REFINE_EXACT takes the
// bracket's ends from the exact value first; where those do not straddle iso, the
// neighbouring segment does (the quantized value crossed a sample early or late); where neither
// does, only the quantized value crossed (a ray grazing the surface) and there is no hit.
float refine_crossing(vec3 ro, vec3 rd, float t0, float u0, float t1, float u1, float iso)
{
    if (REFINE_EXACT) {
        float e0 = refine_value(ro + t0 * rd);
        float e1 = refine_value(ro + t1 * rd);
        if ((e0 < iso) == (e1 < iso)) {
            // Quantization moved the crossing past a sample: it lies in the neighbouring segment,
            // before t0 when both ends are already on the far side (u1's), else after t1.
            float w = t1 - t0;
            if ((e0 < iso) == (u1 < iso)) {
                t1 = t0;
                e1 = e0;
                t0 -= w;
                e0 = refine_value(ro + t0 * rd);
            } else {
                t0 = t1;
                e0 = e1;
                t1 += w;
                e1 = refine_value(ro + t1 * rd);
            }
            if ((e0 < iso) == (e1 < iso)) return NO_CROSSING;  // the exact value never crossed
        }
        u0 = e0;
        u1 = e1;
    }
    float f0 = u0 - iso;
    float f1 = u1 - iso;
    for (int i = 0; i < (REFINE_EXACT ? ISO_BISECTIONS_EXACT : ISO_BISECTIONS); ++i) {
        float tm = 0.5 * (t0 + t1);
        float fm = refine_value(ro + tm * rd) - iso;
        if ((fm < 0.0) == (f0 < 0.0)) {
            t0 = tm;
            f0 = fm;
        } else {
            t1 = tm;
            f1 = fm;
        }
    }
    return t0 + (t1 - t0) * clamp(f0 / (f0 - f1), 0.0, 1.0);
}

// Composites, in ray order, the first crossing of every iso value not yet hit that lies
// between the previous sample (t - step, u_prev) and this one (t, u).
void composite_iso(inout vec4 acc, inout uint hit_mask, vec3 ro, vec3 rd, float t, float step,
                   float u_prev, float u, vec3 v)
{
    float t_hit[MAX_ISO];
    uint pending = 0u;
    for (int k = 0; k < ISO_COUNT; ++k) {
        float iso = iso_value(k);
        if ((hit_mask & (1u << k)) == 0u && ((u_prev < iso) != (u < iso))) {
            t_hit[k] = refine_crossing(ro, rd, t - step, u_prev, t, u, iso);
            if (t_hit[k] != NO_CROSSING) pending |= 1u << k;
        }
    }
    while (pending != 0u) {
        int best = -1;
        for (int k = 0; k < ISO_COUNT; ++k)
            if ((pending & (1u << k)) != 0u && (best < 0 || t_hit[k] < t_hit[best])) best = k;
        pending &= ~(1u << best);
        hit_mask |= 1u << best;
        vec3 p = ro + t_hit[best] * rd;
        vec4 s = sample_at(p);
        vec4 c = P.iso.color[best];
        vec3 g = vec3(0.0);
        bool have_g = false;
        vec3 rgb = shade(c.rgb, c.a, p, s, v, g, have_g, true);
        composite(acc, rgb, c.a);
        record_aov(p, s, g, have_g);
    }
}

// True when the segment from u_prev to u crosses an iso value that is still live (not yet hit):
// live0/live1 hold iso values 0-3 and 4-7, and 3e38 (above every u, so never crossed) for those
// hit or unused. A false alarm only costs time: composite_iso checks again.
bool crosses_iso(float u_prev, float u, vec4 live0, vec4 live1)
{
    bool c = false;
    for (int k = 0; k < ISO_COUNT; ++k) {  // unrolled: ISO_COUNT is a specialization constant
        float iso = k < 4 ? live0[k] : live1[k - 4];
        c = c || ((u_prev < iso) != (u < iso));
    }
    return c;
}

// The iso values not yet hit, 3e38 elsewhere (see crosses_iso).
void live_iso(uint hit_mask, out vec4 live0, out vec4 live1)
{
    for (int k = 0; k < MAX_ISO; ++k) {
        float value = k < ISO_COUNT && (hit_mask & (1u << k)) == 0u ? iso_value(k) : 3.0e38;
        if (k < 4) live0[k] = value; else live1[k - 4] = value;
    }
}

// Whether u may classify to an opacity of at least ALPHA_EPS: u lies in one of the host's
// intervals [M.event_lo[i], M.event_hi[i]], which cover every TF segment that reaches it. A
// superset is harmless: the caller classifies and checks again.
bool may_be_visible(float u)
{
    bool inside = false;
    for (int i = 0; i < EVENT_COUNT; ++i)  // unrolled: EVENT_COUNT is a specialization constant
        inside = inside || (u >= M.event_lo[i] && u <= M.event_hi[i]);
    return inside;
}

// DVR and iso: front-to-back compositing with early ray termination. Samples sit at
// t0 + k * step. The march is split in two nested loops ("while-while"): the inner one only
// fetches until a sample needs work (it may be visible, or an iso value was crossed), the outer
// one does that work. A CPU driver such as lavapipe runs every branch of a loop body for all SIMD
// lanes, taken or not, so classifying and shading inside the fetch loop would be paid on every
// sample; here they are paid once per event. With SKIP the inner loop also jumps over bricks in
// which no sample can contribute.
// acc: what the ray holds already (a cap, or an earlier interval of an inverted crop).
vec4 march_composite(vec4 acc, vec3 ro, vec3 rd, float t0, float t_end, float step, vec3 v)
{
    float ert = M.ert;
    BrickWalk walk = brick_walk(ro, rd, M.bricks, t0, step, t_end);
    uint iso_hits = SEGMENT ? seg_hits[seg_span] : 0u;
    vec4 live0, live1;
    if (ISO) live_iso(iso_hits, live0, live1);
    float u_prev = 0.0;
    // A segment starting after the ray's first sample takes u of the sample before (a ghost voxel).
    if (SEGMENT && ISO && seg_k0 > 0u) u_prev = sample_at(ro + (t0 + float(seg_k0 - 1u) * step) * rd).w;
    // t from an integer count, not a running sum, so sample positions carry no drift.
    for (uint k = SEGMENT ? seg_k0 : 0u; ; ++k) {
        float t;
        vec3 p;
        vec4 s;
        bool event = false;
        for (; ; ++k) {
            t = t0 + float(k) * step;
            if (t > t_end || (SEGMENT && k >= seg_k1)) break;
            p = ro + t * rd;
            if (SKIP) {
                ivec3 b = brick_of(walk, p);
                vec2 entry = brick_entry(walk, b);
                if (entry.x < BRICK_OCCUPIED) {
                    // Samples up to the exit are invisible and cross no iso value; the last of them
                    // is on the same side of every iso value as entry.x, which stands in for it.
                    k = last_sample_in(walk, b, entry.y, k);
                    u_prev = entry.x;
                    continue;
                }
            }
            s = sample_at(p);
            n_samples += 1u;
            bool visible = RENDER_MODE == RENDER_DVR && may_be_visible(s.w);
            bool crossing = ISO && k > 0u && crosses_iso(u_prev, s.w, live0, live1);
            if (visible || crossing) {
                event = true;
                break;
            }
            u_prev = s.w;
        }
        if (!event) break;
        if (ISO && k > 0u) {
            composite_iso(acc, iso_hits, ro, rd, t, step, u_prev, s.w, v);
            live_iso(iso_hits, live0, live1);
            if (acc.a >= ert) break;
        }
        u_prev = s.w;
        if (RENDER_MODE == RENDER_DVR) {
            vec3 g = vec3(0.0);
            bool have_g = false;
            vec4 c;
            if (TF2D) {
                // Classified by (u, |grad u|): the gradient of every event sample is needed here,
                // and shading below reuses it. The event intervals and the bricks come from the
                // largest opacity over all rows, so this stays outside the fetch loop.
                uint fetch_before = n_fetch;
                g = gradient_at(p, s);
                have_g = true;
                n_shaded_fetch += n_fetch - fetch_before;
                c = classify2d(tf2d_tex, G.tf2d_max, s.w, length(g));
            } else {
                c = classify(tf_tex, s.w);
            }
            float a = c.a;
            if (a >= ALPHA_EPS) {
                vec3 rgb = shade(c.rgb, a, p, s, v, g, have_g, false);
                composite(acc, rgb, correct_opacity(a, step));
                if (acc.a >= 0.5) record_aov(p, s, g, have_g);
                if (acc.a >= ert) break;
            }
        }
    }
    if (SEGMENT) seg_hits[seg_span] = iso_hits;
    return acc;
}

// MIP, MinIP and average: every sample counts, so nothing terminates early or is skipped.
// (Skipping bricks that cannot beat the running maximum is exact, but measured slower on lavapipe
// for MIP: see docs/performance.md.) Adds the samples of [t0, t_end] to a projection that may
// span several intervals (an inverted crop): u_acc the running max / min / sum, n_ray its
// samples, t_best where the max / min lies, sum the attenuated MIP's sum of clamped u.
// Attenuated MIP is napari's: each u is scaled by exp(-K (sum - 1) / step), sum counting the
// samples so far (this one included) clamped to the window, and the scaling is of the data
// value, not of u: u' = (u + w) f - w with w = M.attenuation_origin (the u of data value 0).
void march_project(vec3 ro, vec3 rd, float t0, float t_end, float step,
                   inout float u_acc, inout uint n_ray, inout float t_best, inout float sum)
{
    for (uint k = SEGMENT ? seg_k0 : 0u; ; ++k) {
        float t = t0 + float(k) * step;
        if (t > t_end || (SEGMENT && k >= seg_k1)) break;
        float u = sample_at(ro + t * rd).w;
        n_samples += 1u;
        n_ray += 1u;
        if (RENDER_MODE == RENDER_MIP && ATTENUATED_MIP) {
            sum += clamp(u, 0.0, 1.0);
            float w = M.attenuation_origin;
            u = (u + w) * exp(-M.attenuation * (sum - 1.0) / step) - w;
        }
        if (RENDER_MODE == RENDER_MIP) {
            if (AOV && u > u_acc) t_best = t;
            u_acc = max(u_acc, u);
        } else if (RENDER_MODE == RENDER_MINIP) {
            if (AOV && u < u_acc) t_best = t;
            u_acc = min(u_acc, u);
        } else {
            u_acc += u;
        }
    }
}

float projection_start()
{
    return RENDER_MODE == RENDER_MINIP ? 3.0e38 : (RENDER_MODE == RENDER_MIP ? -3.0e38 : 0.0);
}

// The projection's colour; MIP and MinIP record the depth and position of their sample (no
// normal: a projection has no surface).
vec4 projection_color(vec3 ro, vec3 rd, float u_acc, uint n_ray, float t_best)
{
    if (n_ray == 0u) return vec4(0.0);
    if (AOV && RENDER_MODE != RENDER_AVERAGE) record_aov_at(ro + t_best * rd, vec3(uintBitsToFloat(0x7fc00000u)));
    vec4 c = classify(tf_tex, RENDER_MODE == RENDER_AVERAGE ? u_acc / float(n_ray) : u_acc);
    return vec4(c.rgb * c.a, c.a);
}

// Capping (clip.glsl): where the kept interval starts on plane k (entry >= 0) in visible
// material, the cut face is a surface: the sample there is shaded with the face's normal (out
// of the kept side, -n) and composited with its classified opacity for one voxel length (a face
// is as opaque as a voxel of its material, the step does not thin it), and it makes the AOVs.
// With iso values the face takes the colour and opacity of the most opaque one whose surface
// encloses it (u >= that value), or the TF's (DVR) where that is more opaque.
vec4 cap_face(vec3 ro, vec3 rd, float t, int k, vec3 v)
{
    vec3 p = ro + t * rd;
    vec4 s = sample_at(p);
    vec4 c = vec4(0.0);
    if (RENDER_MODE == RENDER_DVR && !TF2D) c = classify(tf_tex, s.w);
    for (int i = ISO_COUNT - 1; i >= 0; --i)
        if (s.w >= iso_value(i) && P.iso.color[i].a > c.a) c = P.iso.color[i];
    if (c.a < ALPHA_EPS) return vec4(0.0);
    vec3 n = clip_face_normal(C, V.spacing, k);
    vec3 rgb = c.rgb;
    if (LIGHTING || ENV_LIGHTING) {
        n_shaded += 1u;
        vec3 pw = index_to_world(p);
        rgb = LIGHTING ? shade_lit(c.rgb, n, p, pw, v, true, 1.0) : vec3(0.0);
        if (ENV_LIGHTING) rgb += env_light(env_irradiance, env_reflection, E, env_to_env, S, c.rgb, n, v);
    }
    if (AOV) record_aov_at(p, n);
    vec4 acc = vec4(0.0);
    composite(acc, rgb, c.a);
    return acc;
}

// SEGMENT: this brick's share [t_in, t_out) of the whole volume's ray (whole index space).
vec2 seg_t = vec2(-3.0e38, 3.0e38);

// SEGMENT: the samples of a march from t0 that are this brick's; false when there are none.
bool segment_range(float t0, float step, int span)
{
    seg_span = span;
    if (!SEGMENT) return true;
    seg_k0 = segment_first(t0, step, seg_t.x);
    seg_k1 = segment_first(t0, step, seg_t.y);
    return seg_k0 < seg_k1;
}

void main()
{
    // The dispatch covers only P.rect, the pixels whose rays may meet the volume's box; the host
    // clears the rest. (On lavapipe a ray that misses still costs a pass through the march loops.)
    // Workgroup rows are permuted: lavapipe hands each CPU thread one contiguous run of
    // workgroups, so without it one thread gets the top of the image and another the bottom.
    uint row = gl_WorkGroupID.y * uint(P.image.tile_stride) % uint(P.image.tile_rows);
    ivec2 pix = ivec2(gl_GlobalInvocationID.x, row * gl_WorkGroupSize.y + gl_LocalInvocationID.y) + P.image.rect.xy;
    if (pix.x >= P.image.rect.z || pix.y >= P.image.rect.w) return;
    load_params();

    // Pixel centre in [-1, 1]^2, row 0 at the top.
    vec2 ndc = vec2(2.0 * (float(pix.x) + 0.5) / float(P.image.size.x) - 1.0,
                    1.0 - 2.0 * (float(pix.y) + 0.5) / float(P.image.size.y));
    vec3 ro_w, rd_w;
    if (P.camera.orthographic != 0) {
        ro_w = P.camera.eye + ndc.x * P.camera.right + ndc.y * P.camera.up;
        rd_w = P.camera.forward;
    } else {
        ro_w = P.camera.eye;
        rd_w = normalize(P.camera.forward + ndc.x * P.camera.right + ndc.y * P.camera.up);
    }
    vec3 v = -rd_w;
    // The ray in index space, with a unit-length direction there: t counts voxels.
    vec3 ro = (ro_w - V.origin) / V.spacing;
    vec3 rd = normalize(rd_w / V.spacing);
    // SEGMENT: V is the brick's image (samples at ro); the ray's interval, clipping and t grid
    // come from the whole volume's index space (rg), the same numbers in every brick.
    vec3 rg = SEGMENT ? (ro_w - P.segment.origin) / V.spacing : ro;
    // The brick's samples ro + t rd are the whole volume's rg + t rd less an integer offset: rg -
    // offset is exact, so a sample's position differs from the one-image render's only by the
    // rounding of one sum (of a smaller number).
    if (SEGMENT) ro = rg - P.segment.offset;
    vec2 tb = intersect_box(rg, rd, vec3(0.0), SEGMENT ? P.segment.dims - 1.0 : vec3(V.dims - 1));
    tb.x = max(tb.x, 0.0);
    // Clipping planes and the crop box cut the interval analytically (clip.glsl): what they
    // remove is never sampled. span1 is empty but for an inverted crop.
    int entry = -1;
    if (CLIP_COUNT > 0) tb = clip_to_planes(C, rg, rd, tb, entry);
    vec2 span0, span1;
    crop_intervals(C, rg, rd, tb, span0, span1);
    // The prefix a chained segment continues: rgba, then the state (iso hits per span, or a
    // projection's u_acc, n_ray, t_best, sum).
    vec4 prefix = vec4(0.0);
    vec4 state = vec4(0.0, 0.0, 0.0, 0.0);
    if (SEGMENT) {
        seg_t = segment_interval(rg, rd, P.segment.lo, P.segment.hi);
        if (!RENDER_COMPOSITES(RENDER_MODE)) state.x = RENDER_MODE == RENDER_MINIP ? 3.0e38 : (RENDER_MODE == RENDER_MIP ? -3.0e38 : 0.0);
        if (P.segment.use_prefix != 0) {
            prefix = texelFetch(segment_prefix, pix, 0);
            state = texelFetch(segment_prefix, pix + ivec2(0, P.segment.rows), 0);
        }
        if (RENDER_COMPOSITES(RENDER_MODE)) {
            seg_hits[0] = floatBitsToUint(state.x);
            seg_hits[1] = floatBitsToUint(state.y);
        }
    }
    // A cap lies on the plane only where the crop keeps the ray's start.
    if (CROP != CROP_NONE && span0.x != tb.x) entry = -1;

    vec4 acc = prefix;
    bool hit_box = span0.x <= span0.y || span1.x <= span1.y;
    if (SEGMENT && !RENDER_COMPOSITES(RENDER_MODE) && state.y > 0.0)  // a projection's prefix
        acc = projection_color(ro, rd, state.x, uint(state.y), state.z);
    if (SEGMENT && seg_t.x >= seg_t.y) hit_box = false;  // nothing of this ray lies in the brick
    if (hit_box) {
        float step = M.step;
        // Sample k stands for the segment [k, k + 1) * step; without jitter it sits at the segment's
        // middle, so a path of L voxels gets L / step samples and alpha 1 - (1 - a)^L.
        float jitter = P.image.jitter != 0 ? jitter01(uvec2(pix), uint(P.image.size.x), uint(P.image.seed)) : 0.5;
        if (RENDER_COMPOSITES(RENDER_MODE)) {
            if (CLIP_COUNT > 0 && C.cap != 0 && entry >= 0 && span0.x <= span0.y
                && (!SEGMENT || (span0.x >= seg_t.x && span0.x < seg_t.y))) {
                vec4 cap = cap_face(ro, rd, span0.x, entry, v);
                acc = SEGMENT ? acc + (1.0 - acc.a) * cap : cap;
            }
            // a chained segment after the ray terminated early marches nothing
            if (span0.x <= span0.y && (!SEGMENT || acc.a < M.ert) && segment_range(span0.x + jitter * step, step, 0))
                acc = march_composite(acc, ro, rd, span0.x + jitter * step, span0.y, step, v);
            if (CROP == CROP_INVERT && span1.x <= span1.y && acc.a < M.ert && segment_range(span1.x + jitter * step, step, 1))
                acc = march_composite(acc, ro, rd, span1.x + jitter * step, span1.y, step, v);
            if (SEGMENT) state.xy = uintBitsToFloat(uvec2(seg_hits[0], seg_hits[1]));
        } else {
            float u_acc = projection_start(), t_best = 0.0, sum = 0.0;
            uint n_ray = 0u;
            if (SEGMENT) {
                u_acc = state.x;
                n_ray = uint(state.y);
                t_best = state.z;
                sum = state.w;
            }
            if (segment_range(span0.x + jitter * step, step, 0))
                march_project(ro, rd, span0.x + jitter * step, span0.y, step, u_acc, n_ray, t_best, sum);
            if (CROP == CROP_INVERT && segment_range(span1.x + jitter * step, step, 1))
                march_project(ro, rd, span1.x + jitter * step, span1.y, step, u_acc, n_ray, t_best, sum);
            acc = projection_color(ro, rd, u_acc, n_ray, t_best);
            if (SEGMENT) state = vec4(u_acc, float(n_ray), t_best, sum);
        }
    }
    if (SEGMENT) imageStore(segment_state, pix, state);
    if (ENV_LIGHTING && E.background != 0 && (!SEGMENT || P.segment.finish != 0)) {  // the environment behind the volume
        vec3 bg = textureLod(env_reflection, env_to_env * rd_w, 0.0).rgb * E.intensity;
        acc = vec4(acc.rgb + (1.0 - acc.a) * bg, 1.0);
    }
    imageStore(out_image, pix, acc);

    if (AOV) {
        float nan = uintBitsToFloat(0x7fc00000u);
        float inf = uintBitsToFloat(0x7f800000u);
        imageStore(aov_nz_image, pix, aov_done ? vec4(aov_normal, aov_depth) : vec4(nan, nan, nan, inf));
        imageStore(aov_p_image, pix, aov_done ? vec4(aov_position, 1.0) : vec4(nan, nan, nan, 0.0));
    }
    if (COUNT) {
        atomicAdd(counters[COUNTER_RAYS], hit_box ? 1u : 0u);
        atomicAdd(counters[COUNTER_SAMPLES], n_samples);
        atomicAdd(counters[COUNTER_SHADED], n_shaded);
        atomicAdd(counters[COUNTER_FETCHES], n_fetch);
        atomicAdd(counters[COUNTER_SHADED_FETCHES], n_shaded_fetch);
    }
}
