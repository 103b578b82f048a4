"""The std140 rules: a :class:`Struct` of :class:`Field` entries gets the numpy dtype, the
offsets and the GLSL text GLSL gives it. The structs themselves are declared in
:mod:`vkvol.contract.layout`."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

# (base alignment, size, numpy element format) of each GLSL type std140 places.
_SCALARS = {
    "float": (4, 4, ("<f4", ())),
    "int": (4, 4, ("<i4", ())),
    "uint": (4, 4, ("<u4", ())),
    "vec2": (8, 8, ("<f4", (2,))),
    "vec3": (16, 12, ("<f4", (3,))),
    "vec4": (16, 16, ("<f4", (4,))),
    "ivec2": (8, 8, ("<i4", (2,))),
    "ivec3": (16, 12, ("<i4", (3,))),
    "ivec4": (16, 16, ("<i4", (4,))),
    "uvec4": (16, 16, ("<u4", (4,))),
    # mat4 is four vec4 columns; numpy index [col, row], so pack ``m.T`` of a row-major matrix.
    "mat4": (16, 64, ("<f4", (4, 4))),
}


def _round_up(x: int, a: int) -> int:
    return (x + a - 1) // a * a


@dataclass(frozen=True)
class Field:
    name: str
    type: "str | Struct"
    count: int = 0  # 0: not an array
    doc: str = ""


class Struct:
    """A GLSL struct laid out by std140 rules, with its numpy dtype and GLSL text."""

    def __init__(self, name: str, fields: list[Field], doc: str = ""):
        self.name = name
        self.fields = fields
        self.doc = doc
        names, formats, offsets = [], [], []
        offset = 0
        for f in fields:
            if isinstance(f.type, Struct):
                align, size, fmt = 16, f.type.dtype.itemsize, (f.type.dtype, ())
            else:
                align, size, fmt = _SCALARS[f.type]
            if f.count:
                # std140: array elements are aligned and strided to a multiple of 16 bytes.
                align = max(align, 16)
                stride = _round_up(size, 16)
                if stride != size:
                    raise ValueError(f"{name}.{f.name}: arrays of padded types are not supported; "
                                     "use vec4 arrays")
                size = stride * f.count
                fmt = (fmt[0], (f.count,) + fmt[1])
            offset = _round_up(offset, align)
            names.append(f.name)
            formats.append(fmt if fmt[1] else fmt[0])
            offsets.append(offset)
            offset += size
        self.offsets = dict(zip(names, offsets))
        # A struct's size is rounded up to its alignment (16) so arrays of it stride correctly.
        self.dtype = np.dtype({"names": names, "formats": formats, "offsets": offsets,
                               "itemsize": _round_up(offset, 16)})

    def zeros(self) -> np.ndarray:
        """A zeroed one-element record, ready to fill and upload with ``.tobytes()``."""
        return np.zeros(1, dtype=self.dtype)[0]

    def glsl(self) -> str:
        lines = [f"// {self.doc}"] if self.doc else []
        lines.append(f"struct {self.name} {{")
        for f in self.fields:
            t = f.type.name if isinstance(f.type, Struct) else f.type
            arr = f"[{f.count}]" if f.count else ""
            comment = f"  // {f.doc}" if f.doc else ""
            lines.append(f"    {t} {f.name}{arr};  // offset {self.offsets[f.name]}{comment}")
        lines.append("};")
        return "\n".join(lines)
