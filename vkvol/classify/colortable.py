"""Colour tables of label maps: 3D Slicer colour tables and ITK-SNAP label description files.

3D Slicer (``.txt`` / ``.ctbl``): ``#`` comments, then one label a line,
``label name R G B A`` (integers 0..255; A may be left out: opaque), the name one word.

ITK-SNAP (``.txt``, "ITK-SnAP Label Description File"): ``#`` comments, then
``IDX -R- -G- -B- -A-- VIS MSH "LABEL"``: colour 0..255, A the opacity 0..1, VIS 0/1 whether
the label is shown, MSH (its mesh) ignored, the name in double quotes.

The kind is told from the content (ITK-SNAP lines quote their name). Colours are sRGB, as both
programs write them. A malformed file raises :class:`~vkvol.errors.VkvolError` naming the file
and the line.

The readers give rows, plain data: ``(value, name, (r, g, b), opacity, visible)`` per listed
label, colour in [0, 1], in file order. :meth:`vkvol.classify.labels.LabelTable.read` builds the
table from them (this module stays below the labels module, so it does not import it).
"""

from __future__ import annotations

import os
import shlex

from ..contract.layout import MAX_LABEL
from ..errors import VkvolError
from ..util.atomic import write_atomic

#: Larger files are not colour tables (65536 labels of ~40 bytes fit well within it).
MAX_BYTES = 16 << 20


def read(path) -> tuple[tuple, ...]:
    """The rows of a Slicer or ITK-SNAP colour file (named in messages by its base name)."""
    path = os.fspath(path)
    name = os.path.basename(path)
    try:
        size = os.path.getsize(path)
        if size > MAX_BYTES:
            raise VkvolError(f"colour table {name}: {size} bytes is too large for a colour table")
        with open(path, "rb") as f:
            raw = f.read()
    except FileNotFoundError:
        raise VkvolError(f"colour table {path}: no such file") from None
    except IsADirectoryError:
        raise VkvolError(f"colour table {path}: is a folder, not a file") from None
    except OSError as exc:
        raise VkvolError(f"colour table {path}: cannot read it ({exc.strerror or exc})") from None
    if b"\0" in raw:
        raise VkvolError(f"colour table {name}: a binary file, not a Slicer or ITK-SNAP colour table")
    try:
        text = raw.decode("utf-8-sig")
    except UnicodeDecodeError:
        text = raw.decode("latin-1")
    return parse(text, name)


def parse(text: str, name: str = "colour table") -> tuple[tuple, ...]:
    """The rows of a colour file's text (``name`` for messages)."""
    lines = [(n, line.strip()) for n, line in enumerate(text.splitlines(), 1)]
    data = [(n, line) for n, line in lines if line and not line.startswith("#")]
    if not data:
        raise VkvolError(f"colour table {name}: no labels (a line 'label name R G B A' or, ITK-SNAP, "
                         "'IDX R G B A VIS MSH \"LABEL\"')")
    itksnap = '"' in data[0][1]
    rows = [(_itksnap_line if itksnap else _slicer_line)(line, n, name) for n, line in data]
    seen = {}
    for n, row in zip((n for n, _ in data), rows):
        if row[0] in seen:
            raise VkvolError(f"colour table {name}, line {n}: label {row[0]} is listed again "
                             f"(first on line {seen[row[0]]})")
        seen[row[0]] = n
    return tuple(rows)


def _int(token: str, what: str, lo: int, hi: int, where: str) -> int:
    try:
        v = int(token)
    except ValueError:
        raise VkvolError(f"{where}: {what} must be an integer from {lo} to {hi}, got {token!r}") from None
    if not lo <= v <= hi:
        raise VkvolError(f"{where}: {what} must be an integer from {lo} to {hi}, got {v}")
    return v


def _slicer_line(line: str, n: int, name: str) -> tuple:
    where = f"colour table {name}, line {n}"
    parts = line.split()
    if len(parts) not in (5, 6):
        raise VkvolError(f"{where}: expected 'label name R G B A' (a 3D Slicer colour table), got {line[:60]!r}")
    value = _int(parts[0], "the label", 0, MAX_LABEL, where)
    rgba = [_int(p, c, 0, 255, where) for p, c in zip(parts[2:], ("R", "G", "B", "A"))]
    alpha = rgba[3] if len(rgba) == 4 else 255
    return value, parts[1], tuple(c / 255.0 for c in rgba[:3]), alpha / 255.0, True


def _itksnap_line(line: str, n: int, name: str) -> tuple:
    where = f"colour table {name}, line {n}"
    try:
        parts = shlex.split(line)
    except ValueError:
        raise VkvolError(f"{where}: an unclosed quote in {line[:60]!r}") from None
    if len(parts) != 8:
        raise VkvolError(f"{where}: expected 'IDX R G B A VIS MSH \"LABEL\"' (an ITK-SNAP label description), "
                         f"got {line[:60]!r}")
    value = _int(parts[0], "the label", 0, MAX_LABEL, where)
    rgb = [_int(p, c, 0, 255, where) for p, c in zip(parts[1:4], ("R", "G", "B"))]
    try:
        alpha = float(parts[4])
    except ValueError:
        alpha = float("nan")
    if not 0.0 <= alpha <= 1.0:
        raise VkvolError(f"{where}: the opacity A must be a number from 0 to 1, got {parts[4]!r}")
    visible = _int(parts[5], "VIS", 0, 1, where)
    _int(parts[6], "MSH", 0, 1, where)
    return value, parts[7], tuple(c / 255.0 for c in rgb), alpha, bool(visible)


def write_slicer(path, table, values) -> None:
    """Write ``values``' entries of ``table`` (a :class:`~vkvol.classify.labels.LabelTable`) as a
    3D Slicer colour table (names' spaces become _)."""
    values = list(values)
    lines = ["# 3D Slicer colour table written by vkvol", f"# {len(values)} values"]
    for v in values:
        e = table.entry(v)
        rgb = " ".join(str(round(c * 255)) for c in e.color)
        lines.append(f"{v} {e.name.replace(' ', '_') or f'label_{v}'} {rgb} {round(e.opacity * 255)}")
    text = "\n".join(lines) + "\n"
    write_atomic(path, lambda tmp: tmp.write_text(text), "colour table")
