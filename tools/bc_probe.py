#!/usr/bin/env python3
"""Issue 13's BC-compressed gradient volumes, measured before building a storage mode for them.

    python tools/bc_probe.py --size 128 --fetch-size 256

1. What the device says: the format features of BC5 / BC7 (3D images, linear filtering).
2. Accuracy: central-difference gradients of Marschner-Lobb (``--size``^3), packed as the
   ``precomputed`` mode packs them (RGBA8: rgb = (n + 1) / 2, a = value), then compressed slice by
   slice (a 3D BC image is 4x4x1 blocks) with etcpak: BC7 (RGBA), and BC5 holding the unit normal
   in octahedral form (two channels; BC5's usual "z from x and y" assumes a hemisphere, and a
   volume's normals span the sphere). Reported: angular error of the decoded normals against
   the float gradient (RGBA8 alongside), PSNR of the channels, and the value's error.
3. Speed: the fetch probe's walk (``Renderer.fetch_probe``) over a ``--fetch-size``^3 image of
   each format. vkvol's gpu/ has no BC format; this tool adds BC5 and BC7 to its format table
   for the probe only (16-byte blocks of 4x4 texels: one byte a texel, as ``r8``).

Needs ``etcpak`` and ``texture2ddecoder`` (vkvol's ``bc`` extra, also in ``test``).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

import vkvol  # noqa: E402

VK_FORMAT_BC5_UNORM_BLOCK = 141
VK_FORMAT_BC7_UNORM_BLOCK = 145


def unit_gradients(data: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Central differences (clamped at the border, as precompute_gradients.comp) and |g|."""
    p = np.pad(data.astype(np.float64), 1, mode="edge")
    gz = (p[2:, 1:-1, 1:-1] - p[:-2, 1:-1, 1:-1]) / 2
    gy = (p[1:-1, 2:, 1:-1] - p[1:-1, :-2, 1:-1]) / 2
    gx = (p[1:-1, 1:-1, 2:] - p[1:-1, 1:-1, :-2]) / 2
    g = np.stack([gx, gy, gz], -1)
    m = np.linalg.norm(g, axis=-1)
    return g / np.where(m > 0, m, 1)[..., None], m


def octahedral_encode(n: np.ndarray) -> np.ndarray:
    """Unit vectors -> [0, 1]^2 (Cigolle et al. 2014)."""
    p = n[..., :2] / np.sum(np.abs(n), axis=-1, keepdims=True)
    neg = n[..., 2] < 0
    folded = (1 - np.abs(p[..., ::-1])) * np.where(p >= 0, 1.0, -1.0)
    p = np.where(neg[..., None], folded, p)
    return p * 0.5 + 0.5


def octahedral_decode(e: np.ndarray) -> np.ndarray:
    f = e * 2 - 1
    z = 1 - np.abs(f[..., 0]) - np.abs(f[..., 1])
    t = np.clip(-z, 0, None)
    x = f[..., 0] + np.where(f[..., 0] >= 0, -t, t)
    y = f[..., 1] + np.where(f[..., 1] >= 0, -t, t)
    v = np.stack([x, y, z], -1)
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def compress_slices(rgba8: np.ndarray, kind: str) -> np.ndarray:
    """(d, h, w, 4) uint8 -> the same after a BC round trip, slice by slice: encoded with etcpak,
    decoded with texture2ddecoder (etcpak 0.9.15's own decoders crash)."""
    import etcpak
    import texture2ddecoder
    d, h, w, _ = rgba8.shape
    out = np.empty_like(rgba8)
    for z in range(d):
        img = np.ascontiguousarray(rgba8[z]).tobytes()
        if kind == "bc7":
            bgra = texture2ddecoder.decode_bc7(etcpak.compress_bc7(img, w, h, None), w, h)
        else:
            bgra = texture2ddecoder.decode_bc5(etcpak.compress_bc5(img, w, h), w, h)
        out[z] = np.frombuffer(bgra, np.uint8).reshape(h, w, 4)[..., [2, 1, 0, 3]]
    return out


def angles_deg(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    a = a / np.linalg.norm(a, axis=-1, keepdims=True)
    return np.degrees(np.arccos(np.clip(np.sum(a * b, -1), -1, 1)))


def psnr(a: np.ndarray, b: np.ndarray) -> float:
    mse = np.mean((a.astype(np.float64) - b.astype(np.float64)) ** 2)
    return float(10 * np.log10(255.0 ** 2 / mse)) if mse > 0 else float("inf")


def stats(ang: np.ndarray) -> dict:
    return {"mean": float(ang.mean()), "p95": float(np.percentile(ang, 95)), "max": float(ang.max())}


def accuracy(size: int) -> dict:
    vol = vkvol.phantom("marschner-lobb", size)
    data = vol.data.astype(np.float64)
    n, m = unit_gradients(data)
    keep = m > 1e-4 * m.max()   # the direction of a zero gradient means nothing
    value8 = np.clip(np.rint(data * 255), 0, 255).astype(np.uint8)
    rgba8 = np.concatenate([np.clip(np.rint((n + 1) * 0.5 * 255), 0, 255).astype(np.uint8), value8[..., None]], -1)
    out = {"rgba8": {"angular_error_deg": stats(angles_deg(rgba8[..., :3] / 255.0 * 2 - 1, n)[keep]),
                     "bytes_per_voxel": 4}}
    bc7 = compress_slices(rgba8, "bc7")
    out["bc7"] = {"angular_error_deg": stats(angles_deg(bc7[..., :3] / 255.0 * 2 - 1, n)[keep]),
                  "psnr_rgb_db": psnr(bc7[..., :3], rgba8[..., :3]), "psnr_value_db": psnr(bc7[..., 3], value8),
                  "value_max_error": float(np.abs(bc7[..., 3].astype(int) - value8).max()) / 255.0,
                  "bytes_per_voxel": 1}
    oct8 = np.clip(np.rint(octahedral_encode(n) * 255), 0, 255).astype(np.uint8)
    rg = np.concatenate([oct8, np.zeros_like(oct8)], -1)
    bc5 = compress_slices(rg, "bc5")
    out["bc5_octahedral"] = {"angular_error_deg": stats(angles_deg(octahedral_decode(bc5[..., :2] / 255.0), n)[keep]),
                             "angular_error_deg_uncompressed": stats(angles_deg(octahedral_decode(oct8 / 255.0), n)[keep]),
                             "psnr_rg_db": psnr(bc5[..., :2], oct8), "bytes_per_voxel": 1,
                             "note": "no value channel: the value stays in its own image"}
    return out


def format_features() -> dict:
    """BC5/BC7 optimal-tiling features and 3D image limits, from the device (vulkan binding)."""
    import vulkan as vk
    r = vkvol.Renderer()
    try:
        pd = r.ctx.physical_device
        feats = vk.vkGetPhysicalDeviceFeatures(pd)
        out = {"textureCompressionBC": bool(feats.textureCompressionBC)}
        for name, fmt in (("bc5", VK_FORMAT_BC5_UNORM_BLOCK), ("bc7", VK_FORMAT_BC7_UNORM_BLOCK)):
            props = vk.vkGetPhysicalDeviceFormatProperties(pd, fmt)
            f = props.optimalTilingFeatures
            entry = {"sampled": bool(f & vk.VK_FORMAT_FEATURE_SAMPLED_IMAGE_BIT),
                     "filter_linear": bool(f & vk.VK_FORMAT_FEATURE_SAMPLED_IMAGE_FILTER_LINEAR_BIT),
                     "transfer_dst": bool(f & 0x4000)}  # VK_FORMAT_FEATURE_TRANSFER_DST_BIT (Vulkan 1.1)
            try:
                ip = vk.vkGetPhysicalDeviceImageFormatProperties(pd, fmt, vk.VK_IMAGE_TYPE_3D, vk.VK_IMAGE_TILING_OPTIMAL,
                                                                 vk.VK_IMAGE_USAGE_SAMPLED_BIT | vk.VK_IMAGE_USAGE_TRANSFER_DST_BIT, 0)
                entry["max_extent_3d"] = [ip.maxExtent.width, ip.maxExtent.height, ip.maxExtent.depth]
            except vk.VkErrorFormatNotSupported:
                entry["max_extent_3d"] = None
            out[name] = entry
        return out
    finally:
        r.close()


def fetch_rates(size: int, repeat: int) -> dict:
    from vkvol.rendering import probes as renderer_module
    from vkvol.gpu import image
    image.FORMATS["bc5"] = (VK_FORMAT_BC5_UNORM_BLOCK, 1, np.uint8, 1)
    image.FORMATS["bc7"] = (VK_FORMAT_BC7_UNORM_BLOCK, 1, np.uint8, 1)
    renderer_module.PROBE_FORMATS = renderer_module.PROBE_FORMATS + ("bc5", "bc7")
    r = vkvol.Renderer()
    try:
        rates = {f: [] for f in ("rgba8", "bc7", "bc5", "r8")}
        for _ in range(repeat):   # interleaved rounds: the ratio survives the machine's load
            for f in rates:
                rates[f].append(r.fetch_probe(f, size=size, repeat=1)["fetches_per_second"])
        return {f: float(np.median(v)) for f, v in rates.items()}
    finally:
        r.close()


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--size", type=int, default=128, help="phantom size for the accuracy figures")
    ap.add_argument("--fetch-size", type=int, default=256, help="volume size of the fetch probe")
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--json", help="write the figures here")
    args = ap.parse_args(argv)
    report = {"features": format_features(), "accuracy": accuracy(args.size),
              "fetches_per_second": fetch_rates(args.fetch_size, args.rounds)}
    text = json.dumps(report, indent=2)
    print(text)
    if args.json:
        Path(args.json).write_text(text + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
