"""Multi-channel volumes, dependent RGBA colour and the additive projection (issue 15 parts 4 and
6): against renders of each channel alone, the scalar renderer, a constant colour and numpy's
interpolation along orthographic rays. Validation layer on for every render."""

from __future__ import annotations

import os
import subprocess
import sys

import numpy as np
import pytest

import vkvol
from vkvol import layout
from vkvol.channels import Channel, channels_from_text, color_tf
from vkvol.cli_parsers import resolve_tf
from vkvol.errors import VkvolError
from vkvol.scene import Camera
from vkvol.settings import RenderSettings
from vkvol.transfer import TransferFunction

# A translucent ramp: a ray through a channel's ball keeps some of what lies behind.
RAMP = "0:0,0.2:0,1:0.6"
HALF = TransferFunction.from_points([(0, 1, 1, 1), (1, 1, 1, 1)], [(0, 0.5), (1, 0.5)])
N = 24


def _balls(n=N):
    """Two balls side by side in x (left, right), each a smooth bump 0..1 that is 0 beyond its
    radius: channel 0 holds the left one, channel 1 the right one; they never overlap."""
    z, y, x = np.mgrid[0:n, 0:n, 0:n].astype(np.float64)
    r = n / 5.0
    left = np.clip(1 - np.sqrt((x - n * 0.27) ** 2 + (y - n / 2) ** 2 + (z - n / 2) ** 2) / r, 0, 1)
    right = np.clip(1 - np.sqrt((x - n * 0.73) ** 2 + (y - n / 2) ** 2 + (z - n / 2) ** 2) / r, 0, 1)
    return np.stack([left, right]).astype(np.float32)


def _top_view(n=N):
    """Orthographic along -z, one pixel per voxel column (x = 0..n-1 left to right)."""
    c = (n - 1) / 2
    return Camera(position=(c, c, 100.0), target=(c, c, 0.0), up=(0, 1, 0), ortho_height=float(n)), (n, n)


def _channels(weights=(1.0, 1.0)):
    return [Channel(color_tf(name, RAMP), window=(0.0, 1.0), weight=w) for name, w in zip(("green", "magenta"), weights)]


def test_disjoint_channels_render_in_their_colours_and_add_up(renderer):
    """Two channels in disjoint balls, lit (central-difference shading of the opacity-weighted
    channels): each ball is in its channel's colour (green: no red or blue; magenta: no green), and
    the image of both equals the sum of the images of each alone (the other channel zero) to 1e-5:
    no ray meets both balls, and where one channel is clear it adds nothing, to colour, opacity
    or the shading gradient. Unlit, the left ball is pure green and the right pure magenta."""
    data = _balls()
    cam, size = _top_view()
    kw = dict(size=size, channels=_channels(), jitter=False)
    both = renderer.render(vkvol.Volume(data, channel_axis=0), cam, **kw).rgba
    alone = []
    for k in range(2):
        d = data.copy()
        d[1 - k] = 0
        alone.append(renderer.render(vkvol.Volume(d, channel_axis=0), cam, **kw).rgba)
    np.testing.assert_allclose(both, alone[0] + alone[1], atol=1e-5)
    assert np.abs(alone[0][..., N // 2:, :]).max() < 1e-6 and np.abs(alone[1][..., : N // 2, :]).max() < 1e-6
    # Colours unlit (a white specular highlight would add every colour)
    flat = renderer.render(vkvol.Volume(data, channel_axis=0), cam, gradient="none", lights=[], **kw).rgba
    left, right = flat[..., : N // 2, :], flat[..., N // 2:, :]
    assert left[..., 3].max() > 0.3 and right[..., 3].max() > 0.3
    assert np.abs(left[..., [0, 2]]).max() < 1e-6 and left[..., 1].max() > 0.1      # green
    assert np.abs(right[..., 1]).max() < 1e-6 and right[..., 0].max() > 0.1         # magenta
    np.testing.assert_allclose(right[..., 0], right[..., 2], atol=1e-6)


@pytest.mark.parametrize("lit", [False, True])
def test_one_channel_volume_equals_the_scalar_render(renderer, lit):
    """A 1-channel multi-channel volume with the scalar render's TF and window renders the scalar
    image to 1e-5 (same fetch, same table, the same central differences), lit or not."""
    vol = vkvol.phantom("sphere", 20)
    tf = TransferFunction.from_cmap("viridis", "0:0,0.4:0,0.6:0.8,1:1") if _has_matplotlib() else color_tf("cyan", RAMP)
    kw = dict(size=(24, 24), value_range=(0.0, 1.0), gradient="central" if lit else "none", lights=None if lit else [])
    want = renderer.render(vol, tf=tf, **kw).rgba
    multi = vkvol.Volume(vol.data[None], channel_axis=0)
    got = renderer.render(multi, channels=[Channel(tf, window=(0.0, 1.0))], tf=tf, **kw).rgba
    assert want[..., 3].max() > 0.5
    np.testing.assert_allclose(got, want, atol=1e-5)


def _has_matplotlib() -> bool:
    try:
        import matplotlib  # noqa: F401
    except ImportError:
        return False
    return True


def test_weight_zero_removes_the_channel(renderer):
    """Two overlapping channels: weight 0 on channel 1 renders as the volume of channel 0 alone, to
    1e-6; weight 0.5 differs from 1 (the weight scales opacity)."""
    data = _balls()
    data[1] = np.roll(data[0], 3, axis=2)  # overlapping the first
    cam, size = _top_view()
    kw = dict(size=size, jitter=False)
    vol = vkvol.Volume(data, channel_axis=0)
    gone = renderer.render(vol, cam, channels=_channels((1.0, 0.0)), **kw).rgba
    only = renderer.render(vkvol.Volume(data[:1], channel_axis=0), cam, channels=_channels()[:1], **kw).rgba
    np.testing.assert_allclose(gone, only, atol=1e-6)
    half = renderer.render(vol, cam, channels=_channels((1.0, 0.5)), **kw).rgba
    full = renderer.render(vol, cam, channels=_channels(), **kw).rgba
    assert np.abs(half - full).max() > 0.02 and np.abs(half - gone).max() > 0.02


@pytest.mark.parametrize("components", [3, 4])
def test_dependent_rgba_of_a_constant_colour_is_that_colour(renderer, components):
    """Dependent colour (rgba): 8-bit data of one colour (200, 100, 50) renders, un-premultiplied,
    as that colour over 255 to 1e-5 wherever anything is seen; the opacity is the TF's (here
    0.5 per voxel at every u) at the fourth component or the luminance, so a ray of L voxels has
    alpha 1 - 0.5^L (to 1e-4; the orthographic rays cross all n voxels)."""
    n = 6
    data = np.empty((n, n, n, components), np.uint8)
    data[..., :3] = (200, 100, 50)
    if components == 4:
        data[..., 3] = 128
    vol = vkvol.Volume(data, channel_axis=3)
    cam, size = _top_view(n)
    res = renderer.render(vol, cam, size=size, rgba=True, tf=HALF, gradient="none", lights=[], jitter=False,
                          step=0.5, ert=1.0)
    a = res.rgba[..., 3]
    np.testing.assert_allclose(a, 1 - 0.5 ** (n - 1), atol=1e-4)  # the box spans n - 1 voxels between centres
    np.testing.assert_allclose(res.rgba[..., :3] / a[..., None], np.broadcast_to([200 / 255, 100 / 255, 50 / 255],
                                                                                  (n, n, 3)), atol=1e-5)


def _column_samples(z_start, z_stop, step):
    """z of the samples of an interval entered at z_start going down to z_stop (no jitter)."""
    k = np.arange(int(np.ceil((z_start - z_stop) / step)) + 2)
    z = z_start - (k + 0.5) * step
    return z[z >= z_stop - 1e-9]


def _additive_reference(columns, tables, windows, weights, zs, step):
    """The additive projection of one ray: per sample the channels' colours combined by VTK's
    rule, premultiplied e = (a c, a), and I = 1 - prod (1 - e)^step; numpy's interpolation along
    the column, the tables' own linear interpolation."""
    xs = np.linspace(0, 1, len(tables[0]))
    prem, alpha = np.zeros((len(zs), 3)), np.zeros(len(zs))
    for col, table, (lo, hi), w in zip(columns, tables, windows, weights):
        u = np.clip((np.interp(zs, np.arange(len(col)), col) - lo) / (hi - lo), 0, 1)
        rgba = np.stack([np.interp(u, xs, table[:, c]) for c in range(4)], axis=-1)
        prem += (w * rgba[:, 3])[:, None] * rgba[:, :3]
        alpha += w * rgba[:, 3]
    straight = np.where(alpha[:, None] > 0, prem / np.maximum(alpha, 1e-30)[:, None], 0)
    a = np.minimum(alpha, 1)
    e = np.concatenate([straight * a[:, None], a[:, None]], axis=1)
    return 1 - np.prod((1 - e) ** step, axis=0)


@pytest.mark.parametrize("channels", [0, 2])
def test_additive_matches_numpy_along_orthographic_rays(renderer, channels):
    """--mode additive along voxel columns (no jitter) against numpy, to 1e-4 per channel of the
    image: a scalar volume with one TF, and two channels combined per sample by VTK's rule."""
    rng = np.random.default_rng(3)
    shape = (14, 10, 8)
    step = 0.5
    if channels:
        data = (rng.random((2,) + shape) * 0.9 + 0.05).astype(np.float32)
        vol = vkvol.Volume(data, channel_axis=0)
        chans = [Channel(color_tf("green", "0:0,1:0.3"), window=(0.0, 1.0), weight=1.0),
                 Channel(color_tf("magenta", "0:0.05,1:0.2"), window=(0.1, 0.9), weight=0.7)]
        tables = [c.tf.table(layout.TF_WIDTH) for c in chans]
        windows, weights, cols = [c.window for c in chans], [c.weight for c in chans], data
        kw = dict(channels=chans)
    else:
        data = (rng.random(shape) * 0.9 + 0.05).astype(np.float32)
        vol = vkvol.Volume(data)
        tf = color_tf("orange", "0:0,1:0.25")
        tables, windows, weights, cols = [tf.table(layout.TF_WIDTH)], [(0.0, 1.0)], [1.0], data[None]
        kw = dict(tf=tf, value_range=(0.0, 1.0))
    nx, ny, nz = vol.dims
    cam = Camera(position=((nx - 1) / 2, (ny - 1) / 2, 100.0), target=((nx - 1) / 2, (ny - 1) / 2, 0.0),
                 up=(0, 1, 0), ortho_height=float(ny))
    res = renderer.render(vol, cam, size=(nx, ny), mode="additive", gradient="none", jitter=False, step=step, **kw)
    zs = _column_samples(nz - 1, 0, step)
    want = np.array([[_additive_reference(cols[:, :, j, i], tables, windows, weights, zs, step) for i in range(nx)]
                     for j in range(ny)])[::-1]
    assert want[..., 3].min() > 0.5
    np.testing.assert_allclose(res.rgba, want, atol=1e-4)
