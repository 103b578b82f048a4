#ifndef VKVOL_TRANSFER_GLSL
#define VKVOL_TRANSFER_GLSL

// Expects sampler2D tf_tex: TF_WIDTH x TF_ROWS, row 0 the RGBA transfer function sampled at
// u = i / (TF_WIDTH - 1), row 1 the gradient-opacity curve in r. Linear filtering between
// texel centres makes the lookup exactly the piecewise-linear table.

vec4 classify(float u)
{
    float x = (clamp(u, 0.0, 1.0) * float(TF_WIDTH - 1) + 0.5) / float(TF_WIDTH);
    return texture(tf_tex, vec2(x, 0.5 / float(TF_ROWS)));
}

// g(|grad|) with |grad| in [0, P.gradient.w] mapped across the row.
float gradient_opacity(float magnitude)
{
    float x = (clamp(magnitude / P.gradient.w, 0.0, 1.0) * float(TF_WIDTH - 1) + 0.5) / float(TF_WIDTH);
    return texture(tf_tex, vec2(x, 1.5 / float(TF_ROWS))).r;
}

// Opacity of one voxel length corrected for a segment of `len` voxels.
float correct_opacity(float a, float len)
{
    return 1.0 - pow(max(1.0 - a, 0.0), len);
}

#endif
