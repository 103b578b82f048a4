#ifndef VKVOL_GRADIENTS_GLSL
#define VKVOL_GRADIENTS_GLSL

// The gradient estimators. Self-contained, as Inviwo's gradients.glsl: every estimator has the
// same signature and takes what it reads as arguments: the value image vol_tex, the precomputed
// gradient image grad_tex (read by the precomputed modes only), the TF image tf (read when the
// gradient is of the opacity), the volume's and the gradient's parameter groups, the sample p
// in index space and the sample's own fetch s (s.w = u; s.xyz = stored gradient in the
// precomputed modes). The result is the gradient of the field along the world axes, in field
// units per min-spacing world length ("per voxel" for isotropic data), pointing toward larger
// values. Differences are taken h voxels apart in index space and divided by the voxel
// spacing, so anisotropic volumes get correct normals.

#include "layout.glsl"
#include "modes.glsl"
#include "sampling.glsl"
#include "transfer.glsl"
#include "octahedral.glsl"

layout(constant_id = SPEC_GRADIENT_OF) const int GRADIENT_OF = GRADIENT_OF_VALUE;

// min spacing / spacing per axis: converts index-space differences to world-axis derivatives.
vec3 axis_scale(VolumeParams vol)
{
    return vec3(vol.min_spacing) / vol.spacing;
}

// The differentiated field: the windowed value, or (VTK's "normal from opacity") its opacity.
float field_of(sampler2D tf, float u)
{
    return GRADIENT_OF == GRADIENT_OF_OPACITY ? classify(tf, u).a : u;
}

float field_at(sampler3D vol_tex, sampler3D grad_tex, sampler2D tf, VolumeParams vol, vec3 p)
{
    return field_of(tf, value_at(vol_tex, grad_tex, vol, p));
}

// g_i = (f(p + h e_i) - f(p - h e_i)) / 2h
vec3 gradient_central(sampler3D vol_tex, sampler3D grad_tex, sampler2D tf, VolumeParams vol, GradientParams grad,
                      vec3 p, vec4 s)
{
    float h = grad.h;
    vec3 g = vec3(field_at(vol_tex, grad_tex, tf, vol, p + vec3(h, 0, 0)) - field_at(vol_tex, grad_tex, tf, vol, p - vec3(h, 0, 0)),
                  field_at(vol_tex, grad_tex, tf, vol, p + vec3(0, h, 0)) - field_at(vol_tex, grad_tex, tf, vol, p - vec3(0, h, 0)),
                  field_at(vol_tex, grad_tex, tf, vol, p + vec3(0, 0, h)) - field_at(vol_tex, grad_tex, tf, vol, p - vec3(0, 0, h)));
    return g / (2.0 * h) * axis_scale(vol);
}

// g_i = (f(p + h e_i) - f(p)) / h, reusing the sample's own f(p)
vec3 gradient_forward(sampler3D vol_tex, sampler3D grad_tex, sampler2D tf, VolumeParams vol, GradientParams grad,
                      vec3 p, vec4 s)
{
    float h = grad.h;
    float f0 = field_of(tf, s.w);
    vec3 g = vec3(field_at(vol_tex, grad_tex, tf, vol, p + vec3(h, 0, 0)), field_at(vol_tex, grad_tex, tf, vol, p + vec3(0, h, 0)),
                  field_at(vol_tex, grad_tex, tf, vol, p + vec3(0, 0, h))) - f0;
    return g / h * axis_scale(vol);
}

// g_i = (f(p) - f(p - h e_i)) / h, reusing the sample's own f(p)
vec3 gradient_backward(sampler3D vol_tex, sampler3D grad_tex, sampler2D tf, VolumeParams vol, GradientParams grad,
                       vec3 p, vec4 s)
{
    float h = grad.h;
    float f0 = field_of(tf, s.w);
    vec3 g = f0 - vec3(field_at(vol_tex, grad_tex, tf, vol, p - vec3(h, 0, 0)), field_at(vol_tex, grad_tex, tf, vol, p - vec3(0, h, 0)),
                       field_at(vol_tex, grad_tex, tf, vol, p - vec3(0, 0, h)));
    return g / h * axis_scale(vol);
}

// g_i = (-f(p + 2h e_i) + 8 f(p + h e_i) - 8 f(p - h e_i) + f(p - 2h e_i)) / 12h
vec3 gradient_central4(sampler3D vol_tex, sampler3D grad_tex, sampler2D tf, VolumeParams vol, GradientParams grad,
                       vec3 p, vec4 s)
{
    float h = grad.h;
    vec3 g;
    for (int i = 0; i < 3; ++i) {
        vec3 e = vec3(0.0);
        e[i] = h;
        g[i] = -field_at(vol_tex, grad_tex, tf, vol, p + 2.0 * e) + 8.0 * field_at(vol_tex, grad_tex, tf, vol, p + e)
               - 8.0 * field_at(vol_tex, grad_tex, tf, vol, p - e) + field_at(vol_tex, grad_tex, tf, vol, p - 2.0 * e);
    }
    return g / (12.0 * h) * axis_scale(vol);
}

// RGBA8: rgb = (g / |g| + 1) / 2, filtered; the unit length is lost in the packing.
// RGBA16F: rgb = g in stored-alpha units; grad.stored_to_u converts to u.
vec3 gradient_precomputed(sampler3D vol_tex, sampler3D grad_tex, sampler2D tf, VolumeParams vol, GradientParams grad,
                          vec3 p, vec4 s)
{
    if (GRADIENT_MODE == GRADIENT_PRECOMPUTED16)
        return s.xyz * grad.stored_to_u;
    return s.xyz * 2.0 - 1.0;
}

// The exact gradient of the trilinear interpolant in the cell holding p (8 texelFetch, clamped at
// the border as clamp-to-edge sampling is): with c_ijk the cell's corner fields and f = p - floor(p),
// g_x = lerp_z(lerp_y(c_1jk - c_0jk, f.y), f.z), and the same for y and z. First order; across a
// cell face the gradient jumps (faceted normals), where central differences stay continuous.
vec3 gradient_trilinear(sampler3D vol_tex, sampler3D grad_tex, sampler2D tf, VolumeParams vol, GradientParams grad,
                        vec3 p, vec4 s)
{
    n_fetch += 8u;
    vec3 b = floor(p);
    vec3 f = p - b;
    ivec3 hi = vol.dims - 1;
    ivec3 i0 = clamp(ivec3(b), ivec3(0), hi);
    ivec3 i1 = clamp(ivec3(b) + 1, ivec3(0), hi);
    float c000 = field_of(tf, texelFetch(vol_tex, ivec3(i0.x, i0.y, i0.z), 0).r * vol.value_scale + vol.value_offset);
    float c100 = field_of(tf, texelFetch(vol_tex, ivec3(i1.x, i0.y, i0.z), 0).r * vol.value_scale + vol.value_offset);
    float c010 = field_of(tf, texelFetch(vol_tex, ivec3(i0.x, i1.y, i0.z), 0).r * vol.value_scale + vol.value_offset);
    float c110 = field_of(tf, texelFetch(vol_tex, ivec3(i1.x, i1.y, i0.z), 0).r * vol.value_scale + vol.value_offset);
    float c001 = field_of(tf, texelFetch(vol_tex, ivec3(i0.x, i0.y, i1.z), 0).r * vol.value_scale + vol.value_offset);
    float c101 = field_of(tf, texelFetch(vol_tex, ivec3(i1.x, i0.y, i1.z), 0).r * vol.value_scale + vol.value_offset);
    float c011 = field_of(tf, texelFetch(vol_tex, ivec3(i0.x, i1.y, i1.z), 0).r * vol.value_scale + vol.value_offset);
    float c111 = field_of(tf, texelFetch(vol_tex, ivec3(i1.x, i1.y, i1.z), 0).r * vol.value_scale + vol.value_offset);
    // Edge differences along each axis, then the bilinear weights of the other two.
    vec4 dx = vec4(c100 - c000, c110 - c010, c101 - c001, c111 - c011);   // (y0z0, y1z0, y0z1, y1z1)
    vec4 dy = vec4(c010 - c000, c110 - c100, c011 - c001, c111 - c101);   // (x0z0, x1z0, x0z1, x1z1)
    vec4 dz = vec4(c001 - c000, c101 - c100, c011 - c010, c111 - c110);   // (x0y0, x1y0, x0y1, x1y1)
    vec2 gx = mix(dx.xz, dx.yw, f.y);
    vec2 gy = mix(dy.xz, dy.yw, f.x);
    vec2 gz = mix(dz.xz, dz.yw, f.x);
    vec3 g = vec3(mix(gx.x, gx.y, f.z), mix(gy.x, gy.y, f.z), mix(gz.x, gz.y, f.y));
    // A clamped axis (p beyond the outer voxel centres) has equal corners: zero, as clamp-to-edge.
    return g * axis_scale(vol);
}

// The stored direction of the nearest voxel (index from glsl/include/octahedral.glsl in the R16
// image bound as grad_tex): one unfiltered fetch, a unit vector (the magnitude is not stored).
vec3 gradient_encoded(sampler3D vol_tex, sampler3D grad_tex, sampler2D tf, VolumeParams vol, GradientParams grad,
                      vec3 p, vec4 s)
{
    n_fetch += 1u;
    ivec3 i = clamp(ivec3(floor(p + 0.5)), ivec3(0), vol.dims - 1);
    return octahedral_direction(uint(texelFetch(grad_tex, i, 0).r * 65535.0 + 0.5));
}

vec3 estimate_gradient(sampler3D vol_tex, sampler3D grad_tex, sampler2D tf, VolumeParams vol, GradientParams grad,
                       vec3 p, vec4 s)
{
    if (GRADIENT_MODE == GRADIENT_FORWARD) return gradient_forward(vol_tex, grad_tex, tf, vol, grad, p, s);
    if (GRADIENT_MODE == GRADIENT_BACKWARD) return gradient_backward(vol_tex, grad_tex, tf, vol, grad, p, s);
    if (GRADIENT_MODE == GRADIENT_CENTRAL4) return gradient_central4(vol_tex, grad_tex, tf, vol, grad, p, s);
    if (GRADIENT_MODE == GRADIENT_TRILINEAR) return gradient_trilinear(vol_tex, grad_tex, tf, vol, grad, p, s);
    if (GRADIENT_MODE == GRADIENT_ENCODED) return gradient_encoded(vol_tex, grad_tex, tf, vol, grad, p, s);
    if (GRADIENT_IS_PRECOMPUTED(GRADIENT_MODE)) return gradient_precomputed(vol_tex, grad_tex, tf, vol, grad, p, s);
    return gradient_central(vol_tex, grad_tex, tf, vol, grad, p, s);
}

bool directional_mode()
{
    return GRADIENT_IS_DIRECTIONAL(GRADIENT_MODE);
}

// <g, l> for a world unit direction l, in the units of the estimators above, without a gradient:
// forward (f(p + h l) - f(p)) / h, backward (f(p) - f(p - h l)) / h,
// central (f(p + h l) - f(p - h l)) / 2h; h l is converted from world to index space.
float gradient_directional(sampler3D vol_tex, sampler3D grad_tex, sampler2D tf, VolumeParams vol, GradientParams grad,
                           vec3 p, vec4 s, vec3 l)
{
    float h = grad.h;
    vec3 d = h * l * axis_scale(vol);
    if (GRADIENT_MODE == GRADIENT_DIRECTIONAL_BACKWARD)
        return (field_of(tf, s.w) - field_at(vol_tex, grad_tex, tf, vol, p - d)) / h;
    if (GRADIENT_MODE == GRADIENT_DIRECTIONAL_CENTRAL)
        return (field_at(vol_tex, grad_tex, tf, vol, p + d) - field_at(vol_tex, grad_tex, tf, vol, p - d)) / (2.0 * h);
    return (field_at(vol_tex, grad_tex, tf, vol, p + d) - field_of(tf, s.w)) / h;
}

#endif
