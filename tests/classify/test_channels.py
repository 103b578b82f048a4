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
from vkvol.contract import layout
from vkvol.classify.channels import Channel, channels_from_text, color_tf
from vkvol.config.parsers import resolve_tf
from vkvol.errors import VkvolError
from vkvol.scene.objects import Camera
from vkvol.scene.settings import RenderSettings
from vkvol.classify.transfer import TransferFunction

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


@pytest.mark.parametrize("mode", ["mip", "minip", "average"])
def test_projections_project_each_channel(renderer, mode):
    """MIP, MinIP and average of a two-channel volume along voxel columns: each channel's own
    max / min / mean of u (numpy's interpolation of the column), classified by its TF and the two
    combined by the channel rule, premultiplied, to 1e-4."""
    rng = np.random.default_rng(5)
    data = (rng.random((2, 12, 9, 7)) * 0.9 + 0.05).astype(np.float32)
    vol = vkvol.Volume(data, channel_axis=0)
    chans = [Channel(color_tf("green", "0:0,1:0.7"), window=(0.0, 1.0)),
             Channel(color_tf("magenta", "0:0.1,1:0.5"), window=(0.2, 0.8), weight=0.6)]
    nx, ny, nz = vol.dims
    cam = Camera(position=((nx - 1) / 2, (ny - 1) / 2, 100.0), target=((nx - 1) / 2, (ny - 1) / 2, 0.0),
                 up=(0, 1, 0), ortho_height=float(ny))
    step = 0.5
    res = renderer.render(vol, cam, size=(nx, ny), mode=mode, channels=chans, gradient="none", jitter=False, step=step)
    zs = _column_samples(nz - 1, 0, step)
    reduce = {"mip": np.max, "minip": np.min, "average": np.mean}[mode]
    xs = np.linspace(0, 1, layout.TF_WIDTH)
    want = np.zeros((ny, nx, 4))
    for j in range(ny):
        for i in range(nx):
            prem, alpha = np.zeros(3), 0.0
            for k, c in enumerate(chans):
                (lo, hi), table = c.window, c.tf.table(layout.TF_WIDTH)
                u = reduce((np.interp(zs, np.arange(nz), data[k, :, j, i]) - lo) / (hi - lo))
                rgba = [np.interp(np.clip(u, 0, 1), xs, table[:, q]) for q in range(4)]
                prem += c.weight * rgba[3] * np.asarray(rgba[:3])
                alpha += c.weight * rgba[3]
            a = min(alpha, 1.0)
            want[ny - 1 - j, i] = (*(prem / alpha * a), a)
    assert want[..., 3].min() > 0.1
    np.testing.assert_allclose(res.rgba, want, atol=1e-4)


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


def _stack(channels=2, shape=(5, 4, 6), dtype=np.uint16):
    """A [c, z, y, x] array whose every voxel and channel differ."""
    n = channels * int(np.prod(shape))
    return (np.arange(n, dtype=np.int64) % 60000).astype(dtype).reshape((channels,) + shape)


def _check_loaded(vol, want_czyx, spacing=(1.0, 1.0, 1.0)):
    assert vol.channels == want_czyx.shape[0]
    assert vol.dims == want_czyx.shape[1:][::-1]
    np.testing.assert_array_equal(vol.data, np.moveaxis(want_czyx, 0, -1))
    np.testing.assert_allclose(vol.spacing, spacing)


def test_numpy_channels_load_and_refuse_more_than_four(tmp_path):
    """numpy [c, z, y, x]: Volume(..., channel_axis=0) and a 4D .npy file give [z, y, x, c] with the
    same voxels; channel_axis may name any axis; 5 channels, a 3D array with a channel axis and a
    bad axis are refused in words."""
    a = _stack(3)
    _check_loaded(vkvol.Volume(a, channel_axis=0), a)
    _check_loaded(vkvol.Volume(np.moveaxis(a, 0, 2), channel_axis=2), a)
    np.save(tmp_path / "c.npy", a)
    _check_loaded(vkvol.load(tmp_path / "c.npy"), a)
    with pytest.raises(VkvolError, match="5 channels"):
        vkvol.Volume(_stack(5), channel_axis=0)
    with pytest.raises(VkvolError, match="4D"):
        vkvol.Volume(a[0], channel_axis=0)
    with pytest.raises(VkvolError, match="channel_axis=AXIS"):
        vkvol.Volume(a)
    with pytest.raises(VkvolError, match="between -4 and 3"):
        vkvol.Volume(a, channel_axis=7)
    assert vkvol.Volume(a[0]).channels is None


@pytest.mark.parametrize("axes", ["ZCYX", "CZYX"])
def test_ome_tiff_channel_axis_round_trips(tmp_path, axes):
    """An OME-TIFF whose axes metadata names C (either order) loads as a multi-channel volume with
    the voxels written (memory-mapped, uncompressed); an RGB stack (samples S) likewise."""
    tifffile = pytest.importorskip("tifffile")
    a = _stack(2)
    stored = a if axes == "CZYX" else np.swapaxes(a, 0, 1)
    tifffile.imwrite(tmp_path / "c.ome.tif", stored, metadata={"axes": axes}, ome=True, photometric="minisblack")
    _check_loaded(vkvol.load(tmp_path / "c.ome.tif"), a)
    rgb = _stack(3, dtype=np.uint8)
    tifffile.imwrite(tmp_path / "rgb.tif", np.moveaxis(rgb, 0, -1), photometric="rgb")
    _check_loaded(vkvol.load(tmp_path / "rgb.tif"), rgb)


@pytest.mark.parametrize("first", [True, False])
def test_nrrd_vector_round_trips(tmp_path, first):
    """A NRRD with a vector axis (kinds vector domain domain domain, the usual fastest axis, or a
    list axis slowest) loads its channels and the spatial spacing of the other three axes."""
    nrrd = pytest.importorskip("nrrd")
    a = _stack(2)
    data = np.moveaxis(a, 0, -1) if first else a  # C order: NRRD axis 0 is the last numpy axis
    nan = [np.nan] * 3
    steps = [[2.0, 0, 0], [0, 3.0, 0], [0, 0, 4.0]]
    kinds = ["vector", "domain", "domain", "domain"] if first else ["domain", "domain", "domain", "list"]
    directions = [nan] + steps if first else steps + [nan]
    nrrd.write(str(tmp_path / "v.nrrd"), data, {"kinds": kinds, "space": "RAS",
                                                "space directions": np.array(directions)}, index_order="C")
    vol = vkvol.load(tmp_path / "v.nrrd")
    _check_loaded(vol, a, spacing=(2.0, 3.0, 4.0))
    info = vkvol.sources.formats.describe(vol)
    assert "channels:" in info and "2 (0: " in info


def test_nifti_vector_and_rgb_round_trip(tmp_path):
    """NIfTI vectors along dimension 5 (x, y, z, 1, c) and the RGB24 colour type load as
    multi-channel volumes with the voxels written (identity affine: RAS as stored)."""
    nib = pytest.importorskip("nibabel")
    a = _stack(3, dtype=np.float32)
    xyz1c = np.transpose(a, (3, 2, 1, 0))[:, :, :, None, :]
    img = nib.Nifti1Image(xyz1c, np.eye(4))
    img.header.set_intent("vector")
    nib.save(img, tmp_path / "v.nii")
    _check_loaded(vkvol.load(tmp_path / "v.nii"), a)
    rgb = _stack(3, dtype=np.uint8)
    records = np.zeros(rgb.shape[1:][::-1], dtype=[("R", "u1"), ("G", "u1"), ("B", "u1")])
    for k, name in enumerate("RGB"):
        records[name] = rgb[k].T
    nib.save(nib.Nifti1Image(records, np.eye(4)), tmp_path / "rgb.nii")
    _check_loaded(vkvol.load(tmp_path / "rgb.nii"), rgb)


@pytest.mark.parametrize("options,words", [
    (dict(mode="pathtrace"), "not pathtrace"),
    (dict(mode="mip", attenuation=0.5), "attenuat"),
    (dict(gradient="forward"), "central or none"),
    (dict(shadows="rays"), "shadows"),
    (dict(channels=[Channel()] * 3), "for 3 channels, but the volume has 2"),
    (dict(rgba=True), "3 or 4 channels"),
    (dict(clip_cap=True, clip=[vkvol.Plane((1, 0, 0))]), "capping"),
])
def test_frames_refuse_what_channels_cannot_do(options, words):
    """pack_frame (no device) refuses a multi-channel frame it cannot draw, in the library's words;
    a scalar volume refuses channel settings and rgba."""
    from vkvol.frame.facts import VolumeFacts
    from vkvol.frame.pack import pack_frame
    from vkvol.sources.upload import Upload
    vol = vkvol.Volume(_balls(8), channel_axis=0)
    facts = VolumeFacts.of(vol, Upload.choose(vol.data))
    with pytest.raises(VkvolError, match=words):
        pack_frame(RenderSettings(**options), facts, vkvol.default_camera(vol))
    scalar = vkvol.Volume(_balls(8)[0])
    sfacts = VolumeFacts.of(scalar, Upload.choose(scalar.data))
    for bad in (dict(channels=[Channel()]), dict(rgba=True)):
        with pytest.raises(VkvolError, match="scalar volume"):
            pack_frame(RenderSettings(**bad), sfacts, vkvol.default_camera(scalar))


def test_frame_packs_each_channel():
    """pack_frame's ChannelParams: each channel's window as u = t * scale + offset (uint16 in R16
    UNORM: t = v / 65535), its weight, its TF row, CHANNELS = 2, the channels' own bricks; a
    never-visible channel (weight 0) has an empty event interval."""
    from vkvol.frame.facts import VolumeFacts
    from vkvol.frame.pack import pack_frame
    from vkvol.sources.upload import Upload
    vol = vkvol.phantom("cells", 16)
    facts = VolumeFacts.of(vol, Upload.choose(vol.data))
    assert facts.upload.fmt == "rg16" and facts.channels == 2
    s = RenderSettings(channels=[Channel("cyan", window=(100, 2100)), Channel(weight=0.0)])
    frame = pack_frame(s, facts, vkvol.default_camera(vol))
    ch = frame.params["channels"]
    v = 1100.0
    assert abs(v / 65535 * ch["scale"][0] + ch["offset"][0] - 0.5) < 1e-6
    lo1, hi1 = vol.channel_ranges[1]
    assert abs(hi1 / 65535 * ch["scale"][1] + ch["offset"][1] - 1.0) < 1e-6
    np.testing.assert_allclose(ch["weight"], [1, 0, 0, 0])
    assert ch["event_lo"][1] > ch["event_hi"][1] and ch["event_lo"][0] <= ch["event_hi"][0]
    assert frame.constants[layout.spec_id("CHANNELS")] == 2 and frame.constants[layout.spec_id("SKIP")] == 1
    assert [p.name for p in frame.passes if "brick" in p.name] == ["channel_bricks"]
    rows = next(p for p in frame.passes if p.name == "channel_tf").args["rows"]
    np.testing.assert_allclose(rows[0, -1], [0, 1, 1, 1])


def test_channel_flags_parse_and_refuse_in_words():
    tf = channels_from_text("0=green,2=magenta", "1=-5:10.5", "0=0.5", resolve_tf)
    assert len(tf) == 3 and tf[0].weight == 0.5 and tf[1].window == (-5.0, 10.5) and tf[1].tf is None
    assert tf[2].tf.name == "magenta"
    assert channels_from_text(None, None, None, resolve_tf) == ()
    for args, words in ((("0=nocolour", None, None), "unknown transfer function"),
                        ((None, "0=1", None), "LO:HI"), ((None, None, "4=1"), "CHANNEL 0 to 3"),
                        ((None, None, "0=-1"), ">= 0"), (("0=green,0=cyan", None, None), "twice"),
                        ((None, "0=3:1", None), "lo < hi")):
        with pytest.raises(VkvolError, match=words):
            channels_from_text(*args, resolve_tf)


def _cli(*args, cwd, command="render"):
    return subprocess.run([sys.executable, "-m", "vkvol", command, *map(str, args)], capture_output=True, text=True,
                          cwd=cwd, timeout=300, env=dict(os.environ))


def test_cli_scene_round_trip_and_info(tmp_path):
    """--channel-tf, --channel-window, --channel-weight and --mode additive reach the render and the
    saved scene, and the scene renders the same image again; --rgba on a 3-channel .npy; `vkvol
    info` shows the channels of a file."""
    from vkvol.util.imageio import read_image
    flags = ("phantom:cells:16", "--size", "16x16", "--channel-tf", "0=cyan,1=yellow", "--channel-window",
             "0=100:3000", "--channel-weight", "1=0.5", "--mode", "additive", "--gradient", "none")
    p = _cli(*flags, "-o", "a.exr", "--save-scene", "a.toml", cwd=tmp_path)
    assert p.returncode == 0, p.stderr
    text = (tmp_path / "a.toml").read_text()
    assert 'channel_tf = "0=cyan,1=yellow"' in text and 'channel_weight = "1=0.5"' in text
    assert 'mode = "additive"' in text
    p = _cli("--scene", "a.toml", "-o", "b.exr", cwd=tmp_path)
    assert p.returncode == 0, p.stderr
    a, b = read_image(tmp_path / "a.exr"), read_image(tmp_path / "b.exr")
    np.testing.assert_array_equal(a, b)
    assert a[..., 3].max() > 0.2
    default = _cli("phantom:cells:16", "--size", "16x16", "--mode", "additive", "--gradient", "none", "-o", "c.exr",
                   cwd=tmp_path)
    assert default.returncode == 0 and np.abs(read_image(tmp_path / "c.exr") - a).max() > 0.05
    rgb = np.zeros((3, 6, 6, 6), np.uint8)
    rgb[0] = 255
    np.save(tmp_path / "rgb.npy", rgb)
    p = _cli("rgb.npy", "--rgba", "--tf", "grayscale", "--opacity", "0:0.5,1:0.5", "--size", "8x8", "--gradient",
             "none", "-o", "r.exr", cwd=tmp_path)
    assert p.returncode == 0, p.stderr
    img = read_image(tmp_path / "r.exr")
    seen = img[..., 3] > 0.1
    assert seen.any() and np.abs(img[seen][:, 1:3]).max() < 1e-6 and img[seen][:, 0].min() > 0.1
    p = _cli("rgb.npy", cwd=tmp_path, command="info")
    assert p.returncode == 0, p.stderr
    assert "channels:     3 (0: 255..255, 1: 0..0, 2: 0..0)" in p.stdout


@pytest.mark.parametrize("args,words", [
    (("--channel-tf", "2=green"), "for 3 channels, but the volume has 2"),
    (("--channel-window", "0=1"), "LO:HI"),
    (("--channel-weight", "0=-2"), ">= 0"),
    (("--channel-tf", "0=plaid"), "unknown transfer function"),
    (("--rgba",), "3 or 4 channels"),
    (("--mode", "pathtrace"), "not pathtrace"),
])
def test_cli_bad_input_is_one_line_and_exit_2(tmp_path, args, words):
    p = _cli("phantom:cells:8", "--size", "8x8", *args, "-o", "x.png", cwd=tmp_path)
    assert p.returncode == 2, (p.returncode, p.stderr)
    lines = [line for line in p.stderr.splitlines() if line.strip()]
    assert len(lines) == 1 and "Traceback" not in p.stderr, p.stderr
    assert words.lower() in lines[0].lower(), lines[0]
    assert not (tmp_path / "x.png").exists()


def test_cli_five_channel_file_is_one_line_and_exit_2(tmp_path):
    """A 5-channel NRRD (vector axis of 5) and a 5D .npy: one line, exit 2, no image."""
    nrrd = pytest.importorskip("nrrd")
    nrrd.write(str(tmp_path / "five.nrrd"), np.zeros((4, 4, 4, 5), np.float32),
               {"kinds": ["vector", "domain", "domain", "domain"]}, index_order="C")
    np.save(tmp_path / "five.npy", np.zeros((5, 4, 4, 4, 2), np.float32))
    for name, words in (("five.nrrd", "5 channels"), ("five.npy", "3d volume")):
        p = _cli(name, "--size", "8x8", "-o", "x.png", cwd=tmp_path)
        assert p.returncode == 2 and len(p.stderr.strip().splitlines()) == 1, p.stderr
        assert words in p.stderr.lower() and "Traceback" not in p.stderr and not (tmp_path / "x.png").exists()


def test_channel_brick_ranges_are_the_reference_per_channel():
    """channels.brick_ranges equals reference.brick_ranges (brick_minmax.comp's contract: each
    brick with a one-voxel apron) channel by channel, on a volume whose sides are not multiples
    of the brick size."""
    from vkvol.classify.channels import brick_ranges
    from vkvol.rendering.reference import brick_ranges as reference
    rng = np.random.default_rng(2)
    data = rng.random((19, 11, 26, 3)).astype(np.float32)
    got = brick_ranges(data)
    for k in range(3):
        np.testing.assert_array_equal(got[..., k, :], reference(data[..., k]))


@pytest.mark.parametrize("rgba", [False, True])
def test_empty_space_skipping_keeps_the_multi_channel_image(renderer, rgba):
    """Skipping bricks that no channel (or the dependent opacity) can make visible leaves the
    image as without skipping, to 1e-6, lit, and the march samples fewer points."""
    if rgba:
        data = np.zeros((3, 32, 32, 32), np.float32)
        data[:, 10:20, 12:22, 8:18] = np.array([0.9, 0.5, 0.2])[:, None, None, None]
        vol = vkvol.Volume(data, channel_axis=0)
        kw = dict(rgba=True, tf=color_tf("gray", "0:0,0.1:0,1:0.6"))
    else:
        vol = vkvol.phantom("cells", 32)
        kw = dict(channels=[Channel("green", window=(100, 4100)), Channel("magenta", window=(100, 4100))])
    kw.update(size=(32, 32), count=True)
    a = renderer.render(vol, **kw)
    b = renderer.render(vol, skip_empty=False, **kw)
    np.testing.assert_allclose(a.rgba, b.rgba, atol=1e-6)
    assert a.rgba[..., 3].max() > 0.3 and a.counters["samples"] < 0.9 * b.counters["samples"]


@pytest.mark.slow
@pytest.mark.parametrize("dtype,channels,precision", [
    (np.uint8, 2, "auto"), (np.int16, 3, "auto"), (np.uint16, 4, "auto"), (np.float32, 3, "auto"),
    (np.float32, 2, "half"), (np.float32, 4, "half")])
def test_every_storage_format_renders_the_float_picture(dtype, channels, precision):
    """Each storage (RG/RGBA of 16-bit UNORM, float32, and with precision half float16; three
    channels in RGBA) renders as the same data in float32 with the same windows, unlit: to 2e-3
    for integer data (their values are exact in 16 bits) and 1e-2 for half floats."""
    rng = np.random.default_rng(9)
    base = rng.random((channels, 12, 12, 12))
    if dtype == np.float32:
        data, exact = base.astype(np.float32), base.astype(np.float32)
    else:
        info = np.iinfo(dtype)
        data = (info.min + base * (min(info.max, 30000) - info.min)).astype(dtype)
        exact = data.astype(np.float32)
    windows = [(float(exact[k].min()), float(exact[k].max())) for k in range(channels)]
    chans = [Channel(color_tf(name, "0:0,1:0.4"), window=w) for name, w in zip(("green", "magenta", "cyan", "yellow"),
                                                                               windows)]
    kw = dict(size=(12, 12), channels=chans, gradient="none", lights=[], jitter=False)
    with vkvol.Renderer(validation=True, precision=precision) as r:
        got = r.render(vkvol.Volume(data, channel_axis=0), **kw).rgba
        ref = r.render(vkvol.Volume(exact, channel_axis=0), **kw).rgba
        fmt = r.upload(vkvol.Volume(data, channel_axis=0)).image.fmt
    assert fmt.startswith("rg" if channels == 2 else "rgba")
    assert ref[..., 3].max() > 0.3
    np.testing.assert_allclose(got, ref, atol=1e-2 if precision == "half" else 2e-3)


@pytest.mark.parametrize("options", [{"labels": "auto"}, {"interpolation": "nearest"}, {"overlay": "labels"}])
def test_channels_refuse_label_options(options):
    """Label tables, overlays and nearest sampling are scalar-volume features (docs/labels.md):
    a multi-channel volume gets one clear refusal, not a render that ignores them."""
    if options.get("overlay") == "labels":
        options = {"overlay": vkvol.phantom("labels", 16)}
    with vkvol.Renderer() as r, pytest.raises(vkvol.VkvolError, match="multi-channel volumes do not take"):
        r.render(vkvol.phantom("cells", 16), size=(16, 16), **options)
