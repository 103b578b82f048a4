"""Exact environment irradiance (issue 14 part 4): the direct cosine convolution against a
brute-force sum written here, end to end through an iso sphere's pixels and AOV normals, and
analytically (a constant environment, a lit hemisphere). The order-2 SH fit is measured beside it.

The brute-force reference sums ``L(w) max(<n, w>, 0) dw`` over every texel of the full-resolution
cube the renderer was given, with the solid angle of each texel from the midpoint rule
``dw = (2 / n)^2 / r^3`` (``r``: the texel centre's distance from the cube centre on the unit cube),
not the library's exact-area formula, and texel directions from ``face_directions`` (pinned to the
Vulkan face table by tests/lighting/test_envmap.py and, through the shader's samplerCube, by
tests/lighting/test_envlight.py)."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import vkvol
from vkvol.cli import main as cli
from vkvol.util.imageio import read_image
from vkvol.lighting.envload import load_environment
from vkvol.lighting.envmap import CubeMap, face_directions
from vkvol.lighting.irradiance import IRRADIANCE_METHODS, irradiance_cube, irradiance_exact
from vkvol.errors import VkvolError
from vkvol.scene.objects import Camera, Iso, Shading
from vkvol.scene.settings import Environment
from vkvol.classify.transfer import TransferFunction

GREY = TransferFunction.preset("grayscale")
EXACT_LIMIT = 0.01  # mean relative error of the exact cube, end to end (the bound)


def _midpoint_solid_angles(n: int) -> np.ndarray:
    """(6, n, n) texel solid angles by the midpoint rule: area (2/n)^2 over r^3."""
    c = (np.arange(n) + 0.5) / n * 2.0 - 1.0
    x, y = np.meshgrid(c, c)
    omega = (2.0 / n) ** 2 / (x * x + y * y + 1.0) ** 1.5
    return np.repeat(omega[None], 6, axis=0)


def brute_force_irradiance(cube: CubeMap, normals) -> np.ndarray:
    """E(n) = sum over all texels of L max(<n, w>, 0) dw, float64, for (k, 3) unit normals."""
    n = cube.size
    w = face_directions(n).reshape(-1, 3)
    radiance = cube.faces.reshape(-1, 3).astype(np.float64) * _midpoint_solid_angles(n).reshape(-1, 1)
    normals = np.asarray(normals, np.float64).reshape(-1, 3)
    out = np.empty((normals.shape[0], 3))
    for lo in range(0, normals.shape[0], 128):
        out[lo:lo + 128] = np.maximum(normals[lo:lo + 128] @ w.T, 0.0) @ radiance
    return out


def _supersampled(radiance, n: int, k: int = 4) -> CubeMap:
    """A cube of face size n whose texels average k x k samples of ``radiance(dirs)``."""
    fine = radiance(face_directions(n * k))
    return CubeMap(fine.reshape(6, n, k, n, k, 3).mean(axis=(2, 4)))


def soft_sky(d: np.ndarray) -> np.ndarray:
    """A soft forest-and-sky environment: blue zenith to a pale horizon, dark green ground below,
    a broad bright haze toward one side; nothing sharp."""
    y = d[..., 1:2]
    sky = np.array([0.25, 0.45, 0.9]) + np.array([0.5, 0.4, 0.1]) * (1 - np.clip(y, 0, 1)) ** 3
    ground = np.array([0.05, 0.12, 0.04]) * (1.0 + 0.5 * np.clip(y + 1, 0, 1))
    t = 0.5 + 0.5 * np.tanh(8.0 * y)
    haze = 1.5 * np.exp(4.0 * (d @ np.array([0.6, 0.3, -0.74]) - 1.0))[..., None]
    return ground + (sky - ground) * t + haze


LAMP = np.array([0.55, 0.25, 0.8]) / np.linalg.norm([0.55, 0.25, 0.8])
LAMP_RADIUS = np.radians(1.5)


def night_sky(d: np.ndarray) -> np.ndarray:
    """A dark night sky (radiance ~0.02, a little brighter toward the horizon, darker ground) and
    one small very bright lamp: a 1.5-degree disc of radiance 100, 5000x the sky's (its irradiance
    at normal incidence, 0.22, is 3-4x that of the whole sky)."""
    y = d[..., 1:2]
    sky = np.array([0.01, 0.015, 0.03]) * (1.0 + (1 - np.abs(y)))
    sky = np.where(y > 0, sky, 0.3 * sky)
    lamp = (np.arccos(np.clip(d @ LAMP, -1, 1)) < LAMP_RADIUS)[..., None]
    return sky + lamp * np.array([100.0, 93.0, 80.0])


def _sphere_volume():
    size, radius = 32, 11.0
    z, y, x = np.mgrid[0:size, 0:size, 0:size].astype(np.float64)
    c0 = (size - 1) / 2
    return vkvol.Volume((radius - np.sqrt((x - c0) ** 2 + (y - c0) ** 2 + (z - c0) ** 2)).astype(np.float32)), c0


def sphere_error(renderer, cube: CubeMap, method: str) -> float:
    """Mean relative error (over pixels and channels) of an iso sphere lit by ``cube`` alone
    (kd = 1, ks = 0, white, one-sided) against E_ref(n) / pi at each pixel's AOV normal, from two
    orthographic views (+z and -z) so that normals all round the sphere are measured. World and
    environment axes coincide (up +y, no rotation)."""
    vol, c0 = _sphere_volume()
    env = Environment(cube, up=(0.0, 1.0, 0.0), irradiance=method)
    got, normals = [], []
    for side in (1.0, -1.0):
        cam = Camera(position=(c0, c0, c0 + side * 100.0), target=(c0, c0, c0), up=(0, 1, 0), ortho_height=26.0)
        res = renderer.render(vol, cam, GREY, size=(32, 32), mode="iso", iso=[Iso(0.0, color=(1, 1, 1))],
                              gradient="central", jitter=False, lights=[], env=env, step=0.25, aov=True,
                              shading=Shading(ka=0.0, kd=1.0, ks=0.0, two_sided=False))
        hit = res.aov["A"] > 0.999
        got.append(res.rgba[..., :3][hit])
        normals.append(res.aov["N"][hit])
    renderer.release(vol)
    got, normals = np.concatenate(got), np.concatenate(normals)
    assert got.shape[0] > 1000
    np.testing.assert_allclose(np.linalg.norm(normals, axis=-1), 1.0, atol=1e-4)
    expected = brute_force_irradiance(cube, normals) / np.pi
    assert expected.min() > 0
    return float(np.mean(np.abs(got - expected) / expected))


@pytest.fixture(scope="module")
def environments():
    """The three environments as 128 cubes: courtyard.exr, the soft sky, the night sky."""
    envs = {"soft sky": _supersampled(soft_sky, 128), "night lamp": _supersampled(night_sky, 128)}
    path = Path(__file__).resolve().parents[3] / "shared" / "data" / "courtyard.exr"
    envs["courtyard"] = load_environment(str(path), 128) if path.is_file() else None
    return envs


@pytest.mark.parametrize("name", ["soft sky", "courtyard", "night lamp"])
def test_exact_irradiance_end_to_end_within_one_percent(renderer, environments, name, record_property, capsys):
    """Each environment lights an iso sphere through the renderer, once with the exact irradiance
    cube and once with SH, the same CubeMap object both times (so the renderer's per-cube cache must
    tell the methods apart). The exact cube's mean relative error against the brute-force sum at the
    AOV normals is <= 1 %. SH's is reported (printed and recorded as a property); it is larger than
    exact's on every environment (measured: soft sky 0.46 % vs 0.03 %, courtyard 5.3 % vs 0.04 %,
    night lamp 9.7 % vs 0.05 %), and > 3 % under the lamp, where its ringing shows: a harness that
    measured the same cube twice, or a stale cache, would fail here."""
    cube = environments[name]
    if cube is None:
        pytest.skip("courtyard.exr is absent from the shared data folder")
    errors = {m: sphere_error(renderer, cube, m) for m in ("sh", "exact")}
    record_property("mean_relative_error", errors)
    with capsys.disabled():
        print(f"\n[envirr] {name}: mean relative error exact {errors['exact']:.4f}, sh {errors['sh']:.4f}")
    assert errors["exact"] <= EXACT_LIMIT, errors
    assert errors["sh"] > errors["exact"], errors
    if name == "night lamp":
        assert errors["sh"] > 0.03, errors


def test_constant_environment_gives_pi_l():
    """A constant environment L = (1, 2, 0.5) gives E = pi L at every normal of the exact cube, to
    1e-3 relative: blocks wholly above a normal's horizon are exact (the first moment of a block
    is its exact cosine integral there); only those the horizon cuts are approximated (3e-4
    measured)."""
    L = np.array([1.0, 2.0, 0.5], np.float32)
    for n in (16, 128):
        e = irradiance_exact(CubeMap(np.broadcast_to(L, (6, n, n, 3))), 16).faces
        np.testing.assert_allclose(e, np.pi * np.broadcast_to(L, e.shape), rtol=1e-3)


@pytest.mark.parametrize("axis", [(0.0, 1.0, 0.0), (1.0, 1.0, 0.3)])
def test_lit_hemisphere_gives_the_analytic_cosine_integral(axis):
    """L = 1 on the hemisphere around a unit axis a, 0 elsewhere: E(n) = pi (1 + <n, a>) / 2 (the
    clamped cosine integrated over a hemisphere). Along +y the hemisphere's edge falls on texel
    edges; along a tilted axis it cuts through texels (the cube is 8x8 supersampled, so its texels
    hold the covered fraction). The exact cube matches to 2e-3 absolute (E up to pi); SH is exact
    only for the axis-aligned case's band limit and is not checked here."""
    a = np.asarray(axis) / np.linalg.norm(axis)
    cube = _supersampled(lambda d: np.repeat((d @ a > 0)[..., None], 3, axis=-1).astype(np.float64), 64, k=8)
    e = irradiance_exact(cube, 32).faces
    truth = np.pi * (1 + face_directions(32) @ a) / 2
    np.testing.assert_allclose(e, np.repeat(truth[..., None], 3, axis=-1), atol=2e-3)


@pytest.mark.parametrize("n", [8, 48, 96])
def test_exact_matches_brute_force_for_any_face_size(n):
    """A cube smaller than the 32-block source (8: used as it is), and sizes 32 does not divide
    evenly (48, 96 -> uneven blocks) give the brute-force irradiance of the night sky to 1 %
    mean and 5 % worst relative, at 24 x 24 normals per face (measured: mean 0.3 %, 0.04 %, 0.02 %;
    worst 0.5 %, 3.9 %, 2.1 %, at normals that see the lamp on their horizon, where the lamp's
    block, a point source, either shows or hides the whole disc)."""
    cube = _supersampled(night_sky, n, k=2)
    e = irradiance_exact(cube, 24).faces.reshape(-1, 3)
    ref = brute_force_irradiance(cube, face_directions(24).reshape(-1, 3))
    rel = np.abs(e - ref) / ref
    assert rel.mean() < 0.01 and rel.max() < 0.05, (rel.mean(), rel.max())


@pytest.mark.parametrize("n", [1, 3, 16, 128])
def test_sh_projection_by_moments_equals_the_basis_sum(n):
    """sh9_project sums the radiance's moments (the basis is quadratic in w); the plain sum of
    L Y_k dw over every texel, written here with the basis and the exact solid angles, agrees to
    1e-12 relative on a random cube (1e-14 measured)."""
    from vkvol.lighting.envmap import texel_solid_angles
    from vkvol.lighting.irradiance import sh9_basis, sh9_project
    cube = CubeMap(np.random.default_rng(n).random((6, n, n, 3), dtype=np.float32))
    direct = np.einsum("fijk,fij,fijc->kc", sh9_basis(face_directions(n)), texel_solid_angles(n),
                       cube.faces.astype(np.float64))
    np.testing.assert_allclose(sh9_project(cube), direct, rtol=0, atol=1e-12 * np.abs(direct).max())


def test_method_names_and_bad_values():
    """The settings, the schema and envmap name the same methods; exact is the default; an unknown
    method is a VkvolError in the library's words, from the settings and from irradiance_cube."""
    from vkvol.config.schema import RENDER
    assert tuple(Environment.IRRADIANCE) == tuple(IRRADIANCE_METHODS)
    assert tuple(RENDER["env_irradiance"].choices) == tuple(IRRADIANCE_METHODS)
    assert RENDER["env_irradiance"].default == Environment(None).irradiance == "exact"
    with pytest.raises(VkvolError, match="environment irradiance must be one of exact, sh"):
        Environment(None, irradiance="exactly")
    with pytest.raises(VkvolError, match="irradiance method"):
        irradiance_cube(CubeMap(np.ones((6, 4, 4, 3))), 4, method="SH")


def test_cli_env_irradiance(tmp_path):
    """``--env-irradiance sh`` and ``exact`` both render (and differ under the studio's small
    lights, so the flag reaches the renderer); the scene key ``env_irradiance = "sh"`` gives the
    flag's image; a bad value exits 2 with one line naming the flag and writes no file."""
    common = ["render", "phantom:sphere:16", "--mode", "iso", "--iso", "0.5", "--size", "24x24", "--env", "studio",
              "--env-size", "32", "--lights", "none"]
    outs = {}
    for m in ("exact", "sh"):
        out = tmp_path / f"{m}.exr"
        assert cli.main(common + ["--env-irradiance", m, "-o", str(out)]) == 0
        outs[m] = read_image(out)
    assert np.abs(outs["exact"] - outs["sh"]).max() > 0.01
    scene = tmp_path / "s.toml"
    scene.write_text('env_irradiance = "sh"\n')
    assert cli.main(common + ["--scene", str(scene), "-o", str(tmp_path / "scene.exr")]) == 0
    np.testing.assert_array_equal(read_image(tmp_path / "scene.exr"), outs["sh"])
    bad = tmp_path / "bad.png"
    proc = subprocess.run([sys.executable, "-m", "vkvol.cli", "render", "phantom:sphere:16", "--env", "sky",
                           "--env-irradiance", "brute", "-o", str(bad)], capture_output=True, text=True, timeout=120)
    err = [line for line in proc.stderr.splitlines() if line.strip()]
    assert proc.returncode == 2 and len(err) == 1 and "--env-irradiance" in err[0], proc.stderr
    assert not bad.exists()


def test_bench_names_and_times_each_method():
    """The bench's environment entry names the default and every method with a positive, finite
    precompute time per environment size, and its terminal line names each method (no timing is
    checked against a target)."""
    from vkvol.bench.harness import env_irradiance_times, format_env_irradiance
    env = env_irradiance_times((16, 128), repeat=1)
    assert env["default"] == "exact" and env["irradiance_size"] == 32
    assert set(env["methods"]) == set(IRRADIANCE_METHODS)
    for m in env["methods"].values():
        assert set(m["precompute_ms"]) == {"16", "128"}
        assert all(0 < t < float("inf") for t in m["precompute_ms"].values())
    line = format_env_irradiance({"env_irradiance": env})
    assert "exact (default)" in line and "sh " in line and line.count("\n") == 1
