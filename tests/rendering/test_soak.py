"""Soak: 10,000 small renders in one process over every render mode, gradient mode, AOVs on and
off, environment light on and off and a few image sizes. After the first 1,000 (which meet every
configuration) resident memory grows by less than 5 MB and the live Vulkan objects stay the
same; the validation layer reports nothing. CI runs it (marked slow: ``-m "not slow"`` skips it
locally); about a minute on lavapipe with two cores."""

from __future__ import annotations

import time

import numpy as np
import pytest

import vkvol
from vkvol.contract import modes
from vkvol.errors import VkvolError
from vkvol.scene.framing import default_camera
from vkvol.scene.settings import Environment, RenderSettings

RENDERS = 10_000
WARMUP = 1_000
SIZES = ((8, 8), (8, 6), (4, 4))
RSS_GROWTH_LIMIT_MB = 5.0


def _rss_mb() -> float:
    """VmRSS of this process in MB (from /proc/self/status, which gives kB)."""
    with open("/proc/self/status") as f:
        for line in f:
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1000.0
    pytest.skip("no VmRSS in /proc/self/status")


def _configs(env: Environment) -> list[dict]:
    """One configuration per pair of render mode and gradient mode, with AOVs, environment light
    and size rotating so that every mode and every gradient meets AOVs on and off, environment on
    and off, and each size. (The full product would compile 170 pipeline variants, two minutes
    of lavapipe's time; the pairs compile 50.) Environment light needs a normal: where the
    gradient mode estimates none, the environment is left off."""
    out = []
    for a, mode in enumerate(modes.RENDER_MODES):
        for b, gradient in enumerate(modes.GRADIENTS):
            opts = dict(mode=mode, gradient=gradient, aov=bool((a + b) % 2), size=SIZES[(a + b) % len(SIZES)],
                        env=env if (a + b // 2) % 2 else None)
            if mode == "iso":
                opts["iso"] = [vkvol.Iso(0.4)]
            if mode == "pathtrace":
                opts["spp"] = 2  # each sample is a dispatch
                opts["aov"] = False  # it writes none
            try:
                RenderSettings.build(None, **opts)
            except VkvolError:
                opts["env"] = None
                RenderSettings.build(None, **opts)
            out.append(opts)
    return out


def _takes_aov(mode: str) -> bool:
    try:
        RenderSettings.build(None, mode=mode, aov=True, iso=[vkvol.Iso(0.4)] if mode == "iso" else None)
    except VkvolError:
        return False
    return True


@pytest.mark.slow
def test_ten_thousand_renders_keep_memory_and_objects_flat():
    from vkvol.lighting.envload import load_environment
    env = Environment(load_environment("sky", size=8), intensity=0.5)
    configs = _configs(env)
    assert len(configs) * 3 < WARMUP  # the warm-up meets every configuration with every volume
    for key, names in (("mode", modes.RENDER_MODES), ("gradient", modes.GRADIENTS)):
        for name in names:
            met = [c for c in configs if c[key] == name]
            assert {c["aov"] for c in met} == ({False, True} if key != "mode" or _takes_aov(name) else {False}), name
            assert {c["size"] for c in met} == set(SIZES) or len(met) < len(SIZES), name
    assert {c["env"] is None for c in configs if c["gradient"] == "central"} == {False, True}
    volumes = [vkvol.phantom("marschner-lobb", 10), vkvol.phantom("sphere", 8),
               vkvol.Volume(np.random.default_rng(3).integers(0, 255, (5, 6, 7), dtype=np.uint8))]
    cameras = [[default_camera(v, azimuth=a, elevation=20.0) for a in (0.0, 75.0, 200.0)] for v in volumes]
    r = vkvol.Renderer(validation=True)
    t0 = time.perf_counter()
    try:
        for i in range(RENDERS):
            if i == WARMUP:
                counts, rss = r.live_counts(), _rss_mb()
            k = i % len(volumes)
            result = r.render(volumes[k], cameras[k][i % 3], **configs[i % len(configs)])
            assert np.isfinite(result.rgba).all(), f"render {i}"
            if i >= WARMUP and i % 500 == 0:
                assert r.live_counts() == counts, f"render {i}"
        grown = _rss_mb() - rss
        assert r.live_counts() == counts
        messages = list(r.ctx.messages)
    finally:
        r.close()  # raises DeviceError on a validation error, leaked objects included
    elapsed = time.perf_counter() - t0
    print(f"soak: {RENDERS} renders of {len(configs)} configurations in {elapsed:.1f} s; resident memory "
          f"grew {grown:+.2f} MB over the last {RENDERS - WARMUP}")
    assert not [m for level, m in messages if level == "error"]
    assert grown < RSS_GROWTH_LIMIT_MB, (f"resident memory grew {grown:.1f} MB over the last "
                                         f"{RENDERS - WARMUP} renders ({elapsed:.0f} s in all)")
