#version 450
#extension GL_GOOGLE_include_directive : require
// One slice of a light volume: the transmittance from each light voxel toward a light, swept
// slice by slice away from it along a grid axis: the one closest to a directional light's
// direction, or one along which a point light lies outside the volume (each voxel then follows
// its own direction toward the light).
// A light voxel x reads the previous slice (one slice toward the light) bilinearly at the point
// where the ray from x toward the light crosses it, and multiplies it by what the segment
// between lets through. The cost is a few fetches per light voxel, not one per voxel and step.
//
// The host dispatches one layer of workgroups per slice in sweep order, with a barrier between
// slices; workgroup z is the slice's place in that order (vkCmdDispatchBase).
#include "layout.glsl"

layout(local_size_x = 8, local_size_y = 8, local_size_z = 1) in;

layout(constant_id = SPEC_ISO_COUNT) const int ISO_COUNT = 0;
layout(constant_id = SPEC_TF_OPACITY) const bool TF_OPACITY = true;

layout(std140, set = SET_MAIN, binding = BINDING_LS_PARAMS) readonly buffer ParamsBlock { LightSweepParams L; };
layout(set = SET_MAIN, binding = BINDING_LS_VOLUME) uniform sampler3D volume_tex;
layout(set = SET_MAIN, binding = BINDING_LS_TF) uniform sampler2D tf_tex;
layout(set = SET_MAIN, binding = BINDING_LS_OUT, r32f) uniform image3D light_image;

#include "sampling.glsl"
#include "transfer.glsl"
#include "shadows.glsl"

// Grid coordinates from in-plane (a, b) and c along the sweep axis (a, b follow x, y, z order).
ivec3 grid_at(int axis, ivec2 ab, int c)
{
    return axis == 0 ? ivec3(c, ab) : (axis == 1 ? ivec3(ab.x, c, ab.y) : ivec3(ab, c));
}

vec2 in_plane(int axis, vec3 q)
{
    return axis == 0 ? q.yz : (axis == 1 ? q.xz : q.xy);
}

bool inside_volume(VolumeParams vol, vec3 x)
{
    return all(greaterThanEqual(x, vec3(0.0))) && all(lessThanEqual(x, vec3(vol.dims - 1)));
}

// The previous slice's transmittance at in-plane grid point q, bilinear; 1 beyond the grid (the
// light's path leaves the volume through a side, and nothing outside it attenuates).
float previous_at(int axis, int c_prev, ivec2 plane, vec2 q)
{
    vec2 f = floor(q);
    vec2 w = q - f;
    ivec2 i0 = ivec2(f);
    float t[4];
    for (int k = 0; k < 4; ++k) {
        ivec2 i = i0 + ivec2(k & 1, k >> 1);
        bool inside = all(greaterThanEqual(i, ivec2(0))) && all(lessThan(i, plane));
        t[k] = inside ? imageLoad(light_image, grid_at(axis, i, c_prev) + ivec3(0, 0, L.layer_offset)).r : 1.0;
    }
    return mix(mix(t[0], t[1], w.x), mix(t[2], t[3], w.x), w.y);
}

void main()
{
    int axis = L.grid.w;
    ivec3 grid = L.grid.xyz;
    ivec2 plane = axis == 0 ? grid.yz : (axis == 1 ? grid.xz : grid.xy);
    ivec2 ab = ivec2(gl_GlobalInvocationID.xy);
    if (any(greaterThanEqual(ab, plane))) return;
    int s = int(gl_WorkGroupID.z);  // 0: the slice nearest the light
    int n = grid[axis];
    bool from_top = L.segment.z > 0.5;
    int c = from_top ? n - 1 - s : s;
    ivec3 here = grid_at(axis, ab, c);
    float trans = 1.0;
    if (s > 0) {
        float voxel = L.toward.w;                          // light voxel size in volume voxels
        vec3 x = vec3(here) * voxel;                        // volume index space
        // Toward the light: one direction, or (a point light, L.toward.xyz its index position)
        // this voxel's own; the light lies beyond the first slice along the axis either way.
        bool point = L.segment.w > 0.5;
        vec3 toward = point ? normalize(L.toward.xyz - x) : L.toward.xyz;
        vec3 to_prev = toward / abs(toward[axis]);          // one slice toward the light, grid units
        // Read back L.lookback slices at once (fewer near the first): each bilinear read of a
        // slice blurs the light sideways, and reading every k-th slice blurs it k times less; the
        // path between is sampled along its straight line.
        int back = min(L.lookback, s);
        vec3 x_prev = x + to_prev * (voxel * float(back));
        trans = previous_at(axis, from_top ? c + back : c - back, plane, in_plane(axis, vec3(here) + to_prev * float(back)));
        float seg = (point ? voxel / abs(toward[axis]) : L.segment.x) * float(back);
        int n_sub = max(int(ceil(seg / L.segment.y - 1e-6)), 1);
        float len = seg / float(n_sub);
        if (TF_OPACITY) {
            for (int k = 0; k < n_sub; ++k) {
                vec3 q = mix(x, x_prev, (float(k) + 0.5) / float(n_sub));
                if (inside_volume(L.volume, q))
                    trans *= segment_transmittance(classify(tf_tex, exact_value_at(volume_tex, L.volume, q)).a, len);
            }
        }
        if (ISO_COUNT > 0) {
            // crossings between consecutive points of the path, its ends included
            float u_prev = 0.0;
            for (int k = 0; k <= n_sub; ++k) {
                vec3 q = mix(x, x_prev, float(k) / float(n_sub));
                bool in_box = inside_volume(L.volume, q);
                float u = in_box ? exact_value_at(volume_tex, L.volume, q) : u_prev;
                if (k > 0 && in_box) trans *= iso_transmittance(L.iso, ISO_COUNT, u_prev, u);
                u_prev = u;
            }
        }
    }
    imageStore(light_image, here + ivec3(0, 0, L.layer_offset), vec4(trans));
}
