"""Issue 13's cheaper gradients, each against an independent reference with a stated tolerance:
the trilinear cell's analytic derivative (``trilinear``) against a numpy derivative of the same
interpolant and against the analytic gradient of a smooth field. Validation layer on."""

from __future__ import annotations

import numpy as np
import pytest

import vkvol


def _trilinear_gradient(data: np.ndarray, p: np.ndarray) -> np.ndarray:
    """numpy: the gradient of the trilinear interpolant of data[z, y, x] at index points p
    (x, y, z), corners clamped to the grid as clamp-to-edge sampling does."""
    dims = np.array(data.shape[::-1])
    b = np.floor(p)
    f = p - b
    i0 = np.clip(b.astype(int), 0, dims - 1)
    i1 = np.clip(b.astype(int) + 1, 0, dims - 1)
    g = np.zeros_like(p)
    for corner in np.ndindex(2, 2, 2):
        idx = np.where(np.array(corner) == 1, i1, i0)
        c = data[idx[:, 2], idx[:, 1], idx[:, 0]].astype(np.float64)
        w = np.where(np.array(corner) == 1, f, 1 - f)      # the corner's weight per axis
        sign = np.where(np.array(corner) == 1, 1.0, -1.0)  # d/df of that weight
        for axis in range(3):
            others = [k for k in range(3) if k != axis]
            g[:, axis] += c * sign[axis] * w[:, others[0]] * w[:, others[1]]
    return g


def test_trilinear_gradient_is_the_interpolants_derivative(renderer):
    """On a random 12^3 field with anisotropic spacing, at random points (inside and beyond the
    outer voxel centres), the shader's estimator (as the oracle returns it: per world length)
    equals the numpy derivative of the trilinear interpolant over the spacing, to 1e-5."""
    rng = np.random.default_rng(3)
    data = rng.uniform(0, 1, (12, 12, 12)).astype(np.float32)
    spacing = np.array([0.5, 1.0, 2.0])
    vol = vkvol.Volume(data, spacing=tuple(spacing))
    p = rng.uniform(-0.4, 11.4, (500, 3))
    g, _ = renderer.sample_gradients(vol, p * spacing, "trilinear", value_range=(0, 1))
    expected = _trilinear_gradient(data, p) / spacing
    np.testing.assert_allclose(g, expected, atol=1e-5)
    renderer.release(vol)


def test_trilinear_gradient_error_against_analytic_is_first_order(renderer):
    """Marschner-Lobb at 97 and 193 voxels per axis, at the same random world points: the
    relative RMS error of ``trilinear`` against the analytic gradient halves with the voxel size
    (measured order 0.98, stated 0.7-1.3), and at 193^3 it is at most 0.12 (measured 0.107;
    central differences, second order, 0.044)."""
    q = np.random.default_rng(1).uniform(-0.6, 0.6, (3000, 3))
    errors = []
    for n in (97, 193):
        vol = vkvol.phantom("marschner-lobb", n)
        world = (q + 1) * (n - 1) / 2
        g, _ = renderer.sample_gradients(vol, world, "trilinear", value_range=(0, 1))
        ga = vol.analytic.gradient(world)
        errors.append(np.sqrt(np.mean(np.sum((g - ga) ** 2, 1)) / np.mean(np.sum(ga ** 2, 1))))
        renderer.release(vol)
    order = np.log2(errors[0] / errors[1])
    assert 0.7 < order < 1.3, errors
    assert errors[1] < 0.12, errors


@pytest.mark.parametrize("gradient_of", ["value", "opacity"])
def test_trilinear_shades_like_central_on_a_sphere(renderer, gradient_of):
    """Iso surface 0.5 of the 48^3 sphere distance field with AOVs: trilinear normals are within
    2.5 degrees of the analytic normal on average and 4.5 at the 99th percentile (measured 1.5 and
    2.9; forward differences, also first order, 2.6 and 3.4; central 0.04 and 0.08); with the
    gradient of the opacity the DVR image stays within 0.08 of central's (measured 0.04; unshaded
    differs from central by 0.31)."""
    from vkvol import Iso, TransferFunction
    from vkvol.renderer import default_camera
    vol = vkvol.phantom("sphere", 48)
    cam = default_camera(vol, zoom=3.0)
    if gradient_of == "value":
        res = renderer.render(vol, cam, TransferFunction.preset("iso-like"), size=(48, 48), mode="iso", iso=[Iso(0.5)],
                              gradient="trilinear", aov=True, jitter=False)
        n, p = res.aov["N"], res.aov["P"]
        hit = np.isfinite(n[..., 0])
        assert hit.sum() > 800
        cos = np.sum(n[hit] * vol.analytic.normal(p[hit]), axis=1)
        ang = np.degrees(np.arccos(np.clip(cos, -1, 1)))
        assert ang.mean() < 2.5 and np.percentile(ang, 99) < 4.5, (ang.mean(), np.percentile(ang, 99))
    else:
        kw = dict(size=(32, 32), tf=TransferFunction.preset("iso-like"), jitter=False, gradient_of="opacity")
        a = renderer.render(vol, cam, gradient="central", **kw).rgba
        b = renderer.render(vol, cam, gradient="trilinear", **kw).rgba
        assert np.abs(a - b).max() < 0.08
    renderer.release(vol)
