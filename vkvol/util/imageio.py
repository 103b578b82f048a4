"""Read and write images with OpenImageIO: rendered frames, AOVs and environment maps.

Conventions:

* In memory every image is float32 ``(h, w, c)``, LINEAR, row 0 = top of the image.
* The renderer's output is premultiplied (associated) RGBA.
* ``.png`` (8-bit) and ``.tif``/``.tiff`` (16-bit) hold opaque sRGB-encoded RGB: the frame is composited
  over a background colour first. ``.exr`` holds float32 linear RGBA plus optional AOV channels.
* Writes are atomic, through :mod:`vkvol.util.atomic` (a temporary beside the target, fsync, rename,
  0666 less the umask).
* The same pixels and metadata give the same bytes in every format: no write time is stored.
  OpenImageIO stamps EXR and TIFF files with the current ``DateTime`` unless told otherwise, so
  that stamp is left out (a caller's own ``DateTime`` in ``metadata`` is written as given). A
  timestamp would say only when the file was made, which the file system already records; what
  made the image (the vkvol version and scene) is in its metadata.
"""

from __future__ import annotations

import json
import tempfile
from pathlib import Path

import numpy as np
import OpenImageIO as oiio

from .atomic import check_writable, write_atomic
from ..errors import VkvolError

# Extension -> OIIO pixel type of the stored colour channels.
_WRITE_FORMATS = {".png": oiio.UINT8, ".tif": oiio.UINT16, ".tiff": oiio.UINT16, ".exr": oiio.FLOAT}
_SUPPORTED = ".png, .exr, .tif/.tiff"

# OIIO names for the colour space it records in the file (OIIO 3 / OCIO built-in names).
_SRGB = "srgb_rec709_scene"
_LINEAR = "lin_rec709_scene"

# TIFF keeps only its fixed tag set; any other metadata key would be dropped silently, so those keys
# travel together as JSON in the ImageDescription tag, marked so read_metadata can unpack them.
_TIFF_NATIVE = frozenset({"Artist", "Copyright", "DateTime", "DocumentName", "HostComputer", "Software"})
_TIFF_JSON_KEY = "vkvol:metadata"

_AXES = "xyzw"


def srgb_encode(linear) -> np.ndarray:
    """Encode linear values with the exact piecewise sRGB curve (IEC 61966-2-1).

    Parameters
    ----------
    linear : array_like
        Linear values, nominally in [0, 1]; values below 0 map to the linear segment, above 1 to the
        power segment (no clipping here).

    Returns
    -------
    numpy.ndarray
        ``12.92 x`` for ``x <= 0.0031308``, else ``1.055 x**(1/2.4) - 0.055``, as float32 for float32
        input, float64 otherwise.
    """
    x = np.asarray(linear)
    x = x.astype(np.float32 if x.dtype == np.float32 else np.float64)
    power = 1.055 * np.power(np.maximum(x, 0.0031308), 1.0 / 2.4) - 0.055
    return np.where(x <= 0.0031308, 12.92 * x, power).astype(x.dtype)


def srgb_decode(encoded) -> np.ndarray:
    """Decode sRGB-encoded values to linear with the exact piecewise curve (inverse of srgb_encode).

    Parameters
    ----------
    encoded : array_like
        sRGB-encoded values, nominally in [0, 1].

    Returns
    -------
    numpy.ndarray
        ``x / 12.92`` for ``x <= 0.04045``, else ``((x + 0.055) / 1.055) ** 2.4``, as float32 for float32
        input, float64 otherwise.
    """
    x = np.asarray(encoded)
    x = x.astype(np.float32 if x.dtype == np.float32 else np.float64)
    power = np.power((np.maximum(x, 0.04045) + 0.055) / 1.055, 2.4)
    return np.where(x <= 0.04045, x / 12.92, power).astype(x.dtype)


def _oiio_error(*sources) -> str:
    """The pending OIIO error text as one line (it may span several, one per library layer)."""
    for source in sources:
        text = source.geterror()
        if text:
            return "; ".join(line.strip() for line in text.splitlines() if line.strip())
    return "unknown OpenImageIO error"


def _check_rgba(rgba) -> np.ndarray:
    arr = np.asarray(rgba, dtype=np.float32)
    if arr.ndim != 3 or arr.shape[2] != 4 or arr.shape[0] == 0 or arr.shape[1] == 0:
        raise VkvolError(f"image to write must be a (height, width, 4) RGBA array, got shape {arr.shape}")
    return arr


def _check_metadata(metadata) -> dict[str, str]:
    if metadata is None:
        return {}
    if not isinstance(metadata, dict):
        raise VkvolError(f"metadata must be a dict of str -> str, got {type(metadata).__name__}")
    for key, value in metadata.items():
        if not isinstance(key, str) or not key or not isinstance(value, str):
            raise VkvolError(f"metadata must map non-empty str keys to str values, got {key!r}: {value!r}")
    return dict(metadata)


def _aov_channels(aov, alpha: np.ndarray) -> tuple[list[str], list[np.ndarray]]:
    """Channel names and (h, w) planes for the AOV dict, in the dict's order.

    An (h, w) AOV named ``A`` is the alpha the RGBA already stores in channel ``A``: it is written
    once, and only accepted when it holds exactly those values.
    """
    shape = alpha.shape
    names: list[str] = []
    planes: list[np.ndarray] = []
    for key, value in aov.items():
        if not isinstance(key, str) or not key or "." in key:
            raise VkvolError(f"AOV name {key!r} must be a non-empty string without '.'")
        arr = np.asarray(value, dtype=np.float32)
        if key == "A" and arr.shape == shape:
            if not np.array_equal(arr, alpha, equal_nan=True):
                raise VkvolError("AOV 'A' differs from the image's alpha, which EXR channel A already "
                                 "holds; rename that AOV")
            continue
        if arr.ndim == 2:
            arr = arr[:, :, None]
            keys = [key]
        elif arr.ndim == 3 and 1 <= arr.shape[2] <= 4:
            keys = [f"{key}.{axis}" for axis in _AXES[: arr.shape[2]]]
        else:
            raise VkvolError(f"AOV {key!r} must be (h, w) or (h, w, k) with k <= 4, got shape {arr.shape}")
        if arr.shape[:2] != shape:
            raise VkvolError(f"AOV {key!r} is {arr.shape[0]}x{arr.shape[1]} (h x w) but the image is "
                             f"{shape[0]}x{shape[1]}; render AOVs at the image size")
        names += keys
        planes += [arr[:, :, k] for k in range(arr.shape[2])]
    taken = {"R", "G", "B", "A"}
    for name in names:
        if name in taken:
            raise VkvolError(f"AOV channel {name!r} clashes with another channel (R, G, B, A are the colour "
                             "channels); rename that AOV")
        taken.add(name)
    return names, planes


def _flatten(rgba: np.ndarray, background) -> np.ndarray:
    """Composite premultiplied RGBA over a linear background: ``rgb + (1 - a) * bg``, clipped to [0, 1]."""
    bg = np.asarray(background, dtype=np.float32).reshape(-1)
    if bg.size != 3 or not np.all(np.isfinite(bg)):
        raise VkvolError(f"background must be three finite linear RGB values, got {background!r}")
    rgb = rgba[:, :, :3] + (1.0 - rgba[:, :, 3:4]) * bg
    return np.clip(np.nan_to_num(rgb, nan=0.0), 0.0, 1.0)


def display_pixels(rgba, background=(0.0, 0.0, 0.0), bits: int = 8) -> np.ndarray:
    """The opaque sRGB pixels a PNG (``bits=8``) or TIFF (``bits=16``) of a frame holds.

    Parameters
    ----------
    rgba : array_like
        ``(h, w, 4)`` float linear premultiplied RGBA, row 0 = top.
    background : sequence of 3 floats
        Linear RGB composited under the frame: ``rgb + (1 - a) * bg``, then clipped to [0, 1]
        (NaN counts as 0).
    bits : {8, 16}
        Code width of the result.

    Returns
    -------
    numpy.ndarray
        ``(h, w, 3)`` uint8 or uint16 sRGB codes, rounded to nearest.
    """
    if bits not in (8, 16):
        raise VkvolError(f"display pixels are 8 or 16 bits, got {bits!r}")
    encoded = srgb_encode(_flatten(_check_rgba(rgba), background))
    return np.round(encoded * float(2 ** bits - 1)).astype(np.uint8 if bits == 8 else np.uint16)


def _tiff_metadata(metadata: dict[str, str]) -> dict[str, str]:
    native = {k: v for k, v in metadata.items() if k in _TIFF_NATIVE}
    packed = {k: v for k, v in metadata.items() if k not in _TIFF_NATIVE}
    if packed:
        native["ImageDescription"] = json.dumps({_TIFF_JSON_KEY: packed}, sort_keys=True)
    return native


def write_image(path, rgba, *, background=(0.0, 0.0, 0.0), aov=None, metadata=None,
                straight_alpha=False) -> None:
    """Write a rendered frame atomically; the format follows the extension.

    Parameters
    ----------
    path : str or os.PathLike
        Target file; ``.png`` (8-bit sRGB RGB), ``.tif``/``.tiff`` (16-bit sRGB RGB) or ``.exr``
        (float32 linear RGBA + AOVs). The directory must exist.
    rgba : array_like
        ``(h, w, 4)`` float linear premultiplied RGBA, row 0 = top.
    background : sequence of 3 floats
        Linear RGB that PNG/TIFF output is composited over (``rgb + (1 - a) * bg``). Ignored for EXR.
    aov : dict[str, array_like], optional
        EXR only. ``(h, w)`` arrays become one channel named by the key (``"Z"``); ``(h, w, k)``
        arrays (k <= 4) become ``key.x key.y ...`` (``"N"`` -> ``N.x N.y N.z``). An ``"A"`` AOV
        equal to the RGBA alpha is that alpha (channel ``A``, written once); other names that
        clash with ``R G B A`` are refused.
    metadata : dict[str, str], optional
        String attributes: PNG text chunks, EXR header attributes, TIFF tags (keys TIFF has no tag
        for are packed as JSON into ImageDescription; :func:`read_metadata` unpacks them).
    straight_alpha : bool
        EXR only: store unpremultiplied colour (``rgb / a`` where ``a > 0``) instead of the EXR
        convention of premultiplied colour.

    Raises
    ------
    VkvolError
        Unknown extension, bad array shapes, AOVs on a non-EXR file, a missing or unwritable
        directory, or any write failure. No partial or temporary file is left behind.
    """
    path = Path(path)
    ext = path.suffix.lower()
    if ext not in _WRITE_FORMATS:
        raise VkvolError(f"cannot write {path}: unknown image extension {path.suffix!r}; use {_SUPPORTED}")
    arr = _check_rgba(rgba)
    meta = _check_metadata(metadata)
    height, width = arr.shape[:2]

    if ext == ".exr":
        aov_names, aov_planes = _aov_channels(aov or {}, arr[:, :, 3])
        color = arr.copy()
        if straight_alpha:
            # Where a == 0 the colour is left as stored (divide by 1): there is nothing to unpremultiply.
            alpha = color[:, :, 3:4]
            color[:, :, :3] /= np.where(alpha > 0, alpha, 1.0)
        pixels = np.dstack([color] + aov_planes) if aov_planes else color
        names = ["R", "G", "B", "A"] + aov_names
    else:
        if aov:
            raise VkvolError(f"cannot write AOVs {sorted(aov)} to {path}: AOVs need an .exr file")
        pixels = display_pixels(arr, background, bits=8 if ext == ".png" else 16)
        names = ["R", "G", "B"]
        if ext in (".tif", ".tiff"):
            meta = _tiff_metadata(meta)

    spec = oiio.ImageSpec(width, height, len(names), _WRITE_FORMATS[ext])
    spec.channelnames = tuple(names)
    if ext == ".exr":
        spec.alpha_channel = 3
        spec.attribute("compression", "zip")
        spec.attribute("oiio:ColorSpace", _LINEAR)
        if straight_alpha:
            spec.attribute("oiio:UnassociatedAlpha", 1)
    else:
        spec.attribute("oiio:ColorSpace", _SRGB)
    # OIIO writes the current time as DateTime unless the attribute is set; an empty one is left
    # out of the file, so identical frames give identical bytes (see the module docstring).
    spec.attribute("DateTime", meta.pop("DateTime", ""))
    for key, value in meta.items():
        spec.attribute(key, value)
    _write_atomic(path, spec, np.ascontiguousarray(pixels))


def encode_png(rgba, *, background=(0.0, 0.0, 0.0)) -> bytes:
    """The bytes of the PNG :func:`write_image` would write (for notebooks' ``_repr_png_``)."""
    with tempfile.TemporaryDirectory(prefix="vkvol-png-") as folder:
        path = Path(folder) / "frame.png"
        write_image(path, rgba, background=background)
        return path.read_bytes()


def _write_atomic(path: Path, spec, pixels: np.ndarray) -> None:
    def write(tmp: Path) -> None:
        # OIIO picks the format from the temporary's extension, which vkvol.util.atomic keeps.
        out = oiio.ImageOutput.create(str(tmp))
        if out is None:
            raise VkvolError(f"cannot write {path}: {_oiio_error(oiio)}")
        try:
            if not out.open(str(tmp), spec):
                raise VkvolError(f"cannot write {path}: {_oiio_error(out, oiio)}; "
                                 f"check that {path.parent} is writable")
            if not out.write_image(pixels):
                raise VkvolError(f"cannot write {path}: {_oiio_error(out, oiio)}")
        finally:
            out.close()

    write_atomic(path, write)


def _open(path):
    path = Path(path)
    if not path.is_file():
        raise VkvolError(f"cannot read image {path}: no such file")
    # Ask for alpha exactly as stored: OIIO would otherwise premultiply 8-bit PNG colour in sRGB space.
    config = oiio.ImageSpec()
    config.attribute("oiio:UnassociatedAlpha", 1)
    inp = oiio.ImageInput.open(str(path), config)
    if inp is None:
        raise VkvolError(f"cannot read image {path}: {_oiio_error(oiio)}")
    return inp


def read_image(path) -> np.ndarray:
    """Read an image as float32 ``(h, w, c)`` linear values, row 0 = top.

    Integer images (8/16-bit PNG, TIFF, JPEG, ...) are taken as sRGB-encoded and decoded to linear,
    unless the file declares a linear colour space; an alpha channel is returned as stored (not
    decoded, and not premultiplied by the reader). Float images (EXR, HDR) come back as stored.

    Parameters
    ----------
    path : str or os.PathLike
        Any file OpenImageIO reads; the first subimage at full resolution is returned.

    Raises
    ------
    VkvolError
        The file is missing or cannot be decoded.
    """
    inp = _open(path)
    try:
        spec = inp.spec()
        pixels = inp.read_image(0, 0, 0, spec.nchannels, "float")
        if pixels is None:
            raise VkvolError(f"cannot read image {path}: {_oiio_error(inp, oiio)}")
    finally:
        inp.close()
    pixels = np.asarray(pixels, dtype=np.float32).reshape(spec.height, spec.width, spec.nchannels)
    colorspace = spec.get_string_attribute("oiio:ColorSpace").lower()
    if spec.format.basetype not in (oiio.HALF, oiio.FLOAT, oiio.DOUBLE) and "lin" not in colorspace:
        color = [c for c in range(spec.nchannels) if c != spec.alpha_channel]
        pixels[:, :, color] = srgb_decode(pixels[:, :, color])
    return pixels


def read_metadata(path) -> dict[str, str]:
    """Return the string attributes of an image file's header.

    Includes what :func:`write_image` stored from its ``metadata`` argument (TIFF's packed JSON is
    unpacked again) and whatever string attributes the format itself records (``compression``,
    ``oiio:ColorSpace``, ...).

    Raises
    ------
    VkvolError
        The file is missing or cannot be opened.
    """
    inp = _open(path)
    try:
        spec = inp.spec()
    finally:
        inp.close()
    meta = {a.name: a.value for a in spec.extra_attribs if a.type == oiio.TypeString}
    description = meta.get("ImageDescription", "")
    if _TIFF_JSON_KEY in description:
        try:
            packed = json.loads(description)[_TIFF_JSON_KEY]
        except (ValueError, KeyError, TypeError):
            packed = None  # someone else's description that merely mentions our key: keep it as is
        if isinstance(packed, dict):
            del meta["ImageDescription"]
            meta.update({str(k): str(v) for k, v in packed.items()})
    return meta


def check_output_path(path, what: str = "image") -> None:
    """Fail early (before rendering) when ``path`` cannot be written: unknown extension, missing
    directory, a directory in its place, or no write permission. ``what`` names the file in the
    message (``"--sheet"``)."""
    check_writable(path, what, extensions=_WRITE_FORMATS, hint=_SUPPORTED)
