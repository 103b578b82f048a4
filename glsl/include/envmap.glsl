#ifndef VKVOL_ENVMAP_GLSL
#define VKVOL_ENVMAP_GLSL

// Expects samplerCube env_irradiance, env_reflection and P.
//
// Environment lighting with the same material as the lights:
//   kd Md E(n) / pi + ks Ms L(r),  r = reflect(-v, n)
// E is the irradiance map (integral of L(w) max(<n,w>,0) dw, so a constant L gives pi L); the
// division by pi makes kd mean the same as for a directional light of intensity 1. L(r) is the
// reflection map at mip level P.env.y (--env-blur). GLSL's reflect() takes the incident
// direction, pointing at the surface: -v, not v. With P.env.w = 1 the terms are added as
// emission instead (the classic fragment program): E / pi and L(r) without Md.
const float PI = 3.14159265358979;

vec3 env_light(vec3 base, vec3 n, vec3 v)
{
    mat3 to_env = mat3(P.world_to_env);
    vec3 e = texture(env_irradiance, to_env * n).rgb / PI;
    vec3 r = textureLod(env_reflection, to_env * reflect(-v, n), P.env.y).rgb;
    vec3 diffuse_color = P.env.w > 0.5 ? vec3(1.0) : base;
    return P.env.x * (P.shading.y * diffuse_color * e + P.shading.z * P.specular_color.rgb * r);
}

#endif
