#version 450
#extension GL_GOOGLE_include_directive : require
// A label volume's visibility mask: one invocation per voxel writes 1 where its label is visible
// in the table (opacity >= ALPHA_EPS), else 0. Run when the volume or the set of visible labels
// changes; raycast.comp filters it trilinearly for the labels' shading normals (labels.glsl,
// label_gradient).
#include "layout.glsl"
#include "labels.glsl"

layout(local_size_x = 4, local_size_y = 4, local_size_z = 4) in;

layout(std140, set = SET_MAIN, binding = BINDING_LM_PARAMS) readonly buffer ParamsBlock { LabelMaskParams M; };
layout(set = SET_MAIN, binding = BINDING_LM_LABELS) uniform sampler3D label_tex;
layout(set = SET_MAIN, binding = BINDING_LM_TABLE) uniform sampler2D table;
layout(set = SET_MAIN, binding = BINDING_LM_OUT, r32f) uniform writeonly image3D out_image;

void main()
{
    ivec3 q = ivec3(gl_GlobalInvocationID);
    if (any(greaterThanEqual(q, M.dims.xyz))) return;
    imageStore(out_image, q, vec4(label_visible(label_tex, table, M.labels, q, M.dims.xyz - 1)));
}
