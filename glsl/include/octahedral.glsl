#ifndef VKVOL_OCTAHEDRAL_GLSL
#define VKVOL_OCTAHEDRAL_GLSL

// The `encoded` gradient mode's direction index (VTK's encoded normals, on an octahedral grid
// instead of VTK's): a unit vector n maps to e in [0, 1]^2 (Cigolle et al. 2014, "A survey of
// efficient representations for independent unit vectors"), each coordinate rounded to 8 bits,
// index = ex + 256 ey. The corner index 65535 is a unit vector too (0, 0, -1), so it is taken
// for "no gradient"; (0, 0, -1) itself is stored as index 0, the same direction.

const uint ENCODED_ZERO = 65535u;

uint octahedral_index(vec3 n)
{
    vec2 p = n.xy / (abs(n.x) + abs(n.y) + abs(n.z));
    if (n.z < 0.0)
        p = (1.0 - abs(p.yx)) * vec2(p.x >= 0.0 ? 1.0 : -1.0, p.y >= 0.0 ? 1.0 : -1.0);
    uvec2 q = uvec2(round(clamp(p * 0.5 + 0.5, 0.0, 1.0) * 255.0));
    uint k = q.x + 256u * q.y;
    return k == ENCODED_ZERO ? 0u : k;
}

// The unit vector of index k (vec3(0) for ENCODED_ZERO).
vec3 octahedral_direction(uint k)
{
    if (k == ENCODED_ZERO) return vec3(0.0);
    vec2 f = vec2(float(k & 255u), float(k >> 8u)) / 255.0 * 2.0 - 1.0;
    vec3 v = vec3(f, 1.0 - abs(f.x) - abs(f.y));
    float t = max(-v.z, 0.0);
    v.xy += vec2(v.x >= 0.0 ? -t : t, v.y >= 0.0 ? -t : t);
    return normalize(v);
}

#endif
