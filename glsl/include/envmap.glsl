#ifndef VKVOL_ENVMAP_GLSL
#define VKVOL_ENVMAP_GLSL

// Environment lighting with the same material as the lights:
//   kd Md E(n) / pi + ks Ms L(r),  r = reflect(-v, n)
// E is the irradiance map (integral of L(w) max(<n,w>,0) dw, so a constant L gives pi L); the
// division by pi makes kd mean the same as for a directional light of intensity 1. L(r) is the
// reflection map at mip level env.mip_level (the blur). GLSL's reflect() takes the incident
// direction, pointing at the surface: -v, not v. With env.emission = 1 the terms are added as
// emission instead (the classic fragment program): E / pi and L(r) without Md.
//
// Self-contained: the cube maps, the EnvParams, the world -> environment rotation (a mat3 the
// caller takes from env.world_to_env once) and the material come in as arguments.

#include "layout.glsl"

const float PI = 3.14159265358979;

// env_light with the irradiance scaled by `visible`, the fraction of it the volume around the
// sample lets through (environment occlusion, envsample.glsl); the reflection is not attenuated.
vec3 env_light_visible(samplerCube irradiance, samplerCube reflection, EnvParams env, mat3 to_env, LightingParams lit,
                       vec3 base, vec3 n, vec3 v, float visible)
{
    vec3 e = texture(irradiance, to_env * n).rgb / PI * visible;  // (x / PI) * 1.0: bit for bit env_light's former value
    vec3 r = textureLod(reflection, to_env * reflect(-v, n), env.mip_level).rgb;
    vec3 diffuse_color = env.emission != 0 ? vec3(1.0) : base;
    return env.intensity * (lit.kd * diffuse_color * e + lit.ks * lit.specular_color * r);
}

vec3 env_light(samplerCube irradiance, samplerCube reflection, EnvParams env, mat3 to_env, LightingParams lit,
               vec3 base, vec3 n, vec3 v)
{
    return env_light_visible(irradiance, reflection, env, to_env, lit, base, n, v, 1.0);
}

#endif
