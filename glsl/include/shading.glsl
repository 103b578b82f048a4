#ifndef VKVOL_SHADING_GLSL
#define VKVOL_SHADING_GLSL

// Blinn/Phong: I = ka Ma Ia + sum_lights (kd Md Id max(<l,n>, 0) + ks Ms Is spec), with
// spec = max(<h,n>, 0)^s (Blinn, h = (v + l) / |v + l|) or max(<r,v>, 0)^s (Phong,
// r = 2 <l,n> n - l). Ma = Md = the transfer-function colour. The specular term is dropped where
// <l,n> <= 0 so a light behind a surface leaves no highlight on it. l points from the sample
// toward the light, v toward the eye, n is the unit normal -g/|g| (out of larger values).
//
// Self-contained: the material and lights come in as a LightingParams (the caller's private
// copy: read from the storage buffer at every shaded sample they cost lavapipe more than the
// lighting arithmetic); the variants are the specialization constants declared here.

#include "layout.glsl"
#include "gradients.glsl"

layout(constant_id = SPEC_SPECULAR_MODEL) const int SPECULAR_MODEL = SPECULAR_BLINN;
layout(constant_id = SPEC_SPECULAR_POWER) const int SPECULAR_POWER = 0;
// The number of Blinn/Phong lights (0: none) and which of them are point lights (bit i).
layout(constant_id = SPEC_LIGHT_COUNT) const int LIGHT_COUNT = 1;
layout(constant_id = SPEC_POINT_LIGHTS) const int POINT_LIGHTS = 0;
const bool LIGHTING = LIGHT_COUNT > 0;

// Unit vector toward light i and its colour (attenuated for point lights) at world point pw.
// Which lights are points is a specialization constant (bit i of POINT_LIGHTS), so a light
// loop unrolled over LIGHT_COUNT has no branch on the kind.
void light_at(LightingParams lit, int i, vec3 pw, out vec3 l, out vec3 color)
{
    color = lit.lights[i].color;
    if ((POINT_LIGHTS & (1 << i)) != 0) {
        vec3 d = lit.lights[i].position - pw;
        float dist = length(d);
        l = d / max(dist, 1e-20);
        vec3 att = lit.lights[i].attenuation;
        color /= att.x + att.y * dist + att.z * dist * dist;
    } else {
        l = lit.lights[i].position;
    }
}

// max(x, 0)^shininess. An integer shininess (SPECULAR_POWER > 0, a specialization constant)
// is raised by repeated squaring, which the compiler unrolls: on lavapipe pow() is an exp2/log2
// pair that cost about a tenth of a shaded frame.
float specular_power(float shininess, float x)
{
    x = max(x, 0.0);
    if (SPECULAR_POWER == 0) return pow(x, shininess);
    float r = 1.0;
    for (int e = SPECULAR_POWER; e > 0; e >>= 1) {
        if ((e & 1) != 0) r *= x;
        x *= x;
    }
    return r;
}

// Light i's diffuse and specular terms at a unit normal n (already turned toward the viewer when
// lighting is two-sided), for l and lc from light_at; zero where the light is behind the surface.
vec3 light_term(LightingParams lit, vec3 base, vec3 n, vec3 l, vec3 lc, vec3 v)
{
    float ndl = dot(n, l);
    if (ndl <= 0.0) return vec3(0.0);
    float spec = SPECULAR_MODEL == SPECULAR_PHONG ? specular_power(lit.shininess, dot(2.0 * ndl * n - l, v))
                                                  : specular_power(lit.shininess, dot(normalize(v + l), n));
    return lc * (lit.kd * base * ndl + lit.ks * lit.specular_color * spec);
}

vec3 shade_normal(LightingParams lit, vec3 base, vec3 n, vec3 pw, vec3 v)
{
    vec3 color = lit.ka * base * lit.ambient;
    for (int i = 0; i < LIGHT_COUNT; ++i) {
        vec3 l, lc;
        light_at(lit, i, pw, l, lc);
        color += light_term(lit, base, n, l, lc, v);
    }
    return color;
}

// Directional-derivative shading: <n, x> ~ -<g, x> / scale with the per-volume gradient scale
// grad.directional_scale, so the dot products grow with |grad f| (no normalization). Two-sided
// lighting takes |<g, x>|.
float directional_dot(sampler3D vol_tex, sampler3D grad_tex, sampler2D tf, VolumeParams vol, GradientParams grad,
                      LightingParams lit, vec3 p, vec4 s, vec3 x)
{
    float d = -gradient_directional(vol_tex, grad_tex, tf, vol, grad, p, s, x) / grad.directional_scale;
    return lit.two_sided != 0 ? abs(d) : d;
}

// Light i's terms for the directional modes; ndv = directional_dot(.., v) (Phong only).
vec3 directional_light_term(sampler3D vol_tex, sampler3D grad_tex, sampler2D tf, VolumeParams vol, GradientParams grad,
                            LightingParams lit, vec3 base, vec3 p, vec4 s, vec3 v, float ndv, vec3 l, vec3 lc)
{
    float ndl = directional_dot(vol_tex, grad_tex, tf, vol, grad, lit, p, s, l);
    if (ndl <= 0.0) return vec3(0.0);
    float spec = SPECULAR_MODEL == SPECULAR_PHONG
        ? specular_power(lit.shininess, 2.0 * ndl * ndv - dot(l, v))
        : specular_power(lit.shininess, directional_dot(vol_tex, grad_tex, tf, vol, grad, lit, p, s, normalize(v + l)));
    return lc * (lit.kd * base * min(ndl, 1.0) + lit.ks * lit.specular_color * spec);
}

float directional_ndv(sampler3D vol_tex, sampler3D grad_tex, sampler2D tf, VolumeParams vol, GradientParams grad,
                      LightingParams lit, vec3 p, vec4 s, vec3 v)
{
    return SPECULAR_MODEL == SPECULAR_PHONG ? directional_dot(vol_tex, grad_tex, tf, vol, grad, lit, p, s, v) : 0.0;
}

vec3 shade_directional(sampler3D vol_tex, sampler3D grad_tex, sampler2D tf, VolumeParams vol, GradientParams grad,
                       LightingParams lit, vec3 base, vec3 p, vec4 s, vec3 pw, vec3 v)
{
    vec3 color = lit.ka * base * lit.ambient;
    float ndv = directional_ndv(vol_tex, grad_tex, tf, vol, grad, lit, p, s, v);
    for (int i = 0; i < LIGHT_COUNT; ++i) {
        vec3 l, lc;
        light_at(lit, i, pw, l, lc);
        color += directional_light_term(vol_tex, grad_tex, tf, vol, grad, lit, base, p, s, v, ndv, l, lc);
    }
    return color;
}

#endif
