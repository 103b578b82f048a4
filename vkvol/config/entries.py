"""A scene file's ``volumes`` list (docs/multivolume.md): each entry checked against
:data:`ENTRY_KEYS` (:func:`check_entries`, called by :mod:`vkvol.config.scenefile`), read into a
:class:`~vkvol.scene.volumes.SceneVolume` (:func:`scene_volume_of`) and described for
``vkvol info`` (:func:`describe_entries`)."""

from __future__ import annotations

import difflib
import os

import numpy as np

from ..classify.classification import auto_window
from ..classify.presets import PRESETS
from ..classify.transfer import TransferFunction, parse_opacity
from ..errors import VkvolError
from ..scene.objects import Shading
from ..scene.volumes import MAX_VOLUMES, SceneVolume, placement
from ..sources.formats import load
from ..sources.phantoms import NAMES, phantom
from ..sources.volume import Volume
from .parsers import resolve_tf

#: The keys of one entry of a scene file's ``volumes`` list, and what each must be.
ENTRY_KEYS = {
    "file": "a volume file or phantom:NAME[:SIZE]",
    "name": "a string",
    "spacing": "a list of 3 positive numbers",
    "origin": "a list of 3 numbers",
    "direction": "a 3x3 list of lists (rows; its columns are the world directions of the index axes)",
    "affine": "a 4x4 list of lists, index -> world (instead of spacing, origin and direction)",
    "tf": "a transfer-function preset or a ParaView .json file",
    "cmap": "a matplotlib colour map name (instead of tf)",
    "opacity": "a number from 0 to 1 (multiplies the TF's opacity) or opacity points 'x:a,...'",
    "range": "a list [lo, hi] with lo < hi: the window in this volume's data units",
    "shade": "true or false",
    "ka": "a number >= 0", "kd": "a number >= 0", "ks": "a number >= 0", "shininess": "a number > 0",
}


def _is_num(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and np.isfinite(v)


def _matrix(v, rows: int, cols: int) -> bool:
    return (isinstance(v, list) and len(v) == rows
            and all(isinstance(r, list) and len(r) == cols and all(_is_num(x) for x in r) for r in v))


def _check_value(key: str, v) -> bool:
    if key in ("file", "name", "tf", "cmap"):
        return isinstance(v, str) and v != ""
    if key == "spacing":
        return isinstance(v, list) and len(v) == 3 and all(_is_num(x) and x > 0 for x in v)
    if key == "origin":
        return isinstance(v, list) and len(v) == 3 and all(_is_num(x) for x in v)
    if key == "direction":
        return _matrix(v, 3, 3)
    if key == "affine":
        return _matrix(v, 4, 4) or _matrix(v, 3, 4)
    if key == "opacity":
        return isinstance(v, str) or (_is_num(v) and 0 <= v <= 1)
    if key == "range":
        return isinstance(v, list) and len(v) == 2 and all(_is_num(x) for x in v) and v[0] < v[1]
    if key == "shade":
        return isinstance(v, bool)
    if key == "shininess":
        return _is_num(v) and v > 0
    return _is_num(v) and v >= 0  # ka, kd, ks


def entry_is_path(key: str, value: str) -> bool:
    """Whether an entry's value names a file (relative ones are relative to the scene file)."""
    if key == "file":
        return not value.startswith("phantom:")
    if key == "tf":
        return value.strip().lower() not in PRESETS
    return False


def check_entries(entries, where: str, folder=None) -> list[dict]:
    """A scene file's ``volumes`` list checked: 1 to MAX_VOLUMES tables of :data:`ENTRY_KEYS`,
    each with a ``file``; relative paths made relative to ``folder`` (the scene file's)."""
    if not isinstance(entries, list) or not all(isinstance(e, dict) for e in entries):
        raise VkvolError(f"{where}: key 'volumes' must be a list of tables, each with a 'file'")
    if not entries:
        raise VkvolError(f"{where}: key 'volumes' lists no volume")
    if len(entries) > MAX_VOLUMES:
        raise VkvolError(f"{where}: a scene holds at most {MAX_VOLUMES} volumes, 'volumes' lists {len(entries)}")
    out = []
    for n, entry in enumerate(entries, 1):
        here = f"{where}: volumes[{n}]"
        for key, value in entry.items():
            if key not in ENTRY_KEYS:
                close = difflib.get_close_matches(key, ENTRY_KEYS, n=1)
                hint = f"; did you mean '{close[0]}'?" if close else f"; keys are {', '.join(ENTRY_KEYS)}"
                raise VkvolError(f"{here}: unknown key '{key}'{hint}")
            if not _check_value(key, value):
                raise VkvolError(f"{here}: key '{key}' must be {ENTRY_KEYS[key]}, got {value!r}")
        if "file" not in entry:
            raise VkvolError(f"{here}: needs a 'file' (a volume file or phantom:NAME)")
        if "affine" in entry and any(k in entry for k in ("spacing", "origin", "direction")):
            raise VkvolError(f"{here}: give either 'affine' or 'spacing'/'origin'/'direction', not both")
        if "tf" in entry and "cmap" in entry:
            raise VkvolError(f"{here}: give either 'tf' or 'cmap', not both")
        entry = dict(entry)
        for key in ("file", "tf"):
            if key in entry and folder is not None and entry_is_path(key, entry[key]):
                entry[key] = os.path.join(str(folder), os.path.expanduser(entry[key]))
        out.append(entry)
    return out


def _load_entry_volume(entry: dict) -> Volume:
    spec = entry["file"]
    if spec.startswith("phantom:"):
        parts = spec.split(":")
        name = parts[1] if len(parts) > 1 else ""
        if name not in NAMES:
            raise VkvolError(f"unknown phantom {name!r}; choose one of {', '.join(NAMES)}")
        try:
            size = int(parts[2]) if len(parts) > 2 else None
        except ValueError:
            raise VkvolError(f"phantom size must be an integer, got {parts[2]!r}") from None
        vol = phantom(name, size)
        if "spacing" in entry or "origin" in entry:
            vol = Volume(vol.data, spacing=entry.get("spacing", vol.spacing), origin=entry.get("origin", vol.origin),
                         name=vol.name)
    else:
        vol = load(spec, spacing=entry.get("spacing"), origin=entry.get("origin"))
    if "name" in entry:
        vol.name = entry["name"]
    return vol


def scene_volume_of(entry: dict, default_range=None, auto: bool = False) -> SceneVolume:
    """The SceneVolume of one checked entry: its file read, its TF resolved (``tf``, ``cmap``,
    ``opacity``), its placement made. Volumes without a ``range`` take ``default_range``, else
    with ``auto`` the histogram window of their own data."""
    vol = _load_entry_volume(entry)
    opacity = entry.get("opacity", 1.0)
    points = parse_opacity(opacity) if isinstance(opacity, str) else None
    tf = None
    if "cmap" in entry:
        tf = TransferFunction.from_cmap(entry["cmap"], "0:0,1:1" if points is None else points)
    elif "tf" in entry or points is not None:
        tf = resolve_tf(entry.get("tf", "default"))
        if points is not None:
            if tf.domain is not None:  # opacity points are in window units; this TF's x in data units
                lo, hi = tf.domain
                points[:, 0] = lo + points[:, 0] * (hi - lo)
            tf = TransferFunction(tf.color_points, points, tf.domain, tf.color_space, tf.name)
    value_range = tuple(entry["range"]) if "range" in entry else default_range
    if value_range is None and auto:
        value_range = auto_window(vol.data)
    shading = None
    if any(k in entry for k in ("ka", "kd", "ks", "shininess")):
        shading = Shading(**{k: entry[k] for k in ("ka", "kd", "ks", "shininess") if k in entry})
    m = None
    if "affine" in entry:
        m = entry["affine"]
    elif "direction" in entry:
        m = placement(vol.origin, vol.spacing, entry["direction"])
    return SceneVolume(vol, tf=tf, value_range=value_range, opacity=opacity if points is None else 1.0,
                       shading=shading, lit=entry.get("shade", True), index_to_world=m)


def describe_entries(entries: list[dict]) -> str:
    """What ``vkvol info`` prints of a scene's volumes: one block per volume."""
    lines = [f"scene volumes:     {len(entries)}"]
    for n, entry in enumerate(entries, 1):
        sv = scene_volume_of(entry)
        v = sv.volume
        lo, hi = sv.corners().min(axis=0), sv.corners().max(axis=0)
        tf = entry.get("tf") or entry.get("cmap") or "(the scene's)"
        lines.append(f"  {n}: {v.name} ({entry['file']})")
        lines.append(f"     dims {v.dims[0]}x{v.dims[1]}x{v.dims[2]} {v.data.dtype}, voxel "
                     + ", ".join(f"{x:g}" for x in sv.voxel_lengths))
        lines.append("     world box " + ", ".join(f"{a:g}..{b:g}" for a, b in zip(lo, hi))
                     + (" (affine)" if "affine" in entry or "direction" in entry else ""))
        window = entry.get("range")
        lines.append(f"     tf {tf}, window {'%g..%g' % tuple(window) if window else '(TF domain or data range)'}, "
                     f"opacity {entry.get('opacity', 1.0)}")
    return "\n".join(lines)
