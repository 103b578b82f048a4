#ifndef VKVOL_FRAME_GLSL
#define VKVOL_FRAME_GLSL

#include "layout.glsl"

// Private copies of the parameter groups that per-sample code reads (sampling, the gradient
// estimators, the event test, the brick table), made once per invocation by load_frame() and
// load_march() at the top of main(): reading a storage buffer inside the loops costs lavapipe
// more than the arithmetic around it (docs/performance.md, changes 11 and 15). The copies keep
// the names layout.py gives the groups (V.inv_dims is P.volume.inv_dims).
VolumeParams V;          // the volume's geometry and its texel -> u maps
GradientParams G;        // gradient estimation and what reads the magnitude
MarchParams M;           // step, termination, visible intervals, brick grid
vec3 frame_axis_scale;   // min spacing / spacing per axis: index differences -> world-axis derivatives

void load_frame(VolumeParams volume, GradientParams gradient)
{
    V = volume;
    G = gradient;
    frame_axis_scale = vec3(V.min_spacing) / V.spacing;
}

void load_march(MarchParams march)
{
    M = march;
}

#endif
