"""Scene files: the settings of one render as a flat TOML or JSON table.

Conventions:

* A scene holds what the ``vkvol render`` flags hold, keyed by each flag's long name with dashes
  turned into underscores (``--camera-pos`` -> ``camera_pos``, the positional volume -> ``volume``);
  the two switches ``--two-sided``/``--one-sided`` share the key ``two_sided``.
* Values are TOML/JSON natives: booleans for switches, numbers, strings, lists of numbers for
  comma-separated flags (``size = [512, 512]``, ``spacing = [1, 1, 2]``) and lists of strings for
  repeatable flags (``light = ["headlight", "directional:1,0,0"]``). The flag's own text is
  accepted too (``size = "512x512"``), and so are numbers in a repeatable list (``iso = [0.5]``).
  JSON ``null`` means "not set".
* Relative paths (``volume``, ``tf``, ``tf2d``, ``env``) are relative to the scene file's folder.
* A scene can also be read back from an image vkvol wrote: its ``vkvol:scene`` metadata.

Which keys exist, what type and range each has, is not written down here: :mod:`vkvol.config.schema`
declares every setting once, and the command-line flags are generated from the same records, so
the flags and the file cannot drift apart.
"""

from __future__ import annotations

import difflib
import json
import math
import os
import tomllib
from pathlib import Path
from typing import Callable

from ..util import atomic
from ..util.imageio import read_metadata
from ..errors import VkvolError
from .entries import check_entries
from .schema import Field, FieldError

SCENE_EXTENSIONS = (".toml", ".json")
IMAGE_EXTENSIONS = (".png", ".exr", ".tif", ".tiff")
#: Image metadata key that holds the scene an image was rendered from, as compact JSON.
METADATA_KEY = "vkvol:scene"


def convert_value(field: Field, value, where: str):
    """A file's value for ``field`` as the parsed flag would hold it; VkvolError if it cannot be."""
    try:
        return field.from_value(value)
    except FieldError as exc:
        raise VkvolError(f"{where}: key '{field.name}' {exc}") from None


def _read_table(path: Path) -> dict:
    suffix = path.suffix.lower()
    if suffix in IMAGE_EXTENSIONS:
        text = read_metadata(path).get(METADATA_KEY)
        if text is None:
            raise VkvolError(f"image {path} carries no vkvol scene (metadata key {METADATA_KEY}); "
                             "render it with vkvol, or give a .toml/.json scene file")
        source = "scene metadata"
    elif suffix in SCENE_EXTENSIONS:
        try:
            text = path.read_text(encoding="utf-8")
        except (OSError, UnicodeDecodeError) as exc:
            reason = exc.strerror if isinstance(exc, OSError) and exc.strerror else str(exc)
            raise VkvolError(f"cannot read scene file {path}: {reason}") from None
        source = suffix[1:].upper()
    else:
        raise VkvolError(f"scene file {path}: unknown extension {path.suffix!r}; use .toml or .json "
                         "(or an image vkvol rendered)")
    if suffix == ".toml":
        try:
            table = tomllib.loads(text)
        except tomllib.TOMLDecodeError as exc:
            raise VkvolError(f"scene file {path} is not valid TOML: {exc}") from None
    else:
        try:
            table = json.loads(text)
        except json.JSONDecodeError as exc:
            raise VkvolError(f"scene file {path}: {source} is not valid JSON (line {exc.lineno}, "
                             f"column {exc.colno}: {exc.msg})") from None
    if not isinstance(table, dict):
        raise VkvolError(f"scene file {path}: expected a table of key = value settings, "
                         f"got a {type(table).__name__}")
    return table


def load(path, fields: dict[str, Field], is_path: Callable[[str, str], bool] | None = None) -> dict:
    """Read and check a scene file.

    Parameters
    ----------
    path : str or os.PathLike
        A ``.toml`` or ``.json`` scene file, or a ``.png``/``.exr``/``.tif`` image vkvol rendered
        (its ``vkvol:scene`` metadata).
    fields : dict[str, Field]
        The keys a scene may hold, by name (:func:`vkvol.config.schema.scene_fields`).
    is_path : callable, optional
        ``is_path(key, value)`` tells whether a string value names a file or folder (rather than,
        say, a preset); relative ones are then taken relative to the scene file's folder.

    Returns
    -------
    dict
        The keys the file sets (``null`` ones left out), converted as the flags would be.

    Raises
    ------
    VkvolError
        Unreadable file, bad syntax, an unknown key or a value of the wrong type; the message
        names the file and the key.
    """
    path = Path(path)
    table = _read_table(path)
    where = f"scene file {path}"
    scene = {}
    for key, value in table.items():
        if key == "volumes":  # several volumes, a list of tables (vkvol.config.entries checks them)
            scene["volumes"] = check_entries(value, where, path.parent)
            continue
        field = fields.get(key)
        if field is None:
            close = difflib.get_close_matches(key, fields, n=1)
            hint = (f"; did you mean '{close[0]}'?" if close else
                    "; keys are the render flags' long names with _ for -, e.g. camera_pos")
            raise VkvolError(f"{where}: unknown key '{key}'{hint}")
        if value is None:
            continue
        value = convert_value(field, value, where)
        if is_path is not None and isinstance(value, str) and is_path(key, value):
            value = os.path.join(path.parent, os.path.expanduser(value))  # an absolute one stays as is
        scene[key] = value
    if "volumes" in scene and "volume" in scene:
        raise VkvolError(f"{where}: give either 'volume' or a 'volumes' list, not both")
    return scene


def merge(defaults: dict, *layers: dict, alternatives=()) -> dict:
    """Layer settings: each of ``layers`` overrides ``defaults`` and the layers before it.

    Parameters
    ----------
    defaults : dict
        Every key's value when no layer sets it.
    *layers : dict
        Lowest precedence first (e.g. the scene file, then the flags given on the command line).
    alternatives : iterable of tuples of tuples of str
        Groups of keys that say the same thing in different ways, such as
        ``(("tf",), ("cmap",))``: a layer that sets a key of one side resets the keys of the
        other sides to their defaults, so that ``--cmap`` on the command line replaces a
        scene file's ``tf`` instead of clashing with it.

    Returns
    -------
    dict
    """
    out = dict(defaults)
    for layer in layers:
        for group in alternatives:
            for side in group:
                if any(k in layer for k in side):
                    for other in group:
                        if other != side:
                            out.update({k: defaults.get(k) for k in other if k not in layer})
        out.update(layer)
    return out


def to_json(scene: dict, compact: bool = False) -> str:
    """A scene as JSON text: indented for files, on one line (``compact``) for image metadata."""
    plain = {k: list(v) if isinstance(v, tuple) else v for k, v in scene.items() if v is not None}
    if compact:
        return json.dumps(plain, separators=(",", ":"))
    return json.dumps(plain, indent=2) + "\n"


def _toml_value(value) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        if math.isnan(value):
            return "nan"
        return repr(value)  # repr gives TOML's spellings too: 0.001, 1e+20, inf, -inf
    if isinstance(value, str):
        # JSON's escapes are TOML basic-string escapes; TOML also wants DEL escaped.
        return json.dumps(value, ensure_ascii=False).replace("\x7f", "\\u007f")
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(_toml_value(v) for v in value) + "]"
    raise TypeError(f"a scene holds no {type(value).__name__} values")


def to_toml(scene: dict, comment: str = "") -> str:
    """A flat scene as TOML text (keys are bare names, values scalars or lists of scalars; a
    ``volumes`` list becomes an array of tables at the end),
    after ``comment`` lines, if any, as TOML comments."""
    head = "".join(f"# {line}\n" for line in comment.splitlines())
    flat = {k: v for k, v in scene.items() if k != "volumes"}
    text = head + "".join(f"{k} = {_toml_value(v)}\n" for k, v in flat.items() if v is not None)
    for entry in scene.get("volumes") or ():  # an array of tables, after every bare key
        text += "\n[[volumes]]\n" + "".join(f"{k} = {_toml_value(v)}\n" for k, v in entry.items())
    return text


def check_writable(path) -> None:
    """Fail before rendering when ``path`` cannot take a scene file (extension, folder)."""
    atomic.check_writable(path, "scene file", SCENE_EXTENSIONS, hint=".toml or .json")


def save(path, scene: dict) -> None:
    """Write a scene as TOML or JSON (by extension), atomically; ``None`` values are left out.

    Parameters
    ----------
    path : str or os.PathLike
        ``.toml`` or ``.json``.
    scene : dict
        Keys and values as :func:`load` returns them.

    Raises
    ------
    VkvolError
        Unknown extension or the file cannot be written; no partial file is left behind.
    """
    path = Path(path)
    check_writable(path)
    if path.suffix.lower() == ".toml":
        text = to_toml(scene, f"A vkvol scene; render it with: vkvol render --scene {path.name} -o OUT.png")
    else:
        text = to_json(scene)
    atomic.write_text(path, text, "scene file")
