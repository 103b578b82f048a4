#version 450
#extension GL_GOOGLE_include_directive : require
// The volumetric path tracer (--mode pathtrace): multiple scattering in the medium the transfer
// function describes. Each invocation adds one sample of its pixel's radiance to out_image;
// workgroup z is the sample's index (the host dispatches one layer per sample with
// vkCmdDispatchBase, a barrier between them) and divides the sum by the count.
//
// The medium: extinction sigma_t = -ln(1 - a(u)) per voxel length (a: the TF's opacity, at most
// MAX_PT_OPACITY), so a voxel length lets 1 - a through, as in DVR; single-scattering albedo the
// TF colour (or PathParams.albedo). Free paths by delta tracking against the majorant
// PathParams.majorant (the largest sigma_t of the TF), or brick by brick against each skipping
// brick's own (PathParams.brick_majorants); at a collision the path scatters with
// probability = albedo (here as a weight: the throughput is multiplied by the albedo, and
// Russian roulette ends weak paths), picks a direction from the Henyey-Greenstein phase
// function, and each light is reached by next-event estimation with ratio-tracked
// transmittance. A path that leaves the volume sees the environment (or nothing).
//
// The environment as a light (ENV_LIGHTING): at every collision a direction is drawn from the
// environment's luminance (ENV_SAMPLING, envsample.glsl) and its radiance, ratio-tracked
// transmittance and phase function scored, weighted by the power heuristic against the phase
// function's density; the path then goes on in a phase-sampled direction, and where it leaves
// the volume the environment it sees is weighted by the heuristic the other way. At the last
// collision (bounce == bounces) the phase-sampled direction is not tracked on: its transmittance
// is ratio-tracked instead, so the environment, like the lights, reaches paths of up to
// bounces + 1 scattering events. Without ENV_SAMPLING the phase-sampled strategy alone, weight 1.
#include "layout.glsl"

layout(local_size_x_id = SPEC_LOCAL_SIZE_X, local_size_y_id = SPEC_LOCAL_SIZE_Y) in;

layout(std140, set = SET_MAIN, binding = BINDING_PARAMS) readonly buffer ParamsBlock { RenderParams P; };
layout(set = SET_MAIN, binding = BINDING_VOLUME) uniform sampler3D volume_tex;
layout(set = SET_MAIN, binding = BINDING_TF) uniform sampler2D tf_tex;
layout(set = SET_MAIN, binding = BINDING_OUTPUT, rgba32f) uniform image2D out_image;
layout(set = SET_MAIN, binding = BINDING_ENV_REFLECTION) uniform samplerCube env_reflection;

layout(constant_id = SPEC_ENV_LIGHTING) const bool ENV_LIGHTING = false;

// PathParams.brick_majorants: the majorant of each BRICK_SIZE^3 brick (x fastest, MarchParams.bricks
// counts), the TF's largest extinction over the brick's value range (vkvol/majorants.py).
layout(std430, set = SET_MAIN, binding = BINDING_BRICKS) readonly buffer MajorantBlock { float brick_majorant[]; };

#include "raybox.glsl"
#include "hash.glsl"
#include "sampling.glsl"
#include "transfer.glsl"
#include "shading.glsl"
#include "scattering.glsl"
#include "envsample.glsl"

VolumeParams V;
LightingParams S;
PathParams T;
EnvSampleParams ES;
mat3 env_to_env;

// A random stream per pixel and sample: a PCG state stepped by each draw.
uint rng_state;

float rand01()
{
    rng_state = rng_state * 747796405u + 2891336453u;
    uint word = ((rng_state >> ((rng_state >> 28u) + 4u)) ^ rng_state) * 277803737u;
    return float(((word >> 22u) ^ word) >> 8u) * (1.0 / 16777216.0);
}

// sigma_t and the albedo at index point p.
float extinction(vec3 p, out vec3 albedo)
{
    vec4 c = classify(tf_tex, exact_value_at(volume_tex, V, p));
    albedo = T.tf_albedo != 0 ? c.rgb : T.albedo;
    return -log(1.0 - min(c.a, T.max_opacity));
}

float extinction_at(vec3 p)
{
    return -log(1.0 - min(classify(tf_tex, exact_value_at(volume_tex, V, p)).a, T.max_opacity));
}

// A walk through the brick grid along a ray (a 3D DDA): the brick b it is in, and the ray
// distances at which it crosses the next brick plane on each axis.
ivec3 brick_grid;
struct BrickStep {
    ivec3 b;
    ivec3 dir;     // +-1 per axis
    vec3 next;     // t of the next plane crossing per axis (huge where d = 0)
    vec3 delta;    // t between planes per axis
};

BrickStep brick_start(vec3 o, vec3 d)
{
    BrickStep w;
    w.b = clamp(ivec3(floor(o / float(BRICK_SIZE))), ivec3(0), brick_grid - 1);
    w.dir = ivec3(greaterThanEqual(d, vec3(0.0))) * 2 - 1;
    vec3 inv = mix(1.0 / d, vec3(1.0e30), equal(d, vec3(0.0)));
    vec3 plane = vec3(w.b + ivec3(greaterThanEqual(d, vec3(0.0)))) * float(BRICK_SIZE);
    w.next = mix((plane - o) * inv, vec3(1.0e30), equal(d, vec3(0.0)));
    w.delta = abs(inv) * float(BRICK_SIZE);
    return w;
}

float brick_end(BrickStep w)
{
    return min(min(w.next.x, w.next.y), w.next.z);
}

// Into the next brick; false when the walk leaves the grid.
bool brick_advance(inout BrickStep w)
{
    int axis = w.next.x <= w.next.y && w.next.x <= w.next.z ? 0 : (w.next.y <= w.next.z ? 1 : 2);
    w.b[axis] += w.dir[axis];
    w.next[axis] += w.delta[axis];
    return w.b[axis] >= 0 && w.b[axis] < brick_grid[axis];
}

float majorant_of(ivec3 b)
{
    return brick_majorant[(b.z * brick_grid.y + b.y) * brick_grid.x + b.x];
}

// Delta tracking brick by brick: free paths against each brick's own majorant mu. An optical
// depth tau ~ Exp(1) is drawn and spent brick by brick (mu times the length crossed) until a
// brick holds the rest: a tentative collision there, accepted with sigma_t / mu, else a new tau.
// A brick of majorant 0 is crossed at once; equal majorants on either side of a brick face
// make the same free path as one majorant over both.
float free_path_bricks(vec3 o, vec3 d, float t_max, out vec3 albedo)
{
    albedo = vec3(0.0);
    BrickStep w = brick_start(o, d);
    float t = 0.0;
    float tau = -log(1.0 - rand01());
    for (int i = 0; i < 1 << 20; ++i) {
        float end = min(brick_end(w), t_max);
        float mu = majorant_of(w.b);
        for (int j = 0; j < 1 << 20; ++j) {
            float room = mu * (end - t);
            if (tau >= room) {
                tau -= room;
                break;
            }
            t += tau / mu;
            if (rand01() * mu < extinction(o + t * d, albedo)) return t;
            tau = -log(1.0 - rand01());
        }
        t = end;
        if (end >= t_max || !brick_advance(w)) break;
    }
    return t_max + 1.0;
}

// Ratio tracking brick by brick, likewise: the transmittance from o along d over t_max voxels.
float transmittance_bricks(vec3 o, vec3 d, float t_max)
{
    BrickStep w = brick_start(o, d);
    float tr = 1.0;
    float t = 0.0;
    float tau = -log(1.0 - rand01());
    for (int i = 0; i < 1 << 20; ++i) {
        float end = min(brick_end(w), t_max);
        float mu = majorant_of(w.b);
        for (int j = 0; j < 1 << 20; ++j) {
            float room = mu * (end - t);
            if (tau >= room) {
                tau -= room;
                break;
            }
            t += tau / mu;
            tr *= 1.0 - extinction_at(o + t * d) / mu;
            if (tr < 1e-6) return 0.0;
            tau = -log(1.0 - rand01());
        }
        t = end;
        if (end >= t_max || !brick_advance(w)) break;
    }
    return tr;
}

// Delta tracking from o along unit d up to t_max (index space): the distance to the first real
// collision, or a value above t_max when the path leaves.
float free_path(vec3 o, vec3 d, float t_max, out vec3 albedo)
{
    if (T.brick_majorants != 0) return free_path_bricks(o, d, t_max, albedo);
    float t = 0.0;
    albedo = vec3(0.0);
    for (int i = 0; i < 1 << 20; ++i) {
        t -= log(1.0 - rand01()) / T.majorant;
        if (t > t_max) break;
        if (rand01() * T.majorant < extinction(o + t * d, albedo)) return t;
    }
    return t_max + 1.0;
}

// Ratio tracking: the transmittance from o along d over t_max voxels, unbiased.
float transmittance(vec3 o, vec3 d, float t_max)
{
    if (T.brick_majorants != 0) return transmittance_bricks(o, d, t_max);
    float tr = 1.0;
    float t = 0.0;
    for (int i = 0; i < 1 << 20; ++i) {
        t -= log(1.0 - rand01()) / T.majorant;
        if (t > t_max) break;
        tr *= 1.0 - extinction_at(o + t * d) / T.majorant;
        if (tr < 1e-6) return 0.0;
    }
    return tr;
}

// A direction drawn from the HG phase function about the propagation direction w (g > 0:
// forward), by inverting its CDF in cos t.
vec3 sample_hg(vec3 w, float g)
{
    float u1 = rand01(), u2 = rand01();
    float cos_t;
    if (abs(g) < 1e-3) {
        cos_t = 1.0 - 2.0 * u1;
    } else {
        float s = (1.0 - g * g) / (1.0 - g + 2.0 * g * u1);
        cos_t = (1.0 + g * g - s * s) / (2.0 * g);
    }
    float sin_t = sqrt(max(1.0 - cos_t * cos_t, 0.0));
    float phi = 2.0 * SCATTER_PI * u2;
    vec3 t1, t2;
    basis_of(w, t1, t2);
    return normalize(sin_t * cos(phi) * t1 + sin_t * sin(phi) * t2 + cos_t * w);
}

// World <-> index directions.
vec3 to_index(vec3 d_world) { return normalize(d_world / V.spacing); }
vec3 to_world(vec3 d_index) { return normalize(d_index * V.spacing); }

float box_exit(vec3 o, vec3 d)
{
    return intersect_box(o, d, vec3(0.0), vec3(V.dims - 1)).y;
}

// The environment's radiance toward world direction w (the reflection cube's full-resolution
// level, as the camera rays see it).
vec3 env_radiance(vec3 w)
{
    return textureLod(env_reflection, env_to_env * w, 0.0).rgb * P.env.intensity;
}

// The HG phase function's density (over solid angle) of scattering the propagation d into w, world.
float phase_pdf(vec3 d, vec3 w)
{
    return hg_phase4pi(T.g, dot(d, w)) / (4.0 * SCATTER_PI);
}

void main()
{
    uint row = gl_WorkGroupID.y * uint(P.image.tile_stride) % uint(P.image.tile_rows);
    ivec2 pix = ivec2(gl_GlobalInvocationID.x, row * gl_WorkGroupSize.y + gl_LocalInvocationID.y) + P.image.rect.xy;
    if (pix.x >= P.image.rect.z || pix.y >= P.image.rect.w) return;
    uint sample_index = gl_WorkGroupID.z;
    V = P.volume;
    S = P.lighting;
    T = P.path;
    if (ENV_LIGHTING) env_to_env = mat3(P.env.world_to_env);
    if (ENV_SAMPLING) ES = P.env_sample;
    brick_grid = P.march.bricks;
    rng_state = pcg_hash(uint(pix.y * P.image.size.x + pix.x) ^ pcg_hash(sample_index + pcg_hash(uint(P.image.seed))));

    // A camera ray through a random point of the pixel.
    vec2 sub = vec2(rand01(), rand01());
    vec2 ndc = vec2(2.0 * (float(pix.x) + sub.x) / float(P.image.size.x) - 1.0,
                    1.0 - 2.0 * (float(pix.y) + sub.y) / float(P.image.size.y));
    vec3 ro_w, rd_w;
    if (P.camera.orthographic != 0) {
        ro_w = P.camera.eye + ndc.x * P.camera.right + ndc.y * P.camera.up;
        rd_w = P.camera.forward;
    } else {
        ro_w = P.camera.eye;
        rd_w = normalize(P.camera.forward + ndc.x * P.camera.right + ndc.y * P.camera.up);
    }
    vec3 o = (ro_w - V.origin) / V.spacing;
    vec3 d = to_index(rd_w);
    vec2 tb = intersect_box(o, d, vec3(0.0), vec3(V.dims - 1));
    vec3 radiance = vec3(0.0);
    float hit = 0.0;  // 1 when the camera ray collided: the pixel's alpha
    vec3 throughput = vec3(1.0);
    bool inside = tb.x <= tb.y && tb.y > 0.0;
    if (inside) o += max(tb.x, 0.0) * d;
    float escape_pdf = 0.0;  // the phase density of the direction the path goes on in (0: a camera ray)
    for (int bounce = 0; inside && bounce <= T.bounces; ++bounce) {
        vec3 albedo;
        float t = free_path(o, d, box_exit(o, d), albedo);
        if (t > box_exit(o, d)) {
            inside = false;
            break;
        }
        if (bounce == 0) hit = 1.0;
        o += t * d;
        throughput *= albedo;
        vec3 wo_world = -to_world(d);  // toward where the path came from
        vec3 pw = V.origin + V.spacing * o;
        // Next-event estimation: each light, attenuated by the medium on the way.
        for (int i = 0; i < LIGHT_COUNT; ++i) {
            vec3 l, lc;
            light_at(S, i, pw, l, lc);
            vec3 li = to_index(l);
            float t_max = box_exit(o, li);
            if ((POINT_LIGHTS & (1 << i)) != 0)
                t_max = min(t_max, length((S.lights[i].position - V.origin) / V.spacing - o));
            // p(cos t) with t between the light's propagation (-l) and the way back (wo)
            float phase = hg_phase4pi(T.g, dot(-l, wo_world)) / (4.0 * SCATTER_PI);
            radiance += throughput * lc * phase * transmittance(o, li, t_max);
        }
        if (ENV_LIGHTING && ENV_SAMPLING) {
            // the environment by its own density, MIS-weighted against the phase function's
            float pdf_env;
            vec3 we = transpose(env_to_env) * env_sample(ES, vec4(rand01(), rand01(), rand01(), rand01()), pdf_env);
            if (pdf_env > 0.0) {
                float phase = phase_pdf(-wo_world, we);
                vec3 wi = to_index(we);
                radiance += throughput * env_radiance(we) * (phase / pdf_env * power_heuristic(pdf_env, phase)
                                                             * transmittance(o, wi, box_exit(o, wi)));
            }
        }
        if (bounce == T.bounces) {
            if (ENV_LIGHTING) {
                // the phase-sampled strategy's share, its transmittance ratio-tracked (no bounce left)
                vec3 w_next = sample_hg(-wo_world, T.g);
                float phase = phase_pdf(-wo_world, w_next);
                float weight = ENV_SAMPLING ? power_heuristic(phase, env_pdf(ES, env_to_env * w_next)) : 1.0;
                vec3 wi = to_index(w_next);
                radiance += throughput * env_radiance(w_next) * (weight * transmittance(o, wi, box_exit(o, wi)));
            }
            break;
        }
        // Russian roulette on weak paths, unbiased.
        float keep = clamp(max(throughput.r, max(throughput.g, throughput.b)), 0.05, 1.0);
        if (keep < 1.0) {
            if (rand01() >= keep) break;
            throughput /= keep;
        }
        vec3 w_next = sample_hg(-wo_world, T.g);
        escape_pdf = phase_pdf(-wo_world, w_next);
        d = to_index(w_next);
    }
    if (!inside && ENV_LIGHTING && (hit > 0.0 || P.env.background != 0)) {
        // the environment where the path left (index direction back to world)
        vec3 w = to_world(d);
        float weight = ENV_SAMPLING && escape_pdf > 0.0 ? power_heuristic(escape_pdf, env_pdf(ES, env_to_env * w)) : 1.0;
        radiance += throughput * env_radiance(w) * weight;
    }
    if (!inside && ENV_LIGHTING && hit == 0.0 && P.env.background != 0) hit = 1.0;
    imageStore(out_image, pix, imageLoad(out_image, pix) + vec4(radiance, hit));
}
