#ifndef VKVOL_SCATTERING_GLSL
#define VKVOL_SCATTERING_GLSL

// Single scattering and local ambient occlusion.
//
// - Henyey-Greenstein phase function p(cos t; g) = (1 - g^2) / (4 pi (1 + g^2 - 2 g cos t)^1.5),
//   t the angle between the light's propagation (-l) and the way to the eye (v), so g > 0
//   scatters forward (bright looking toward the light). A scattered light adds
//   kd * base * colour * T * 4 pi p: the 4 pi makes g = 0 (isotropic) a plain kd * base * colour.
// - VTK's VolumetricScatteringBlending b in [0, 2] mixes that with the gradient-based shading
//   S by the gradient magnitude m (of u, per voxel) and the sample's opacity a:
//   c = 2 b exp(-2 b m a) for b < 1, c = 2 (1 - b) exp(-2 b m a) + 2 b - 1 for b >= 1;
//   colour = max((1 - c) S + c * scattered, 0). b = 0: surfaces only; c reaches 1 where the
//   gradient vanishes at b = 1/2, and everywhere at b = 1; beyond, c exceeds 1 (up to 3 at b = 2:
//   VTK extrapolates past pure scattering, and so does this).
// - Local ambient occlusion: the mean transmittance over AO_SAMPLES directions, marched over
//   ScatterParams.ao_radius voxels, multiplies the ambient and environment terms.
//
// Self-contained: images and parameter groups come in as arguments.

#include "layout.glsl"
#include "shadows.glsl"

layout(constant_id = SPEC_SCATTERING) const int SCATTERING = SCATTER_SURFACE;
// Directions of local ambient occlusion (0: off).
layout(constant_id = SPEC_AO_SAMPLES) const int AO_SAMPLES = 0;

const float SCATTER_PI = 3.14159265358979;
const float GOLDEN_ANGLE = 2.39996322972865;

// 4 pi p(cos t; g), g kept off +-1 where the function becomes a delta.
float hg_phase4pi(float g, float cos_t)
{
    g = clamp(g, -0.999, 0.999);
    float d = 1.0 + g * g - 2.0 * g * cos_t;
    return (1.0 - g * g) / (d * sqrt(d));
}

// VTK's blend coefficient (see the top of this file).
float scattering_coefficient(float b, float m, float a)
{
    float e = exp(-2.0 * b * m * a);
    return b < 1.0 ? 2.0 * b * e : 2.0 * (1.0 - b) * e + 2.0 * b - 1.0;
}

// Two unit vectors completing n to an orthonormal basis.
void basis_of(vec3 n, out vec3 t1, out vec3 t2)
{
    vec3 a = abs(n.x) < 0.9 ? vec3(1.0, 0.0, 0.0) : vec3(0.0, 1.0, 0.0);
    t1 = normalize(cross(n, a));
    t2 = cross(n, t1);
}

// The mean transmittance from index point p over AO_SAMPLES world directions: cosine-weighted
// over the hemisphere around the world normal n (a Fibonacci spiral), or spread over the whole
// sphere without a normal. Each is a shadow ray from bias out to bias + ao_radius voxels.
float ambient_occlusion(sampler3D volume_tex, sampler2D tf, VolumeParams vol, IsoParams iso, int iso_count,
                        bool tf_opacity, ScatterParams sc, float bias, vec3 p, vec3 n, bool hemisphere)
{
    vec3 t1, t2;
    basis_of(n, t1, t2);
    float sum = 0.0;
    for (int k = 0; k < AO_SAMPLES; ++k) {
        float f = (float(k) + 0.5) / float(AO_SAMPLES);
        float z = hemisphere ? sqrt(1.0 - f) : 1.0 - 2.0 * f;
        float r = sqrt(max(1.0 - z * z, 0.0));
        float phi = float(k) * GOLDEN_ANGLE;
        vec3 d = normalize((r * cos(phi) * t1 + r * sin(phi) * t2 + z * n) / vol.spacing);  // index space
        sum += shadow_ray(volume_tex, tf, vol, iso, iso_count, tf_opacity, sc.ao_step, bias, p, d, bias + sc.ao_radius);
    }
    return sum / float(AO_SAMPLES);
}

#endif
