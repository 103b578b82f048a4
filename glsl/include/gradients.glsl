#ifndef VKVOL_GRADIENTS_GLSL
#define VKVOL_GRADIENTS_GLSL

// Expects GRADIENT_MODE, GRADIENT_OF and what sampling.glsl and transfer.glsl expect.
#include "sampling.glsl"
#include "transfer.glsl"
//
// Every estimator has the same signature: p is the sample in index space, s the sample's own
// fetch (s.w = u; s.xyz = stored gradient in the precomputed modes). The result is the gradient
// of the field along the world axes, in field units per min-spacing world length ("per voxel"
// for isotropic data), pointing toward larger values. Differences are taken h voxels apart in
// index space and divided by the voxel spacing, so anisotropic volumes get correct normals.

// min spacing / spacing per axis: converts index-space differences to world-axis derivatives.
vec3 axis_scale()
{
    return frame_axis_scale;
}

// The differentiated field: the windowed value, or (VTK's "normal from opacity") its opacity.
float field_of(float u)
{
    return GRADIENT_OF == GRADIENT_OF_OPACITY ? classify(u).a : u;
}

float field_at(vec3 p)
{
    return field_of(value_at(p));
}

// g_i = (f(p + h e_i) - f(p - h e_i)) / 2h
vec3 gradient_central(vec3 p, vec4 s)
{
    float h = G.h;
    vec3 g = vec3(field_at(p + vec3(h, 0, 0)) - field_at(p - vec3(h, 0, 0)),
                  field_at(p + vec3(0, h, 0)) - field_at(p - vec3(0, h, 0)),
                  field_at(p + vec3(0, 0, h)) - field_at(p - vec3(0, 0, h)));
    return g / (2.0 * h) * axis_scale();
}

// g_i = (f(p + h e_i) - f(p)) / h, reusing the sample's own f(p)
vec3 gradient_forward(vec3 p, vec4 s)
{
    float h = G.h;
    float f0 = field_of(s.w);
    vec3 g = vec3(field_at(p + vec3(h, 0, 0)), field_at(p + vec3(0, h, 0)),
                  field_at(p + vec3(0, 0, h))) - f0;
    return g / h * axis_scale();
}

// g_i = (f(p) - f(p - h e_i)) / h, reusing the sample's own f(p)
vec3 gradient_backward(vec3 p, vec4 s)
{
    float h = G.h;
    float f0 = field_of(s.w);
    vec3 g = f0 - vec3(field_at(p - vec3(h, 0, 0)), field_at(p - vec3(0, h, 0)),
                       field_at(p - vec3(0, 0, h)));
    return g / h * axis_scale();
}

// g_i = (-f(p + 2h e_i) + 8 f(p + h e_i) - 8 f(p - h e_i) + f(p - 2h e_i)) / 12h
vec3 gradient_central4(vec3 p, vec4 s)
{
    float h = G.h;
    vec3 g;
    for (int i = 0; i < 3; ++i) {
        vec3 e = vec3(0.0);
        e[i] = h;
        g[i] = -field_at(p + 2.0 * e) + 8.0 * field_at(p + e) - 8.0 * field_at(p - e) + field_at(p - 2.0 * e);
    }
    return g / (12.0 * h) * axis_scale();
}

// RGBA8: rgb = (g / |g| + 1) / 2, filtered; the unit length is lost in the packing.
// RGBA16F: rgb = g in stored-alpha units; G.stored_to_u converts to u.
vec3 gradient_precomputed(vec3 p, vec4 s)
{
    if (GRADIENT_MODE == GRADIENT_PRECOMPUTED16)
        return s.xyz * G.stored_to_u;
    return s.xyz * 2.0 - 1.0;
}

vec3 estimate_gradient(vec3 p, vec4 s)
{
    if (GRADIENT_MODE == GRADIENT_FORWARD) return gradient_forward(p, s);
    if (GRADIENT_MODE == GRADIENT_BACKWARD) return gradient_backward(p, s);
    if (GRADIENT_MODE == GRADIENT_CENTRAL4) return gradient_central4(p, s);
    if (GRADIENT_MODE == GRADIENT_PRECOMPUTED || GRADIENT_MODE == GRADIENT_PRECOMPUTED16)
        return gradient_precomputed(p, s);
    return gradient_central(p, s);
}

bool directional_mode()
{
    return GRADIENT_IS_DIRECTIONAL(GRADIENT_MODE);
}

// <g, l> for a world unit direction l, in the units of the estimators above, without a gradient:
// forward (f(p + h l) - f(p)) / h, backward (f(p) - f(p - h l)) / h,
// central (f(p + h l) - f(p - h l)) / 2h; h l is converted from world to index space.
float gradient_directional(vec3 p, vec4 s, vec3 l)
{
    float h = G.h;
    vec3 d = h * l * axis_scale();
    if (GRADIENT_MODE == GRADIENT_DIRECTIONAL_BACKWARD)
        return (field_of(s.w) - field_at(p - d)) / h;
    if (GRADIENT_MODE == GRADIENT_DIRECTIONAL_CENTRAL)
        return (field_at(p + d) - field_at(p - d)) / (2.0 * h);
    return (field_at(p + d) - field_of(s.w)) / h;
}

#endif
