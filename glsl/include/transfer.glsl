#ifndef VKVOL_TRANSFER_GLSL
#define VKVOL_TRANSFER_GLSL

// The transfer-function texture tf (TF_WIDTH x TF_ROWS): row 0 the RGBA transfer function
// sampled at u = i / (TF_WIDTH - 1), row 1 the gradient-opacity curve in r.

#include "layout.glsl"

// The piecewise-linear table at u: two texel fetches and a mix. (A bilinear texture() lookup
// gives the same values but fetches four texels, and a GPU may round its weights to 8 bits.)
vec4 classify(sampler2D tf, float u)
{
    float x = clamp(u, 0.0, 1.0) * float(TF_WIDTH - 1);
    int i = clamp(int(x), 0, TF_WIDTH - 2);  // clamped again: int(NaN) is undefined
    return mix(texelFetch(tf, ivec2(i, 0), 0), texelFetch(tf, ivec2(i + 1, 0), 0), x - float(i));
}

// g(|grad|) with |grad| in [0, opacity_max] (GradientParams.opacity_max) mapped across the row.
float gradient_opacity(sampler2D tf, float opacity_max, float magnitude)
{
    float x = (clamp(magnitude / opacity_max, 0.0, 1.0) * float(TF_WIDTH - 1) + 0.5) / float(TF_WIDTH);
    return texture(tf, vec2(x, 1.5 / float(TF_ROWS))).r;
}

#endif
