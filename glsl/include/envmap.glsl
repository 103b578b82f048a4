#ifndef VKVOL_ENVMAP_GLSL
#define VKVOL_ENVMAP_GLSL

// Expects samplerCube env_irradiance, env_reflection, shading.glsl and P; load_env() called at
// the top of main().
//
// Environment lighting with the same material as the lights:
//   kd Md E(n) / pi + ks Ms L(r),  r = reflect(-v, n)
// E is the irradiance map (integral of L(w) max(<n,w>,0) dw, so a constant L gives pi L); the
// division by pi makes kd mean the same as for a directional light of intensity 1. L(r) is the
// reflection map at mip level P.env.y (--env-blur). GLSL's reflect() takes the incident
// direction, pointing at the surface: -v, not v. With P.env.w = 1 the terms are added as
// emission instead (the classic fragment program): E / pi and L(r) without Md.
const float PI = 3.14159265358979;

// Private copies, as frame.glsl's.
mat3 env_to_env;  // P.world_to_env
vec4 env_params;  // P.env: intensity, reflection mip level, mip count, emission mode

void load_env()
{
    env_to_env = mat3(P.world_to_env);
    env_params = P.env;
}

vec3 env_light(vec3 base, vec3 n, vec3 v)
{
    vec3 e = texture(env_irradiance, env_to_env * n).rgb / PI;
    vec3 r = textureLod(env_reflection, env_to_env * reflect(-v, n), env_params.y).rgb;
    vec3 diffuse_color = env_params.w > 0.5 ? vec3(1.0) : base;
    return env_params.x * (S.shading.y * diffuse_color * e + S.shading.z * S.specular * r);
}

#endif
