"""What a descriptor binding is: its :class:`Kind`, a :class:`Binding` and the
:class:`ShaderLayout` of one compute shader. The bindings themselves are declared in
:mod:`vkvol.contract.layout`."""

from __future__ import annotations

from dataclasses import dataclass
from enum import IntEnum


class Kind(IntEnum):
    """Descriptor kinds; gpu/pipeline.py maps them to VkDescriptorType."""
    UNIFORM = 0
    SAMPLED = 1        # combined image sampler
    STORAGE_IMAGE = 2
    STORAGE_BUFFER = 3


@dataclass(frozen=True)
class Binding:
    name: str
    binding: int
    kind: Kind
    set: int = 0


@dataclass(frozen=True)
class ShaderLayout:
    """The descriptor bindings one compute shader declares, all in set ``SET_MAIN``."""
    name: str
    bindings: tuple[Binding, ...]

    def __getitem__(self, name: str) -> Binding:
        for b in self.bindings:
            if b.name == name:
                return b
        raise KeyError(name)
