#ifndef VKVOL_SHADING_GLSL
#define VKVOL_SHADING_GLSL

// Expects SPECULAR_MODEL, SPECULAR_POWER, LIGHT_COUNT, POINT_LIGHTS, RenderParams P and what
// gradients.glsl expects; load_lights() called at the top of main().
//
// Blinn/Phong: I = ka Ma Ia + sum_lights (kd Md Id max(<l,n>, 0) + ks Ms Is spec), with
// spec = max(<h,n>, 0)^s (Blinn, h = (v + l) / |v + l|) or max(<r,v>, 0)^s (Phong,
// r = 2 <l,n> n - l). Ma = Md = the transfer-function colour. The specular term is dropped where
// <l,n> <= 0 so a light behind a surface leaves no highlight on it. l points from the sample
// toward the light, v toward the eye, n is the unit normal -g/|g| (out of larger values).

#include "gradients.glsl"

// A private copy of P.lighting, made once per invocation (as frame.glsl's): read from P at
// every shaded sample, lights and material cost lavapipe more than the lighting arithmetic.
// Only the LIGHT_COUNT lights in use are copied.
LightingParams S;

void load_lights()
{
    for (int i = 0; i < LIGHT_COUNT; ++i)
        S.lights[i] = P.lighting.lights[i];
    S.ka = P.lighting.ka;
    S.kd = P.lighting.kd;
    S.ks = P.lighting.ks;
    S.shininess = P.lighting.shininess;
    S.ambient = P.lighting.ambient;
    S.two_sided = P.lighting.two_sided;
    S.specular_color = P.lighting.specular_color;
}

// Unit vector toward light i and its colour (attenuated for point lights) at world point pw.
// Which lights are points is a specialization constant (bit i of POINT_LIGHTS), so a light
// loop unrolled over LIGHT_COUNT has no branch on the kind.
void light_at(int i, vec3 pw, out vec3 l, out vec3 color)
{
    color = S.lights[i].color;
    if ((POINT_LIGHTS & (1 << i)) != 0) {
        vec3 d = S.lights[i].position - pw;
        float dist = length(d);
        l = d / max(dist, 1e-20);
        vec3 att = S.lights[i].attenuation;
        color /= att.x + att.y * dist + att.z * dist * dist;
    } else {
        l = S.lights[i].position;
    }
}

// max(x, 0)^shininess. An integer shininess (SPECULAR_POWER > 0, a specialization constant)
// is raised by repeated squaring, which the compiler unrolls: on lavapipe pow() is an exp2/log2
// pair that cost about a tenth of a shaded frame.
float specular_power(float x)
{
    x = max(x, 0.0);
    if (SPECULAR_POWER == 0) return pow(x, S.shininess);
    float r = 1.0;
    for (int e = SPECULAR_POWER; e > 0; e >>= 1) {
        if ((e & 1) != 0) r *= x;
        x *= x;
    }
    return r;
}

// n: unit normal, already turned toward the viewer when lighting is two-sided.
vec3 shade_normal(vec3 base, vec3 n, vec3 pw, vec3 v)
{
    vec3 color = S.ka * base * S.ambient;
    for (int i = 0; i < LIGHT_COUNT; ++i) {
        vec3 l, lc;
        light_at(i, pw, l, lc);
        float ndl = dot(n, l);
        if (ndl <= 0.0) continue;
        float spec = SPECULAR_MODEL == SPECULAR_PHONG ? specular_power(dot(2.0 * ndl * n - l, v))
                                                      : specular_power(dot(normalize(v + l), n));
        color += lc * (S.kd * base * ndl + S.ks * S.specular_color * spec);
    }
    return color;
}

// Directional-derivative shading: <n, x> ~ -<g, x> / scale with the per-volume gradient scale
// G.directional_scale, so the dot products grow with |grad f| (no normalization). Two-sided lighting
// takes |<g, x>|.
float directional_dot(vec3 p, vec4 s, vec3 x)
{
    float d = -gradient_directional(p, s, x) / G.directional_scale;
    return S.two_sided != 0 ? abs(d) : d;
}

vec3 shade_directional(vec3 base, vec3 p, vec4 s, vec3 pw, vec3 v)
{
    vec3 color = S.ka * base * S.ambient;
    float ndv = SPECULAR_MODEL == SPECULAR_PHONG ? directional_dot(p, s, v) : 0.0;
    for (int i = 0; i < LIGHT_COUNT; ++i) {
        vec3 l, lc;
        light_at(i, pw, l, lc);
        float ndl = directional_dot(p, s, l);
        if (ndl <= 0.0) continue;
        float spec = SPECULAR_MODEL == SPECULAR_PHONG ? specular_power(2.0 * ndl * ndv - dot(l, v))
                                                      : specular_power(directional_dot(p, s, normalize(v + l)));
        color += lc * (S.kd * base * min(ndl, 1.0) + S.ks * S.specular_color * spec);
    }
    return color;
}

#endif
