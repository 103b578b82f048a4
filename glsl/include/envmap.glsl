#ifndef VKVOL_ENVMAP_GLSL
#define VKVOL_ENVMAP_GLSL

// Expects samplerCube env_irradiance, env_reflection, RenderParams P and what shading.glsl
// expects; load_env() called at the top of main().
//
// Environment lighting with the same material as the lights:
//   kd Md E(n) / pi + ks Ms L(r),  r = reflect(-v, n)
// E is the irradiance map (integral of L(w) max(<n,w>,0) dw, so a constant L gives pi L); the
// division by pi makes kd mean the same as for a directional light of intensity 1. L(r) is the
// reflection map at mip level E.mip_level (the blur). GLSL's reflect() takes the incident
// direction, pointing at the surface: -v, not v. With E.emission = 1 the terms are added as
// emission instead (the classic fragment program): E / pi and L(r) without Md.
const float PI = 3.14159265358979;

#include "shading.glsl"

// Private copies, as frame.glsl's.
EnvParams E;      // P.env
mat3 env_to_env;  // its rotation, world -> environment

void load_env()
{
    E = P.env;
    env_to_env = mat3(E.world_to_env);
}

vec3 env_light(vec3 base, vec3 n, vec3 v)
{
    vec3 e = texture(env_irradiance, env_to_env * n).rgb / PI;
    vec3 r = textureLod(env_reflection, env_to_env * reflect(-v, n), E.mip_level).rgb;
    vec3 diffuse_color = E.emission != 0 ? vec3(1.0) : base;
    return E.intensity * (S.kd * diffuse_color * e + S.ks * S.specular_color * r);
}

#endif
