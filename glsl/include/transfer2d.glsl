#ifndef VKVOL_TRANSFER2D_GLSL
#define VKVOL_TRANSFER2D_GLSL

// The 2D TF texture tf2d (TF2D_WIDTH x TF2D_ROWS): column i at u = i / (TF2D_WIDTH - 1), row j at
// |grad u| = j / (TF2D_ROWS - 1) * tf2d_max (GradientParams.tf2d_max; row 0: |grad u| = 0).
// Bilinear filtering between texel centres makes the lookup exactly the bilinear interpolation
// of the table; u and the magnitude are clamped to the table, so magnitudes above tf2d_max
// classify as the top row.

#include "layout.glsl"

vec4 classify2d(sampler2D tf2d, float tf2d_max, float u, float magnitude)
{
    float x = (clamp(u, 0.0, 1.0) * float(TF2D_WIDTH - 1) + 0.5) / float(TF2D_WIDTH);
    float y = (clamp(magnitude / tf2d_max, 0.0, 1.0) * float(TF2D_ROWS - 1) + 0.5) / float(TF2D_ROWS);
    return texture(tf2d, vec2(x, y));
}

#endif
