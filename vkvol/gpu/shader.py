"""Loading the shipped SPIR-V and building specialization info."""

from __future__ import annotations

import os
from importlib import resources
from pathlib import Path

import numpy as np
import vulkan as vk

from ..errors import DeviceError

# Installed: vkvol/spv/ (package data mapped from the repo's spv/). From a source tree: ../../spv.
SOURCE_SPV = Path(__file__).resolve().parent.parent.parent / "spv"


def load_spirv(name: str) -> bytes:
    """The bytes of ``spv/<name>``; ``VKVOL_SPV_DIR`` names a folder to read instead (shader
    development: tools/ab_shaders.py times two builds against each other in one process)."""
    override = os.environ.get("VKVOL_SPV_DIR")
    if override:
        try:
            return (Path(override) / name).read_bytes()
        except OSError:
            raise DeviceError(f"VKVOL_SPV_DIR={override}: no {name} there") from None
    try:
        return (resources.files("vkvol.spv") / name).read_bytes()
    except (ModuleNotFoundError, FileNotFoundError, OSError):
        pass
    path = SOURCE_SPV / name
    try:
        return path.read_bytes()
    except OSError:
        raise DeviceError(f"compiled shader {name} is missing; reinstall vkvol or run "
                          "tools/compile_shaders.py") from None


class Specialization:
    """VkSpecializationInfo for 32-bit constants, keeping its buffers alive as long as itself.

    The cffi binding does not own nested arrays or ``pData``: every piece is held here until
    the pipeline is created.
    """

    def __init__(self, constants: dict[int, int]):
        ids = sorted(constants)
        self.data = np.array([int(constants[i]) for i in ids], dtype="<i4").tobytes()
        self._data_ptr = vk.ffi.from_buffer(self.data)
        self.entries = [vk.VkSpecializationMapEntry(constantID=cid, offset=4 * k, size=4)
                        for k, cid in enumerate(ids)]
        self.info = vk.VkSpecializationInfo(mapEntryCount=len(ids), pMapEntries=self.entries,
                                            dataSize=len(self.data), pData=self._data_ptr)
