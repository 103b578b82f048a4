#version 450
#extension GL_GOOGLE_include_directive : require
// Several volumes in one scene, intermixed per sample (docs/multivolume.md): one invocation per
// pixel. The ray is marched in world space over the union of the volumes' boxes at one world
// step; at each sample every volume whose box holds it is sampled, classified by its own TF and
// shaded at its own gradient, and the samples are mixed by their extinctions:
//   T_i = (1 - a_i)^L_i   (L_i: the step's length in volume i's voxels; raycast.comp's correction)
//   alpha = 1 - prod T_i,   rgb = sum w_i rgb_i / sum w_i,   w_i = -ln T_i (the optical depth),
// which is independent of the order the volumes are listed in, and for one volume is exactly
// raycast.comp's sample. MIP takes each volume's maximum u over its part of the ray, classifies
// it by that volume's TF, and mixes the projections by the same rule.
#include "layout.glsl"

layout(local_size_x_id = SPEC_LOCAL_SIZE_X, local_size_y_id = SPEC_LOCAL_SIZE_Y) in;

layout(constant_id = SPEC_RENDER_MODE) const int RENDER_MODE = RENDER_DVR;
// The scene's volume count (the loops over volumes unroll) and which of them are shaded (bit i).
layout(constant_id = SPEC_MV_COUNT) const int MV_COUNT = 1;
layout(constant_id = SPEC_MV_LIT) const int MV_LIT = 0;
// Empty-space skipping (DVR): a sample in an empty brick of its volume (no TF opacity of ALPHA_EPS
// anywhere its trilinear reads reach, the host's BRICKS test) is not fetched.
layout(constant_id = SPEC_MV_SKIP) const bool MV_SKIP = false;
// GRADIENT_MODE, GRADIENT_OF, SPECULAR_MODEL, SPECULAR_POWER, LIGHT_COUNT and POINT_LIGHTS are
// declared by the includes that read them.

layout(std140, set = SET_MAIN, binding = BINDING_MV_PARAMS) readonly buffer ParamsBlock { MultiVolumeParams P; };
layout(set = SET_MAIN, binding = BINDING_MV_OUTPUT, rgba32f) uniform writeonly image2D out_image;
layout(set = SET_MAIN, binding = BINDING_MV_VOLUME0) uniform sampler3D volume0;
layout(set = SET_MAIN, binding = BINDING_MV_VOLUME1) uniform sampler3D volume1;
layout(set = SET_MAIN, binding = BINDING_MV_VOLUME2) uniform sampler3D volume2;
layout(set = SET_MAIN, binding = BINDING_MV_VOLUME3) uniform sampler3D volume3;
layout(set = SET_MAIN, binding = BINDING_MV_TF0) uniform sampler2D tf0;
layout(set = SET_MAIN, binding = BINDING_MV_TF1) uniform sampler2D tf1;
layout(set = SET_MAIN, binding = BINDING_MV_TF2) uniform sampler2D tf2;
layout(set = SET_MAIN, binding = BINDING_MV_TF3) uniform sampler2D tf3;

#include "raybox.glsl"
#include "hash.glsl"
#include "sampling.glsl"
#include "transfer.glsl"
#include "gradients.glsl"
#include "shading.glsl"
// Its BRICKS buffer is this shader's MV_BRICKS (layout.py gives the two one binding); its walk
// turns an empty cube of bricks into the last sample index inside it.
#include "bricks.glsl"

// Private copies made once per invocation (reading the storage buffer inside the loops costs
// lavapipe more than the arithmetic, as in raycast.comp).
MultiVolumeItem Vol[MV_MAX_VOLUMES];
LightingParams S;  // the lights; each shaded sample puts its volume's material in first

// The loops over the volumes are written out (MV_EACH): with the index a constant in every call,
// the compiler keeps Vol, the per-volume rays and spans in registers and picks each volume's
// images statically. A loop over MV_COUNT is not unrolled once its body is large (a shaded
// sample's), and indexing them at run time cost lavapipe 2x per volume (docs/multivolume.md).
#define MV_EACH(call) { call(0); if (MV_COUNT > 1) call(1); if (MV_COUNT > 2) call(2); if (MV_COUNT > 3) call(3); }

void load_params()
{
#define LOAD_VOLUME(i) Vol[i] = P.volumes[i]
    MV_EACH(LOAD_VOLUME)
    for (int i = 0; i < LIGHT_COUNT; ++i)
        S.lights[i] = P.lighting.lights[i];
    S.ambient = P.lighting.ambient;
    S.two_sided = P.lighting.two_sided;
}

// Volume i's images. A sampler array would need descriptor indexing: the four bindings are
// picked by the volume index, a constant once the loops over MV_COUNT unroll.
vec4 sample_volume(int i, vec3 p)
{
    if (i == 0) return fetch_sample(volume0, volume0, Vol[0].volume, p);
    if (i == 1) return fetch_sample(volume1, volume1, Vol[1].volume, p);
    if (i == 2) return fetch_sample(volume2, volume2, Vol[2].volume, p);
    return fetch_sample(volume3, volume3, Vol[3].volume, p);
}

vec4 classify_volume(int i, float u)
{
    if (i == 0) return classify(tf0, u);
    if (i == 1) return classify(tf1, u);
    if (i == 2) return classify(tf2, u);
    return classify(tf3, u);
}

// The index-space gradient (spacing 1 in Vol[i].volume) of volume i at index point p.
vec3 gradient_volume(int i, vec3 p, vec4 s)
{
    if (i == 0) return estimate_gradient(volume0, volume0, tf0, Vol[0].volume, Vol[0].gradient, p, s);
    if (i == 1) return estimate_gradient(volume1, volume1, tf1, Vol[1].volume, Vol[1].gradient, p, s);
    if (i == 2) return estimate_gradient(volume2, volume2, tf2, Vol[2].volume, Vol[2].gradient, p, s);
    return estimate_gradient(volume3, volume3, tf3, Vol[3].volume, Vol[3].gradient, p, s);
}

// Blinn/Phong of volume i's sample at index point p (world point pw) with its own material;
// unlit (base) where |grad u| per its shortest voxel side is at most its gate, as raycast.comp.
vec3 shade_volume(int i, vec3 base, vec3 p, vec4 s, vec3 pw, vec3 v)
{
    if ((MV_LIT & (1 << i)) == 0 || GRADIENT_MODE == GRADIENT_NONE || !LIGHTING) return base;
    // A world gradient is the index gradient through the transpose of world -> index (a covector).
    vec3 g = transpose(mat3(Vol[i].world_to_index)) * gradient_volume(i, p, s);
    float m = length(g);
    if (!(m * Vol[i].min_spacing > Vol[i].gradient.gate)) return base;
    vec3 n = -g / m;
    if (S.two_sided != 0 && dot(n, v) < 0.0) n = -n;
    S.ka = Vol[i].ka;
    S.kd = Vol[i].kd;
    S.ks = Vol[i].ks;
    S.shininess = Vol[i].shininess;
    S.specular_color = Vol[i].specular_color;
    return shade_normal(S, base, n, pw, v);
}

// Front-to-back "over": acc is premultiplied, (rgb, a) straight.
void composite(inout vec4 acc, vec3 rgb, float a)
{
    acc.rgb += (1.0 - acc.a) * a * rgb;
    acc.a += (1.0 - acc.a) * a;
}

// The optical depth -ln T of a transmittance, finite for an opaque sample (T = 0: 69), so that
// an opaque sample outweighs any translucent one it meets without a division by infinity.
float depth_of(float T)
{
    return -log(max(T, 1e-30));
}

// Each volume's ray in its index space (not normalized: t stays the world distance) and the
// part [t_lo, t_hi] of the ray inside its box.
vec3 ro_i[MV_MAX_VOLUMES];
vec3 rd_i[MV_MAX_VOLUMES];
vec2 span_i[MV_MAX_VOLUMES];

// The current sample of each volume, fetched and classified by probe_sample: s as fetched,
// c the TF colour with the opacity (times the volume's) in a, visible when a >= ALPHA_EPS.
vec4 s_i[MV_MAX_VOLUMES];
vec4 c_i[MV_MAX_VOLUMES];
bool visible_i[MV_MAX_VOLUMES];

// Fetch and classify volume i's sample number k (at t; nothing outside its box); true when it is
// visible. With MV_SKIP, k_skip comes down to the last sample index up to which volume i is known
// to show nothing: its span's start (before it), its empty cube of bricks (inside one), or k
// itself (a sample it had to fetch); past its span it leaves k_skip as it is.
BrickWalk walk_i[MV_MAX_VOLUMES];

bool probe_sample(int i, float t, uint k, float t0, float step, inout uint k_skip)
{
    visible_i[i] = false;
    if (t > span_i[i].y) return false;
    if (t < span_i[i].x) {
        // Two samples short of the span's first (rounding may put that one a hair earlier).
        if (MV_SKIP) k_skip = min(k_skip, max(k, uint(clamp(ceil((span_i[i].x - t0) / step) - 2.0, 0.0, 4.0e9))));
        return false;
    }
    vec3 p = ro_i[i] + t * rd_i[i];
    if (MV_SKIP) {
        ivec3 b = min(ivec3(max(p, 0.0)) / BRICK_SIZE, Vol[i].bricks - 1);  // as brick_of()
        vec2 entry = bricks[Vol[i].brick_offset + (b.z * Vol[i].bricks.y + b.y) * Vol[i].bricks.x + b.x];
        if (entry.x < BRICK_OCCUPIED) {
            k_skip = min(k_skip, last_sample_in(walk_i[i], b, entry.y, k));
            return false;
        }
        k_skip = k;
    }
    s_i[i] = sample_volume(i, p);
    // Classified only inside the host's intervals of u that may be visible (a superset).
    vec4 u = vec4(s_i[i].w);
    if (!any(bvec4(uvec4(greaterThanEqual(u, Vol[i].event_lo)) & uvec4(lessThanEqual(u, Vol[i].event_hi)))))
        return false;
    vec4 c = classify_volume(i, s_i[i].w);
    c_i[i] = vec4(c.rgb, min(c.a * Vol[i].opacity, 1.0));
    visible_i[i] = c_i[i].a >= ALPHA_EPS;
    return visible_i[i];
}

// Volume i's visible sample at t, shaded and added to the step's mix: its optical depth over the
// step, w = -ln T_i = -L ln(1 - a), to w_sum, and its colour weighted by it to rgb_sum. The
// step's transmittance is exp(-w_sum): one log per sample and one exp per step, where
// pow(1 - a, L) per sample and a log of it would be three (each an exp2/log2 on lavapipe).
void add_sample(int i, float t, float L, vec3 pw, vec3 v, inout float w_sum, inout vec3 rgb_sum)
{
    if (!visible_i[i]) return;
    float w = L * depth_of(1.0 - c_i[i].a);
    rgb_sum += w * shade_volume(i, c_i[i].rgb, ro_i[i] + t * rd_i[i], s_i[i], pw, v);
    w_sum += w;
}

// Front-to-back compositing of the mixed steps, split in two nested loops as raycast.comp's
// march_composite: the inner one only fetches and classifies until some volume's sample is
// visible, the outer one shades and mixes that step. A CPU driver runs a loop body's branches for
// all SIMD lanes, taken or not, so shading inside the fetch loop was paid at nearly every step:
// one loop made a lit one-volume scene 2x raycast.comp's frame (docs/multivolume.md).
vec4 march_composite(vec3 ro_w, vec3 rd_w, float t0, float t_end, float step, vec3 v)
{
    vec4 acc = vec4(0.0);
    float L[MV_MAX_VOLUMES];  // the world step in volume i's voxels
#define STEP_LENGTH(i) L[i] = step * length(rd_i[i])
    MV_EACH(STEP_LENGTH)
#define WALK(i) if (MV_SKIP) walk_i[i] = brick_walk(ro_i[i], rd_i[i], Vol[i].bricks, t0, step, t_end)
    MV_EACH(WALK)
    // t from an integer count, not a running sum, so sample positions carry no drift.
    for (uint k = 0u; ; ++k) {
        float t;
        bool event = false;
        for (; ; ++k) {
            t = t0 + float(k) * step;
            if (t > t_end) break;
            bool visible = false;
            uint k_skip = 0xffffffffu;
#define PROBE_SAMPLE(i) visible = probe_sample(i, t, k, t0, step, k_skip) || visible
            MV_EACH(PROBE_SAMPLE)
            if (visible) {
                event = true;
                break;
            }
            // Every volume shows nothing up to sample k_skip (past every span: none is left). The
            // samples jumped over would all have been invisible, so the image is the same.
            if (MV_SKIP) {
                if (k_skip == 0xffffffffu) break;
                k = max(k, k_skip);
            }
        }
        if (!event) break;
        float w_sum = 0.0;
        vec3 rgb_sum = vec3(0.0);
        vec3 pw = ro_w + t * rd_w;
#define ADD_SAMPLE(i) add_sample(i, t, L[i], pw, v, w_sum, rgb_sum)
        MV_EACH(ADD_SAMPLE)
        if (w_sum > 0.0) composite(acc, rgb_sum / w_sum, 1.0 - exp(-w_sum));
        if (acc.a >= P.ert) break;
    }
    return acc;
}

float u_max[MV_MAX_VOLUMES];  // MIP: each volume's largest u on the ray so far

void mip_sample(int i, float t)
{
    if (t >= span_i[i].x && t <= span_i[i].y) u_max[i] = max(u_max[i], sample_volume(i, ro_i[i] + t * rd_i[i]).w);
}

// Volume i's projection, classified by its TF and added to the mix as a sample is.
void mix_projection(int i, inout float T, inout float w_sum, inout vec3 rgb_sum)
{
    if (u_max[i] == -3.0e38) return;  // no sample of volume i on this ray
    vec4 c = classify_volume(i, u_max[i]);
    float Ti = 1.0 - min(c.a * Vol[i].opacity, 1.0);
    float w = depth_of(Ti);
    rgb_sum += w * c.rgb;
    w_sum += w;
    T *= Ti;
}

vec4 march_mip(float t0, float t_end, float step)
{
#define MIP_START(i) u_max[i] = -3.0e38
    MV_EACH(MIP_START)
    for (uint k = 0u; ; ++k) {
        float t = t0 + float(k) * step;
        if (t > t_end) break;
#define MIP_SAMPLE(i) mip_sample(i, t)
        MV_EACH(MIP_SAMPLE)
    }
    float T = 1.0;
    float w_sum = 0.0;
    vec3 rgb_sum = vec3(0.0);
#define MIX_PROJECTION(i) mix_projection(i, T, w_sum, rgb_sum)
    MV_EACH(MIX_PROJECTION)
    return w_sum > 0.0 ? vec4(rgb_sum / w_sum * (1.0 - T), 1.0 - T) : vec4(0.0);
}

// Volume i's ray and its part of the ray inside its box; t0 / t_end grow to the union.
void setup_volume(int i, vec3 ro_w, vec3 rd_w, inout float t0, inout float t_end)
{
    ro_i[i] = (Vol[i].world_to_index * vec4(ro_w, 1.0)).xyz;
    rd_i[i] = mat3(Vol[i].world_to_index) * rd_w;
    vec2 tb = intersect_box(ro_i[i], rd_i[i], vec3(0.0), Vol[i].box_hi);
    tb.x = max(tb.x, 0.0);
    span_i[i] = tb;
    if (tb.x <= tb.y) {
        t0 = min(t0, tb.x);
        t_end = max(t_end, tb.y);
    }
}

void main()
{
    // The dispatch covers P.image.rect (the screen rectangle of the union of the boxes; the host
    // clears the rest), its workgroup rows permuted as in raycast.comp.
    uint row = gl_WorkGroupID.y * uint(P.image.tile_stride) % uint(P.image.tile_rows);
    ivec2 pix = ivec2(gl_GlobalInvocationID.x, row * gl_WorkGroupSize.y + gl_LocalInvocationID.y) + P.image.rect.xy;
    if (pix.x >= P.image.rect.z || pix.y >= P.image.rect.w) return;
    load_params();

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
    float t0 = 3.0e38, t_end = -3.0e38;
#define SETUP_VOLUME(i) setup_volume(i, ro_w, rd_w, t0, t_end)
    MV_EACH(SETUP_VOLUME)
    vec4 acc = vec4(0.0);
    if (t0 <= t_end) {
        float step = P.step;
        float jitter = P.image.jitter != 0 ? jitter01(uvec2(pix), uint(P.image.size.x), uint(P.image.seed)) : 0.5;
        if (RENDER_MODE == RENDER_MIP) acc = march_mip(t0 + jitter * step, t_end, step);
        else acc = march_composite(ro_w, rd_w, t0 + jitter * step, t_end, step, -rd_w);
    }
    imageStore(out_image, pix, acc);
}
