"""The lean ray casters (layout.LEAN_MODULES, docs/performance.md "time to first pixel"): raycast.spv
with the feature switches of layout.LEAN_SPEC frozen at their defaults (raycast_lean.spv; also the
gradient mode at central: raycast_lean_central.spv) and their code removed.

Contract: for every scene whose specialization constants leave LEAN_SPEC at its defaults, the
renderer picks a lean module (the central one for central gradients), and its image is
bit-identical to the full module's (the peer: the same renderer with the choice forced to
raycast.spv); a scene that turns on any frozen feature renders with raycast.spv. Validation layer on (conftest), so binding the full module's descriptor
set with the lean pipeline is checked as well.
"""

from __future__ import annotations

import numpy as np
import pytest

import vkvol
from vkvol.contract import layout
from vkvol.frame.pack import pack_frame
from vkvol.sources.phantoms import label_phantom, label_phantom_table
from vkvol.scene.objects import Iso, Light, Plane, Shading
from vkvol.classify.transfer import TransferFunction

GREY = TransferFunction.from_points([(0, 0, 0, 0), (1, 1, 1, 1)], [(0, 0), (0.3, 0), (1, 0.6)])
SIZE = (40, 32)

# Plain scenes: each keeps every LEAN_SPEC constant at its default (checked below), and between
# them they cover DVR/MIP/iso, the gradient modes, several lights, specular models and skipping.
PLAIN = {
    "dvr-central-skip": dict(tf=GREY),
    "dvr-central-noskip": dict(tf=GREY, skip_empty=False),
    "dvr-none": dict(tf=GREY, gradient="none"),
    "dvr-precomputed-2lights": dict(tf=GREY, gradient="precomputed",
                                    lights=(Light.headlight(), Light.fill())),
    "dvr-forward-phong": dict(tf=GREY, gradient="forward", shading=Shading(specular="phong", shininess=20.0),
                              lights=(Light("directional", vector=(1, 1, 1)),)),
    "mip": dict(mode="mip", tf=GREY),
    "iso-two": dict(mode="iso", iso=(Iso(0.3), Iso(0.6, color=(1.0, 0.5, 0.2), opacity=0.5))),
    "iso-noskip-unlit": dict(mode="iso", iso=(Iso(0.5),), skip_empty=False, lights=()),
}

# Scenes that need a frozen feature, and which constant it is.
FEATURED = {
    "shadows": (dict(tf=GREY, shadows="rays"), "SHADOW_RAYS"),
    "clip": (dict(tf=GREY, clip=(Plane((1, 0, 0), -12.0),)), "CLIP_COUNT"),
    "labels": (dict(labels=label_phantom_table()), "LABELS"),
    "aov": (dict(tf=GREY, aov=True), "AOV"),
    "point-light": (dict(tf=GREY, lights=(Light("point", vector=(0, 0, 40)),)), "POINT_LIGHTS"),
    "count": (dict(tf=GREY, count=True), "COUNT"),
}


def _volume(name: str) -> vkvol.Volume:
    return label_phantom(32) if name == "labels" else vkvol.phantom("marschner-lobb", 32)


def _programs(renderer):
    """(pipelines of raycast.spv, pipelines of each lean module) created so far."""
    lean = {name: renderer.programs.programs[name].pipeline_count() if name in renderer.programs.programs else 0
            for name in layout.LEAN_MODULES}
    return renderer.program.pipeline_count(), lean


def _constants(renderer, volume, kw) -> dict:
    settings = renderer.settings(None, SIZE, dict(kw))
    return pack_frame(settings, renderer.upload(volume).facts, vkvol.default_camera(volume, azimuth=30, elevation=20),
                      workgroup=renderer.workgroup, cpu_device=renderer.ctx.device_type == "cpu").constants


def test_lean_modules_freeze_lean_spec_and_are_chosen_by_their_values():
    """Every lean module freezes LEAN_SPEC at the defaults (not the workgroup size or render mode);
    lean_module picks the first whose frozen values a frame has, and none when any differs."""
    assert set(layout.LEAN_SPEC) <= set(layout.SPEC)
    defaults = {sid: d for sid, d in layout.SPEC.values()}
    for name, frozen in layout.LEAN_MODULES.items():
        assert {k: frozen[k] for k in layout.LEAN_SPEC} == {k: layout.SPEC[k][1] for k in layout.LEAN_SPEC}
        assert not {"LOCAL_SIZE_X", "LOCAL_SIZE_Y", "RENDER_MODE"} & set(frozen)
    central = {**defaults, layout.spec_id("GRADIENT_MODE"): int(layout.GradientMode.CENTRAL)}
    assert layout.lean_module(central) == "raycast_lean_central.spv"
    assert layout.lean_module(defaults) == layout.lean_module({}) == "raycast_lean.spv"
    for name in layout.LEAN_SPEC:
        sid, d = layout.SPEC[name]
        assert layout.lean_module({**central, sid: d + 1}) is None, name
    # The kept constants change nothing about the choice.
    assert layout.lean_module({**central, layout.spec_id("RENDER_MODE"): 2, layout.spec_id("SKIP"): 1,
                               layout.spec_id("LIGHT_COUNT"): 3}) == "raycast_lean_central.spv"


@pytest.mark.parametrize("name", sorted(PLAIN))
def test_lean_renders_plain_scenes_bit_identical_to_full(renderer, monkeypatch, name):
    """A plain scene renders with its lean module, and exactly (every float) as raycast.spv renders it."""
    vol, kw = _volume(name), PLAIN[name]
    cam = vkvol.default_camera(vol, azimuth=30, elevation=20)
    module = layout.lean_module(_constants(renderer, vol, kw))
    assert module == ("raycast_lean_central.spv" if kw.get("gradient", "central") == "central" else "raycast_lean.spv")
    before = _programs(renderer)
    lean = renderer.render(vol, cam, size=SIZE, **kw).rgba
    after = _programs(renderer)
    assert after[0] == before[0], "a plain scene made a pipeline of the full module"
    assert after[1][module] >= 1
    with monkeypatch.context() as m:
        m.setattr(layout, "lean_module", lambda constants: None)
        full = renderer.render(vol, cam, size=SIZE, **kw).rgba
    assert _programs(renderer)[1] == after[1]
    assert lean.max() > 0.05, "the scene shows nothing, so the comparison would prove nothing"
    np.testing.assert_array_equal(lean, full)


@pytest.mark.parametrize("name", sorted(FEATURED))
def test_renderer_chooses_full_when_a_frozen_feature_is_on(renderer, name):
    """A scene that turns on a LEAN_SPEC feature renders with raycast.spv, never the lean module."""
    kw, constant = FEATURED[name]
    vol = _volume(name)
    constants = _constants(renderer, vol, kw)
    sid, default = layout.SPEC[constant]
    assert constants[sid] != default and layout.lean_module(constants) is None
    before = _programs(renderer)
    renderer.render(vol, size=SIZE, **kw)
    after = _programs(renderer)
    assert after[1] == before[1], f"{name} rendered with the lean module"
    assert after[0] >= before[0]


def test_ttfp_reports_the_ray_caster_module(tmp_path):
    """`vkvol bench --ttfp` says which module the timed command's frame used: the lean one for a
    plain render, the full one with shadow rays (a LEAN_SPEC feature)."""
    from vkvol.bench.ttfp import run_ttfp
    base = ["render", "phantom:sphere:16", "--size", "16x16", "-o", str(tmp_path / "t.png")]
    assert run_ttfp(runs=1, argv=base)["raycast_module"] == "raycast_lean_central.spv"
    assert run_ttfp(runs=1, argv=[*base, "--shadows", "rays"])["raycast_module"] == "raycast.spv"
