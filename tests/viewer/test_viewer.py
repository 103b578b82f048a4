"""The interactive viewer on rendercanvas's offscreen canvas: scripted pointer, wheel and key
events go through the same handlers as a window's; the camera they make is checked against
Camera math written out here, and the refined frame against ``vkvol render`` of the viewer's
own scene text (a separate process)."""

from __future__ import annotations

import os
import subprocess
import sys

import numpy as np
import pytest

pytest.importorskip("rendercanvas", reason="rendercanvas is not installed (pip install 'vkvol[view]')")

import vkvol  # noqa: E402
from vkvol.util.imageio import read_image, read_metadata  # noqa: E402
from vkvol.util.math3d import look_at_basis  # noqa: E402

W, H = 40, 32
VOLUME = "phantom:sphere:24"


def cli(*args, cwd=None):
    return subprocess.run([sys.executable, "-m", "vkvol.cli", *map(str, args)], capture_output=True, text=True,
                          env=dict(os.environ), cwd=cwd, timeout=300)


@pytest.fixture
def viewer(renderer):
    v = vkvol.Viewer(VOLUME, canvas="offscreen", size=(W, H), renderer=renderer, idle=0.05)
    yield v
    v.close()


def orbit_camera(volume, azimuth, elevation, zoom=1.0):
    """The CLI's orbit camera of the phantom (vkvol.default_camera frames its bounding sphere)."""
    return vkvol.default_camera(volume, azimuth=azimuth, elevation=elevation, zoom=zoom)


def test_initial_camera_is_the_render_commands(viewer):
    """With no camera keys the viewer starts where `vkvol render` looks from: azimuth 60,
    elevation 20, zoom 1 (the phantom's bounding-sphere framing)."""
    expect = orbit_camera(viewer.state.volume, 60.0, 20.0)
    assert np.allclose(viewer.camera.position, expect.position, atol=1e-12)
    assert np.allclose(viewer.camera.target, expect.target, atol=1e-12)


def test_horizontal_drag_of_the_width_orbits_180_degrees(viewer):
    """A left drag across the whole canvas width turns the azimuth by -180 degrees (dragging
    right moves the camera to its left); a drag of a quarter of the height down raises the
    elevation by 45 degrees. Compared with Camera.orbit at the expected angles."""
    vol = viewer.state.volume
    viewer.drag((0, H / 2), (W, H / 2))
    expect = orbit_camera(vol, 60.0 - 180.0, 20.0)
    assert np.allclose(viewer.camera.position, expect.position, atol=1e-9)
    viewer.drag((5, 3), (5, 3 + H / 4))
    expect = orbit_camera(vol, 60.0 - 180.0, 20.0 + 45.0)
    assert np.allclose(viewer.camera.position, expect.position, atol=1e-9)
    # A drag of a fifth of the width to the left, made of 7 merged moves: +36 degrees.
    viewer.drag((W, 0), (W - W / 5, 0), steps=7)
    expect = orbit_camera(vol, 60.0 - 180.0 + 36.0, 65.0)
    assert np.allclose(viewer.camera.position, expect.position, atol=1e-9)
    assert np.allclose(viewer.camera.target, expect.target, atol=1e-12)


def test_elevation_stops_short_of_the_pole(viewer):
    """Dragging down by twice the height asks for +360 degrees of elevation; the orbit stops at
    89 degrees so that the view never looks along the up axis."""
    viewer.drag((0, 0), (0, 2 * H))
    expect = orbit_camera(viewer.state.volume, 60.0, 89.0)
    assert np.allclose(viewer.camera.position, expect.position, atol=1e-9)


def test_wheel_steps_zoom_by_1_1_each(viewer):
    """Each wheel step toward the screen divides the distance to the target by 1.1 (the view
    direction stays); steps away multiply it."""
    cam0 = viewer.camera
    d0 = np.linalg.norm(np.subtract(cam0.position, cam0.target))
    viewer.scroll(3)
    d3 = np.linalg.norm(np.subtract(viewer.camera.position, viewer.camera.target))
    assert d3 == pytest.approx(d0 / 1.1 ** 3, rel=1e-12)
    expect = orbit_camera(viewer.state.volume, 60.0, 20.0, zoom=1.1 ** 3)
    assert np.allclose(viewer.camera.position, expect.position, atol=1e-9)
    viewer.scroll(-5)
    d = np.linalg.norm(np.subtract(viewer.camera.position, viewer.camera.target))
    assert d == pytest.approx(d0 * 1.1 ** 2, rel=1e-12)


def test_wheel_zoom_of_an_orthographic_view_scales_its_height(renderer):
    """In an orthographic view a wheel step divides the view's height by 1.1."""
    with vkvol.Viewer(VOLUME, canvas="offscreen", size=(W, H), renderer=renderer, ortho=30.0) as v:
        v.scroll(2)
        assert v.camera.ortho_height == pytest.approx(30.0 / 1.21, rel=1e-12)


@pytest.mark.parametrize("button", ["right", "middle"])
def test_pan_keeps_the_target_under_the_pointer(viewer, button):
    """A right or middle drag by (dx, dy) pixels moves the view so that the old target, at the
    target's depth, projects (x right, y down) (dx, dy) pixels away from the canvas centre;
    the view direction does not change."""
    cam0 = viewer.camera
    dx, dy = 7.0, -4.0
    viewer.drag((10, 10), (10 + dx, 10 + dy), button=button)
    cam = viewer.camera
    right, up, forward = look_at_basis(cam.position, cam.target, cam.up)
    _, _, forward0 = look_at_basis(cam0.position, cam0.target, cam0.up)
    assert np.allclose(forward, forward0, atol=1e-12)
    rel = np.subtract(cam0.target, cam.position)
    depth = rel @ forward
    half_h = depth * np.tan(np.radians(cam.fov) / 2)  # world half-height at that depth
    px = (rel @ right) / half_h * (H / 2)
    py = -(rel @ up) / half_h * (H / 2)
    assert px == pytest.approx(dx, abs=1e-9) and py == pytest.approx(dy, abs=1e-9)


def test_interaction_frames_are_quarter_size_with_a_doubled_step(viewer, renderer):
    """While the button is held the frame is 1/4 of the canvas per side, rendered with twice the
    ray step: it equals Renderer.render of that smaller, coarser scene. After release the full
    frame comes back."""
    viewer.drag((0, 0), (W / 2, 0), release=False)
    coarse = viewer.draw()
    assert coarse.shape == (H // 4, W // 4, 4)
    assert viewer.stats["quality"] == "interaction"
    expect = renderer.render(viewer.state.volume, viewer.camera,
                             viewer.settings.replace(size=(W // 4, H // 4), step=2 * viewer.settings.step)).rgba
    assert np.abs(coarse - expect).max() <= 1e-6
    viewer.drag((W / 2, 0), (W / 2, 0))
    assert viewer.draw().shape == (H, W, 4)


def test_refined_frame_equals_vkvol_render_of_its_scene(viewer, tmp_path):
    """After a drag, a wheel zoom, a pan and a switch to MIP, once idle the viewer's frame
    equals (to 1e-6) what `vkvol render --scene` makes of viewer.scene in another process."""
    viewer.drag((0, 0), (13, 5))
    viewer.scroll(2)
    assert viewer.draw().shape == (H // 4, W // 4, 4)  # the wheel is not idle yet
    viewer.drag((0, 0), (3, -2), button="right")
    viewer.key("m")
    assert viewer.settings.mode == "mip"
    viewer.wait_idle()
    frame = viewer.draw()
    assert frame.shape == (H, W, 4) and viewer.stats["quality"] == "full"
    scene = tmp_path / "view.toml"
    scene.write_text(viewer.scene)
    out = tmp_path / "again.exr"
    proc = cli("render", "--scene", scene, "-o", out)
    assert proc.returncode == 0, proc.stderr
    again = read_image(out)
    assert again.shape == frame.shape
    assert np.abs(again - frame).max() <= 1e-6
    assert frame[..., 3].max() > 0.1  # the sphere is in view


def test_snapshot_round_trips_through_vkvol_render(viewer, tmp_path):
    """viewer.snapshot writes the full-quality frame through vkvol.save with the scene in its
    metadata; `vkvol render --scene SNAPSHOT` renders the same pixels."""
    viewer.drag((0, 0), (W / 3, H / 5))
    viewer.key("t")  # the next TF preset
    snap = tmp_path / "snap.exr"
    viewer.snapshot(snap)
    assert "vkvol:scene" in read_metadata(snap)
    out = tmp_path / "again.exr"
    proc = cli("render", "--scene", snap, "-o", out)
    assert proc.returncode == 0, proc.stderr
    assert np.abs(read_image(out) - read_image(snap)).max() <= 1e-6
    assert np.abs(read_image(snap) - viewer.render("full").rgba).max() <= 1e-6


def test_keys_switch_mode_gradient_tf_lights_and_reset(viewer):
    """m, g, t, l step through render modes (iso skipped without iso values, the path tracer
    and the additive projection included), gradient modes, TF presets and lightings; r returns
    to the first camera exactly."""
    seen = set()
    for _ in range(6):
        viewer.key("m")
        seen.add(viewer.settings.mode)
    assert seen == {"dvr", "mip", "minip", "average", "pathtrace", "additive"}
    viewer.key("g")
    assert viewer.settings.gradient != "central"
    tf0 = viewer.state.args.tf
    viewer.key("t")
    assert viewer.state.args.tf != tf0
    viewer.key("l")
    n0 = len(viewer.settings.lights)
    viewer.key("l")
    assert len(viewer.settings.lights) != n0
    home = viewer.camera
    viewer.drag((0, 0), (9, 9))
    assert viewer.camera != home
    viewer.key("r")
    assert viewer.camera == home


def test_iso_mode_keeps_its_values_across_mode_switches(renderer):
    """A scene with iso values visits iso mode; the values leave with MIP and come back."""
    with vkvol.Viewer(VOLUME, canvas="offscreen", size=(W, H), renderer=renderer, mode="iso", iso=["0.5"]) as v:
        modes = []
        for _ in range(7):  # pathtrace, additive, dvr, mip, minip, average, iso
            v.key("m")
            modes.append(v.settings.mode)
            assert bool(v.settings.iso) == (v.settings.mode in ("dvr", "iso"))
        assert "iso" not in modes[:-1] and modes[-1] == "iso"


def test_scene_file_and_options(renderer, tmp_path):
    """A scene file sets the view; keyword options win over it, as flags do."""
    scene = tmp_path / "s.toml"
    scene.write_text(f'volume = "{VOLUME}"\nmode = "mip"\nazimuth = 10.0\nsize = [20, 16]\n')
    with vkvol.Viewer(scene=scene, canvas="offscreen", renderer=renderer, mode="average") as v:
        assert v.settings.mode == "average" and v.settings.size == (20, 16)
        expect = orbit_camera(v.state.volume, 10.0, 20.0)
        assert np.allclose(v.camera.position, expect.position, atol=1e-12)
        assert v.draw().shape == (16, 20, 4)


def test_a_callers_canvas_sets_the_size(renderer):
    """A canvas made by the caller: the view renders at its size, not the settings'."""
    from rendercanvas.offscreen import RenderCanvas
    with vkvol.Viewer(VOLUME, canvas=RenderCanvas(size=(24, 20)), renderer=renderer, size=(W, H)) as v:
        assert v.draw().shape == (20, 24, 4) and "size = [24, 20]" in v.scene


def test_in_memory_volume(renderer, tmp_path):
    """A Volume object views like a file; its scene names no volume and says so."""
    vol = vkvol.phantom("sphere", 16)
    with vkvol.Viewer(vol, canvas="offscreen", size=(W, H), renderer=renderer) as v:
        frame = v.draw()
        assert "volume =" not in v.scene and "in-memory volume" in v.scene
        assert np.abs(frame - renderer.render(vol, v.camera, v.settings).rgba).max() == 0


@pytest.mark.parametrize("kwargs, words", [
    ({"bogus": 1}, "unknown viewer option"),
    ({"mode": "nope"}, "mode"),
    ({"size": (0, 5)}, "size"),
    ({"canvas": "nope"}, "unknown canvas"),
    ({"mode": "iso"}, "iso"),
])
def test_bad_options_are_vkvol_errors(renderer, kwargs, words):
    """Bad options raise VkvolError in words (the CLI prints them as one line)."""
    kwargs = {"canvas": "offscreen", **kwargs}
    with pytest.raises(vkvol.VkvolError, match=words):
        vkvol.Viewer(VOLUME, renderer=renderer, **kwargs)


def test_importing_vkvol_does_not_import_the_viewer():
    """`import vkvol` and `vkvol.Viewer` load neither rendercanvas nor vulkan: the canvas
    library loads when a viewer is made."""
    code = ("import sys, vkvol; a = 'rendercanvas' in sys.modules; vkvol.Viewer; "
            "print(a, 'rendercanvas' in sys.modules, 'vulkan' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.split() == ["False", "False", "False"]


@pytest.mark.parametrize("args, words", [
    (["--mode", "nope"], "vkvol view --help"),
    (["--size", "0x5"], "--size"),
    (["--fov=--"], "expected one argument"),
    (["--output", "x.png"], "unrecognized arguments"),
])
def test_vkvol_view_bad_flags_are_one_line(args, words):
    """`vkvol view` takes render's scene flags (not its output ones); a bad one is one line on
    stderr naming `vkvol view --help`, exit 2, before any window opens."""
    proc = cli("view", *args)
    assert proc.returncode == 2, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in proc.stderr and words in lines[0], proc.stderr


def test_vkvol_view_takes_negative_coordinates():
    """Signed values join their flags as for render (`--camera-pos -5,0,0`); here the parse
    succeeds and the command stops at the missing display."""
    env = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY")}
    proc = subprocess.run([sys.executable, "-m", "vkvol.cli", "view", "--camera-pos", "-5,0,0"], env=env,
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2 and "DISPLAY" in proc.stderr and "argument" not in proc.stderr, proc.stderr


def test_notebook_controls_change_the_scene(renderer, tmp_path, monkeypatch):
    """On a jupyter_rfb canvas the viewer displays as a widget: dropdowns for the TF preset,
    mode, gradient and environment and a window range slider, each changing the scene the
    next frame renders; a value the scene cannot take leaves it as it was and says why."""
    pytest.importorskip("jupyter_rfb", reason="jupyter_rfb is not installed (pip install 'vkvol[notebook]')")
    pytest.importorskip("ipywidgets", reason="ipywidgets is not installed (pip install 'vkvol[notebook]')")
    from rendercanvas.jupyter import RenderCanvas
    with vkvol.Viewer(VOLUME, canvas=RenderCanvas(size=(W, H)), renderer=renderer) as v:
        widget = v.widget
        assert "application/vnd.jupyter.widget-view+json" in v._repr_mimebundle_()
        (tf, mode), (gradient, env), (window, snapshot), (shadows, ao), canvas, status = (
            *(row.children for row in widget.children[:4]), *widget.children[4:])
        assert canvas is v.canvas and tf.value == "default"
        assert "pathtrace" in mode.options and list(shadows.options) == ["none", "volume", "rays"]
        shadows.value = "volume"
        ao.value = True
        assert (v.settings.shadows, v.settings.ao) == ("volume", True)
        shadows.value = "none"
        ao.value = False
        tf.value = "hot"
        mode.value = "mip"
        window.value = (0.1, 0.5)
        assert (v.state.args.tf, v.settings.mode, v.settings.classification.value_range) == ("hot", "mip", (0.1, 0.5))
        mode.value = "dvr"
        env.value = "sky"
        assert v.settings.env is not None
        gradient.value = "directional-central"  # estimates no normal: environment light needs one
        assert v.settings.gradient == "central" and "not applied" in status.value
        monkeypatch.chdir(tmp_path)
        (tmp_path / "vkvol-view-001.png").write_bytes(b"")  # taken: the next free name is used
        snapshot.click()
        assert "vkvol-view-002.png" in status.value
        assert read_metadata(tmp_path / "vkvol-view-002.png")["vkvol:scene"] == v.state.scene_json(v.camera, v.settings.size)


def test_desktop_canvas_without_a_display_is_a_vkvol_error(renderer, monkeypatch):
    """canvas='glfw' with no DISPLAY/WAYLAND_DISPLAY raises VkvolError before glfw is asked for
    a window (libglfw would abort the process)."""
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    with pytest.raises(vkvol.VkvolError, match="needs a desktop|not available"):
        vkvol.Viewer(VOLUME, canvas="glfw", renderer=renderer, size=(W, H))


def test_shadow_and_ao_keys_refine_to_vkvol_render(viewer, tmp_path):
    """h steps the shadows none -> volume -> rays -> none and o turns ambient occlusion on and
    off; after each, the refined frame equals (to 1e-6) `vkvol render --scene` of
    viewer.scene in another process, and differs from the unshadowed frame."""
    viewer.drag((0, 0), (W / 4, H / 8))
    plain = viewer.draw().copy()
    viewer.key("h")
    assert viewer.settings.shadows == "volume"
    shadowed = viewer.draw()
    assert viewer.stats["quality"] == "full"
    again = _render_scene(viewer.scene, tmp_path, "volume")
    assert np.abs(again - shadowed).max() <= 1e-6
    assert np.abs(shadowed - plain).max() > 1e-3  # the key changed the picture
    viewer.key("h")
    viewer.key("o")
    assert (viewer.settings.shadows, viewer.settings.ao) == ("rays", True)
    frame = viewer.draw()
    again = _render_scene(viewer.scene, tmp_path, "rays-ao")
    assert np.abs(again - frame).max() <= 1e-6
    viewer.key("h")
    viewer.key("o")
    assert (viewer.settings.shadows, viewer.settings.ao) == ("none", False)
    assert np.abs(viewer.draw() - plain).max() <= 1e-6


def _render_scene(text, tmp_path, name):
    scene = tmp_path / f"{name}.toml"
    scene.write_text(text)
    out = tmp_path / f"{name}.exr"
    proc = cli("render", "--scene", scene, "-o", out)
    assert proc.returncode == 0, proc.stderr
    return read_image(out)


def test_shadows_and_ao_wait_aside_for_projections(viewer):
    """Projections and the path tracer take no shadows or AO: switching to them sets the
    scene's shadows and AO aside, and dvr brings them back; h in a projection changes nothing
    and says why."""
    viewer.key("h")
    viewer.key("o")
    viewer.key("m")
    assert (viewer.settings.mode, viewer.settings.shadows, viewer.settings.ao) == ("mip", "none", False)
    viewer.key("h")
    assert viewer.settings.shadows == "none" and "shaded render mode" in viewer.stats["message"]
    for _ in range(5):  # minip, average, pathtrace, additive, dvr
        viewer.key("m")
    assert (viewer.settings.mode, viewer.settings.shadows, viewer.settings.ao) == ("dvr", "volume", True)


def _pathtracer(renderer, **kwargs):
    return vkvol.Viewer(VOLUME, canvas="offscreen", size=(W, H), renderer=renderer, idle=0.05,
                        mode="pathtrace", **kwargs)


def test_path_tracer_accumulates_to_its_render_while_idle(renderer):
    """In pathtrace mode each idle draw adds one batch of `every` samples and shows the mean so
    far (viewer.stats: spp of spp_target); after spp samples the frame equals
    Renderer.render(mode="pathtrace", spp=N) of the same scene to 1e-6 (the same samples,
    added in the same order), and later draws show it unchanged without rendering."""
    with _pathtracer(renderer, spp=7, every=3) as v:
        seen = []
        for _ in range(4):
            frame = v.draw()
            seen.append((v.stats["spp"], v.stats["spp_target"], v.stats["quality"]))
        assert seen == [(3, 7, "full"), (6, 7, "full"), (7, 7, "full"), (7, 7, "full")]
        assert v.stats["samples_per_s"] > 0 and "7/7 spp" in v.stats["title"]
        expect = renderer.render(v.state.volume, v.camera, v.settings.replace(spp=7)).rgba
        assert v.settings.mode == "pathtrace" and frame.shape == (H, W, 4)
        assert np.abs(frame - expect).max() <= 1e-6 and frame[..., 3].max() > 0.1
        three = renderer.render(v.state.volume, v.camera, v.settings.replace(spp=3)).rgba
        assert np.abs(three - expect).max() > 1e-4  # the partial mean is not the whole
        assert v.draw() is frame or np.array_equal(v.draw(), frame)


def test_input_restarts_the_path_tracers_accumulation(renderer):
    """A drag during accumulation: while the button is held the frame is the interaction one
    (1 sample per pixel at 1/4 size, equal to Renderer.render of those settings); on release
    the accumulation starts again from zero at the new camera and ends at its render. A key
    (a TF preset) restarts it too."""
    with _pathtracer(renderer, spp=6, every=2) as v:
        v.draw()
        v.draw()
        assert v.stats["spp"] == 4
        v.drag((0, 0), (W / 3, 0), release=False)
        coarse = v.draw()
        assert coarse.shape == (H // 4, W // 4, 4) and v.stats["quality"] == "interaction" and v.stats["spp"] == 1
        small = v.settings.replace(size=(W // 4, H // 4), step=2 * v.settings.step, spp=1)
        assert np.abs(coarse - renderer.render(v.state.volume, v.camera, small).rgba).max() <= 1e-6
        v.drag((W / 3, 0), (W / 3, 0))
        counts = []
        for _ in range(3):
            frame = v.draw()
            counts.append(v.stats["spp"])
        assert counts == [2, 4, 6]
        assert np.abs(frame - renderer.render(v.state.volume, v.camera, v.settings).rgba).max() <= 1e-6
        v.key("t")
        v.draw()
        assert v.stats["spp"] == 2
        for _ in range(2):
            frame = v.draw()
        assert np.abs(frame - renderer.render(v.state.volume, v.camera, v.settings).rgba).max() <= 1e-6


@pytest.mark.parametrize("batch_s, second", [(1e-9, 2), (1e9, 9)])
def test_path_tracing_batches_follow_the_time_per_batch(renderer, batch_s, second):
    """With no `every` given, the first idle draw path-traces one sample to measure its cost,
    then batches take batch_s / (cost of a sample) samples, from 1 to the scene's spp: a tiny
    batch_s adds one sample a draw (2 after the second), a huge one all 9 at once (started
    again after the measuring sample); the frame still ends at Renderer.render's."""
    with _pathtracer(renderer, spp=9, batch_s=batch_s) as v:
        v.draw()
        assert v.stats["spp"] == 1
        v.draw()
        assert v.stats["spp"] == second
        for _ in range(9):
            frame = v.draw()
        assert v.stats["spp"] == 9
        assert np.abs(frame - renderer.render(v.state.volume, v.camera, v.settings).rgba).max() <= 1e-6


@pytest.mark.parametrize("kwargs, words", [
    ({"interaction_spp": 0}, "interaction spp"),
    ({"batch_s": 0.0}, "batch seconds"),
    ({"every": 0}, "every must be"),
])
def test_bad_path_tracing_options_are_vkvol_errors(renderer, kwargs, words):
    with pytest.raises(vkvol.VkvolError, match=words):
        _pathtracer(renderer, **kwargs)


def test_interaction_frames_sweep_a_headlights_light_volume_coarser(renderer):
    """With volume shadows a headlight's light volume is swept again at every view, so
    interaction frames sweep it at quarter resolution: the frame equals Renderer.render of the
    small, coarse scene with shadow_resolution quarter; the refined frame is full resolution."""
    with vkvol.Viewer(VOLUME, canvas="offscreen", size=(W, H), renderer=renderer, shadows="volume") as v:
        assert v.settings.shadow_resolution == "full" and v.settings.lights[0].kind == "headlight"
        v.drag((0, 0), (W / 3, 0), release=False)
        coarse = v.draw()
        small = v.settings.replace(size=(W // 4, H // 4), step=2 * v.settings.step, shadow_resolution="quarter")
        assert np.abs(coarse - renderer.render(v.state.volume, v.camera, small).rgba).max() <= 1e-6
        v.drag((W / 3, 0), (W / 3, 0))
        frame = v.draw()
        assert np.abs(frame - renderer.render(v.state.volume, v.camera, v.settings).rgba).max() <= 1e-6


def test_a_world_fixed_lights_volume_is_swept_once_for_a_drag(renderer):
    """A world-fixed directional light keeps its full-resolution light volume through a drag
    and the refined frame after it: no sweep after the first frame."""
    with vkvol.Viewer(VOLUME, canvas="offscreen", size=(W, H), renderer=renderer, shadows="volume",
                      light=["directional:1,0,1"]) as v:
        v.draw()
        sweeps = renderer.light_volume_sweeps
        v.drag((0, 0), (W / 3, 0), release=False)
        v.draw()
        v.drag((W / 3, 0), (W / 2, 0))
        frame = v.draw()
        assert renderer.light_volume_sweeps == sweeps
        assert np.abs(frame - renderer.render(v.state.volume, v.camera, v.settings).rgba).max() <= 1e-6


def test_snapshot_of_a_finished_accumulation_renders_nothing_again(renderer, tmp_path, monkeypatch):
    """Once the path tracer has reached spp, viewer.snapshot writes the accumulated image (it is
    Renderer.render's) without tracing the samples again."""
    with _pathtracer(renderer, spp=4, every=2) as v:
        v.draw()
        frame = v.draw()
        assert v.stats["spp"] == 4
        expect = renderer.render(v.state.volume, v.camera, v.settings).rgba

        def no_render(*args, **kwargs):
            raise AssertionError("rendered again")
        monkeypatch.setattr(renderer, "render", no_render)
        snap = tmp_path / "snap.exr"
        v.snapshot(snap)
        assert np.abs(read_image(snap) - expect).max() <= 1e-6 and np.array_equal(frame, v.render("full").rgba)
