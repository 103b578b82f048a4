"""vkvol's path tracer against Mitsuba 3 (variant scalar_rgb, integrator volpath), a renderer
nobody here wrote, on the same heterogeneous media (tools/mitsuba_compare.py builds both scenes
and says how the conventions are matched: extinction linear in the value, the half voxel of
Mitsuba's grid outside the voxel centres, max_depth = bounces + 2, HG g > 0 forward in both,
directional irradiance E in both).

- A smoke-like noise cloud and the Marschner-Lobb field, each lit by one directional light and
  seen through an orthographic camera: vkvol's image is within 2 % mean relative error of
  Mitsuba's (pixels above 5 % of the maximum). At the sample counts used, the noise of the two
  runs alone accounts for about 1.0-1.4 % (measured: it falls as spp^-1/2), so 2 % leaves room for
  noise but not for a wrong convention: the same comparison with one bounce fewer or the phase
  function's sign flipped is far outside it (checked below, so the test can fail).
- vkvol's RMSE against its own long run falls as spp^-1/2 over four sample counts.
"""

from __future__ import annotations

import dataclasses
import sys
from pathlib import Path

import numpy as np
import pytest
from tool_modules import load_tool

ROOT = Path(__file__).resolve().parents[2]
VOXELS = 40
SIZE = 24            # few pixels, many samples: the relative error per pixel is what counts
VKVOL_SPP = 32768
MITSUBA_SPP = 16384


@pytest.fixture(scope="module")
def compare():
    module = load_tool("mitsuba_compare")
    try:
        yield module
    finally:
        sys.modules.pop(module.__name__, None)


@pytest.fixture(scope="module")
def mitsuba():
    return pytest.importorskip("mitsuba", reason="mitsuba is not installed (pip install mitsuba)")


def _scene(compare, name):
    return {sc.name: sc for sc in compare.scenes(VOXELS)}[name]


@pytest.mark.slow
@pytest.mark.parametrize("name", ["cloud", "marschner-lobb"])
def test_path_tracer_matches_mitsuba(renderer, compare, mitsuba, name):
    sc = _scene(compare, name)
    theirs = compare.render_mitsuba(sc, SIZE, MITSUBA_SPP, seed=0)
    ours = compare.render_vkvol(renderer, sc, SIZE, VKVOL_SPP, seed=1)
    assert theirs.max() > 0.05, "the scene is lit and seen"
    mre = compare.mean_relative_error(ours, theirs)
    # the image means agree far closer than single pixels (their noise averages out)
    assert abs(ours.mean() / theirs.mean() - 1) < 0.01, (ours.mean(), theirs.mean())
    assert mre < 0.02, f"mean relative error {100 * mre:.2f} %"
    # The comparison can tell a wrong convention: one bounce fewer, or g of the other sign.
    for wrong in (dataclasses.replace(sc, bounces=sc.bounces - 1), dataclasses.replace(sc, g=-sc.g)):
        off = compare.mean_relative_error(compare.render_vkvol(renderer, wrong, SIZE, VKVOL_SPP // 4), theirs)
        assert off > 2 * 0.02, (wrong.bounces, wrong.g, off)


def test_geometry_matches_mitsuba(compare):
    """The box Mitsuba's grid spans puts its voxel centres, (i + 0.5) / n of it, on vkvol's
    origin + spacing * i, and the cube that holds the medium is vkvol's box of voxel centres."""
    sc = _scene(compare, "cloud")
    lo, hi = sc.box
    n = sc.n
    np.testing.assert_allclose(hi - lo, sc.spacing * (n - 1))
    grid_lo, grid_hi = lo - sc.spacing / 2, hi + sc.spacing / 2  # as mitsuba_scene builds it
    i = np.arange(n[0])
    np.testing.assert_allclose(grid_lo[0] + (i + 0.5) / n[0] * (grid_hi - grid_lo)[0], sc.origin[0] + sc.spacing * i)
    # the cloud is empty within 2 voxels of every face
    u = sc.values
    for axis in range(3):
        for side in (slice(0, 2), slice(-2, None)):
            index = [slice(None)] * 3
            index[axis] = side
            assert not u[tuple(index)].any()
    assert u.max() > 0.5


def test_vkvol_tf_gives_linear_extinction(compare):
    """-ln(1 - a(u)) of the TF table vkvol uses is k u to 1e-5 (the medium Mitsuba's grid holds)."""
    from vkvol.classify.classification import Classification
    k = 0.35
    c = Classification(tf=compare.vkvol_tf(k))
    table = c.tf_table(256)
    u = np.linspace(0, 1, 256)
    np.testing.assert_allclose(-np.log1p(-table[:, 3].astype(np.float64)), k * u, atol=1e-5)


@pytest.mark.slow
def test_rmse_falls_as_inverse_square_root(renderer, compare):
    sc = _scene(compare, "cloud")
    errors, slope = compare.rmse_slope(renderer, sc, SIZE, counts=(16, 64, 256, 1024), reference_spp=16384)
    assert all(a > b for a, b in zip(errors, errors[1:])), errors
    assert -0.62 < slope < -0.38, (errors, slope)
