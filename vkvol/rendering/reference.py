"""A small, independent numpy ray caster and gradient oracle for tests and the benchmark.

It follows the renderer's documented conventions, not its code: rays through pixel centres
(row 0 at the top), marched in index space (voxel centres at integer coordinates) from
``max(t_near, 0) + j * step`` (j the per-pixel jitter in [0, 1), or 0.5 without jitter) in steps of ``step`` voxels while ``t <= t_far``; trilinear
interpolation with clamp-to-edge; post-classification through the TF table with linear
interpolation; opacity corrected as ``1 - (1 - a)^step``; front-to-back compositing with early
termination; Blinn/Phong from central-difference gradients. Samples with classified opacity
below 1e-5 contribute nothing, as in the shader. Use it on tiny volumes and images only.
"""

from __future__ import annotations

import numpy as np

from ..contract.layout import BRICK_SIZE
from ..scene.objects import Camera, Light, Shading
from ..sources.volume import Volume

ALPHA_EPS = 1e-5


def pcg_hash(v: np.ndarray) -> np.ndarray:
    """PCG hash on uint32 (wrapping arithmetic), as glsl/include/hash.glsl."""
    v = np.asarray(v, dtype=np.uint32)
    with np.errstate(over="ignore"):
        state = v * np.uint32(747796405) + np.uint32(2891336453)
        word = ((state >> ((state >> np.uint32(28)) + np.uint32(4))) ^ state) * np.uint32(277803737)
    return (word >> np.uint32(22)) ^ word


def jitter01(width: int, height: int, seed: int) -> np.ndarray:
    """(h, w) ray-start jitter in [0, 1)."""
    y, x = np.mgrid[0:height, 0:width].astype(np.uint32)
    with np.errstate(over="ignore"):
        h = pcg_hash(y * np.uint32(width) + x + pcg_hash(np.uint32(seed)))
    return (h >> np.uint32(8)).astype(np.float64) / 16777216.0


def trilinear(data: np.ndarray, p: np.ndarray) -> np.ndarray:
    """Trilinear interpolation of ``data[z, y, x]`` at index positions ``p`` (..., 3) in x, y, z
    order, clamped to the edge voxels."""
    nz, ny, nx = data.shape
    hi = np.array([nx - 1, ny - 1, nz - 1], dtype=np.float64)
    q = np.clip(p, 0.0, hi)
    i0 = np.floor(q).astype(np.int64)
    i0 = np.minimum(i0, np.maximum(hi.astype(np.int64) - 1, 0))
    f = q - i0
    i1 = np.minimum(i0 + 1, hi.astype(np.int64))
    d = data
    out = 0.0
    for cz in (0, 1):
        z = i1[..., 2] if cz else i0[..., 2]
        wz = f[..., 2] if cz else 1 - f[..., 2]
        for cy in (0, 1):
            y = i1[..., 1] if cy else i0[..., 1]
            wy = f[..., 1] if cy else 1 - f[..., 1]
            for cx in (0, 1):
                x = i1[..., 0] if cx else i0[..., 0]
                wx = f[..., 0] if cx else 1 - f[..., 0]
                out = out + d[z, y, x] * (wz * wy * wx)
    return out


def brick_ranges(data: np.ndarray, brick: int | None = None) -> np.ndarray:
    """brick_minmax.comp's contract: per brick b, the min and max of voxels b*B - 1 .. b*B + B + 1
    on each axis (clamped to the volume), shape (grid z, grid y, grid x, 2)."""
    b = BRICK_SIZE if brick is None else brick
    grid = [-(-n // b) for n in data.shape]
    out = np.zeros((*grid, 2), np.float32)
    for idx in np.ndindex(*grid):
        sl = tuple(slice(max(i * b - 1, 0), min(i * b + b + 2, n)) for i, n in zip(idx, data.shape))
        out[idx] = data[sl].min(), data[sl].max()
    return out


def classify(table: np.ndarray, u: np.ndarray) -> np.ndarray:
    """RGBA from the TF table (rows at u = i / (n - 1)), linearly interpolated, u clamped."""
    n = table.shape[0]
    x = np.clip(u, 0.0, 1.0) * (n - 1)
    i0 = np.minimum(np.floor(x).astype(np.int64), n - 2)
    f = (x - i0)[..., None]
    return table[i0] * (1 - f) + table[i0 + 1] * f


def central_gradient(data: np.ndarray, p: np.ndarray, spacing, h: float = 1.0) -> np.ndarray:
    """Central-difference gradient of the trilinear field at index positions p, along world
    axes, per min-spacing length (the renderer's gradient units)."""
    scale = min(spacing) / np.asarray(spacing, dtype=np.float64)
    g = np.empty(p.shape, dtype=np.float64)
    for i in range(3):
        e = np.zeros(3)
        e[i] = h
        g[..., i] = (trilinear(data, p + e) - trilinear(data, p - e)) / (2 * h) * scale[i]
    return g


def blinn_phong(base, n, pw, v, lights_world, shading: Shading) -> np.ndarray:
    """The shader's Blinn/Phong at many samples; ``lights_world`` = [(vector, is_point, rgb, att)]."""
    color = shading.ka * base * np.asarray(shading.ambient_color)
    for vec, is_point, rgb, att in lights_world:
        if is_point:
            d = vec - pw
            dist = np.linalg.norm(d, axis=-1, keepdims=True)
            l = d / np.maximum(dist, 1e-20)
            lc = rgb / (att[0] + att[1] * dist + att[2] * dist * dist)
        else:
            l = np.broadcast_to(vec, n.shape)
            lc = rgb
        ndl = np.sum(n * l, axis=-1, keepdims=True)
        if shading.specular == "phong":
            r = 2 * ndl * n - l
            x = np.sum(r * v, axis=-1, keepdims=True)
        else:
            hv = v + l
            hv = hv / np.linalg.norm(hv, axis=-1, keepdims=True)
            x = np.sum(hv * n, axis=-1, keepdims=True)
        spec = np.maximum(x, 0.0) ** shading.shininess
        term = lc * (shading.kd * base * ndl + shading.ks * np.asarray(shading.specular_color) * spec)
        color = color + np.where(ndl > 0, term, 0.0)
    return color


def resolve_lights(lights: list[Light], camera: Camera):
    out = []
    for light in lights:
        vec, is_point = light.world_vector(camera)
        out.append((np.asarray(vec), is_point, np.asarray(light.color) * light.intensity,
                    np.asarray(light.attenuation)))
    return out


def _rays(volume: Volume, camera: Camera, size):
    """Per pixel: the ray in index space (unit direction there), the world direction toward the
    eye, and the entry/exit of the box of voxel centres (``hit`` where entry <= exit)."""
    w, h = size
    spacing = np.asarray(volume.spacing, dtype=np.float64)
    origin = np.asarray(volume.origin, dtype=np.float64)
    dims = np.asarray(volume.dims, dtype=np.float64)
    eye, right, up, forward = camera.rays_basis(w / h)
    jy, jx = np.mgrid[0:h, 0:w]
    ndc_x = 2 * (jx + 0.5) / w - 1
    ndc_y = 1 - 2 * (jy + 0.5) / h
    if camera.orthographic:
        ro_w = eye + ndc_x[..., None] * right + ndc_y[..., None] * up
        rd_w = np.broadcast_to(forward, ro_w.shape)
    else:
        rd_w = forward + ndc_x[..., None] * right + ndc_y[..., None] * up
        rd_w = rd_w / np.linalg.norm(rd_w, axis=-1, keepdims=True)
        ro_w = np.broadcast_to(eye, rd_w.shape)
    v = -rd_w
    ro = (ro_w - origin) / spacing
    rd = rd_w / spacing
    rd = rd / np.linalg.norm(rd, axis=-1, keepdims=True)
    with np.errstate(divide="ignore", invalid="ignore"):
        inv = 1.0 / rd
        t0 = (0 - ro) * inv
        t1 = (dims - 1 - ro) * inv
    lo_t, hi_t = np.minimum(t0, t1), np.maximum(t0, t1)
    # A ray lying in a slab's plane (zero direction component): no constraint inside the closed
    # slab, a miss outside (0 * inf would be NaN).
    parallel = rd == 0
    outside = (ro < 0) | (ro > dims - 1)
    lo_t = np.where(parallel, np.where(outside, np.inf, -np.inf), lo_t)
    hi_t = np.where(parallel, np.where(outside, -np.inf, np.inf), hi_t)
    tnear = np.max(lo_t, axis=-1)
    tfar = np.min(hi_t, axis=-1)
    tnear = np.maximum(tnear, 0.0)
    return ro, rd, v, tnear, tfar, tnear <= tfar


def render(volume: Volume, camera: Camera, table: np.ndarray, size, window, *, mode: str = "dvr",
           step: float = 0.5, gradient: str = "none", shading: Shading | None = None,
           lights: list[Light] | None = None, jitter: bool = False, seed: int = 0,
           ert: float = 0.99) -> np.ndarray:
    """Reference image: linear premultiplied RGBA float64 (h, w, 4).

    ``gradient`` is ``none`` or ``central``; ``window`` is the (lo, hi) data range the TF spans.
    """
    shading = shading or Shading()
    lights = [Light.headlight()] if lights is None else lights
    w, h = size
    lo, hi = window
    data = (volume.data.astype(np.float64) - lo) / (hi - lo)  # u is affine in v: interpolate u
    spacing = np.asarray(volume.spacing, dtype=np.float64)
    origin = np.asarray(volume.origin, dtype=np.float64)
    ro, rd, v, tnear, tfar, hit = _rays(volume, camera, size)
    start = tnear + (jitter01(w, h, seed) if jitter else 0.5) * step

    acc = np.zeros((h, w, 4))
    u_acc = np.full((h, w), -np.inf if mode == "mip" else (np.inf if mode == "minip" else 0.0))
    n_samples = np.zeros((h, w))
    active = hit.copy()
    lights_world = resolve_lights(lights, camera)
    k = 0
    while active.any():
        t = start + k * step
        active &= t <= tfar
        if not active.any():
            break
        idx = np.nonzero(active)
        p = ro[idx] + t[idx][:, None] * rd[idx]
        u = trilinear(data, p)
        n_samples[idx] += 1
        if mode == "mip":
            u_acc[idx] = np.maximum(u_acc[idx], u)
        elif mode == "minip":
            u_acc[idx] = np.minimum(u_acc[idx], u)
        elif mode == "average":
            u_acc[idx] += u
        else:
            c = classify(table, u)
            a = c[:, 3]
            rgb = c[:, :3]
            keep = a >= ALPHA_EPS
            if gradient == "central" and lights and keep.any():
                g = central_gradient(data, p, spacing, shading.gradient_step)
                m = np.linalg.norm(g, axis=-1)
                lit = keep & (m > shading.gradient_threshold)
                n = -g / np.where(m > 0, m, 1.0)[:, None]
                if shading.two_sided:
                    flip = np.sum(n * v[idx], axis=-1) < 0
                    n[flip] = -n[flip]
                pw = origin + spacing * p
                shaded = blinn_phong(rgb, n, pw, v[idx], lights_world, shading)
                rgb = np.where(lit[:, None], shaded, rgb)
            ac = np.where(keep, 1 - (1 - a) ** step, 0.0)
            cur = acc[idx]
            cur[:, :3] += ((1 - cur[:, 3]) * ac)[:, None] * rgb
            cur[:, 3] += (1 - cur[:, 3]) * ac
            acc[idx] = cur
            done = np.zeros(active.shape, bool)
            done[idx] = cur[:, 3] >= ert
            active &= ~done
        k += 1
    if mode in ("mip", "minip", "average"):
        got = n_samples > 0
        uu = np.where(got, u_acc / np.where(mode == "average", np.maximum(n_samples, 1), 1), 0.0)
        c = classify(table, uu)
        acc = np.where(got[..., None], np.concatenate([c[..., :3] * c[..., 3:], c[..., 3:]], -1), 0.0)
    return acc
