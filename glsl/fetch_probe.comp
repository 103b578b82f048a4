#version 450
#extension GL_GOOGLE_include_directive : require
// Fetch-throughput probe: each invocation makes D.w trilinear fetches at scattered, dependent
// positions inside the volume (so none can be hoisted) and writes their sum, giving the raw
// cost of one filtered fetch on this device for the bench's efficiency figure.
#include "layout.glsl"

layout(local_size_x_id = SPEC_LOCAL_SIZE_X, local_size_y_id = SPEC_LOCAL_SIZE_Y) in;

layout(std140, set = SET_MAIN, binding = BINDING_PR_PARAMS) readonly buffer ParamsBlock { ProbeParams D; };
layout(set = SET_MAIN, binding = BINDING_PR_VOLUME) uniform sampler3D volume_tex;
layout(std430, set = SET_MAIN, binding = BINDING_PR_OUT) buffer OutBlock { float sums[]; };

void main()
{
    uvec2 id = gl_GlobalInvocationID.xy;
    if (id.x >= uint(D.frame.x) || id.y >= uint(D.frame.y)) return;
    // A ray-like walk: neighbouring invocations fetch neighbouring texels, as rays do.
    vec3 p = vec3((vec2(id) + 0.5) / vec2(D.frame.xy), 0.0);
    vec3 dir = vec3(0.0, 0.0, 1.0 / float(D.dims.w));
    float sum = 0.0;
    for (int k = 0; k < D.dims.w; ++k) {
        // All four channels, as the precomputed-gradient modes use them (r, 0, 0, 1 for the
        // one-channel formats).
        vec4 t = texture(volume_tex, p);
        float v = t.r;
        sum += t.r + t.g + t.b + t.a;
        p += dir + vec3(v * 1e-6);
    }
    sums[id.y * uint(D.frame.x) + id.x] = sum;
}
