#ifndef VKVOL_CHANNELS_GLSL
#define VKVOL_CHANNELS_GLSL

// Multi-channel volumes (vkvol/channels.py, docs/channels.md) and the additive projection.
// Self-contained: every function takes the images and parameter groups it reads.
//
// A multi-channel volume is one value image with up to four components (R, RG or RGBA), so a
// sample is one fetch; its windowed values are the vec4 "uc" (u of each channel, 0 where the
// volume has no such channel). Two readings of it:
//   CHANNELS = n > 0  independent channels (VTK's IndependentComponentsOn): channel k is
//                     classified by TF row k of the CHANNEL_TF image, (c_k, a_k), and scaled by
//                     its weight w_k; the sample is, premultiplied,
//                         rgb = sum_k w_k a_k c_k,  alpha = min(sum_k w_k a_k, 1)
//                     (VTK's rule: colours weighted by opacity and weight, opacity the sum).
//   DEPENDENT = 3, 4  the components are the colour (VTK's IndependentComponentsOff):
//                     rgb = the first three u, opacity = the 1D TF (tf) at the 4th u, or with
//                     three components at the luminance dot(uc.rgb, luminance).

#include "layout.glsl"
#include "sampling.glsl"
#include "transfer.glsl"

layout(constant_id = SPEC_CHANNELS) const int CHANNELS = 0;
layout(constant_id = SPEC_DEPENDENT) const int DEPENDENT = 0;
// Whether the value image is read as a multi-channel one (either reading).
const bool MULTI_CHANNEL = CHANNELS > 0 || DEPENDENT > 0;

// The windowed values of every channel at index point p: one fetch of all components.
// Only the components the volume has are mapped: lavapipe runs a vec4 multiply-add as four
// scalar ones per lane, and the fetch loop pays for every one.
vec4 channel_sample(sampler3D vol_tex, VolumeParams vol, ChannelParams ch, vec3 p)
{
    n_fetch += 1u;
    vec4 t = texture(vol_tex, index_to_texture(vol, p));
    int n = DEPENDENT > 0 ? DEPENDENT : CHANNELS;
    if (n == 1) return vec4(t.r * ch.scale.r + ch.offset.r, 0.0, 0.0, 0.0);
    if (n == 2) return vec4(t.rg * ch.scale.rg + ch.offset.rg, 0.0, 0.0);
    if (n == 3) return vec4(t.rgb * ch.scale.rgb + ch.offset.rgb, 0.0);
    return t * ch.scale + ch.offset;
}

// The u the opacity TF reads in the dependent reading.
float dependent_u(ChannelParams ch, vec4 uc)
{
    return DEPENDENT == 4 ? uc.a : dot(uc.rgb, ch.luminance.rgb);
}

// Whether any channel may classify to an opacity of at least ALPHA_EPS (the host's per-channel
// interval, a superset); the march classifies only such samples.
bool channels_may_be_visible(ChannelParams ch, vec4 uc)
{
    if (DEPENDENT > 0) {
        float u = dependent_u(ch, uc);
        return u >= ch.event_lo.x && u <= ch.event_hi.x;
    }
    bool inside = false;
    for (int k = 0; k < CHANNELS; ++k)  // unrolled: the channels the volume has
        inside = inside || (uc[k] >= ch.event_lo[k] && uc[k] <= ch.event_hi[k]);
    return inside;
}

// Channel k's TF row at u (as classify(): two texel fetches and a mix).
vec4 classify_row(sampler2D rows, int k, float u)
{
    float x = clamp(u, 0.0, 1.0) * float(TF_WIDTH - 1);
    int i = clamp(int(x), 0, TF_WIDTH - 2);
    return mix(texelFetch(rows, ivec2(i, k), 0), texelFetch(rows, ivec2(i + 1, k), 0), x - float(i));
}

// The sample's straight colour and opacity (see the rules at the top); opacity_w receives each
// channel's weighted opacity w_k a_k (the shading gradient's weights).
vec4 classify_channels(sampler2D rows, sampler2D tf, ChannelParams ch, vec4 uc, out vec4 opacity_w)
{
    if (DEPENDENT > 0) {
        float a = classify(tf, dependent_u(ch, uc)).a;
        opacity_w = vec4(a, 0.0, 0.0, 0.0);
        return vec4(clamp(uc.rgb, 0.0, 1.0), a);
    }
    vec3 rgb = vec3(0.0);
    opacity_w = vec4(0.0);
    for (int k = 0; k < CHANNELS; ++k) {  // unrolled: CHANNELS is a specialization constant
        vec4 c = classify_row(rows, k, uc[k]);
        opacity_w[k] = ch.weight[k] * c.a;
        rgb += opacity_w[k] * c.rgb;
    }
    float sum = opacity_w.x + opacity_w.y + opacity_w.z + opacity_w.w;
    return sum > 0.0 ? vec4(rgb / sum, min(sum, 1.0)) : vec4(0.0);
}

// The shading gradient: of the opacity-weighted sum of the channels' u, sum_k w_k a_k u_k over
// sum_k w_k a_k with the weights of the sample (held fixed), by central differences h voxels
// apart: six fetches of all components, as gradient_central's six of one. The dependent reading
// takes the gradient of the u its opacity TF reads. Units as gradients.glsl's (u per
// min-spacing length).
vec3 channel_gradient(sampler3D vol_tex, VolumeParams vol, GradientParams grad, ChannelParams ch, vec3 p,
                      vec4 opacity_w)
{
    float h = grad.h;
    vec4 dx = channel_sample(vol_tex, vol, ch, p + vec3(h, 0, 0)) - channel_sample(vol_tex, vol, ch, p - vec3(h, 0, 0));
    vec4 dy = channel_sample(vol_tex, vol, ch, p + vec3(0, h, 0)) - channel_sample(vol_tex, vol, ch, p - vec3(0, h, 0));
    vec4 dz = channel_sample(vol_tex, vol, ch, p + vec3(0, 0, h)) - channel_sample(vol_tex, vol, ch, p - vec3(0, 0, h));
    vec4 w;
    if (DEPENDENT == 4) {
        w = vec4(0.0, 0.0, 0.0, 1.0);
    } else if (DEPENDENT == 3) {
        w = vec4(ch.luminance.rgb, 0.0);
    } else {
        float sum = opacity_w.x + opacity_w.y + opacity_w.z + opacity_w.w;
        w = sum > 0.0 ? opacity_w / sum : vec4(0.0);
    }
    vec3 g = vec3(dot(dx, w), dot(dy, w), dot(dz, w));
    return g / (2.0 * h) * (vec3(vol.min_spacing) / vol.spacing);
}

// MIP, MinIP and average of a multi-channel volume, channel by channel (napari's channels as
// separate layers): uc_acc holds each channel's running max / min / sum of u over the samples of
// [t0, t_end] (mode: the RENDER_ enum of raycast.comp's RENDER_MODE); n_ray counts them.
void channels_project(sampler3D vol_tex, VolumeParams vol, ChannelParams ch, int mode, vec3 ro, vec3 rd,
                      float t0, float t_end, float step, inout vec4 uc_acc, inout uint n_ray)
{
    for (uint k = 0u; ; ++k) {
        float t = t0 + float(k) * step;
        if (t > t_end) break;
        vec4 uc = channel_sample(vol_tex, vol, ch, ro + t * rd);
        n_ray += 1u;
        if (mode == RENDER_MIP) uc_acc = max(uc_acc, uc);
        else if (mode == RENDER_MINIP) uc_acc = min(uc_acc, uc);
        else uc_acc += uc;
    }
}

// The projection's premultiplied colour: each channel's projected u classified by its own TF
// and the channels combined by the rule at the top (as one sample of them).
vec4 channels_projection_color(sampler2D rows, sampler2D tf, ChannelParams ch, int mode, vec4 uc_acc, uint n_ray)
{
    if (n_ray == 0u) return vec4(0.0);
    vec4 opacity_w;
    vec4 c = classify_channels(rows, tf, ch, mode == RENDER_AVERAGE ? uc_acc / float(n_ray) : uc_acc, opacity_w);
    return vec4(c.rgb * c.a, c.a);
}

// Additive projection (vispy's "additive", napari's additive volumes): every sample's
// premultiplied colour e = (a c, a) is let through as 1 - (1 - e)^step per component, and
// the ray's colour is I = 1 - prod (1 - e')  (vispy: I = 1 - (1 - I)(1 - colour) per sample,
// step 1). No early termination: every sample counts.
void additive_add(inout vec4 acc, vec4 straight, float step)
{
    vec4 e = clamp(vec4(straight.rgb * straight.a, straight.a), 0.0, 1.0);
    acc = 1.0 - (1.0 - acc) * pow(1.0 - e, vec4(step));
}

#endif
