"""layout.py is the single source of truth: std140 rules, generated GLSL, and the compiled SPIR-V's
decorations (Offset, Binding, DescriptorSet, SpecId) must all agree with it."""

from __future__ import annotations

import struct
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from vkvol.contract import glsl, layout
from vkvol.contract.descriptors import Kind
from vkvol.contract.std140 import Field, Struct

ROOT = Path(__file__).resolve().parents[2]
SPV = ROOT / "spv"

# SPIR-V opcodes and decorations used below (SPIR-V spec, section 3).
OP_NAME, OP_MEMBER_NAME, OP_TYPE_IMAGE, OP_TYPE_SAMPLED_IMAGE = 5, 6, 25, 27
OP_TYPE_ARRAY, OP_TYPE_RUNTIME_ARRAY, OP_TYPE_STRUCT, OP_TYPE_POINTER = 28, 29, 30, 32
OP_SPEC_CONSTANT_TRUE, OP_SPEC_CONSTANT_FALSE, OP_SPEC_CONSTANT = 48, 49, 50
OP_VARIABLE, OP_DECORATE, OP_MEMBER_DECORATE = 59, 71, 72
DEC_SPEC_ID, DEC_BLOCK, DEC_BUFFER_BLOCK, DEC_ARRAY_STRIDE = 1, 2, 3, 6
DEC_BINDING, DEC_SET, DEC_OFFSET = 33, 34, 35
SC_UNIFORM_CONSTANT, SC_UNIFORM, SC_STORAGE_BUFFER = 0, 2, 12


class Module:
    """The few facts of a SPIR-V module these tests need, parsed from the binary."""

    def __init__(self, path: Path):
        words = struct.unpack(f"<{path.stat().st_size // 4}I", path.read_bytes())
        assert words[0] == 0x07230203, "not SPIR-V"
        self.names, self.member_names, self.decorations = {}, {}, {}
        self.member_offsets, self.types, self.variables, self.spec_consts = {}, {}, {}, []
        i = 5
        while i < len(words):
            op, count = words[i] & 0xFFFF, words[i] >> 16
            args = words[i + 1:i + count]
            if op == OP_NAME:
                self.names[args[0]] = _string(args[1:])
            elif op == OP_MEMBER_NAME:
                self.member_names[(args[0], args[1])] = _string(args[2:])
            elif op == OP_DECORATE:
                self.decorations.setdefault(args[0], {})[args[1]] = args[2] if len(args) > 2 else True
            elif op == OP_MEMBER_DECORATE and args[2] == DEC_OFFSET:
                self.member_offsets[(args[0], args[1])] = args[3]
            elif op in (OP_TYPE_IMAGE, OP_TYPE_SAMPLED_IMAGE, OP_TYPE_STRUCT, OP_TYPE_POINTER,
                        OP_TYPE_ARRAY, OP_TYPE_RUNTIME_ARRAY):
                self.types[args[0]] = (op, args[1:])
            elif op == OP_VARIABLE:
                self.variables[args[1]] = (args[0], args[2])
            elif op in (OP_SPEC_CONSTANT_TRUE, OP_SPEC_CONSTANT_FALSE, OP_SPEC_CONSTANT):
                self.spec_consts.append(args[1])
            i += count

    def has_block_struct(self, name: str) -> bool:
        """Whether the module lays ``name`` out in a buffer (not only as a private copy)."""
        return any(v == name and any(s == k for s, _ in self.member_offsets) for k, v in self.names.items())

    def struct_id(self, name: str) -> int:
        # Only the block-layout copy carries Offsets; a function-local copy of the struct is a
        # second, undecorated type of the same name.
        ids = [k for k, v in self.names.items() if v == name and self.types.get(k, (0,))[0] == OP_TYPE_STRUCT
               and any(s == k for s, _ in self.member_offsets)]
        assert len(ids) == 1, f"struct {name} with offsets not found once in the module"
        return ids[0]

    def struct_offsets(self, sid: int) -> dict[str, int]:
        return {self.member_names[(s, m)]: off for (s, m), off in self.member_offsets.items() if s == sid}

    def bindings(self) -> dict[tuple[int, int], Kind]:
        """(set, binding) -> descriptor kind, derived from each variable's storage class and type."""
        out = {}
        for var, dec in self.decorations.items():
            if DEC_BINDING not in dec or var not in self.variables:
                continue
            ptr_type, storage = self.variables[var]
            pointee = self.types[ptr_type][1][1]
            op = self.types[pointee][0]
            block = self.decorations.get(pointee, {})
            if storage == SC_UNIFORM and DEC_BLOCK in block:
                kind = Kind.UNIFORM
            elif storage == SC_STORAGE_BUFFER or (storage == SC_UNIFORM and DEC_BUFFER_BLOCK in block):
                kind = Kind.STORAGE_BUFFER
            elif op == OP_TYPE_SAMPLED_IMAGE:
                kind = Kind.SAMPLED
            elif op == OP_TYPE_IMAGE:
                kind = Kind.STORAGE_IMAGE
            else:
                raise AssertionError(f"unexpected descriptor type for variable {var}")
            out[(dec.get(DEC_SET, 0), dec[DEC_BINDING])] = kind
        return out


def _string(words) -> str:
    raw = b"".join(struct.pack("<I", w) for w in words)
    return raw.split(b"\0", 1)[0].decode()


SHADERS = {
    "raycast.spv": layout.RAYCAST,
    "precompute_gradients_rgba8.spv": layout.PRECOMPUTE,
    "precompute_gradients_rgba16f.spv": layout.PRECOMPUTE,
    "fetch_probe.spv": layout.PROBE,
    "gradient_probe.spv": layout.GRADIENT_ORACLE,
    "multivolume.spv": layout.MULTIVOLUME,
}
# The lean ray casters (layout.LEAN_MODULES: constants frozen, their code removed) keep only the
# bindings their code reads.
SUBSET_SHADERS = {name: layout.RAYCAST for name in layout.LEAN_MODULES}


def test_std140_vec3_followed_by_vec3_is_at_16():
    """std140: vec3 aligns to 16, so a second vec3 lands at byte 16 (not 12); a float packs into
    the vec3's tail; vec4 arrays stride 16; mat4 is 64 bytes; struct size rounds up to 16."""
    s = Struct("T", [Field("a", "vec3"), Field("b", "vec3"), Field("c", "float"), Field("d", "vec4", count=2),
                     Field("m", "mat4"), Field("e", "float")])
    assert s.offsets == {"a": 0, "b": 16, "c": 28, "d": 32, "m": 64, "e": 128}
    assert s.dtype.itemsize == 144


def test_generated_glsl_header_is_current():
    """glsl/include/layout.glsl is exactly what layout.py generates, and spv/ is not stale."""
    assert (ROOT / "glsl" / "include" / "layout.glsl").read_text() == glsl.glsl_header()
    proc = subprocess.run([sys.executable, str(ROOT / "tools" / "compile_shaders.py"), "--check"],
                          capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr


@pytest.mark.parametrize("name", sorted(SHADERS))
def test_spirv_bindings_match_layout(name):
    """Every descriptor a shader declares has the set, binding and kind layout.py gives it."""
    module = Module(SPV / name)
    want = {(b.set, b.binding): b.kind for b in SHADERS[name].bindings}
    got = module.bindings()
    assert got == want


@pytest.mark.parametrize("name", sorted(SUBSET_SHADERS))
def test_lean_spirv_bindings_are_a_subset_of_layout(name):
    """The lean ray caster's descriptors each have the set, binding and kind of RAYCAST, and it
    still reads the parameters, the volume, the TF and writes the output."""
    got = Module(SPV / name).bindings()
    want = {(b.set, b.binding): b.kind for b in SUBSET_SHADERS[name].bindings}
    assert {k: want.get(k) for k in got} == got
    for b in ("PARAMS", "VOLUME", "TF", "OUTPUT"):
        assert (layout.SET_MAIN, layout.RAYCAST[b].binding) in got, b


@pytest.mark.parametrize("struct", layout.STRUCTS, ids=lambda s: s.name)
def test_spirv_struct_offsets_match_layout(struct):
    """Each std140 struct's member Offsets in the SPIR-V equal the numpy dtype's offsets."""
    found = 0
    for path in sorted(SPV.glob("*.spv")):
        module = Module(path)
        if not module.has_block_struct(struct.name):
            continue  # absent, or only a private copy (raycast.comp's V, G, M) without offsets
        sid = module.struct_id(struct.name)
        offsets = module.struct_offsets(sid)
        assert offsets == struct.offsets, path.name
        found += 1
    assert found, f"no shader uses {struct.name}"


def test_spirv_array_strides_match_layout():
    """Arrays in RenderParams (vec4 iso values/colours, Light[8]) stride as the dtype does."""
    module = Module(SPV / "raycast.spv")
    strides = {}
    for tid, (op, args) in module.types.items():
        if op == OP_TYPE_ARRAY and DEC_ARRAY_STRIDE in module.decorations.get(tid, {}):
            strides[args[0]] = module.decorations[tid][DEC_ARRAY_STRIDE]
    light = module.struct_id("Light")
    assert strides[light] == layout.LIGHT.dtype.itemsize == 48
    lp = layout.LIGHTING_PARAMS.dtype
    assert lp["lights"].base.itemsize == 48 and lp.fields["lights"][1] == layout.LIGHTING_PARAMS.offsets["lights"]


@pytest.mark.parametrize("name", ["raycast.spv", *layout.LEAN_MODULES])
def test_spirv_spec_ids_match_layout(name):
    """Every named specialization constant in raycast.spv has the SpecId layout.SPEC gives it,
    and every variant constant of layout.SPEC exists in the shader; a lean module has the same
    less those layout.LEAN_MODULES freezes (plain constants now: no SpecId of theirs is left)."""
    module = Module(SPV / name)
    named = {module.names[c]: module.decorations[c][DEC_SPEC_ID] for c in module.spec_consts
             if c in module.names and DEC_SPEC_ID in module.decorations.get(c, {})}
    frozen = layout.LEAN_MODULES.get(name, {})
    variants = {k: v[0] for k, v in layout.SPEC.items()
                if not k.startswith("LOCAL_SIZE") and k not in layout.LIGHT_SWEEP_ONLY_SPEC
                and k not in layout.MULTIVOLUME_ONLY_SPEC and k not in frozen}
    ids = {d[DEC_SPEC_ID] for d in module.decorations.values() if DEC_SPEC_ID in d}
    assert not ids & {layout.SPEC[k][0] for k in frozen}
    assert named == variants
    local = sorted(module.decorations[c][DEC_SPEC_ID] for c in module.spec_consts
                   if DEC_SPEC_ID in module.decorations.get(c, {}) and c not in module.names)
    assert local == sorted(layout.SPEC[k][0] for k in ("LOCAL_SIZE_X", "LOCAL_SIZE_Y"))


def test_light_sweep_spec_ids_match_layout():
    module = Module(SPV / "light_volume.spv")
    named = {module.names[c]: module.decorations[c][DEC_SPEC_ID] for c in module.spec_consts
             if c in module.names and DEC_SPEC_ID in module.decorations.get(c, {})}
    assert {"ISO_COUNT", "TF_OPACITY"} <= set(named)
    assert named == {k: layout.SPEC[k][0] for k in named}


def test_multivolume_spec_ids_match_layout():
    """multivolume.comp's constants: its own (MULTIVOLUME_ONLY_SPEC) and those it shares with
    raycast.comp through the includes, each with the SpecId layout.SPEC gives it."""
    module = Module(SPV / "multivolume.spv")
    named = {module.names[c]: module.decorations[c][DEC_SPEC_ID] for c in module.spec_consts
             if c in module.names and DEC_SPEC_ID in module.decorations.get(c, {})}
    assert set(layout.MULTIVOLUME_ONLY_SPEC) | {"RENDER_MODE", "GRADIENT_MODE", "LIGHT_COUNT"} <= set(named)
    assert named == {k: layout.SPEC[k][0] for k in named}


def test_render_params_dtype_packs_as_declared():
    """Writing a field through the dtype puts its bytes at the declared std140 offset."""
    p = layout.render_params()
    p["march"]["ert"] = 0.75
    raw = p.tobytes()
    off = layout.RENDER_PARAMS.offsets["march"] + layout.MARCH_PARAMS.offsets["ert"]
    assert np.frombuffer(raw[off:off + 4], "<f4")[0] == 0.75
    assert len(raw) == layout.RENDER_PARAMS.dtype.itemsize


@pytest.mark.parametrize("include", sorted(p.name for p in (ROOT / "glsl" / "include").glob("*.glsl")))
def test_each_include_compiles_on_its_own(include, tmp_path):
    """Includes are self-contained: each compiles in an otherwise empty shader, so none reads a
    global (parameters, images, counters, specialization constants) that its includer must
    declare; what a function reads comes in as arguments or is declared by the include."""
    import shutil
    glslang = shutil.which("glslangValidator")
    if glslang is None:
        pytest.fail("glslangValidator is missing; tools/setup.sh installs Debian's glslang-tools")
    src = tmp_path / "only.comp"
    src.write_text("#version 450\n#extension GL_GOOGLE_include_directive : require\n"
                   f"layout(local_size_x = 1) in;\n#include \"{include}\"\nvoid main() {{}}\n")
    proc = subprocess.run([glslang, "-V", "--target-env", "vulkan1.0", f"-I{ROOT / 'glsl' / 'include'}",
                           "-o", str(tmp_path / "only.spv"), str(src)], capture_output=True, text=True)
    assert proc.returncode == 0, proc.stdout + proc.stderr
