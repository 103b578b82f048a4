"""Label maps (issue 15 part 3): nearest sampling, the categorical table, label visibility, the
overlay over an intensity volume, colour-table files, the CLI and scene keys. References are numpy
(the first visible voxel along a voxel column, the over rule composited along a column) and the
renderer itself on a numpy-edited volume (a hidden label against the label zeroed). Validation
layer on for every render."""

from __future__ import annotations

import os
import subprocess
import sys

import numpy as np
import pytest

import vkvol
from vkvol.contract import layout
from vkvol.errors import VkvolError
from vkvol.classify.colortable import parse, write_slicer
from vkvol.classify.labels import CYCLE, Label, LabelTable, label_counts, parse_label_list
from vkvol.sources.phantoms import label_phantom, label_phantom_table
from vkvol.scene.objects import Camera
from vkvol.scene.settings import RenderSettings
from vkvol.classify.transfer import TransferFunction


def _column_view(vol):
    """Orthographic along -z, one pixel per voxel column: pixel (row, col) looks down column
    x = col, y = ny - 1 - row."""
    nx, ny = vol.dims[0], vol.dims[1]
    cam = Camera(position=((nx - 1) / 2, (ny - 1) / 2, 100.0), target=((nx - 1) / 2, (ny - 1) / 2, 0.0),
                 up=(0, 1, 0), ortho_height=float(ny))
    return cam, (nx, ny)


def _first_visible_from_top(data, visible):
    """Per column (y, x), the label of the highest-z voxel whose label is visible (0 if none),
    as an image (row 0 = y ny - 1)."""
    nz = data.shape[0]
    vis = visible[data]
    has = vis.any(axis=0)
    top = nz - 1 - np.argmax(vis[::-1], axis=0)
    first = np.take_along_axis(data, top[None], axis=0)[0]
    return np.where(has, first, 0)[::-1]


def _random_table(values, seed=0):
    rng = np.random.default_rng(seed)
    return LabelTable([Label(int(v), f"l{v}", tuple(rng.random(3)), 1.0) for v in values], name="random")


@pytest.mark.parametrize("dtype,top", [(np.uint8, 255), (np.uint16, 65535), (np.int32, 65535)])
def test_nearest_sampling_returns_exact_label_values(renderer, dtype, top):
    """Along voxel columns (orthographic, one pixel per column, no jitter, no lights) each pixel is
    the table colour of the first labelled voxel from the top, to 1e-6: labels up to 65535 (8-bit,
    16-bit and 32-bit data) come back as the exact integers the volume holds, each with its own
    random colour, so a label off by one would show another colour."""
    rng = np.random.default_rng(3)
    shape = (12, 10, 9)
    values = np.concatenate([[1, 2, top - 1, top], rng.integers(1, top + 1, 60)]).astype(np.int64)
    data = np.where(rng.random(shape) < 0.25, rng.choice(values, shape), 0).astype(dtype)
    vol = vkvol.Volume(data)
    table = _random_table(np.unique(data[data > 0]))
    cam, size = _column_view(vol)
    res = renderer.render(vol, cam, size=size, labels=table, lights=(), jitter=False, ert=1.0)
    assert res.metadata["vkvol:interpolation"] == "nearest"
    count = int(data.max()) + 1
    rgba = table.rgba(count)
    visible = np.zeros(count, bool)
    visible[1:] = True
    want = _first_visible_from_top(data.astype(np.int64), visible)
    hit = want > 0
    assert hit.mean() > 0.9
    np.testing.assert_allclose(res.rgba[..., :3][hit], rgba[want[hit], :3], atol=1e-6)
    np.testing.assert_allclose(res.rgba[..., 3][hit], 1.0, atol=1e-6)
    assert np.all(res.rgba[~hit] == 0)


def test_nearest_interpolation_of_a_scalar_volume(renderer):
    """interpolation="nearest" without labels: a MIP along voxel columns is numpy's max of each
    column's voxels through the TF (orthographic, one pixel per column, to 1e-6), where trilinear
    sampling at the same samples gives the same maximum only because samples hit voxel centres
    on x and y: between the z samples the nearest MIP never exceeds the largest voxel."""
    rng = np.random.default_rng(5)
    vol = vkvol.Volume(rng.random((9, 7, 6)).astype(np.float32))
    cam, size = _column_view(vol)
    grey = TransferFunction.from_points([(0, 0, 0, 0), (1, 1, 1, 1)], [(0, 1), (1, 1)])
    res = renderer.render(vol, cam, size=size, tf=grey, value_range=(0, 1), mode="mip", interpolation="nearest",
                          jitter=False, step=0.37)
    want = vol.data.max(axis=0)[::-1]
    np.testing.assert_allclose(res.rgba[..., 0], want, atol=1e-5)


def _two_labels(n=32):
    """Label 20 in a ball, 0 around it: where they meet, trilinear blending passes through 10."""
    idx = np.arange(n) - (n - 1) / 2
    z, y, x = np.meshgrid(idx, idx, idx, indexing="ij")
    return vkvol.Volume(np.where(x * x + y * y + z * z <= (0.35 * n) ** 2, 20, 0).astype(np.uint8))


TWO = LabelTable([Label(0, "background", (0, 0, 0), 0.0), Label(10, "ten", (0, 1, 0)), Label(20, "twenty", (1, 0, 0))])
VIEWS = [dict(azimuth=a, elevation=e) for a, e in ((0, 0), (37, 20), (120, -45), (200, 70))]


@pytest.mark.parametrize("table", [TWO, LabelTable.auto()], ids=["table", "auto"])
def test_two_labels_never_show_label_10(renderer, table):
    """The two-label volume (0 and 20) shows no pixel in label 10's colour at any of four views:
    unlit, every pixel's colour over its alpha is label 20's table colour (to 1e-5); lit (a
    headlight, Blinn/Phong with white specular), label 20's colour shaded keeps g == b where
    label 10's green (table) or cyan (auto) would raise g above b. The control: the same volume as
    a scalar field, linearly interpolated through a TF that is green at 10 and red at 20, does
    show green at the ball's rim."""
    vol = _two_labels()
    c20 = table.rgba(21)[20, :3].astype(np.float64)
    c10 = table.rgba(21)[10, :3].astype(np.float64)
    assert np.abs(c10 - c20).max() > 0.3
    for view in VIEWS:
        cam = vkvol.default_camera(vol, **view)
        flat = renderer.render(vol, cam, size=(40, 40), labels=table, lights=())
        a = flat.rgba[..., 3]
        seen = a > 1e-4
        assert seen.mean() > 0.08
        np.testing.assert_allclose(flat.rgba[..., :3][seen] / a[seen, None], np.broadcast_to(c20, (seen.sum(), 3)),
                                   atol=1e-5)
        lit = renderer.render(vol, cam, size=(40, 40), labels=table)
        rgb = lit.rgba[..., :3]
        if table is TWO:  # red: diffuse only in r, the specular adds equally to r, g and b
            assert np.abs(rgb[..., 1] - rgb[..., 2]).max() < 1e-5
            assert (rgb[..., 0] - rgb[..., 1]).max() > 0.2
        else:  # label 20's auto colour, shaded: every pixel is k c20 + s (1, 1, 1)
            k = (rgb[..., 0] - rgb[..., 2]) / (c20[0] - c20[2])
            np.testing.assert_allclose(rgb[..., 1] - rgb[..., 2], k * (c20[1] - c20[2]), atol=1e-5)
    halo_tf = TransferFunction.from_points([(0, 0, 1, 0), (0.74, 0, 1, 0), (0.76, 1, 0, 0), (1, 1, 0, 0)],
                                           [(0, 0), (0.3, 0), (0.35, 1), (1, 1)])
    halo = renderer.render(vol, vkvol.default_camera(vol, **VIEWS[1]), size=(40, 40), tf=halo_tf, value_range=(0, 20),
                           lights=())
    assert (halo.rgba[..., 1] - halo.rgba[..., 2]).max() > 0.2


@pytest.mark.parametrize("hidden", [5, 20, 1])
def test_hiding_a_label_removes_exactly_its_voxels(renderer, hidden):
    """Hiding a label renders as the volume with that label's voxels set to 0 (to 1e-6, lit, so the
    normals of the smoothed mask agree too), and needs no new pipeline and no upload: the same
    resident volume, only the label table changes."""
    vol = label_phantom(32)
    table = label_phantom_table().with_opacity(1, 0.02)
    kw = dict(size=(48, 48), labels=table)
    cam = vkvol.default_camera(vol, azimuth=30, elevation=25)
    full = renderer.render(vol, cam, **kw).rgba
    resident = renderer.upload(vol)
    count = renderer.program.pipeline_count()
    got = renderer.render(vol, cam, **{**kw, "labels": table.hide(hidden)}).rgba
    assert renderer.program.pipeline_count() == count and renderer.upload(vol) is resident
    edited = vol.data.copy()
    edited[edited == hidden] = 0
    want = renderer.render(vkvol.Volume(edited), cam, **kw).rgba
    np.testing.assert_allclose(got, want, atol=1e-6)
    assert np.abs(got - full).max() > 0.05


def test_show_keeps_only_the_listed_labels(renderer):
    """show(4, 20) renders as the volume with every other label set to 0 (to 1e-6)."""
    vol = label_phantom(32)
    table = label_phantom_table()
    cam = vkvol.default_camera(vol, azimuth=200, elevation=-30)
    got = renderer.render(vol, cam, size=(40, 40), labels=table.show(4, 20)).rgba
    edited = np.where(np.isin(vol.data, (4, 20)), vol.data, 0).astype(np.uint8)
    want = renderer.render(vkvol.Volume(edited), cam, size=(40, 40), labels=table).rgba
    np.testing.assert_allclose(got, want, atol=1e-6)


def _over(c, l, k):
    """The overlay rule (labels.glsl overlay_over) in numpy."""
    k = k * l[3]
    if k <= 0:
        return c
    a = k + (1 - k) * c[3]
    return np.concatenate([(k * l[:3] + (1 - k) * c[3] * c[:3]) / a, [a]])


def test_overlay_composites_the_label_layer_over_each_sample(renderer):
    """A constant intensity volume (one TF colour and opacity everywhere) under a label volume on the
    same grid: along voxel columns (orthographic, no jitter, no lights, step 0.5, no early
    termination) every pixel is numpy's front-to-back composite of the over rule at each sample's
    nearest label, to 1e-5; with every label hidden the image is the intensity volume's alone."""
    rng = np.random.default_rng(9)
    shape = (10, 6, 5)
    vol = vkvol.Volume(np.full(shape, 0.5, np.float32))
    seg = vkvol.Volume(np.where(rng.random(shape) < 0.4, rng.integers(1, 4, shape), 0).astype(np.uint8))
    tf = TransferFunction.from_points([(0, 0.2, 0.4, 0.9), (1, 0.2, 0.4, 0.9)], [(0, 0.1), (1, 0.1)])
    table = LabelTable([Label(1, "a", (1, 0, 0), 1.0), Label(2, "b", (0, 1, 0), 0.5), Label(3, "c", (0, 0, 1), 0.0)])
    cam, size = _column_view(vol)
    kw = dict(size=size, tf=tf, value_range=(0, 1), lights=(), jitter=False, ert=1.0, step=0.5)
    res = renderer.render(vol, cam, overlay=seg, labels=table, overlay_opacity=0.8, **kw)
    c = tf.table(layout.TF_WIDTH)[128].astype(np.float64)
    c = np.concatenate([c[:3], [c[3]]])
    rgba = table.rgba(4).astype(np.float64)
    nz = shape[0]
    zs = (nz - 1) - (np.arange(2 * (nz - 1)) + 0.5) * 0.5
    want = np.zeros(size[::-1] + (4,))
    for y in range(shape[1]):
        for x in range(shape[2]):
            acc = np.zeros(4)
            for z in zs:
                s = _over(c, rgba[seg.data[int(np.floor(z + 0.5)), y, x]], 0.8)
                a = 1 - (1 - s[3]) ** 0.5
                acc[:3] += (1 - acc[3]) * a * s[:3]
                acc[3] += (1 - acc[3]) * a
            want[shape[1] - 1 - y, x] = acc
    np.testing.assert_allclose(res.rgba, want, atol=1e-5)
    alone = renderer.render(vol, cam, **kw).rgba
    hidden = renderer.render(vol, cam, overlay=seg, labels=table.hide(1, 2, 3), **kw).rgba
    np.testing.assert_allclose(hidden, alone, atol=1e-6)
    assert np.abs(res.rgba - alone).max() > 0.1


def test_overlay_over_the_head_changes_only_where_labels_are(renderer):
    """A thresholded mask of the MRI head as its overlay: the lit image differs from the head's alone
    only on rays that meet a labelled voxel's neighbourhood, and a hidden overlay is the head's
    own image (to 1e-6)."""
    head = vkvol.phantom("head")
    mask = np.zeros(head.data.shape, np.uint8)
    mask[:, :, : head.data.shape[2] // 2][head.data[:, :, : head.data.shape[2] // 2] > 80] = 1
    seg = vkvol.Volume(mask)
    kw = dict(size=(40, 40))
    alone = renderer.render(head, **kw).rgba
    over = renderer.render(head, overlay=seg, overlay_opacity=0.6, **kw).rgba
    hidden = renderer.render(head, overlay=seg, labels=LabelTable.auto().hide(1), **kw).rgba
    np.testing.assert_allclose(hidden, alone, atol=1e-6)
    assert np.abs(over - alone).max() > 0.05


def test_empty_space_skipping_is_exact_with_labels(renderer):
    """Skipping bricks by label visibility renders what marching every sample does (to 1e-6): a
    label volume with hidden labels, and an overlay whose labels lie where the intensity's TF is
    clear (the overlay alone makes those bricks occupied)."""
    vol = label_phantom(32)
    table = label_phantom_table().hide(1, 6)
    cam = vkvol.default_camera(vol, azimuth=150, elevation=10)
    a = renderer.render(vol, cam, size=(40, 40), labels=table).rgba
    b = renderer.render(vol, cam, size=(40, 40), labels=table, skip_empty=False).rgba
    np.testing.assert_allclose(a, b, atol=1e-6)
    assert a[..., 3].max() > 0.5
    clear = TransferFunction.from_points([(0, 1, 1, 1), (1, 1, 1, 1)], [(0, 0), (0.5, 0), (0.6, 1), (1, 1)])
    intensity = vkvol.Volume(np.where(np.isin(vol.data, (0, 1)), 0.0, 1.0).astype(np.float32))
    seg = vkvol.Volume(np.where(vol.data == 1, 1, 0).astype(np.uint8))
    kw = dict(size=(40, 40), tf=clear, value_range=(0, 1), overlay=seg, overlay_opacity=0.3)
    a = renderer.render(intensity, cam, **kw).rgba
    b = renderer.render(intensity, cam, skip_empty=False, **kw).rgba
    alone = renderer.render(intensity, cam, size=(40, 40), tf=clear, value_range=(0, 1)).rgba
    np.testing.assert_allclose(a, b, atol=1e-6)
    assert np.abs(a - alone).max() > 0.05


@pytest.mark.parametrize("options,words", [
    (dict(labels="auto", interpolation="linear"), "nearest voxel"),
    (dict(labels="auto", mode="mip"), "mode dvr"),
    (dict(labels="auto", gradient="precomputed"), "smoothed label mask"),
    (dict(labels="auto", shadows="rays"), "shadows"),
    (dict(overlay=vkvol.Volume(np.zeros((2, 2, 2), np.uint8)), iso=[vkvol.Iso(0.5)]), "iso values"),
    (dict(labels="labels.txt"), "LabelTable"),
    (dict(overlay=np.zeros((2, 2, 2))), "Volume"),
    (dict(overlay_opacity=1.5), "overlay opacity"),
    (dict(interpolation="cubic"), "linear or nearest"),
    (dict(interpolation="nearest", mode="pathtrace"), "path tracer"),
])
def test_bad_settings_say_what_is_wrong(options, words):
    with pytest.raises(VkvolError, match=words):
        RenderSettings(**options)


def test_bad_volumes_say_what_is_wrong(renderer):
    with pytest.raises(VkvolError, match="from 0 to 65535"):
        renderer.render(vkvol.Volume(np.full((4, 4, 4), -3, np.int16)), size=(8, 8), labels="auto")
    with pytest.raises(VkvolError, match="differs from the volume"):
        renderer.render(vkvol.phantom("sphere", 8), size=(8, 8), overlay=vkvol.Volume(np.zeros((4, 8, 8), np.uint8)))


# -- tables and files ---------------------------------------------------------------------------

SLICER = """# Color table file GenericColors.txt
# 4 values
0 Background 0 0 0 0
1 tissue 128 174 128 255
2 bone 241 214 145
20 vessel 216 101 79 128
"""

ITKSNAP = """################################################
# ITK-SnAP Label Description File
# IDX   -R-  -G-  -B-  -A--  VIS MSH  LABEL
################################################
    0     0    0    0        0  0  0    "Clear Label"
    1   255    0    0        1  1  1    "Left lung"
    5     0  255    0      0.5  0  1    "Heart muscle"
"""


def test_slicer_and_itksnap_files_parse(tmp_path):
    """A 3D Slicer table (A optional) and an ITK-SNAP description (A 0..1, VIS) give the labels,
    names, sRGB colours, opacities and visibility they list; a Slicer file vkvol writes reads back."""
    (tmp_path / "s.txt").write_text(SLICER)
    t = LabelTable.read(tmp_path / "s.txt")
    assert [x.value for x in t.labels] == [0, 1, 2, 20]
    assert t.entry(2).name == "bone" and t.entry(2).opacity == 1.0
    np.testing.assert_allclose(t.entry(20).color, (216 / 255, 101 / 255, 79 / 255))
    assert t.entry(20).opacity == pytest.approx(128 / 255)
    assert not t.is_visible(0) and t.is_visible(1)
    (tmp_path / "i.txt").write_text(ITKSNAP)
    k = LabelTable.read(tmp_path / "i.txt")
    assert k.entry(1).name == "Left lung" and k.entry(5).name == "Heart muscle"
    assert k.entry(5).opacity == 0.5 and not k.is_visible(5) and k.is_visible(1)
    assert k.rgba(6)[5, 3] == 0 and k.rgba(6)[1, 3] == 1
    write_slicer(tmp_path / "w.txt", t, [0, 1, 2, 20])
    back = LabelTable.read(tmp_path / "w.txt")
    for v in (0, 1, 2, 20):
        assert back.entry(v).color == pytest.approx(t.entry(v).color)
        assert back.entry(v).opacity == pytest.approx(t.entry(v).opacity, abs=1 / 510)


@pytest.mark.parametrize("text,words", [
    ("", "no labels"),
    ("# only a comment\n", "no labels"),
    ("1 tissue 128 174\n", "line 1"),
    ("1 tissue 128 174 300 255\n", "from 0 to 255"),
    ("x tissue 1 2 3 4\n", "the label"),
    ("70000 big 1 2 3 4\n", "65535"),
    ("1 a 1 2 3 4\n1 b 1 2 3 4\n", "listed again"),
    ('  1 255 0 0 1.5 1 1 "L"\n', "opacity"),
    ('  1 255 0 0 1 1 "L"\n', "ITK-SNAP"),
    ('  1 255 0 0 1 1 1 "L\n', "quote"),
])
def test_bad_colour_tables_say_what_and_where(text, words):
    with pytest.raises(VkvolError, match=words):
        parse(text, "bad.txt")


def test_auto_table_cycles_and_keeps_zero_clear():
    """auto: label 0 transparent, label k the cycle's colour (k - 1) % 20, opaque; hide and show
    only change visibility."""
    t = LabelTable.auto()
    rgba = t.rgba(45)
    assert rgba[0, 3] == 0 and np.all(rgba[1:, 3] == 1)
    np.testing.assert_allclose(rgba[21], rgba[1])
    assert t.entry(3).color == pytest.approx(tuple(c / 255 for c in CYCLE[2]))
    assert t.hide(3).rgba(45)[3, 3] == 0 and t.hide(3).rgba(45)[4, 3] == 1
    assert np.flatnonzero(t.show(2, 7).rgba(45)[:, 3]).tolist() == [2, 7]
    assert parse_label_list("3,5,10-12") == (3, 5, 10, 11, 12)
    with pytest.raises(VkvolError, match="integer"):
        parse_label_list("3,x")
    assert label_counts(np.array([[[0, 2, 2], [7, 0, 0]]], np.uint16)) == {0: 3, 2: 2, 7: 1}


# -- the command line ---------------------------------------------------------------------------

def _vkvol(*args, cwd):
    return subprocess.run([sys.executable, "-m", "vkvol", *map(str, args)], capture_output=True, text=True,
                          cwd=cwd, timeout=300, env=dict(os.environ))


@pytest.fixture
def frog(tmp_path):
    """The label phantom as a .npy and its table as a 3D Slicer file."""
    vol = label_phantom(24)
    np.save(tmp_path / "frog.npy", vol.data)
    write_slicer(tmp_path / "frog.txt", label_phantom_table(), [0, 1, 2, 3, 4, 5, 6, 7, 8, 20])
    return vol


def test_cli_scene_round_trip(tmp_path, frog):
    """--labels FILE, --label-hide, --overlay and --overlay-opacity reach the render, go into the saved
    scene, and the scene renders the same image again; hiding a label changes the image; a JSON
    scene takes labels = "auto"."""
    from vkvol.util.imageio import read_image
    common = ("--size", "24x24", "--no-jitter")
    p = _vkvol("render", "frog.npy", "--labels", "frog.txt", "--label-hide", "1", *common, "-o", "a.exr",
               "--save-scene", "a.toml", cwd=tmp_path)
    assert p.returncode == 0, p.stderr
    text = (tmp_path / "a.toml").read_text()
    assert f'labels = "{tmp_path / "frog.txt"}"' in text and 'label_hide = "1"' in text
    p = _vkvol("render", "--scene", "a.toml", "-o", "b.exr", cwd=tmp_path)
    assert p.returncode == 0, p.stderr
    a, b = read_image(tmp_path / "a.exr"), read_image(tmp_path / "b.exr")
    np.testing.assert_array_equal(a, b)
    p = _vkvol("render", "frog.npy", "--labels", "frog.txt", *common, "-o", "c.exr", cwd=tmp_path)
    assert p.returncode == 0 and np.abs(read_image(tmp_path / "c.exr") - a).max() > 0.05
    p = _vkvol("render", "phantom:sphere:24", "--overlay", "frog.npy", "--overlay-opacity", "0.8", *common,
               "-o", "o.exr", "--save-scene", "o.toml", cwd=tmp_path)
    assert p.returncode == 0, p.stderr
    text = (tmp_path / "o.toml").read_text()
    assert f'overlay = "{tmp_path / "frog.npy"}"' in text and "overlay_opacity = 0.8" in text
    (tmp_path / "j.json").write_text('{"volume": "frog.npy", "labels": "auto", "interpolation": "nearest", '
                                     '"size": [16, 16]}')
    p = _vkvol("render", "--scene", "j.json", "-o", "j.png", "--save-scene", "j.toml", cwd=tmp_path)
    assert p.returncode == 0, p.stderr
    assert 'labels = "auto"' in (tmp_path / "j.toml").read_text()


@pytest.mark.parametrize("args,words", [
    (("--labels", "missing.txt"), "no such file"),
    (("--labels", "bad.txt"), "line 2"),
    (("--labels", "auto", "--label-hide", "x"), "integer labels"),
    (("--label-hide", "3"), "need --labels"),
    (("--labels", "auto", "--interpolation", "linear"), "nearest voxel"),
    (("--labels", "auto", "--mode", "mip"), "mode dvr"),
    (("--overlay", "small.npy"), "differs from the volume"),
    (("--overlay", "frog.npy", "--overlay-opacity", "2"), "--overlay-opacity"),
])
def test_cli_bad_input_is_one_line_and_exit_2(tmp_path, frog, args, words):
    (tmp_path / "bad.txt").write_text("0 background 0 0 0 0\n1 tissue 1 2\n")
    np.save(tmp_path / "small.npy", np.zeros((4, 4, 4), np.uint8))
    p = _vkvol("render", "frog.npy", "--size", "8x8", *args, "-o", "x.png", cwd=tmp_path)
    assert p.returncode == 2, (p.returncode, p.stderr)
    lines = [line for line in p.stderr.splitlines() if line.strip()]
    assert len(lines) == 1 and "Traceback" not in p.stderr, p.stderr
    assert words.lower() in lines[0].lower(), lines[0]
    assert not (tmp_path / "x.png").exists()


def test_info_shows_the_labels_and_their_table(tmp_path, frog):
    """vkvol info FILE --labels TABLE: the label count and range, the shown count, and one line per
    label with its name, colour, opacity, visibility and voxel count (numpy's)."""
    p = _vkvol("info", "frog.npy", "--labels", "frog.txt", cwd=tmp_path)
    assert p.returncode == 0, p.stderr
    counts = dict(zip(*np.unique(frog.data, return_counts=True)))
    assert f"{len(counts)} labels in the volume (0..20)" in p.stdout
    leg = next(line for line in p.stdout.splitlines() if " leg " in line)
    assert "#2ba12b" in leg and leg.split()[-1] == str(counts[20])
    p = _vkvol("info", "--labels", "auto", cwd=tmp_path)
    assert p.returncode == 0 and "colour cycle" in p.stdout
    p = _vkvol("info", "--labels", "missing.txt", cwd=tmp_path)
    assert p.returncode == 2 and len(p.stderr.strip().splitlines()) == 1


def test_capped_cut_shows_the_labels_on_the_plane(renderer):
    """A capping plane through the label volume: where the cut face is drawn (its AOV position on the
    plane), an opaque label's face is that label's table colour at the nearest voxel of the face
    point, to 1e-5 (unlit, auto table), and the cut changes the image."""
    vol = label_phantom(32)
    cut = 15.25  # keep x >= 15.25: the face's nearest voxels are x = 15
    cam = Camera(position=(-100.0, 15.5, 15.5), target=(0.0, 15.5, 15.5), up=(0, 0, 1), ortho_height=32.0)
    kw = dict(size=(32, 32), labels="auto", lights=(), jitter=False, aov=True)
    res = renderer.render(vol, cam, clip=[vkvol.Plane((1, 0, 0), point=(cut, 0, 0))], clip_cap=True, **kw)
    plain = renderer.render(vol, cam, **kw)
    P = res.aov["P"]
    on = np.isfinite(P[..., 0]) & (np.abs(P[..., 0] - cut) < 1e-3)
    q = np.clip(np.floor(P[on] + 0.5).astype(int), 0, 31)
    labels = vol.data[q[:, 2], q[:, 1], q[:, 0]]
    assert on.sum() > 50 and (labels > 0).all()
    want = LabelTable.auto().rgba(21)[labels]
    np.testing.assert_allclose(res.rgba[on][:, :3], want[:, :3], atol=1e-5)
    assert np.abs(res.rgba - plain.rgba).max() > 0.1


def test_label_events_and_bricks_are_categorical():
    """A visible label makes no neighbour visible: the events are the runs of visible labels
    +- 0.5 (beyond four runs the closest merge, a superset), and a brick is occupied only when a
    visible label lies in its label range; hiding labels changes no specialization constant."""
    from vkvol.classify.labels import label_brick_values, label_events
    from vkvol.frame.facts import VolumeFacts
    from vkvol.frame.pack import pack_frame
    from vkvol.sources.upload import Upload
    alpha = np.array([0, 1, 0, 0, 1, 1, 0, 0.5, 0, 1, 0, 1], np.float32)
    lo, hi = label_events(alpha, 4)
    assert lo.tolist() == [0.5, 3.5, 8.5, 10.5] and hi.tolist() == [1.5, 7.5, 9.5, 11.5]  # 4-5 and 7 merged
    lo, hi = label_events(np.array([0, 1, 0, 0], np.float32), 4)
    assert (lo[0], hi[0]) == (0.5, 1.5) and np.all(lo[1:] > hi[1:])
    ranges = np.array([[0, 0], [2, 3], [2, 4], [6, 6]], np.float32)[None, None]  # labels as texels
    occupied = label_brick_values(ranges, 1.0, 0.0, alpha)[..., 0] >= layout.BRICK_OCCUPIED
    assert occupied.ravel().tolist() == [False, False, True, False]
    vol = label_phantom(16)
    facts = VolumeFacts.of(vol, Upload.choose(vol.data))
    cam = vkvol.default_camera(vol)
    a = pack_frame(RenderSettings(labels="auto", size=(8, 8)), facts, cam)
    b = pack_frame(RenderSettings(labels=LabelTable.auto().hide(2, 5, 7), size=(8, 8)), facts, cam)
    assert a.constants == b.constants
    assert a.constants[layout.spec_id("LABELS")] == int(layout.LabelSource.VOLUME)
    assert a.constants[layout.spec_id("NEAREST")] == 1
