"""Tests for vkvol.util.imageio: formats, compositing, AOV channels, metadata and atomic writes."""

import os
import struct
import sys
import zlib

import numpy as np
import OpenImageIO as oiio
import pytest

from vkvol.errors import VkvolError
from vkvol.util.imageio import encode_png, read_image, read_metadata, srgb_decode, srgb_encode, write_image


def _opaque(h=6, w=9, seed=0):
    rng = np.random.default_rng(seed)
    rgba = rng.random((h, w, 4), dtype=np.float32)
    rgba[:, :, 3] = 1.0
    return rgba


def _premultiplied(h=6, w=9, seed=1):
    rng = np.random.default_rng(seed)
    rgb = rng.random((h, w, 3), dtype=np.float32)
    alpha = rng.random((h, w, 1), dtype=np.float32)
    return np.concatenate([rgb * alpha, alpha], axis=2)


def _file_spec(path):
    inp = oiio.ImageInput.open(str(path))
    spec = inp.spec()
    inp.close()
    return spec


def test_srgb_curve_matches_the_standard_formula():
    """srgb_encode is 12.92x below 0.0031308 and 1.055x^(1/2.4)-0.055 above (exact to 1e-7), srgb_decode
    inverts it to 1e-6 over [0, 1], and the two pieces meet at the breakpoint (0.0031308 -> ~0.04045)."""
    x = np.array([0.0, 0.001, 0.0031308, 0.01, 0.18, 0.5, 1.0])
    expected = np.where(x <= 0.0031308, 12.92 * x, 1.055 * x ** (1 / 2.4) - 0.055)
    np.testing.assert_allclose(srgb_encode(x), expected, rtol=0, atol=1e-7)
    assert srgb_encode(0.5) == pytest.approx(0.735356983, abs=1e-8)
    assert srgb_encode(0.0031308) == pytest.approx(0.04045, abs=1e-5)
    grid = np.linspace(0.0, 1.0, 1001)
    np.testing.assert_allclose(srgb_decode(srgb_encode(grid)), grid, rtol=0, atol=1e-6)
    assert srgb_encode(np.float32(0.5)).dtype == np.float32


@pytest.mark.parametrize("ext, bits", [(".png", 8), (".tif", 16), (".tiff", 16)])
def test_png_and_tiff_round_trip_within_half_a_code(tmp_path, ext, bits):
    """An opaque frame written as 8-bit PNG / 16-bit TIFF is stored as 3-channel sRGB of that depth and
    reads back linear; re-encoded, every value is within 0.5 code (0.5/255 or 0.5/65535) of the exact
    sRGB encoding of the input."""
    rgba = _opaque()
    path = tmp_path / f"frame{ext}"
    write_image(path, rgba)
    spec = _file_spec(path)
    assert spec.nchannels == 3
    assert spec.format == (oiio.UINT8 if bits == 8 else oiio.UINT16)
    back = read_image(path)
    assert back.shape == (6, 9, 3) and back.dtype == np.float32
    code = 2 ** bits - 1
    err = np.abs(srgb_encode(back.astype(np.float64)) - srgb_encode(rgba[:, :, :3].astype(np.float64)))
    assert err.max() <= 0.5 / code + 1e-6


def test_png_composites_premultiplied_over_background(tmp_path):
    """PNG output is rgb + (1 - a) * background in linear light, then sRGB: compared (encoded) with the
    numpy composite within 0.5/255. Half-transparent pixels over (0.2, 0.4, 0.6) must not come out as
    over black (they differ by up to 0.3 linear)."""
    rgba = _premultiplied()
    bg = (0.2, 0.4, 0.6)
    path = tmp_path / "over.png"
    write_image(path, rgba, background=bg)
    expected = np.clip(rgba[:, :, :3] + (1 - rgba[:, :, 3:]) * np.array(bg, np.float32), 0, 1)
    back = read_image(path)
    err = np.abs(srgb_encode(back.astype(np.float64)) - srgb_encode(expected.astype(np.float64)))
    assert err.max() <= 0.5 / 255 + 1e-6
    over_black = srgb_encode(rgba[:, :, :3].astype(np.float64))
    assert np.abs(srgb_encode(back.astype(np.float64)) - over_black).max() > 0.1


def test_png_clips_hdr_and_nan(tmp_path):
    """Values above 1 store as 255 and NaN as 0 (no undefined casts)."""
    rgba = np.ones((2, 2, 4), np.float32)
    rgba[0, 0, :3] = 7.5
    rgba[1, 1, 0] = np.nan
    path = tmp_path / "hdr.png"
    write_image(path, rgba)
    inp = oiio.ImageInput.open(str(path))
    codes = inp.read_image("uint8")
    inp.close()
    assert codes[0, 0].tolist() == [255, 255, 255]
    assert codes[1, 1, 0] == 0


def test_exr_is_exact_premultiplied_float32_with_alpha(tmp_path):
    """EXR stores float32 R, G, B, A exactly as given (premultiplied, HDR and negative values kept)."""
    rgba = _premultiplied() * np.float32(3.0) - np.float32(0.5)
    path = tmp_path / "frame.exr"
    write_image(path, rgba)
    spec = _file_spec(path)
    assert spec.format == oiio.FLOAT
    assert tuple(spec.channelnames) == ("R", "G", "B", "A")
    assert spec.alpha_channel == 3
    np.testing.assert_array_equal(read_image(path), rgba)


def test_exr_straight_alpha_divides_colour_by_alpha(tmp_path):
    """straight_alpha=True stores rgb / a (float32 rounding, rtol 1e-6) where a > 0 and leaves a == 0
    pixels as given; alpha itself is unchanged."""
    rgba = _premultiplied()
    rgba[0, 0] = (0.0, 0.0, 0.0, 0.0)
    path = tmp_path / "straight.exr"
    write_image(path, rgba, straight_alpha=True)
    back = read_image(path)
    a = rgba[:, :, 3:]
    expected = np.where(a > 0, rgba[:, :, :3] / np.where(a > 0, a, 1), rgba[:, :, :3])
    np.testing.assert_allclose(back[:, :, :3], expected, rtol=1e-6, atol=0)
    np.testing.assert_array_equal(back[:, :, 3], rgba[:, :, 3])
    np.testing.assert_array_equal(back[0, 0], 0.0)


def test_exr_aov_channel_names_and_values(tmp_path):
    """AOVs become EXR channels named N.x N.y N.z, P.x P.y P.z, Z, and K.x..K.w for a generic 4-vector;
    each channel holds exactly the float32 values given."""
    h, w = 5, 7
    rng = np.random.default_rng(3)
    aov = {"N": rng.normal(size=(h, w, 3)), "P": rng.normal(size=(h, w, 3)),
           "Z": rng.random((h, w)), "K": rng.random((h, w, 4))}
    path = tmp_path / "aov.exr"
    write_image(path, _opaque(h, w), aov=aov)
    names = list(_file_spec(path).channelnames)
    expected = {"N.x": aov["N"][..., 0], "N.y": aov["N"][..., 1], "N.z": aov["N"][..., 2],
                "P.x": aov["P"][..., 0], "P.y": aov["P"][..., 1], "P.z": aov["P"][..., 2],
                "Z": aov["Z"], "K.x": aov["K"][..., 0], "K.y": aov["K"][..., 1],
                "K.z": aov["K"][..., 2], "K.w": aov["K"][..., 3]}
    assert sorted(names) == sorted(["R", "G", "B", "A", *expected])
    pixels = read_image(path)
    for name, values in expected.items():
        np.testing.assert_array_equal(pixels[:, :, names.index(name)], values.astype(np.float32))


def test_exr_alpha_aov_is_the_alpha_channel(tmp_path):
    """An "A" (h, w) AOV equal to the RGBA alpha (what the renderer passes) is stored once, as channel A;
    one that differs from the alpha raises VkvolError."""
    rgba = _premultiplied()
    path = tmp_path / "a.exr"
    write_image(path, rgba, aov={"A": rgba[:, :, 3].copy(), "Z": np.ones((6, 9))})
    assert tuple(_file_spec(path).channelnames) == ("R", "G", "B", "A", "Z")
    np.testing.assert_array_equal(read_image(path)[:, :, 3], rgba[:, :, 3])
    with pytest.raises(VkvolError, match="differs"):
        write_image(tmp_path / "b.exr", rgba, aov={"A": np.zeros((6, 9))})


def _decode_png(data: bytes) -> np.ndarray:
    """A minimal PNG decoder, independent of OpenImageIO: 8-bit RGB, not interlaced, every chunk's
    CRC checked, the five scanline filters undone. Returns the (h, w, 3) uint8 codes."""
    assert data[:8] == b"\x89PNG\r\n\x1a\n"
    pos, chunks = 8, []
    while pos < len(data):
        length = struct.unpack(">I", data[pos:pos + 4])[0]
        kind, body = data[pos + 4:pos + 8], data[pos + 8:pos + 8 + length]
        assert struct.unpack(">I", data[pos + 8 + length:pos + 12 + length])[0] == zlib.crc32(kind + body), kind
        chunks.append((kind, body))
        pos += 12 + length
    assert chunks[0][0] == b"IHDR" and chunks[-1][0] == b"IEND"
    w, h, depth, color, _, _, interlace = struct.unpack(">IIBBBBB", chunks[0][1])
    assert (depth, color, interlace) == (8, 2, 0), "8-bit RGB, not interlaced"
    raw = zlib.decompress(b"".join(body for kind, body in chunks if kind == b"IDAT"))
    stride, bpp = 3 * w, 3
    rows, prev = [], np.zeros(stride, np.int64)
    for y in range(h):
        line = raw[y * (stride + 1):(y + 1) * (stride + 1)]
        kind, cur = line[0], np.frombuffer(line[1:], np.uint8).astype(np.int64)
        out = np.zeros(stride, np.int64)
        for i in range(stride):
            a = out[i - bpp] if i >= bpp else 0
            b, c = prev[i], prev[i - bpp] if i >= bpp else 0
            if kind == 0:
                pred = 0
            elif kind == 1:
                pred = a
            elif kind == 2:
                pred = b
            elif kind == 3:
                pred = (a + b) // 2
            else:
                assert kind == 4, kind
                p = a + b - c
                pa, pb, pc = abs(p - a), abs(p - b), abs(p - c)
                pred = a if pa <= pb and pa <= pc else (b if pb <= pc else c)
            out[i] = (cur[i] + pred) & 0xFF
        rows.append(out)
        prev = out
    return np.stack(rows).reshape(h, w, 3).astype(np.uint8)


def test_encode_png_holds_the_srgb_codes_of_the_frame_over_its_background():
    """encode_png's bytes, decoded without OpenImageIO, are an 8-bit RGB PNG of the frame's size
    whose codes are round(255 * sRGB(clip(rgb + (1 - a) * bg))) by the standard formula, row 0
    at the top: exact for every pixel."""
    rgba = _premultiplied(h=5, w=7)
    rgba[0, 0] = (2.0, -1.0, 0.5, 1.0)  # clipped to 1 and 0
    bg = np.array([0.1, 0.2, 0.3])
    data = encode_png(rgba, background=tuple(bg))
    lin = np.clip(rgba[:, :, :3].astype(np.float64) + (1 - rgba[:, :, 3:].astype(np.float64)) * bg, 0, 1)
    srgb = np.where(lin <= 0.0031308, 12.92 * lin, 1.055 * lin ** (1 / 2.4) - 0.055)
    expected = np.round(srgb * 255).astype(np.uint8)
    decoded = _decode_png(data)
    assert decoded.shape == (5, 7, 3)
    # float32 rounding in the encoder may flip a code that sits within 1e-4 of a half step
    near_half = np.abs(srgb * 255 - np.floor(srgb * 255) - 0.5) < 1e-4
    assert np.array_equal(decoded[~near_half], expected[~near_half])
    assert np.abs(decoded.astype(int) - expected).max() <= 1
    assert decoded[0, 0].tolist() == [255, 0, round(255 * (1.055 * 0.5 ** (1 / 2.4) - 0.055))]


@pytest.mark.parametrize("aov, words", [
    ({"R": np.zeros((6, 9))}, "clashes"),
    ({"N": np.zeros((6, 9, 5))}, "k <= 4"),
    ({"Z": np.zeros((3, 9))}, "image size"),
    ({"N.x": np.zeros((6, 9))}, "without '.'"),
])
def test_bad_aovs_are_refused(tmp_path, aov, words):
    """AOVs clashing with R/G/B, with more than 4 components, of the wrong size or with a dot in the
    name raise VkvolError and write nothing."""
    with pytest.raises(VkvolError, match=words):
        write_image(tmp_path / "x.exr", _opaque(), aov=aov)
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("ext", [".png", ".tif"])
def test_aov_on_non_exr_is_refused(tmp_path, ext):
    """AOVs on PNG/TIFF output raise VkvolError saying AOVs need .exr, and leave no file."""
    with pytest.raises(VkvolError, match=r"\.exr"):
        write_image(tmp_path / f"x{ext}", _opaque(), aov={"Z": np.zeros((6, 9))})
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("ext", [".png", ".exr", ".tif"])
def test_metadata_round_trip(tmp_path, ext):
    """Every metadata key/value written (including one TIFF has no tag for) reads back identical."""
    meta = {"vkvol:gradient_mode": "central", "vkvol:camera": "eye=(0, 0, 3) fov=40",
            "Software": "vkvol test"}
    path = tmp_path / f"meta{ext}"
    write_image(path, _opaque(), metadata=meta)
    back = read_metadata(path)
    assert {k: back.get(k) for k in meta} == meta


def test_unknown_extension_lists_supported_formats(tmp_path):
    """A .jpg target raises VkvolError naming .png, .exr and .tif, and creates nothing."""
    with pytest.raises(VkvolError) as info:
        write_image(tmp_path / "x.jpg", _opaque())
    for ext in (".png", ".exr", ".tif"):
        assert ext in str(info.value)
    assert list(tmp_path.iterdir()) == []


def test_missing_directory_raises_and_creates_nothing(tmp_path):
    """Writing into a directory that does not exist raises VkvolError naming it; it is not created."""
    target = tmp_path / "missing" / "x.png"
    with pytest.raises(VkvolError, match="does not exist"):
        write_image(target, _opaque())
    assert list(tmp_path.iterdir()) == []


def test_read_only_directory_raises_and_leaves_nothing(tmp_path):
    """Writing into a directory the process cannot write raises VkvolError and leaves no file. As root
    (permissions do not bind) the kernel's /proc, which refuses new files for everyone, stands in."""
    if os.geteuid() != 0:
        ro = tmp_path / "ro"
        ro.mkdir()
        ro.chmod(0o555)
        try:
            with pytest.raises(VkvolError):
                write_image(ro / "x.exr", _opaque())
            assert list(ro.iterdir()) == []
        finally:
            ro.chmod(0o755)
    elif sys.platform.startswith("linux") and os.path.isdir("/proc/self"):
        with pytest.raises(VkvolError, match="writable"):
            write_image("/proc/vkvol-test.exr", _opaque())
        assert not os.path.exists("/proc/vkvol-test.exr")
    else:
        pytest.skip("running as root without /proc: no directory refuses writes")


def test_failed_replace_keeps_old_file_and_no_temp(tmp_path):
    """When the final rename fails (target is a directory) a VkvolError is raised, the temp file is
    removed and the directory holds only what was there; a valid earlier file is left untouched."""
    (tmp_path / "frame.png").mkdir()
    good = tmp_path / "good.png"
    write_image(good, _opaque())
    before = good.read_bytes()
    with pytest.raises(VkvolError):
        write_image(tmp_path / "frame.png", _opaque(seed=5))
    assert sorted(p.name for p in tmp_path.iterdir()) == ["frame.png", "good.png"]
    assert good.read_bytes() == before


def test_overwrite_replaces_file(tmp_path):
    """Writing over an existing file replaces it completely (and leaves no temp file)."""
    path = tmp_path / "x.exr"
    write_image(path, np.zeros((4, 4, 4), np.float32))
    write_image(path, np.ones((2, 3, 4), np.float32))
    assert read_image(path).shape == (2, 3, 4)
    assert [p.name for p in tmp_path.iterdir()] == ["x.exr"]


def test_bad_input_array_is_refused(tmp_path):
    """A (h, w, 3) array is not RGBA: VkvolError naming the shape."""
    with pytest.raises(VkvolError, match=r"\(6, 9, 3\)"):
        write_image(tmp_path / "x.png", np.zeros((6, 9, 3)))


def test_read_missing_or_corrupt_file_raises(tmp_path):
    """A missing file and a truncated PNG both raise VkvolError naming the path."""
    with pytest.raises(VkvolError, match="no such file"):
        read_image(tmp_path / "nothing.exr")
    bad = tmp_path / "bad.png"
    bad.write_bytes(b"\x89PNG\r\n\x1a\n" + b"\0" * 20)
    with pytest.raises(VkvolError, match="bad.png"):
        read_image(bad)
    with pytest.raises(VkvolError, match="bad.png"):
        read_metadata(bad)


def test_read_rgba_png_keeps_straight_alpha_and_decodes_colour(tmp_path):
    """An RGBA 8-bit PNG written by another tool reads with colour decoded from sRGB (code 188 ->
    srgb_decode(188/255)) and alpha as stored (128/255), not premultiplied by the reader."""
    path = str(tmp_path / "rgba.png")
    out = oiio.ImageOutput.create(path)
    spec = oiio.ImageSpec(1, 1, 4, oiio.UINT8)
    spec.alpha_channel = 3
    spec.attribute("oiio:UnassociatedAlpha", 1)
    out.open(path, spec)
    out.write_image(np.array([[[188, 0, 255, 128]]], np.uint8))
    out.close()
    px = read_image(path)[0, 0]
    np.testing.assert_allclose(px[:3], srgb_decode(np.array([188, 0, 255]) / 255.0), rtol=0, atol=1e-6)
    assert px[3] == pytest.approx(128 / 255, abs=1e-6)
