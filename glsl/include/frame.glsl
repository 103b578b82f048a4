#ifndef VKVOL_FRAME_GLSL
#define VKVOL_FRAME_GLSL

// Expects RenderParams P.
//
// Private copies of the RenderParams fields that per-sample code reads (sampling, the event
// test, the brick table, the gradient estimators), made once per invocation by load_frame()
// at the top of main(). On lavapipe this measured 15-35 % faster for DVR and for marches
// without empty-space skipping than reading P inside the loops (and up to 30 % slower for iso
// surfaces of the analytic phantoms with skipping): docs/performance.md, change 10.
struct Frame {
    vec3 tex_scale;    // P.inv_dims: texture coordinate = (index + 0.5) * tex_scale
    vec4 value_map;    // P.value_map: texel -> u
    float h;           // P.gradient.x: difference step in voxels
    vec3 axis_scale;   // min spacing / spacing per axis
    float stored_to_u; // P.march.z: RGBA16F stored gradient -> u gradient
    vec4 event_lo;     // P.event_lo, P.event_hi: the u intervals that may be visible
    vec4 event_hi;
    ivec3 bricks;      // P.bricks.xyz: brick-grid counts
};
Frame F;

void load_frame()
{
    F.tex_scale = P.inv_dims.xyz;
    F.value_map = P.value_map;
    F.h = P.gradient.x;
    F.axis_scale = vec3(P.spacing.w) / P.spacing.xyz;
    F.stored_to_u = P.march.z;
    F.event_lo = P.event_lo;
    F.event_hi = P.event_hi;
    F.bricks = P.bricks.xyz;
}

#endif
