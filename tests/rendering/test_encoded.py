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
    from vkvol.scene.framing import default_camera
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


# --- BC-compressed gradients (tools/bc_probe.py) ---------------------------------------------

def _bc_probe():
    pytest.importorskip("etcpak", reason="etcpak not installed (vkvol[bc])")
    pytest.importorskip("texture2ddecoder", reason="texture2ddecoder not installed (vkvol[bc])")
    from tool_modules import load_tool
    return load_tool("bc_probe")


def test_octahedral_packing_round_trips():
    """The octahedral map the BC5 variant stores is a bijection on the unit sphere: unquantized,
    decode(encode(n)) == n to 1e-12; at 8 bits a channel within 0.5 degrees on average (measured
    0.33) and 1 degree at worst."""
    bc = _bc_probe()
    n = np.random.default_rng(5).normal(size=(5000, 3))
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    np.testing.assert_allclose(bc.octahedral_decode(bc.octahedral_encode(n)), n, atol=1e-12)
    q = np.rint(bc.octahedral_encode(n) * 255) / 255
    assert bc.angles_deg(bc.octahedral_decode(q), n).max() < 1.0
    assert bc.angles_deg(bc.octahedral_decode(q), n).mean() < 0.5


def test_bc_gradient_angular_error_bounds():
    """Central-difference normals of the 32^3 sphere distance field, packed as the precomputed
    mode packs them and BC-compressed slice by slice (etcpak), decoded independently
    (texture2ddecoder): BC7 within 3 degrees mean and 6 at p95 (measured 2.1 / 4.5), BC5 of the
    octahedral map within 2.5 / 5 (measured 1.6 / 3.5); both worse than uncompressed RGBA8
    (0.16 / 0.29), so the blocks really were lossy-compressed."""
    bc = _bc_probe()
    data = vkvol.phantom("sphere", 32).data.astype(np.float64)
    n, m = bc.unit_gradients(data)
    keep = m > 1e-4 * m.max()
    rgba8 = np.concatenate([np.clip(np.rint((n + 1) * 0.5 * 255), 0, 255).astype(np.uint8),
                            np.clip(np.rint(data * 255), 0, 255).astype(np.uint8)[..., None]], -1)
    a8 = bc.angles_deg(rgba8[..., :3] / 255 * 2 - 1, n)[keep]
    bc7 = bc.compress_slices(rgba8, "bc7")
    a7 = bc.angles_deg(bc7[..., :3] / 255 * 2 - 1, n)[keep]
    oct8 = np.clip(np.rint(bc.octahedral_encode(n) * 255), 0, 255).astype(np.uint8)
    bc5 = bc.compress_slices(np.concatenate([oct8, np.zeros_like(oct8)], -1), "bc5")
    a5 = bc.angles_deg(bc.octahedral_decode(bc5[..., :2] / 255), n)[keep]
    assert a7.mean() < 3.0 and np.percentile(a7, 95) < 6.0, (a7.mean(), np.percentile(a7, 95))
    assert a5.mean() < 2.5 and np.percentile(a5, 95) < 5.0, (a5.mean(), np.percentile(a5, 95))
    assert a8.mean() < 0.3 and a7.mean() > 2 * a8.mean() and a5.mean() > 2 * a8.mean()


# --- time to first pixel (vkvol bench --ttfp) -------------------------------------------------

def test_ttfp_report_keys_and_partition(tmp_path):
    """``vkvol bench --ttfp``'s report has its documented keys, one figure per step, and the steps
    partition the process: their sum is the process's wall time (within 5 % + 50 ms); the first
    pixel comes before the process ends, and the command really wrote its PNG. Not timed."""
    from vkvol.bench.ttfp import REPORT_KEYS, STAGES, run_ttfp
    out = tmp_path / "t.png"
    report = run_ttfp(runs=1, argv=["render", "phantom:sphere:16", "--size", "32x32", "-o", str(out)])
    assert tuple(report) == REPORT_KEYS
    assert tuple(report["stages_s"]) == STAGES and tuple(report["stages_cpu_s"]) == STAGES
    assert all(v >= 0 for v in report["stages_s"].values())
    assert report["stages_cpu_s"]["exit"] is None and report["stages_cpu_s"]["pipelines"] > 0
    process = report["process_s"]["median"]
    assert abs(sum(report["stages_s"].values()) - process) < 0.05 * process + 0.05
    assert 0 < report["first_pixel_s"]["median"] <= process
    assert report["met"] == (report["first_pixel_s"]["median"] <= report["target_s"])
    assert out.stat().st_size > 0 and report["device"]


def test_ttfp_failing_command_is_one_clear_error(tmp_path):
    from vkvol.bench.ttfp import run_ttfp
    from vkvol.errors import VkvolError
    with pytest.raises(VkvolError, match="--ttfp"):
        run_ttfp(runs=1, argv=["render", "phantom:nosuch", "-o", str(tmp_path / "t.png")])


# --- encoded normals (gradient mode `encoded`) ------------------------------------------------

def _octahedral_index(n: np.ndarray) -> np.ndarray:
    """numpy twin of glsl/include/octahedral.glsl's octahedral_index (65535 -> 0)."""
    p = n[:, :2] / np.abs(n).sum(1, keepdims=True)
    neg = n[:, 2] < 0
    p = np.where(neg[:, None], (1 - np.abs(p[:, ::-1])) * np.where(p >= 0, 1.0, -1.0), p)
    q = np.rint(np.clip(p * 0.5 + 0.5, 0, 1) * 255).astype(np.int64)
    k = q[:, 0] + 256 * q[:, 1]
    return np.where(k == 65535, 0, k)


def _octahedral_direction(k: np.ndarray) -> np.ndarray:
    f = np.stack([k & 255, k >> 8], -1) / 255.0 * 2 - 1
    v = np.concatenate([f, 1 - np.abs(f).sum(1, keepdims=True)], 1)
    t = np.clip(-v[:, 2], 0, None)
    v[:, :2] += np.where(v[:, :2] >= 0, -t[:, None], t[:, None])
    return v / np.linalg.norm(v, axis=1, keepdims=True)


def test_encoded_is_the_quantized_central_difference_of_the_nearest_voxel(renderer):
    """On a random 12^3 field with anisotropic spacing, the shader's `encoded` direction at
    random points equals, to 1e-5, the numpy octahedral quantization (8 bits a coordinate) of the
    central-difference gradient (clamped at the border) of the nearest voxel; the quantization
    itself is within 1 degree of the unquantized direction (measured 0.87 at worst)."""
    rng = np.random.default_rng(4)
    data = rng.uniform(0, 1, (12, 12, 12)).astype(np.float32)
    spacing = np.array([0.5, 1.0, 2.0])
    vol = vkvol.Volume(data, spacing=tuple(spacing))
    p = rng.uniform(-0.4, 11.4, (400, 3))
    g, _ = renderer.sample_gradients(vol, p * spacing, "encoded", value_range=(0, 1))
    pad = np.pad(data.astype(np.float64), 1, mode="edge")
    i = np.clip(np.floor(p + 0.5).astype(int), 0, 11) + 1
    diff = [pad[i[:, 2], i[:, 1], i[:, 0] + 1] - pad[i[:, 2], i[:, 1], i[:, 0] - 1],
            pad[i[:, 2], i[:, 1] + 1, i[:, 0]] - pad[i[:, 2], i[:, 1] - 1, i[:, 0]],
            pad[i[:, 2] + 1, i[:, 1], i[:, 0]] - pad[i[:, 2] - 1, i[:, 1], i[:, 0]]]
    exact = np.stack(diff, 1) / spacing
    exact /= np.linalg.norm(exact, axis=1, keepdims=True)
    expected = _octahedral_direction(_octahedral_index(exact))
    np.testing.assert_allclose(g, expected, atol=1e-5)
    ang = np.degrees(np.arccos(np.clip(np.sum(expected * exact, 1), -1, 1)))
    assert ang.max() < 1.0
    renderer.release(vol)


def test_encoded_sphere_normals_and_memory(renderer):
    """Iso surface 0.5 of the 48^3 sphere with AOVs: `encoded` normals (nearest voxel, 16-bit
    direction) within 2.5 degrees of the analytic normal on average and 5 at the 99th percentile
    (measured 1.85 / 3.7; precomputed RGBA8, filtered, 0.26 / 0.6); the stored directions take less memory than `precomputed`'s RGBA8
    (2 bytes a voxel; lavapipe pads this 48^3 R16 image to 48x48x64)."""
    from vkvol import Iso, TransferFunction
    from vkvol.scene.framing import default_camera
    vol = vkvol.phantom("sphere", 48)
    cam = default_camera(vol, zoom=3.0)
    res = renderer.render(vol, cam, TransferFunction.preset("iso-like"), size=(48, 48), mode="iso", iso=[Iso(0.5)],
                          gradient="encoded", aov=True, jitter=False)
    n, p = res.aov["N"], res.aov["P"]
    hit = np.isfinite(n[..., 0])
    assert hit.sum() > 800
    ang = np.degrees(np.arccos(np.clip(np.sum(n[hit] * vol.analytic.normal(p[hit]), axis=1), -1, 1)))
    assert ang.mean() < 2.5 and np.percentile(ang, 99) < 5.0, (ang.mean(), np.percentile(ang, 99))
    renderer.render(vol, cam, size=(8, 8), gradient="precomputed")
    mem = renderer.memory_bytes(vol)
    assert 2 * vol.data.size <= mem["gradient_r16"] < mem["gradient_rgba8"] == 4 * vol.data.size
    renderer.release(vol)


@pytest.mark.parametrize("gradient", ["trilinear", "encoded"])
@pytest.mark.parametrize("mode", ["dvr", "iso"])
def test_new_modes_skip_without_changing_a_pixel(renderer, gradient, mode):
    """Empty-space skipping gives exactly the plain march's image in the two new gradient
    modes too (DVR with the iso-like TF, and an iso surface), on Marschner-Lobb 48^3."""
    from vkvol import Iso, TransferFunction
    vol = vkvol.phantom("marschner-lobb", 48)
    kw = dict(tf=TransferFunction.preset("iso-like")) if mode == "dvr" else dict(mode="iso", iso=[Iso(0.5)])
    on = renderer.render(vol, size=(48, 48), gradient=gradient, skip_empty=True, **kw).rgba
    off = renderer.render(vol, size=(48, 48), gradient=gradient, skip_empty=False, **kw).rgba
    assert on.max() > 0.5 and np.array_equal(on, off)
    renderer.release(vol)
