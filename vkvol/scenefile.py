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

Which keys exist and what type each has is not written down here: :func:`fields_from_parser`
reads both from the command's argparse parser, so the flags and the file cannot drift apart.
"""

from __future__ import annotations

import argparse
import difflib
import json
import math
import os
import uuid
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

from .errors import VkvolError

SCENE_EXTENSIONS = (".toml", ".json")
IMAGE_EXTENSIONS = (".png", ".exr", ".tif", ".tiff")
#: Image metadata key that holds the scene an image was rendered from, as compact JSON.
METADATA_KEY = "vkvol:scene"


@dataclass(frozen=True)
class Field:
    """One scene key: what values it takes, as its argparse action says.

    ``kind`` is ``bool``, ``int``, ``float``, ``str``, ``numbers`` (a fixed-length tuple of
    ``element``) or ``strings`` (a list of str). ``parse`` turns the flag's text into the value
    (``None`` for plain strings); ``describe`` words the expected value for messages.
    """

    key: str
    kind: str
    parse: Callable | None = None
    choices: tuple | None = None
    count: int = 0
    element: type = float
    describe: str = ""


def fields_from_parser(parser: argparse.ArgumentParser, exclude=()) -> dict[str, Field]:
    """The scene keys of a command: one :class:`Field` per argparse destination.

    Parameters
    ----------
    parser : argparse.ArgumentParser
        The command's parser. A ``type`` callable that carries ``count`` and ``element``
        attributes (see ``vkvol.cli.Numbers``) makes a ``numbers`` field.
    exclude : iterable of str
        Destinations that are not part of a scene (output, run-time switches, help).

    Returns
    -------
    dict[str, Field]
        In the parser's order.
    """
    skip = set(exclude) | {"help"}
    fields: dict[str, Field] = {}
    for action in parser._actions:  # argparse has no public list of its actions
        key = action.dest
        if key in skip or key in fields or key == argparse.SUPPRESS:
            continue
        choices = tuple(action.choices) if action.choices is not None else None
        if isinstance(action, (argparse._StoreTrueAction, argparse._StoreFalseAction,
                               argparse.BooleanOptionalAction)):
            fields[key] = Field(key, "bool", describe="true or false")
        elif isinstance(action, argparse._AppendAction):
            fields[key] = Field(key, "strings", describe="a list of strings")
        elif hasattr(action.type, "count"):
            fields[key] = Field(key, "numbers", parse=action.type, count=action.type.count,
                                element=action.type.element, describe=action.type.describe)
        elif action.type in (int, float):
            fields[key] = Field(key, action.type.__name__, parse=action.type,
                                describe="an integer" if action.type is int else "a number")
        else:
            fields[key] = Field(key, "str", parse=action.type, choices=choices,
                                describe=("one of " + ", ".join(map(str, choices))) if choices else "a string")
    return fields


def _is_number(value, element=float) -> bool:
    if isinstance(value, bool):
        return False
    return isinstance(value, int) or (element is float and isinstance(value, float))


def _convert(field: Field, value, where: str):
    """A file's value for ``field`` as the parsed flag would hold it; VkvolError if it cannot be."""
    def bad(detail=""):
        return VkvolError(f"{where}: key '{field.key}' must be {field.describe}, got {value!r}{detail}")

    if field.kind == "bool":
        if not isinstance(value, bool):
            raise bad()
        return value
    if field.kind in ("int", "float"):
        if not _is_number(value, int if field.kind == "int" else float):
            raise bad()
        return field.parse(value)
    if field.kind == "strings":
        items = [value] if isinstance(value, str) else value
        if not isinstance(items, list) or not all(isinstance(v, str) or _is_number(v) for v in items):
            raise bad()
        return [v if isinstance(v, str) else repr(v) for v in items]
    if field.kind == "numbers":
        if isinstance(value, str):
            try:
                return field.parse(value)
            except argparse.ArgumentTypeError:
                raise bad() from None
        if (not isinstance(value, list) or len(value) != field.count
                or not all(_is_number(v, field.element) for v in value)):
            raise bad()
        return tuple(field.element(v) for v in value)
    if not isinstance(value, str):
        raise bad()
    if field.choices is not None and value not in field.choices:
        raise bad()
    if field.parse is not None:
        try:
            return field.parse(value)
        except (argparse.ArgumentTypeError, ValueError) as exc:
            raise bad(f" ({exc})") from None
    return value


def _read_table(path: Path) -> dict:
    suffix = path.suffix.lower()
    if suffix in IMAGE_EXTENSIONS:
        from .imageio import read_metadata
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
        tomllib = _tomllib(path)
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


def _tomllib(path):
    try:
        import tomllib
    except ImportError:  # Python 3.10
        try:
            import tomli as tomllib
        except ImportError:
            raise VkvolError(f"reading {path} needs Python 3.11 or tomli (pip install tomli); "
                             "or use a .json scene") from None
    return tomllib


def load(path, fields: dict[str, Field], is_path: Callable[[str, str], bool] | None = None) -> dict:
    """Read and check a scene file.

    Parameters
    ----------
    path : str or os.PathLike
        A ``.toml`` or ``.json`` scene file, or a ``.png``/``.exr``/``.tif`` image vkvol rendered
        (its ``vkvol:scene`` metadata).
    fields : dict[str, Field]
        The keys a scene may hold (:func:`fields_from_parser`).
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
        field = fields.get(key)
        if field is None:
            close = difflib.get_close_matches(key, fields, n=1)
            hint = (f"; did you mean '{close[0]}'?" if close else
                    "; keys are the render flags' long names with _ for -, e.g. camera_pos")
            raise VkvolError(f"{where}: unknown key '{key}'{hint}")
        if value is None:
            continue
        value = _convert(field, value, where)
        if is_path is not None and isinstance(value, str) and is_path(key, value):
            value = os.path.join(path.parent, os.path.expanduser(value))  # an absolute one stays as is
        scene[key] = value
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
    """A flat scene as TOML text (keys are bare names, values scalars or lists of scalars),
    after ``comment`` lines, if any, as TOML comments."""
    head = "".join(f"# {line}\n" for line in comment.splitlines())
    return head + "".join(f"{k} = {_toml_value(v)}\n" for k, v in scene.items() if v is not None)


def check_writable(path) -> None:
    """Fail before rendering when ``path`` cannot take a scene file (extension, folder)."""
    path = Path(path)
    if path.suffix.lower() not in SCENE_EXTENSIONS:
        raise VkvolError(f"cannot write scene file {path}: use a .toml or .json extension")
    if path.is_dir():
        raise VkvolError(f"cannot write scene file {path}: it is a directory")
    if not path.parent.is_dir():
        raise VkvolError(f"cannot write scene file {path}: directory {path.parent} does not exist; "
                         "create it first")
    if not os.access(path.parent, os.W_OK):
        raise VkvolError(f"cannot write scene file {path}: directory {path.parent} is not writable")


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
    # A dot-prefixed name beside the target, so os.replace is an atomic rename; open() (unlike
    # mkstemp) gives the file the user's umask permissions.
    tmp = path.parent / f".{path.name}.{uuid.uuid4().hex[:12]}.tmp"
    try:
        with open(tmp, "x", encoding="utf-8") as f:
            f.write(text)
        os.replace(tmp, path)
    except OSError as exc:
        raise VkvolError(f"cannot write scene file {path}: {exc.strerror or exc}") from None
    finally:
        tmp.unlink(missing_ok=True)  # gone already when renamed into place
