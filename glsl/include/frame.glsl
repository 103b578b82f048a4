#ifndef VKVOL_FRAME_GLSL
#define VKVOL_FRAME_GLSL

// Expects RenderParams P.
//
// Private copies of the RenderParams fields that per-sample code reads (sampling, the event
// test, the brick table, the gradient estimators, shading), made once per invocation by
// load_frame() at the top of main(). Reading a storage buffer inside the loops costs lavapipe
// more than the arithmetic around it: docs/performance.md, changes 11 and 15.
struct Frame {
    vec3 tex_scale;    // P.inv_dims: texture coordinate = (index + 0.5) * tex_scale
    vec4 value_map;    // P.value_map: texel -> u
    float h;           // P.gradient.x: difference step in voxels
    vec3 axis_scale;   // min spacing / spacing per axis
    float stored_to_u; // P.march.z: RGBA16F stored gradient -> u gradient
    vec4 event_lo;     // P.event_lo, P.event_hi: the u intervals that may be visible
    vec4 event_hi;
    ivec3 bricks;      // P.bricks.xyz: brick-grid counts
    vec3 origin;       // P.origin, P.spacing: index -> world
    vec3 spacing;
    float gate;        // P.gradient.y: |grad| below which a sample is left unlit
    float dir_scale;   // P.gradient.z: the directional modes' gradient scale
    float go_max;      // P.gradient.w: |grad| at the end of the gradient-opacity row
    bool two_sided;    // P.flags.y
    float tf2d_max;    // P.tf2d.x: |grad u| of the 2D TF's top row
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
    F.origin = P.origin.xyz;
    F.spacing = P.spacing.xyz;
    F.gate = P.gradient.y;
    F.dir_scale = P.gradient.z;
    F.go_max = P.gradient.w;
    F.two_sided = P.flags.y != 0;
    F.tf2d_max = P.tf2d.x;
}

#endif
