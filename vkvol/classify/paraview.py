"""ParaView JSON colour-map presets: reading them into TF points and writing TFs as them.

A file holds one preset (an object) or a list of them, as ParaView's own ``ColorMaps.json``
does; trailing commas are tolerated. Keys: ``RGBPoints`` (flat x, r, g, b, ...), ``Points``
(flat x, alpha, midpoint, sharpness, ...), ``ColorSpace``, ``Name``, and ``vkvolDomain``, which
vkvol adds so that a TF in data units survives a round trip (ParaView ignores it).

:meth:`vkvol.classify.transfer.TransferFunction.load` and ``save`` call :func:`read` and :func:`write`.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from ..util.atomic import write_text
from .colorspace import check_color_points, check_color_space, check_domain, check_opacity_points
from ..errors import VkvolError

# ParaView's spelling of each of vkvol's colour spaces, for writing.
COLOR_SPACE_NAMES = {"rgb": "RGB", "hsv": "HSV", "lab": "Lab", "diverging": "Diverging"}
#: Key vkvol adds to the ParaView JSON it writes so that a TF in data units survives a round trip.
DOMAIN_KEY = "vkvolDomain"


def read(path, name: str | None = None, absolute: bool | None = None) -> dict:
    """The TF of a ParaView JSON preset, as keyword arguments of ``TransferFunction``.

    Parameters
    ----------
    path : str or os.PathLike
        The JSON file.
    name, absolute
        As for :meth:`vkvol.classify.transfer.TransferFunction.load`.

    Returns
    -------
    dict
        ``color_points``, ``opacity_points`` (checked, float64), ``domain``, ``color_space`` and
        ``name``.

    Raises
    ------
    VkvolError
        The file cannot be read, is not JSON, has no such preset, or its points are invalid.
    """
    path = Path(path)
    preset = read_preset(path, name)
    try:
        color = check_color_points(_flat_rows(preset["RGBPoints"], 4, "RGBPoints"), "RGBPoints")
        if "Points" in preset:
            opacity = check_opacity_points(_flat_rows(preset["Points"], 4, "Points"), "Points")
        else:
            opacity = np.array([[color[0, 0], 0.0, 0.5, 0.0], [color[-1, 0], 1.0, 0.5, 0.0]])
        space = check_color_space(preset.get("ColorSpace", "RGB"))
        stored = check_domain(preset.get(DOMAIN_KEY))
        if absolute is None:
            absolute = stored is not None
        lo, hi = stored if stored is not None else (color[0, 0], color[-1, 0])
        xs = np.concatenate([color[:, 0], opacity[:, 0]])
        rescale = not absolute and (stored is not None or xs.min() < 0 or xs.max() > 1)
        if (absolute or rescale) and not hi > lo:
            raise ValueError(f"RGBPoints span the single value {lo:g}, so there is no range "
                             "to rescale or to use as the domain")
        if rescale:
            color[:, 0] = (color[:, 0] - lo) / (hi - lo)
            opacity[:, 0] = (opacity[:, 0] - lo) / (hi - lo)
        domain = (float(lo), float(hi)) if absolute else None
    except ValueError as exc:
        raise VkvolError(f"transfer function file {path}: {exc}") from None
    return dict(color_points=color, opacity_points=opacity, domain=domain, color_space=space,
                name=str(preset.get("Name", path.stem)))


def write(path, name: str, color_space: str, color_points, opacity_points, domain=None) -> None:
    """Write a TF as a ParaView JSON preset (a list with one object), atomically.

    Parameters
    ----------
    path : str or os.PathLike
        The target; its directory must exist. Written with mode 0666 less the umask.
    name : str
        The preset's ``Name``.
    color_space : str
        A vkvol colour-space name (``"rgb"``, ``"hsv"``, ``"lab"``, ``"diverging"``).
    color_points, opacity_points : numpy.ndarray
        Rows (x, r, g, b) and (x, a, midpoint, sharpness), written flat.
    domain : (float, float) or None
        Recorded under ``vkvolDomain`` when given.

    Raises
    ------
    VkvolError
        The file cannot be written; an existing file is left as it was.
    """
    preset = {
        "Name": name,
        "Creator": "vkvol",
        "ColorSpace": COLOR_SPACE_NAMES[color_space],
        "RGBPoints": [float(v) for v in np.ravel(color_points)],
        "Points": [float(v) for v in np.ravel(opacity_points)],
    }
    if domain is not None:
        preset[DOMAIN_KEY] = list(domain)
    write_text(path, json.dumps([preset], indent=1) + "\n", what="transfer function file")


def _flat_rows(value, width, key):
    if not isinstance(value, list) or not value:
        raise ValueError(f"{key} must be a non-empty list of numbers")
    if len(value) % width:
        raise ValueError(f"{key} has {len(value)} numbers, not a multiple of {width}")
    if not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in value):
        raise ValueError(f"{key} must contain only numbers")
    return np.array(value, dtype=np.float64).reshape(-1, width)


def _strip_trailing_commas(text):
    """Drop commas that directly precede ``]`` or ``}`` outside strings (ParaView writes them)."""
    out, i, in_string = [], 0, False
    while i < len(text):
        c = text[i]
        if in_string:
            out.append(c)
            if c == "\\":
                out.append(text[i + 1:i + 2])
                i += 1
            elif c == '"':
                in_string = False
        elif c == '"':
            in_string = True
            out.append(c)
        elif c == ",":
            j = i + 1
            while j < len(text) and text[j] in " \t\r\n":
                j += 1
            if j >= len(text) or text[j] not in "]}":
                out.append(c)
        else:
            out.append(c)
        i += 1
    return "".join(out)


def read_preset(path, name=None):
    """The chosen preset object of a ParaView JSON file, as parsed (not yet checked).

    Parameters
    ----------
    path : pathlib.Path
        The JSON file.
    name : str, optional
        Pick the preset whose ``Name`` matches; default the first one with ``RGBPoints``.

    Raises
    ------
    VkvolError
        The file cannot be read, is not JSON, or holds no such preset.
    """
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        reason = exc.strerror if isinstance(exc, OSError) and exc.strerror else str(exc)
        raise VkvolError(f"cannot read transfer function file {path}: {reason}") from None
    try:
        data = json.loads(_strip_trailing_commas(text))
    except json.JSONDecodeError as exc:
        raise VkvolError(f"transfer function file {path} is not valid JSON (line {exc.lineno}, "
                         f"column {exc.colno}: {exc.msg})") from None
    entries = [data] if isinstance(data, dict) else data
    if not isinstance(entries, list) or not all(isinstance(e, dict) for e in entries):
        raise VkvolError(f"transfer function file {path}: expected a ParaView preset object or "
                         "a list of them")
    if name is not None:
        for entry in entries:
            if entry.get("Name") == name:
                if "RGBPoints" not in entry:
                    raise VkvolError(f"transfer function file {path}: preset '{name}' has no "
                                     "RGBPoints")
                return entry
        names = [str(e["Name"]) for e in entries if "Name" in e]
        shown = ", ".join(names[:10]) + (f" and {len(names) - 10} more" if len(names) > 10 else "")
        raise VkvolError(f"transfer function file {path} has no preset named '{name}'"
                         + (f"; it has: {shown}" if names else ""))
    for entry in entries:
        if "RGBPoints" in entry:
            return entry
    raise VkvolError(f"transfer function file {path}: no preset with RGBPoints (a ParaView "
                     "colour-map preset needs RGBPoints = [x, r, g, b, ...])")
