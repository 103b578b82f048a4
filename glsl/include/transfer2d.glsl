#ifndef VKVOL_TRANSFER2D_GLSL
#define VKVOL_TRANSFER2D_GLSL

#include "frame.glsl"

// Expects sampler2D tf2d_tex and load_frame() called (G.tf2d_max). tf2d_tex is TF2D_WIDTH x TF2D_ROWS, column i at u = i / (TF2D_WIDTH - 1), row j
// at |grad u| = j / (TF2D_ROWS - 1) * G.tf2d_max (row 0: |grad u| = 0). Bilinear filtering between
// texel centres makes the lookup exactly the bilinear interpolation of the table; u and the
// magnitude are clamped to the table, so magnitudes above G.tf2d_max classify as the top row.
vec4 classify2d(float u, float magnitude)
{
    float x = (clamp(u, 0.0, 1.0) * float(TF2D_WIDTH - 1) + 0.5) / float(TF2D_WIDTH);
    float y = (clamp(magnitude / G.tf2d_max, 0.0, 1.0) * float(TF2D_ROWS - 1) + 0.5) / float(TF2D_ROWS);
    return texture(tf2d_tex, vec2(x, y));
}

#endif
