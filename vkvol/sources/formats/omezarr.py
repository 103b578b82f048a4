"""OME-Zarr multiscale images (the ``ome-zarr`` and ``zarr`` libraries, extra ``vkvol[scale]``).

An OME-Zarr image is a Zarr group whose ``multiscales`` metadata lists its resolution levels,
finest first, each an array with a ``scale`` (and optional ``translation``) coordinate
transformation per axis. vkvol reads the three spatial axes ``z, y, x``; any other axis (time,
channel) is taken at index 0. Each level stays a lazy dask array (the library's), read slab by
slab when uploaded. Physical position = index * scale + translation, i.e. the centre of voxel
``(0, 0, 0)`` of a level is at its translation, as vkvol's ``origin``.

:func:`read` (the format reader) gives level 0; :func:`read_multiscale` gives every level as a
:class:`vkvol.sources.multiscale.Multiscale`, which picks one for a camera (``--level auto``).
"""

from __future__ import annotations

import json
from pathlib import Path

from ...errors import VkvolError
from ..multiscale import Level, Multiscale
from ._common import Loaded, fail, require


def _attributes(path: Path) -> dict:
    """The group's attributes: v0.5 (Zarr v3) keeps them under ``zarr.json`` -> ``attributes``
    -> ``ome``, v0.4 (Zarr v2) in ``.zattrs``."""
    for name in ("zarr.json", ".zattrs"):
        f = path / name
        if f.is_file():
            try:
                attrs = json.loads(f.read_text())
            except (OSError, ValueError):
                return {}
            if name == "zarr.json":
                attrs = attrs.get("attributes", {}) if isinstance(attrs, dict) else {}
            if isinstance(attrs, dict):
                return attrs.get("ome", attrs) if isinstance(attrs.get("ome"), dict) else attrs
    return {}


def is_omezarr(path) -> bool:
    """A folder whose Zarr group metadata holds ``multiscales`` (OME-NGFF 0.4 or 0.5)."""
    path = Path(path).expanduser()
    return path.is_dir() and "multiscales" in _attributes(path)


def _levels(path: Path):
    """[(dataset path, lazy [z, y, x] array, spacing xyz, origin xyz)] finest first, and the name."""
    require("zarr", "zarr", "OME-Zarr images", "scale")
    require("ome_zarr", "ome-zarr", "OME-Zarr images", "scale")
    # ome_zarr: the "scale" extra (checked by require above)
    from ome_zarr.io import parse_url
    from ome_zarr.reader import Multiscales, Reader
    location = parse_url(str(path), mode="r")
    if location is None:
        raise fail(path, "is not a readable OME-Zarr image")
    node = next((n for n in Reader(location)() if any(isinstance(s, Multiscales) for s in n.specs)), None)
    if node is None or not node.data:
        raise fail(path, "has multiscales metadata but no image levels")
    axes = [a["name"] if isinstance(a, dict) else str(a) for a in node.metadata.get("axes") or ["z", "y", "x"]]
    if not all(k in axes for k in "zyx"):
        raise fail(path, f"has axes {axes}; vkvol needs the spatial axes z, y and x")
    datasets = node.specs[[isinstance(s, Multiscales) for s in node.specs].index(True)].datasets
    transforms = node.metadata.get("coordinateTransformations") or [None] * len(node.data)
    levels = []
    for name, data, trans in zip(datasets, node.data, transforms):
        scale = [1.0] * len(axes)
        offset = [0.0] * len(axes)
        for t in trans or []:
            if t.get("type") == "scale" and "scale" in t:
                scale = [float(v) for v in t["scale"]]
            elif t.get("type") == "translation" and "translation" in t:
                offset = [float(v) for v in t["translation"]]
        if len(scale) != len(axes) or len(offset) != len(axes):
            raise fail(path, f"level {name}: a coordinate transformation does not have one value per axis")
        # Non-spatial axes at index 0, the spatial ones in z, y, x order.
        index = tuple(slice(None) if a in "zyx" else 0 for a in axes)
        kept = [a for a in axes if a in "zyx"]
        data = data[index]
        order = [kept.index(a) for a in "zyx"]
        if order != [0, 1, 2]:
            data = data.transpose(order)
        pick = {a: i for i, a in enumerate(axes)}
        levels.append((name, data, tuple(scale[pick[a]] for a in "xyz"), tuple(offset[pick[a]] for a in "xyz")))
    name = node.metadata.get("name")
    return levels, name if name and name.strip("/") else path.name


def read_multiscale(path, spacing=None, origin=None):
    """Every level of the OME-Zarr image at ``path`` as a :class:`vkvol.sources.multiscale.Multiscale`.

    ``spacing`` / ``origin`` (x, y, z) override level 0's; the other levels keep their ratio
    to level 0 (so a user's spacing scales the whole pyramid).
    """
    path = Path(path).expanduser()
    try:
        levels, name = _levels(path)
    except VkvolError:
        raise
    except Exception as exc:  # the boundary: library errors on damaged folders become one line
        raise fail(path, f"damaged or not a valid OME-Zarr image ({type(exc).__name__}: "
                         f"{' '.join(str(exc).split())[:200]})") from exc
    s0, o0 = levels[0][2], levels[0][3]
    out = []
    for n, (dataset, data, s, o) in enumerate(levels):
        if spacing is not None:
            sp = tuple(float(v) for v in (spacing if len(spacing) == 3 else spacing * 3))
            s = tuple(sp[i] * s[i] / s0[i] for i in range(3))
            o = tuple(o0[i] + (o[i] - o0[i]) * sp[i] / s0[i] for i in range(3))
        if origin is not None:
            shift = [float(origin[i]) - (o0[i] if spacing is None else o0[i]) for i in range(3)]
            o = tuple(o[i] + shift[i] for i in range(3))
        out.append(Level(n, dataset, data, s, o))
    return Multiscale(out, name=str(name))


def read(path) -> Loaded:
    """The format reader: level 0 (the finest), unread, with its spacing and origin."""
    levels, _ = _levels(path)
    _, data, spacing, origin = levels[0]
    return Loaded(data, spacing, origin)
