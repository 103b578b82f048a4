#!/usr/bin/env python3
"""Regenerate glsl/include/layout.glsl and modes.glsl from vkvol/contract/layout.py and vkvol/contract/modes.py, and
compile glsl/ into spv/.

    python tools/compile_shaders.py           # regenerate + compile what is stale
    python tools/compile_shaders.py --force   # compile everything
    python tools/compile_shaders.py --check   # exit 1 when layout.glsl or any .spv is stale

spv/manifest.json records, for every .spv, the hash of everything it was built from (its
source, every include, its defines, the constants frozen in it) and the hash of the .spv itself,
so --check needs no compiler: users and CI can verify the shipped SPIR-V without glslang.
Compiling the lean ray casters (FROZEN) also needs spirv-opt and spirv-val (Debian's
spirv-tools, a dependency of glslang-tools).
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import shutil
import struct
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
GLSL = ROOT / "glsl"
INCLUDE = GLSL / "include"
SPV = ROOT / "spv"
MANIFEST = SPV / "manifest.json"
sys.path.insert(0, str(ROOT))

from vkvol.contract import glsl, layout, modes  # noqa: E402  (needs ROOT on the path)

# Headers generated from Python: the single sources of truth for the host/shader contract and
# the mode tables.
GENERATED = {"layout.glsl": glsl.glsl_header, "modes.glsl": modes.glsl_header}

# output name -> (source, defines). One source may build several variants whose difference
# cannot be a specialization constant (a storage-image format qualifier).
TARGETS = {
    "raycast.spv": ("raycast.comp", {}),
    "precompute_gradients_rgba8.spv": ("precompute_gradients.comp", {"OUT_FORMAT": "rgba8", "PACK_UNIT": "1"}),
    "precompute_gradients_rgba16f.spv": ("precompute_gradients.comp", {"OUT_FORMAT": "rgba16f"}),
    "precompute_gradients_r16.spv": ("precompute_gradients.comp", {"OUT_FORMAT": "r16", "PACK_OCTAHEDRAL": "1"}),
    "brick_minmax.spv": ("brick_minmax.comp", {}),
    "fetch_probe.spv": ("fetch_probe.comp", {}),
    "light_volume.spv": ("light_volume.comp", {}),
    "pathtrace.spv": ("pathtrace.comp", {}),
    "label_mask.spv": ("label_mask.comp", {}),
    "gradient_probe.spv": ("gradient_probe.comp", {}),
    "multivolume.spv": ("multivolume.comp", {}),
    **{name: ("raycast.comp", {}) for name in layout.LEAN_MODULES},
}

# output -> the specialization constants frozen in it (name -> value): glslang's module, those
# constants made plain constants of that value, then spirv-opt's dead-code passes drop the code they
# switch off. These are the lean ray casters of plain scenes (layout.LEAN_MODULES): lavapipe
# translates a whole SPIR-V module to NIR at every pipeline creation, before specialization removes
# dead code, so a module without the unused features is a faster first pixel (docs/performance.md).
FROZEN = dict(layout.LEAN_MODULES)
# Dead-code removal only: -O (inlining everything) made the frames slower (docs/performance.md).
DCE_PASSES = ("--fold-spec-const-op-composite", "--eliminate-dead-branches", "--eliminate-dead-code-aggressive",
              "--eliminate-dead-functions", "--eliminate-dead-inserts")


def sha256(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


def input_hash(source: str, defines: dict[str, str], layout_text: str, frozen: dict | None = None) -> str:
    h = hashlib.sha256()
    h.update((GLSL / source).read_bytes())
    for inc in sorted(INCLUDE.glob("*.glsl")):
        if inc.name not in GENERATED:
            h.update(inc.name.encode() + b"\0" + inc.read_bytes())
    h.update(layout_text.encode())
    h.update(json.dumps(defines, sort_keys=True).encode())
    if frozen:
        h.update(json.dumps([[name, *layout.SPEC[name], frozen[name]] for name in frozen]).encode())
        h.update(json.dumps(DCE_PASSES).encode())
    return h.hexdigest()


def load_manifest() -> dict:
    try:
        return json.loads(MANIFEST.read_text())
    except (OSError, ValueError):
        return {}


def stale_targets(layout_text: str) -> list[str]:
    manifest = load_manifest()
    stale = []
    for out, (src, defines) in TARGETS.items():
        entry = manifest.get(out)
        spv = SPV / out
        inputs = input_hash(src, defines, layout_text, FROZEN.get(out))
        if (entry is None or not spv.exists() or entry.get("inputs") != inputs
                or entry.get("spv") != sha256(spv.read_bytes())):
            stale.append(out)
    return stale


def compile_target(out: str, tmp: Path) -> bytes:
    src, defines = TARGETS[out]
    glslang = shutil.which("glslangValidator")
    if glslang is None:
        sys.exit("compile_shaders: glslangValidator not found; install Debian's glslang-tools")
    target = tmp / out
    cmd = [glslang, "-V", "--target-env", "vulkan1.0", f"-I{INCLUDE}", "-o", str(target)]
    cmd += [f"-D{k}={v}" for k, v in defines.items()]
    cmd.append(str(GLSL / src))
    proc = subprocess.run(cmd, capture_output=True, text=True)
    if proc.returncode != 0:
        sys.exit(f"compile_shaders: {src} failed to compile:\n{proc.stdout}{proc.stderr}")
    if out not in FROZEN:
        return target.read_bytes()
    frozen = tmp / (out + ".frozen")
    frozen.write_bytes(freeze_spec_constants(target.read_bytes(), FROZEN[out], out))
    opt, val = shutil.which("spirv-opt"), shutil.which("spirv-val")
    if opt is None or val is None:
        sys.exit("compile_shaders: spirv-opt or spirv-val not found; install Debian's spirv-tools")
    for cmd in ([opt, *DCE_PASSES, str(frozen), "-o", str(target)], [val, "--target-env", "vulkan1.0", str(target)]):
        proc = subprocess.run(cmd, capture_output=True, text=True)
        if proc.returncode != 0:
            sys.exit(f"compile_shaders: {out}: {Path(cmd[0]).name} failed:\n{proc.stdout}{proc.stderr}")
    return target.read_bytes()


# SPIR-V opcodes and the SpecId decoration (SPIR-V spec, section 3).
_OP_DECORATE, _DEC_SPEC_ID = 71, 1
_OP_CONSTANT_TRUE, _OP_CONSTANT_FALSE, _OP_CONSTANT = 41, 42, 43
_OP_SPEC_CONSTANT_TRUE, _OP_SPEC_CONSTANT_FALSE, _OP_SPEC_CONSTANT = 48, 49, 50


def freeze_spec_constants(code: bytes, frozen: dict, out: str) -> bytes:
    """The module with the specialization constants ``frozen`` (layout.SPEC name -> value) made
    plain constants of that value: their SpecId decorations dropped, their opcodes changed.
    spirv-opt's --freeze-spec-const freezes every constant (the workgroup size and render mode
    too), so this picks the ones to freeze. Each must exist with layout.SPEC's default."""
    words = list(struct.unpack(f"<{len(code) // 4}I", code))
    wanted = {layout.SPEC[n][0]: n for n in frozen}
    targets: dict[int, str] = {}  # result id -> name
    i = 5
    while i < len(words):
        op, count = words[i] & 0xFFFF, words[i] >> 16
        if op == _OP_DECORATE and words[i + 2] == _DEC_SPEC_ID and words[i + 3] in wanted:
            targets[words[i + 1]] = wanted[words[i + 3]]
        i += count
    missing = set(frozen) - set(targets.values())
    if missing:
        sys.exit(f"compile_shaders: {out}: no specialization constant {sorted(missing)} to freeze")
    kept, i = words[:5], 5
    while i < len(words):
        op, count = words[i] & 0xFFFF, words[i] >> 16
        inst = words[i:i + count]
        i += count
        if op == _OP_DECORATE and inst[1] in targets:
            continue
        if op in (_OP_SPEC_CONSTANT_TRUE, _OP_SPEC_CONSTANT_FALSE, _OP_SPEC_CONSTANT) and inst[2] in targets:
            name, value = targets[inst[2]], frozen[targets[inst[2]]]
            if op == _OP_SPEC_CONSTANT:  # a 32-bit int: result type, result id, the literal
                default = struct.unpack("<i", struct.pack("<I", inst[3]))[0]
                inst = [(count << 16) | _OP_CONSTANT, inst[1], inst[2], value & 0xFFFFFFFF]
            else:  # a bool: the opcode is its value
                default = int(op == _OP_SPEC_CONSTANT_TRUE)
                inst = [(count << 16) | (_OP_CONSTANT_TRUE if value else _OP_CONSTANT_FALSE), *inst[1:]]
            if default != layout.SPEC[name][1]:
                sys.exit(f"compile_shaders: {out}: the shader's default of {name} is {default}, "
                         f"layout.SPEC's {layout.SPEC[name][1]}")
        kept += inst
    return struct.pack(f"<{len(kept)}I", *kept)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--check", action="store_true", help="fail when spv/ or a generated header is stale")
    ap.add_argument("--force", action="store_true", help="recompile every shader")
    args = ap.parse_args(argv)

    texts = {name: make() for name, make in GENERATED.items()}
    layout_text = "".join(texts[name] for name in sorted(texts))  # every generated header, hashed as one
    stale_headers = [name for name, text in texts.items()
                     if not (INCLUDE / name).exists() or (INCLUDE / name).read_text() != text]
    if args.check:
        problems = [f"glsl/include/{name} is not what vkvol/ generates" for name in stale_headers]
        problems += [f"spv/{name} is stale or missing" for name in stale_targets(layout_text)]
        for p in problems:
            print(f"compile_shaders --check: {p}", file=sys.stderr)
        if problems:
            print("run: python tools/compile_shaders.py", file=sys.stderr)
            return 1
        print(f"compile_shaders --check: {len(TARGETS)} shaders up to date")
        return 0

    for name in stale_headers:
        (INCLUDE / name).write_text(texts[name])
    todo = list(TARGETS) if args.force else stale_targets(layout_text)
    manifest = load_manifest()
    SPV.mkdir(exist_ok=True)
    # Compile into a temporary folder outside the tree; only finished files are moved in.
    with tempfile.TemporaryDirectory(prefix="vkvol-spv-") as tmp:
        for out in todo:
            code = compile_target(out, Path(tmp))
            part = SPV / (out + ".part")
            part.write_bytes(code)
            os.replace(part, SPV / out)
            src, defines = TARGETS[out]
            manifest[out] = {"source": src, "defines": defines,
                             "inputs": input_hash(src, defines, layout_text, FROZEN.get(out)),
                             "spv": sha256(code)}
            if out in FROZEN:
                manifest[out]["frozen"] = FROZEN[out]
            print(f"compiled spv/{out}")
    manifest = {k: v for k, v in sorted(manifest.items()) if k in TARGETS}
    MANIFEST.write_text(json.dumps(manifest, indent=2, sort_keys=True) + "\n")
    for stray in SPV.glob("*.spv"):
        if stray.name not in TARGETS:
            stray.unlink()
    return 0


if __name__ == "__main__":
    sys.exit(main())
