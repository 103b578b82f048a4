"""Local illumination: every gradient mode against analytic gradients and normals, Blinn/Phong
against closed forms, and shaded DVR against the numpy reference. Validation layer on."""

from __future__ import annotations

import numpy as np
import pytest

import vkvol
from vkvol.rendering import reference
from vkvol.contract.modes import GRADIENTS as GRADIENT_MODES
from vkvol.scene.framing import default_camera
from vkvol.classify.transfer import TransferFunction
from vkvol.scene.objects import Camera, Iso, Light, Shading

ALL_MODES = [m for m in GRADIENT_MODES if m != "none"]
NORMAL_MODES = ["central", "forward", "backward", "central4", "precomputed", "precomputed16"]
RAMP_A = np.array([0.3, -0.5, 0.8])


def _ramp(n=16, spacing=(1.0, 1.0, 1.0)):
    """f = a . x_world on an n^3 grid (trilinear interpolation reproduces it exactly)."""
    z, y, x = np.mgrid[0:n, 0:n, 0:n].astype(np.float64)
    s = np.asarray(spacing)
    return vkvol.Volume((RAMP_A[0] * x * s[0] + RAMP_A[1] * y * s[1] + RAMP_A[2] * z * s[2]).astype(np.float32),
                        spacing=spacing)


def _angle_deg(u, v):
    u = u / np.linalg.norm(u, axis=-1, keepdims=True)
    v = v / np.linalg.norm(v, axis=-1, keepdims=True)
    return np.degrees(np.arccos(np.clip(np.sum(u * v, axis=-1), -1, 1)))


@pytest.mark.parametrize("mode", ALL_MODES)
@pytest.mark.parametrize("spacing", [(1.0, 1.0, 1.0), (0.5, 1.0, 2.0)])
def test_linear_ramp_gradient_is_exact(renderer, mode, spacing):
    """On f = a.x every estimator (through the shader's own functions) recovers a: direction to
    1e-3 degrees and value to 1e-5 relative in float precision, also for anisotropic spacing;
    precomputed RGBA8 keeps only a direction quantized to 8 bits per component (stated limit
    0.5 degrees); precomputed16 stores half floats (0.1 degrees, 1e-3 relative); encoded keeps a
    direction on a 256x256 octahedral grid (0.8 degrees; measured 0.63)."""
    vol = _ramp(spacing=spacing)
    pts = np.random.default_rng(0).uniform(3, 12, (300, 3)) * np.asarray(spacing)
    g, _ = renderer.sample_gradients(vol, pts, mode)
    ang = _angle_deg(g, RAMP_A)
    limit = {"precomputed": 0.5, "precomputed16": 0.1, "encoded": 0.8}.get(mode, 1e-3)
    assert ang.max() < limit
    if mode not in ("precomputed", "encoded"):
        rel = np.linalg.norm(g - RAMP_A, axis=1) / np.linalg.norm(RAMP_A)
        assert rel.max() < (1e-3 if mode == "precomputed16" else 1e-5)


@pytest.mark.parametrize("mode,order", [("forward", 1), ("backward", 1), ("central", 2), ("central4", 4)])
def test_marschner_lobb_gradient_error_converges_at_the_scheme_order(renderer, mode, order):
    """On Marschner-Lobb sampled at 49, 97 and 193 voxels per axis, the relative RMS gradient
    error at the same world points (shared grid points, so interpolation adds nothing) falls at
    every refinement, and between the two finest grids by 2^order: the measured order is within
    0.3 of the scheme's (coarser pairs are pre-asymptotic for central4: 3.6 measured)."""
    q = np.random.default_rng(1).integers(-14, 15, (2000, 3)) / 24.0
    errors = []
    for n in (49, 97, 193):
        vol = vkvol.phantom("marschner-lobb", n)
        world = (q + 1) * (n - 1) / 2
        g, _ = renderer.sample_gradients(vol, world, mode, value_range=(0, 1))
        ga = vol.analytic.gradient(world)
        errors.append(np.sqrt(np.mean(np.sum((g - ga) ** 2, 1)) / np.mean(np.sum(ga ** 2, 1))))
        renderer.release(vol)
    measured = np.log2(np.array(errors[:-1]) / np.array(errors[1:]))
    assert np.all(measured > 0.5 * order) and abs(measured[-1] - order) < 0.3, measured


# Per-mode tolerances (degrees) for the sphere iso normals: (mean, 99th percentile). Measured on
# lavapipe at 48^3: central 0.04/0.08, forward and backward 2.6/3.4 (first order),
# central4 0.02/0.05, precomputed 0.27/0.67 (8-bit), precomputed16 0.04/0.09.
SPHERE_TOL = {"central": (0.15, 0.3), "forward": (4.0, 5.0), "backward": (4.0, 5.0),
              "central4": (0.1, 0.2), "precomputed": (0.6, 1.2), "precomputed16": (0.15, 0.3)}


@pytest.mark.parametrize("mode", NORMAL_MODES)
def test_sphere_iso_normals_match_analytic(renderer, mode):
    """Isosurface 0.5 of the sphere distance field, rendered with AOVs: the angular error between
    the returned normal and the analytic normal at the returned position stays within the
    per-mode tolerances above; hit positions lie on the radius-0.5 sphere."""
    vol = vkvol.phantom("sphere", 48)
    cam = default_camera(vol, zoom=3.0)
    res = renderer.render(vol, cam, TransferFunction.preset("iso-like"), size=(48, 48), mode="iso", iso=[Iso(0.5)], gradient=mode,
                          aov=True, jitter=False)
    n, p = res.aov["N"], res.aov["P"]
    hit = np.isfinite(n[..., 0])
    assert hit.sum() > 800
    assert np.all(np.isinf(res.aov["Z"][~hit])) and np.all(np.isnan(p[~hit]))
    ang = _angle_deg(n[hit], vol.analytic.normal(p[hit]))
    mean_tol, p99_tol = SPHERE_TOL[mode]
    assert ang.mean() < mean_tol and np.percentile(ang, 99) < p99_tol
    radius = np.linalg.norm(-1 + 2 * p[hit] / 47, axis=1)
    assert np.abs(radius - 0.5).max() < (0.02 if mode == "precomputed" else 0.003)
    depth = np.linalg.norm(p[hit] - np.asarray(cam.position), axis=1)
    np.testing.assert_allclose(res.aov["Z"][hit], depth, rtol=1e-4)


def _plane_scene(renderer, mode, light, shading, color=(0.8, 0.5, 0.2), sign=1.0):
    """The ramp's iso plane seen head-on (orthographic, along -a), one light, opaque iso colour.
    sign = -1 negates the field, so the renderer's normal -grad points away from the viewer."""
    vol = _ramp(24)
    vol = vkvol.Volume(vol.data * sign)
    c = vol.center
    toward_viewer = -RAMP_A / np.linalg.norm(RAMP_A)
    cam = Camera(position=tuple(c + 60 * toward_viewer), target=tuple(c), up=(0, 0, 1), ortho_height=4.0)
    iso = sign * float(np.dot(RAMP_A, c))
    res = renderer.render(vol, cam, TransferFunction.preset("grayscale"), size=(8, 8), mode="iso", iso=[Iso(iso, color=color)],
                          gradient=mode, lights=[light], shading=shading, jitter=False)
    return res.rgba, np.asarray(color)


@pytest.mark.parametrize("mode", ALL_MODES)
@pytest.mark.parametrize("specular", ["blinn", "phong"])
def test_plane_lit_head_on_is_ka_plus_kd_plus_ks(renderer, mode, specular):
    """A plane-like isosurface lit head-on by a headlight: I = ka*M + kd*M + ks (n.l = n.h =
    r.v = 1), to 1e-4 (5e-3 for the 8-bit precomputed and octahedral-encoded normals); every gradient mode, both
    specular models (the directional modes' unnormalized dot products equal the normalized ones
    on a ramp, whose |grad| is its own percentile scale)."""
    sh = Shading(ka=0.1, kd=0.7, ks=0.2, shininess=32, specular=specular)
    rgba, m = _plane_scene(renderer, mode, Light.headlight(), sh)
    expected = 0.1 * m + 0.7 * m + 0.2
    tol = 5e-3 if mode in ("precomputed", "encoded") else 1e-4
    np.testing.assert_allclose(rgba[..., :3], np.broadcast_to(expected, rgba[..., :3].shape), atol=tol)
    np.testing.assert_allclose(rgba[..., 3], 1.0, atol=1e-6)


@pytest.mark.parametrize("mode", ["central", "precomputed16", "directional-central"])
def test_light_behind_gives_ambient_only_when_one_sided(renderer, mode):
    """A light behind the plane (the normal faces the viewer) with one-sided lighting leaves
    only ka*M: no diffuse, and no highlight either (specular needs <l,n> > 0)."""
    behind = Light("directional", vector=(0.0, 0.0, -1.0), space="camera")
    one, m = _plane_scene(renderer, mode, behind, Shading(two_sided=False))
    np.testing.assert_allclose(one[..., :3], np.broadcast_to(0.1 * m, one[..., :3].shape), atol=1e-4)


@pytest.mark.parametrize("mode", ["central", "precomputed", "precomputed16", "directional-central"])
def test_two_sided_lights_the_back_of_a_surface(renderer, mode):
    """Seen from its back (the normal -grad points away from the viewer), a plane under a
    headlight is ambient-only one-sided, and fully lit (ka*M + kd*M + ks) two-sided: the normal
    is flipped toward the viewer (normal modes) or |<grad f, l>| is taken (directional modes)."""
    head = Light.headlight()
    one, m = _plane_scene(renderer, mode, head, Shading(two_sided=False), sign=-1.0)
    np.testing.assert_allclose(one[..., :3], np.broadcast_to(0.1 * m, one[..., :3].shape), atol=1e-4)
    two, m = _plane_scene(renderer, mode, head, Shading(two_sided=True), sign=-1.0)
    tol = 5e-3 if mode == "precomputed" else 1e-4
    np.testing.assert_allclose(two[..., :3], np.broadcast_to(0.8 * m + 0.2, two[..., :3].shape), atol=tol)


def test_point_light_attenuation_and_colour(renderer):
    """A coloured point light on the view axis at distance d with attenuation (1, 0, q): the
    diffuse + specular terms scale by colour / (1 + q d^2)."""
    vol = _ramp(24)
    c = vol.center
    normal = -RAMP_A / np.linalg.norm(RAMP_A)
    q = 0.001
    d = 30.0
    light = Light("point", vector=tuple(c + d * normal), color=(1.0, 0.5, 0.25), attenuation=(1.0, 0.0, q))
    rgba, m = _plane_scene(renderer, "central", light, Shading(two_sided=False))
    # only the central pixels sit on the light's axis closely enough for n.l = n.h = 1
    centre = rgba[3:5, 3:5, :3].reshape(-1, 3)
    k = np.array([1.0, 0.5, 0.25]) / (1 + q * d * d)
    np.testing.assert_allclose(centre, np.broadcast_to(0.1 * m + k * (0.7 * m + 0.2), centre.shape), atol=2e-3)


def test_shaded_dvr_matches_reference(renderer):
    """A small shaded DVR image (central differences, headlight and a fill light, Blinn) equals
    the numpy reference's Blinn/Phong + central mode: mean |diff| < 2e-3, max < 3e-2."""
    vol = vkvol.phantom("marschner-lobb", 20)
    tf = vkvol.TransferFunction.preset("iso-like")
    cam = default_camera(vol, azimuth=30, elevation=30)
    lights = [Light.headlight(), Light.fill()]
    sh = Shading()
    res = renderer.render(vol, cam, tf, size=(40, 32), gradient="central", lights=lights, shading=sh, jitter=False)
    ref = reference.render(vol, cam, tf.table(256), (40, 32), vol.value_range, gradient="central", lights=lights,
                           shading=sh)
    unlit = reference.render(vol, cam, tf.table(256), (40, 32), vol.value_range, gradient="none")
    diff = np.abs(res.rgba - ref)
    assert np.abs(ref - unlit).max() > 0.1, "shading must change the image"
    assert diff.mean() < 2e-3 and diff.max() < 3e-2


def test_gradient_gating_keeps_homogeneous_regions_unlit(renderer):
    """In a constant volume |grad f| = 0 < threshold: DVR with lighting equals DVR without."""
    vol = vkvol.Volume(np.full((10, 10, 10), 0.5, np.float32))
    tf = vkvol.TransferFunction.from_points([(0, 0.2, 0.6, 0.9), (1, 0.2, 0.6, 0.9)], [(0, 0.1), (1, 0.1)])
    kw = dict(size=(16, 16), jitter=False, value_range=(0, 1))
    lit = renderer.render(vol, None, tf, gradient="central", **kw).rgba
    flat = renderer.render(vol, None, tf, gradient="none", **kw).rgba
    np.testing.assert_allclose(lit, flat, atol=1e-6)


def test_gradient_opacity_modulation(renderer):
    """g(|grad|) = 0 everywhere removes all opacity; g = 1 changes nothing."""
    vol = vkvol.phantom("marschner-lobb", 20)
    kw = dict(size=(16, 16), jitter=False, gradient="central")
    base = renderer.render(vol, None, TransferFunction.preset("iso-like"), **kw).rgba
    one = renderer.render(vol, None, TransferFunction.preset("iso-like"), gradient_opacity=[(0, 1), (1, 1)], **kw).rgba
    zero = renderer.render(vol, None, TransferFunction.preset("iso-like"), gradient_opacity=[(0, 0), (1, 0)], **kw).rgba
    np.testing.assert_allclose(one, base, atol=1e-6)
    assert zero.max() == 0 and base[..., 3].max() > 0.5


def test_counted_fetches_per_shaded_sample(renderer):
    """The counting pipeline reports the extra fetches each mode makes per shaded sample (its own
    fetch included): none 0 shaded, central 7, forward/backward 4, central4 13, precomputed 1,
    directional-forward/backward 3 and directional-central 5 with one light (l and h)."""
    vol = vkvol.phantom("sphere", 24)
    expected = {"central": 7, "forward": 4, "backward": 4, "central4": 13, "precomputed": 1, "precomputed16": 1,
                "directional-forward": 3, "directional-backward": 3, "directional-central": 5}
    for mode, per in expected.items():
        c = renderer.render(vol, None, TransferFunction.preset("iso-like"), size=(24, 24), gradient=mode, count=True, jitter=False).counters
        assert c["shaded"] > 0 and c["shaded_fetches"] == per * c["shaded"], mode
    c = renderer.render(vol, None, TransferFunction.preset("iso-like"), size=(24, 24), gradient="none", count=True).counters
    assert c["shaded"] == 0 and c["fetches"] == c["samples"]


def test_multiple_isosurfaces_composite_front_to_back(renderer):
    """Two nested sphere isosurfaces (0.6 inside 0.4): with the outer one at opacity 0.5 the centre
    pixel is 0.5*outer + (1 - 0.5)*inner (unlit, gradient none), alpha 1."""
    vol = vkvol.phantom("sphere", 32)
    cam = default_camera(vol, zoom=2.0)
    outer = Iso(0.4, color=(1.0, 0.0, 0.0), opacity=0.5)
    inner = Iso(0.6, color=(0.0, 0.0, 1.0), opacity=1.0)
    res = renderer.render(vol, cam, TransferFunction.preset("grayscale"), size=(9, 9), mode="iso", iso=[inner, outer], gradient="none",
                          jitter=False)
    np.testing.assert_allclose(res.rgba[4, 4], [0.5, 0.0, 0.5, 1.0], atol=1e-5)


def test_iso_and_dvr_together(renderer):
    """--mode dvr with an iso value adds an opaque surface to the DVR image: the iso pixels
    become opaque where DVR alone is translucent."""
    vol = vkvol.phantom("sphere", 32)
    cam = default_camera(vol, zoom=2.0)
    tf = vkvol.TransferFunction.from_points([(0, 1, 1, 1), (1, 1, 1, 1)], [(0, 0.0), (0.3, 0.0), (1, 0.02)])
    kw = dict(size=(9, 9), jitter=False, value_range=(0, 1), gradient="central")
    dvr = renderer.render(vol, cam, tf, **kw).rgba
    both = renderer.render(vol, cam, tf, iso=[Iso(0.5)], **kw).rgba
    assert dvr[4, 4, 3] < 0.5 and both[4, 4, 3] > 0.999


def iso_hit_distances(vol, res, iso: float) -> np.ndarray:
    """Distance in voxels of every AOV hit position from the trilinear interpolant's iso surface,
    |f(p) - iso| / |grad f|, evaluated in numpy; at least 1000 pixels must hit."""
    p = res.aov["P"]
    hit = np.isfinite(p[..., 0])
    assert hit.sum() > 1000
    idx = (p[hit] - np.asarray(vol.origin)) / np.asarray(vol.spacing)
    f = reference.trilinear(vol.data.astype(np.float64), idx)
    g = np.linalg.norm(reference.central_gradient(vol.data.astype(np.float64), idx, vol.spacing, h=0.01), axis=-1)
    return np.abs(f - iso) / g


@pytest.mark.parametrize("skip", [True, False])
def test_iso_hits_lie_on_the_interpolated_surface(renderer, skip):
    """The iso crossing's refinement (bisections, then a linear interpolation) puts every hit on
    the trilinear interpolant's iso surface: the distance |f(p) - iso| / |grad f| of the returned
    position p, evaluated in numpy, is below 1e-3 voxel at the 95th percentile and 1e-2 at the
    worst (grazing rays), with empty-space skipping (a stand-in value before the first sample
    after a jump) and without. A midpoint after the same bisections would be ~8e-3 at p95."""
    vol = vkvol.phantom("marschner-lobb", 40)
    cam = default_camera(vol, zoom=1.4)
    res = renderer.render(vol, cam, TransferFunction.preset("iso-like"), size=(64, 64), mode="iso", iso=[Iso(0.5)], gradient="central",
                          aov=True, jitter=False, skip_empty=skip)
    dist = iso_hit_distances(vol, res, 0.5)
    assert np.percentile(dist, 95) < 1e-3 and dist.max() < 1e-2, (np.percentile(dist, 95), dist.max())


@pytest.mark.parametrize("count", [1, 4, 5, 8])
def test_every_nested_isosurface_composites_once(renderer, count):
    """``count`` nested sphere isosurfaces (0.15 to 0.85 of the field, listed in shuffled order),
    each of opacity 0.3, unlit: the centre ray crosses each one once on its way in, so its alpha
    is 1 - 0.7^count (5e-5). Exercises iso values past the first four (the shader holds them
    four to a vector) and the per-count specialization of the crossing test."""
    vol = vkvol.phantom("sphere", 32)
    cam = default_camera(vol, zoom=2.0)
    values = np.linspace(0.15, 0.85, count) if count > 1 else [0.5]
    order = np.random.default_rng(count).permutation(count)
    isos = [Iso(float(values[i]), color=(1.0, 1.0, 1.0), opacity=0.3) for i in order]
    res = renderer.render(vol, cam, TransferFunction.preset("grayscale"), size=(9, 9), mode="iso", iso=isos, gradient="none", jitter=False)
    np.testing.assert_allclose(res.rgba[4, 4, 3], 1 - 0.7 ** count, atol=5e-5)


@pytest.mark.parametrize("order", [(0, 1, 2), (1, 2, 0), (2, 0, 1)])
def test_mixed_point_and_directional_lights_match_reference(renderer, order):
    """Two coloured point lights (different attenuations) and a directional light, in three
    orders: the shader tells point lights from directional ones by their place in the list (a
    specialization constant), and every order equals the numpy reference's Blinn/Phong to a mean
    |diff| < 2e-3, max < 3e-2."""
    vol = vkvol.phantom("marschner-lobb", 20)
    tf = vkvol.TransferFunction.preset("iso-like")
    cam = default_camera(vol, azimuth=-40, elevation=20)
    c = np.asarray(vol.center)
    kinds = [Light("point", vector=tuple(c + (30.0, -20.0, 10.0)), color=(1.0, 0.4, 0.2), attenuation=(1.0, 0.01, 0.0)),
             Light("directional", vector=(0.0, 0.0, 1.0), color=(0.2, 0.4, 1.0), intensity=0.8),
             Light("point", vector=tuple(c + (-25.0, 5.0, -30.0)), color=(0.3, 1.0, 0.3), attenuation=(1.0, 0.0, 1e-3))]
    lights = [kinds[i] for i in order]
    sh = Shading()
    res = renderer.render(vol, cam, tf, size=(40, 32), gradient="central", lights=lights, shading=sh, jitter=False)
    ref = reference.render(vol, cam, tf.table(256), (40, 32), vol.value_range, gradient="central", lights=lights,
                           shading=sh)
    diff = np.abs(res.rgba - ref)
    assert diff.mean() < 2e-3 and diff.max() < 3e-2, (diff.mean(), diff.max())


@pytest.mark.parametrize("gradient", ["precomputed", "precomputed16"])
def test_precomputed_iso_hits_are_refined_on_the_full_precision_value(renderer, gradient):
    """The precomputed modes march on the value stored beside their gradients (8 bits in RGBA8,
    11 in RGBA16F), but iso hits are refined against the resident full-precision value image:
    every hit lies within 0.05 voxel of the trilinear interpolant's iso surface (distance
    |f(p) - iso| / |grad f| in numpy), as the issue asks; RGBA8 was 0.095 voxel off before."""
    vol = vkvol.phantom("sphere", 48)
    cam = default_camera(vol, zoom=2.5)
    res = renderer.render(vol, cam, TransferFunction.preset("iso-like"), size=(64, 64), mode="iso", iso=[Iso(0.5)],
                          gradient=gradient, aov=True, jitter=False)
    dist = iso_hit_distances(vol, res, 0.5)
    assert dist.max() <= 0.05, (np.percentile(dist, 95), dist.max())
