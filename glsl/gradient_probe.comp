#version 450
#extension GL_GOOGLE_include_directive : require
// Gradient oracle entry point: evaluates the selected gradient estimator (the very functions
// raycast.comp uses) at given index-space points, so tests and the benchmark can measure
// estimator error against analytic gradients without going through rays. Directional modes
// report their derivatives along the three world axes.
#include "layout.glsl"

layout(local_size_x = 64) in;

// GRADIENT_MODE and GRADIENT_OF are declared by the includes (sampling, gradients).

layout(std140, set = SET_MAIN, binding = BINDING_GO_PARAMS) readonly buffer ParamsBlock { OracleParams P; };
layout(set = SET_MAIN, binding = BINDING_GO_VOLUME) uniform sampler3D volume_tex;
layout(set = SET_MAIN, binding = BINDING_GO_GRADIENT) uniform sampler3D gradient_tex;
layout(set = SET_MAIN, binding = BINDING_GO_TF) uniform sampler2D tf_tex;
layout(std430, set = SET_MAIN, binding = BINDING_GO_POINTS) readonly buffer PointBlock { vec4 points[]; };
layout(std430, set = SET_MAIN, binding = BINDING_GO_RESULTS) writeonly buffer ResultBlock { vec4 results[]; };

#include "gradients.glsl"

void main()
{
    uint i = gl_GlobalInvocationID.x;
    if (i >= uint(P.count)) return;
    VolumeParams vol = P.volume;
    GradientParams grad = P.gradient;
    vec3 p = points[i].xyz;
    vec4 s = fetch_sample(volume_tex, gradient_tex, vol, p);
    vec3 g;
    if (directional_mode()) {
        for (int k = 0; k < 3; ++k) {
            vec3 axis = vec3(0.0);
            axis[k] = 1.0;
            g[k] = gradient_directional(volume_tex, gradient_tex, tf_tex, vol, grad, p, s, axis);
        }
    } else {
        g = estimate_gradient(volume_tex, gradient_tex, tf_tex, vol, grad, p, s);
    }
    results[i] = vec4(g, s.w);
}
