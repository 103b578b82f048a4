#version 450
#extension GL_GOOGLE_include_directive : require
// Gradient oracle entry point: evaluates the selected gradient estimator (the very functions
// raycast.comp uses) at given index-space points, so tests and the benchmark can measure
// estimator error against analytic gradients without going through rays. Directional modes
// report their derivatives along the three world axes.
#include "layout.glsl"

layout(local_size_x = 64) in;

layout(constant_id = SPEC_GRADIENT_MODE) const int GRADIENT_MODE = GRADIENT_CENTRAL;
layout(constant_id = SPEC_GRADIENT_OF) const int GRADIENT_OF = GRADIENT_OF_VALUE;

layout(std140, set = SET_MAIN, binding = BINDING_GO_PARAMS) readonly buffer ParamsBlock { OracleParams P; };
layout(set = SET_MAIN, binding = BINDING_GO_VOLUME) uniform sampler3D volume_tex;
layout(set = SET_MAIN, binding = BINDING_GO_GRADIENT) uniform sampler3D gradient_tex;
layout(set = SET_MAIN, binding = BINDING_GO_TF) uniform sampler2D tf_tex;
layout(std430, set = SET_MAIN, binding = BINDING_GO_POINTS) readonly buffer PointBlock { vec4 points[]; };
layout(std430, set = SET_MAIN, binding = BINDING_GO_RESULTS) writeonly buffer ResultBlock { vec4 results[]; };

uint n_fetch = 0u;

#include "gradients.glsl"

void main()
{
    uint i = gl_GlobalInvocationID.x;
    if (i >= uint(P.count)) return;
    load_frame(P.volume, P.gradient);
    vec3 p = points[i].xyz;
    vec4 s = fetch_sample(p);
    vec3 g;
    if (directional_mode()) {
        g = vec3(gradient_directional(p, s, vec3(1, 0, 0)), gradient_directional(p, s, vec3(0, 1, 0)),
                 gradient_directional(p, s, vec3(0, 0, 1)));
    } else {
        g = estimate_gradient(p, s);
    }
    results[i] = vec4(g, s.w);
}
