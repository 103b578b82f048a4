"""pack_frame is pure numpy: these tests run without a Vulkan device.

Each checks a packed value against an independent construction (closed forms, numpy), not
against the packing code's own helpers.
"""

from __future__ import annotations

import numpy as np
import pytest

import vkvol
from vkvol.contract import layout
from vkvol.classify.classification import TransferFunction2D
from vkvol.lighting.envmap import CubeMap
from vkvol.errors import VkvolError
from vkvol.frame.facts import VolumeFacts
from vkvol.frame.pack import opacity_roots, pack_frame, row_stride
from vkvol.scene.settings import Environment, RenderSettings
from vkvol.sources.upload import Upload


def facts_of(volume):
    return VolumeFacts.of(volume, Upload.choose(volume.data))


def ramp_u8(shape=(6, 7, 8)):
    data = (np.arange(np.prod(shape)) % 256).astype(np.uint8).reshape(shape)
    return vkvol.Volume(data, spacing=(0.5, 1.0, 2.0), origin=(-3.0, 4.0, 10.0))


def pack(volume=None, camera=None, **options):
    volume = volume if volume is not None else vkvol.phantom("sphere", 16)
    camera = camera or vkvol.default_camera(volume)
    return pack_frame(RenderSettings.build(**options), facts_of(volume), camera)


def test_passes_are_listed_in_order_with_what_they_read_and_write():
    """A default DVR frame uploads the TF, finds brick ranges, fills the brick table and ray-casts;
    the precomputed modes add the gradient pass, a 2D TF and an environment their uploads, MIP
    and skip_empty=False drop the bricks. The raycast pass reads everything written before it."""
    names = lambda f: [p.name for p in f.passes]  # noqa: E731
    assert names(pack()) == ["tf", "brick_ranges", "bricks", "raycast"]
    assert names(pack(gradient="precomputed16")) == ["tf", "gradients", "brick_ranges", "bricks", "raycast"]
    assert names(pack(mode="mip")) == ["tf", "raycast"]
    assert names(pack(skip_empty=False)) == ["tf", "raycast"]
    cube = CubeMap(np.ones((6, 4, 4, 3), np.float32))
    tf2d = TransferFunction2D.from_boxes([(0, 1, 0, 1, (1, 1, 1, 1))], m_max=1.0)
    frame = pack(env=Environment(cube), tf2d=tf2d, skip_empty=False)
    assert names(frame) == ["tf", "tf2d", "env", "raycast"]
    raycast = frame.passes[-1]
    assert set(raycast.reads) == {"tf", "tf2d", "env"} and raycast.writes == ("rgba",)
    assert pack(aov=True, count=True).passes[-1].writes == ("rgba", "aov", "counters")
    grad = pack(gradient="precomputed").passes[1]
    assert grad.reads == ("volume",) and grad.writes == ("gradient_rgba8",)


def test_texel_to_u_maps_recover_the_windowed_value():
    """For 8-bit data stored as R16 UNORM (t = v / 255), u = t * value_scale + value_offset is
    (v - lo) / (hi - lo) for every value; the stored-alpha map of the precomputed images gives
    the same u from s = t * s_scale + s_offset."""
    vol = ramp_u8()
    lo, hi = 20.0, 200.0
    facts = facts_of(vol)
    frame = pack(vol, value_range=(lo, hi))
    v = frame.params["volume"]
    values = np.arange(256, dtype=np.float64)
    t = values / 255.0
    want = (values - lo) / (hi - lo)
    np.testing.assert_allclose(t * v["value_scale"] + v["value_offset"], want, atol=2e-6)
    s = t * facts.s_scale + facts.s_offset
    np.testing.assert_allclose(s * v["stored_scale"] + v["stored_offset"], want, atol=2e-6)
    assert frame.window == (lo, hi)


def test_volume_geometry_is_packed_as_declared():
    """origin, spacing, min spacing, dims (x, y, z) and 1/dims of a volume indexed [z, y, x]."""
    vol = ramp_u8((6, 7, 8))
    v = pack(vol).params["volume"]
    np.testing.assert_array_equal(v["dims"], [8, 7, 6])
    np.testing.assert_allclose(v["inv_dims"], [1 / 8, 1 / 7, 1 / 6], rtol=1e-7)
    np.testing.assert_allclose(v["spacing"], vol.spacing)
    np.testing.assert_allclose(v["origin"], vol.origin)
    assert v["min_spacing"] == 0.5


def test_perspective_camera_spans_the_field_of_view():
    """The ray through the top edge's middle makes half the vertical field of view with the
    view direction; right is perpendicular to up and scaled by the aspect ratio; forward points
    from the eye at the target."""
    vol = vkvol.phantom("sphere", 16)
    cam = vkvol.Camera(position=(10.0, -20.0, 5.0), target=(1.0, 2.0, 3.0), fov=50.0)
    c = pack(vol, cam, size=(300, 200)).params["camera"]
    fwd = np.asarray(c["forward"], float)
    np.testing.assert_allclose(fwd, (np.subtract((1, 2, 3), (10, -20, 5)) / np.linalg.norm((-9, 22, -2))), atol=1e-6)
    top = fwd + np.asarray(c["up"], float)
    angle = np.degrees(np.arccos(top @ fwd / np.linalg.norm(top)))
    assert angle == pytest.approx(25.0, abs=1e-4)
    assert abs(np.dot(c["right"], c["up"])) < 1e-6
    assert np.linalg.norm(c["right"]) == pytest.approx(1.5 * np.linalg.norm(c["up"]), rel=1e-6)
    assert c["orthographic"] == 0


def test_lights_are_resolved_in_world_space_with_their_kind_in_a_mask():
    """A headlight points from the target to the eye; a point light keeps its world position and
    sets its bit in POINT_LIGHTS; colours are colour * intensity."""
    vol = vkvol.phantom("sphere", 16)
    cam = vkvol.Camera(position=(0.0, -10.0, 0.0), target=(0.0, 0.0, 0.0))
    point = vkvol.Light("point", vector=(1.0, 2.0, 3.0), intensity=2.0, color=(1.0, 0.5, 0.25))
    frame = pack(vol, cam, lights=[vkvol.Light.headlight(), point])
    lights = frame.params["lighting"]["lights"]
    np.testing.assert_allclose(lights[0]["position"], (0, -1, 0), atol=1e-6)
    np.testing.assert_allclose(lights[1]["position"], (1, 2, 3))
    np.testing.assert_allclose(lights[1]["color"], (2.0, 1.0, 0.5))
    assert (lights[0]["is_point"], lights[1]["is_point"]) == (0, 1)
    assert frame.constants[layout.spec_id("POINT_LIGHTS")] == 0b10
    assert frame.constants[layout.spec_id("LIGHT_COUNT")] == 2


@pytest.mark.parametrize("step,roots", [(1.0, 0), (0.5, 1), (0.25, 2), (0.125, 3), (0.3, -1), (0.0625, -1), (2.0, -1)])
def test_opacity_roots_only_for_power_of_two_steps(step, roots):
    """1 - (1 - a)^step is k square roots exactly when step = 2^-k, k = 0..3."""
    assert opacity_roots(step) == roots
    assert pack(step=step).constants[layout.spec_id("OPACITY_ROOTS")] == roots


def test_event_intervals_cover_each_visible_bump():
    """A TF with two separate opacity bumps gives two visible u intervals (EVENT_COUNT 2), each
    containing its bump, and nothing visible between them."""
    tf = vkvol.TransferFunction.from_points([(0, 1, 1, 1), (1, 1, 1, 1)],
                                            [(0, 0), (0.2, 0), (0.25, 0.5), (0.3, 0), (0.7, 0), (0.75, 1), (0.8, 0),
                                             (1, 0)])
    frame = pack(tf=tf, value_range=(0, 1))
    m = frame.params["march"]
    assert frame.constants[layout.spec_id("EVENT_COUNT")] == 2
    lo, hi = m["event_lo"][:2], m["event_hi"][:2]
    assert lo[0] <= 0.25 <= hi[0] and lo[1] <= 0.75 <= hi[1]
    assert hi[0] < 0.5 < lo[1]


def test_iso_values_are_in_window_units_with_tf_colours():
    """Iso values become u = (v - lo) / (hi - lo); one without a colour takes the TF's colour
    at u, one with a colour keeps it."""
    tf = vkvol.TransferFunction.from_points([(0, 0, 0, 0), (1, 1, 0.5, 0.25)], [(0, 0), (1, 1)])
    frame = pack(mode="iso", iso=[vkvol.Iso(30.0), vkvol.Iso(70.0, (0, 1, 0), 0.5)], tf=tf, value_range=(10, 110))
    iso = frame.params["iso"]
    np.testing.assert_allclose(iso["value"].ravel()[:2], [0.2, 0.6], rtol=1e-6)
    np.testing.assert_allclose(iso["color"][0], [0.2, 0.1, 0.05, 1.0], atol=2e-3)
    np.testing.assert_allclose(iso["color"][1], [0, 1, 0, 0.5])
    assert frame.constants[layout.spec_id("ISO_COUNT")] == 2


def test_dispatch_covers_the_box_and_aovs_cover_the_image():
    """A small volume far away covers a small screen rectangle; AOVs need every pixel. The
    workgroup counts cover the rectangle."""
    vol = vkvol.phantom("sphere", 16)
    cam = vkvol.default_camera(vol, zoom=0.25)
    frame = pack(vol, cam, size=(200, 100))
    x0, y0, x1, y1 = frame.params["image"]["rect"]
    assert 0 < x0 < x1 < 200 and 0 < y0 < y1 < 100
    groups = frame.passes[-1].args["groups"]
    assert groups[0] * 8 >= x1 - x0 and groups[1] * 8 >= y1 - y0
    assert tuple(pack(vol, cam, size=(200, 100), aov=True).params["image"]["rect"]) == (0, 0, 200, 100)


@pytest.mark.parametrize("rows", [1, 2, 3, 7, 64, 100, 2048])
def test_row_stride_is_a_bijection_on_cpu_and_identity_on_gpu(rows):
    stride = row_stride(rows, cpu_device=True)
    assert sorted(r * stride % rows for r in range(rows)) == list(range(rows))
    assert row_stride(rows, cpu_device=False) == 1


def test_precomputed_bricks_are_widened_by_the_stored_quantum():
    """RGBA8 stores the value to 1/255 of the data range: its brick ranges are widened by that
    in u; full-precision modes are not widened."""
    vol = ramp_u8()
    frame = pack(vol, gradient="precomputed", value_range=(0, 255))
    bricks = next(p for p in frame.passes if p.name == "bricks")
    assert bricks.args["margin"] == pytest.approx(2.0 / 255.0, rel=1e-5)
    plain = next(p for p in pack(vol, value_range=(0, 255)).passes if p.name == "bricks")
    assert plain.args["margin"] == 0.0


@pytest.mark.parametrize("options,words", [
    (dict(mode="iso"), "needs at least one iso value"),
    (dict(mode="mip", iso=[vkvol.Iso(0.5)]), "not mip"),
    (dict(step=0.0), "step must be between"),
    (dict(ert=0.0), "early ray termination"),
    (dict(gradient="sobel"), "unknown gradient mode"),
    (dict(mode="volume"), "unknown render mode"),
    (dict(gradient="precomputed", gradient_of="opacity"), "cannot be precomputed"),
    (dict(tf="default"), "TransferFunction.preset"),
    (dict(size=(0, 5)), "image size"),
    (dict(lights=[vkvol.Light.headlight()] * 9), "at most 8 lights"),
    (dict(gradient_opacity=[(1, 1), (0.5, 0)]), "increasing"),
    (dict(value_range=(5, 5)), "hi > lo"),
    (dict(fov=3), "unknown render option"),
])
def test_settings_refuse_bad_combinations_in_library_words(options, words):
    with pytest.raises(VkvolError) as exc:
        RenderSettings.build(**options)
    assert words in str(exc.value) and "--" not in str(exc.value)


def test_environment_refuses_negative_light_and_blur_outside_0_1():
    cube = CubeMap(np.ones((6, 4, 4, 3), np.float32))
    for kw, words in ((dict(intensity=-1), "intensity"), (dict(blur=5), "blur"), (dict(up=(0, 0, 0)), "up")):
        with pytest.raises(VkvolError, match=words):
            Environment(cube, **kw)
    with pytest.raises(VkvolError, match="needs a normal"):
        RenderSettings.build(env=Environment(cube), gradient="directional-central")


def test_settings_are_frozen_and_replace_builds_new_ones():
    s = RenderSettings.build(size=(32, 16), mode="ISO", iso=[vkvol.Iso(0.5)])
    assert s.mode == "iso" and s.size == (32, 16)
    with pytest.raises(AttributeError):
        s.step = 1.0  # type: ignore[misc]
    t = s.replace(step=0.25, value_range=(0, 2))
    assert (t.step, s.step) == (0.25, 0.5) and t.classification.value_range == (0.0, 2.0)
    assert s.classification.value_range is None


def test_pack_frame_needs_no_vulkan():
    """Packing a frame imports nothing that loads libvulkan: with the binding made unimportable
    a whole frame still packs (a subprocess, so other tests' imports do not count)."""
    import subprocess
    import sys
    code = ("import sys; sys.modules['vulkan'] = None\n"
            "import vkvol\nfrom vkvol.frame.pack import pack_frame\nfrom vkvol.frame.facts import VolumeFacts\nfrom vkvol.sources.upload import Upload\n"
            "v = vkvol.phantom('sphere', 8)\n"
            "f = pack_frame(vkvol.RenderSettings(gradient='precomputed16', aov=True), "
            "VolumeFacts.of(v, Upload.choose(v.data)), vkvol.default_camera(v))\n"
            "assert 'vkvol.gpu' not in sys.modules\nprint(len(f.passes))\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "5"
