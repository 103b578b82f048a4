#!/usr/bin/env python3
"""Mutation trial of the shaders: which plausible one-line GLSL bugs do the tests catch?

    python tools/mutate.py                                  # every mutation, the default tests
    python tools/mutate.py --tests tests/rendering/test_pinned.py     # other test files or node ids
    python tools/mutate.py --only opacity-pow-inverse       # some mutations (repeatable)
    python tools/mutate.py --list                           # the mutations and whether each applies
    python tools/mutate.py --fail-on-survivor               # exit 1 when a mutation survives

Each mutation replaces one exact text (it must occur exactly once in its file) in a scratch copy
of glsl/ made in a temporary folder outside the tree; the working tree's glsl/ and spv/ are never
written. The copy's generated headers (layout.glsl, modes.glsl) are regenerated from vkvol/ and
every target of tools/compile_shaders.py is compiled into the scratch spv/ with the same
glslangValidator command. The tests then run in a child pytest with ``VKVOL_SPV_DIR`` pointing at
that spv/ (without it the unmutated SPIR-V would run) and stop at the first failure.

First the unmutated scratch build runs the same tests (the baseline). Tests that fail there are
reported and deselected from every mutation's run, so a failure that has nothing to do with the
mutation cannot count as a kill; when nothing passes in the baseline the trial stops.

A mutation is ``killed`` (a test failed), ``timeout`` (the run exceeded --timeout: a hang counts
as caught), ``survived`` (every test passed), ``missing`` (its text is not in the current glsl:
the list needs updating), ``ambiguous`` (the text occurs more than once), ``no-compile`` (the
mutated GLSL is not valid) or ``error`` (pytest could not run the tests). Exit status: 2 when any
mutation is missing, ambiguous, does not compile or errs (the list or the tree needs attention),
else 1 when --fail-on-survivor is given and one survived, else 0.
"""

from __future__ import annotations

import argparse
import dataclasses
import importlib.util
import os
import re
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent

DEFAULT_TESTS = ("tests/rendering/test_pinned.py", "tests/rendering/test_render.py", "tests/rendering/test_shading.py", "tests/lighting/test_envlight.py")


@dataclasses.dataclass(frozen=True)
class Mutation:
    """One plausible bug: in ``file`` (relative to glsl/), ``original`` becomes ``replacement``."""

    name: str
    file: str
    original: str
    replacement: str
    why: str


# Keep the original texts exactly as they stand in glsl/ (tests/tools/test_mutate_tool.py checks that each
# occurs exactly once); when a refactor moves one, update it here.
MUTATIONS = (
    Mutation("reflect-v", "include/envmap.glsl",
             "to_env * reflect(-v, n)", "to_env * reflect(v, n)",
             "mirror direction from the outgoing instead of the incident vector"),
    Mutation("central-scale-divided", "include/gradients.glsl",
             "return g / (2.0 * h) * axis_scale(vol);", "return g / (2.0 * h) / axis_scale(vol);",
             "central difference divided by the axis scale instead of multiplied"),
    Mutation("blinn-half-from-n", "include/shading.glsl",
             "dot(normalize(v + l), n)", "dot(normalize(n + l), n)",
             "Blinn half vector built from n + l instead of v + l"),
    Mutation("opacity-pow-inverse", "raycast.comp",
             "return 1.0 - pow(t, step);", "return 1.0 - pow(t, 1.0 / step);",
             "opacity correction raised to 1/step instead of step"),
    Mutation("phong-reflect-factor", "include/shading.glsl",
             "dot(2.0 * ndl * n - l, v)", "dot(ndl * n - l, v)",
             "Phong mirror vector without the factor 2"),
    Mutation("jitter-off-zero", "raycast.comp",
             "uint(P.image.seed)) : 0.5;", "uint(P.image.seed)) : 0.0;",
             "unjittered rays start at the segment's start, not its middle"),
    Mutation("composite-weight", "raycast.comp",
             "acc.rgb += (1.0 - acc.a) * a * rgb;", "acc.rgb += a * rgb;",
             "front-to-back colour not weighted by the remaining transparency"),
    Mutation("ert-ignored", "raycast.comp",
             "float ert = M.ert;", "float ert = 1.0;",
             "early ray termination threshold ignored (never terminates early)"),
    Mutation("texcoord-no-half", "include/sampling.glsl",
             "return (p + 0.5) * vol.inv_dims;", "return p * vol.inv_dims;",
             "index -> texture coordinate without the half-texel offset"),
    Mutation("iso-bisection-side", "raycast.comp",
             "if ((fm < 0.0) == (f0 < 0.0)) {", "if ((fm < 0.0) != (f0 < 0.0)) {",
             "iso refinement keeps the wrong half of the bracket"),
    Mutation("env-blur-ignored", "include/envmap.glsl",
             "env.mip_level).rgb", "0.0).rgb",
             "reflection lookup always at mip 0 (blur ignored)"),
    Mutation("env-irradiance-unrotated", "include/envmap.glsl",
             "texture(irradiance, to_env * n)", "texture(irradiance, n)",
             "irradiance looked up in world space, not rotated into the environment"),
    Mutation("env-emission-keeps-colour", "include/envmap.glsl",
             "env.emission != 0 ? vec3(1.0) : base", "base",
             "emission mode still multiplies the diffuse term by the TF colour"),
    Mutation("pixel-centre", "raycast.comp",
             "2.0 * (float(pix.x) + 0.5)", "2.0 * float(pix.x)",
             "ray through the pixel's corner instead of its centre (columns)"),
)

STATUS_BAD = ("missing", "ambiguous", "no-compile", "error")


def _compile_shaders_module():
    """tools/compile_shaders.py as a module: its TARGETS (output -> source, defines) and GENERATED
    (header -> function that writes it) are the one list of what to build."""
    spec = importlib.util.spec_from_file_location("vkvol_compile_shaders", ROOT / "tools" / "compile_shaders.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def locate(mutation: Mutation, glsl: Path) -> str:
    """``ok`` when the original text occurs exactly once in its file under ``glsl``, else
    ``missing`` or ``ambiguous``."""
    path = glsl / mutation.file
    text = path.read_text() if path.is_file() else ""
    count = text.count(mutation.original)
    return "ok" if count == 1 else ("missing" if count == 0 else "ambiguous")


def make_scratch(dest: Path, cs, mutation: Mutation | None = None) -> tuple[str, str]:
    """Copy glsl/ to dest/glsl, regenerate its headers, apply ``mutation`` and compile every
    target into dest/spv. Returns (status, detail): ``ok``, or a failure status and its message."""
    glsl = dest / "glsl"
    if glsl.exists():
        shutil.rmtree(glsl)
    shutil.copytree(ROOT / "glsl", glsl)
    for name, make in cs.GENERATED.items():
        (glsl / "include" / name).write_text(make())
    if mutation is not None:
        found = locate(mutation, glsl)
        if found != "ok":
            return found, f"{mutation.file}: text {mutation.original!r} occurs " + \
                ("nowhere" if found == "missing" else "more than once")
        path = glsl / mutation.file
        path.write_text(path.read_text().replace(mutation.original, mutation.replacement, 1))
    glslang = shutil.which("glslangValidator")
    if glslang is None:
        sys.exit("mutate: glslangValidator not found; install Debian's glslang-tools")
    spv = dest / "spv"
    if spv.exists():
        shutil.rmtree(spv)
    spv.mkdir()
    for out, (src, defines) in cs.TARGETS.items():
        # the command of compile_shaders.compile_target, on the scratch copy
        cmd = [glslang, "-V", "--target-env", "vulkan1.0", f"-I{glsl / 'include'}", "-o", str(spv / out)]
        cmd += [f"-D{k}={v}" for k, v in defines.items()]
        cmd.append(str(glsl / src))
        proc = subprocess.run(cmd, capture_output=True, text=True)
        if proc.returncode != 0:
            return "no-compile", f"{src} -> {out}:\n{proc.stdout}{proc.stderr}".strip()
    return "ok", ""


def run_tests(spv: Path, tests, deselect, timeout: float, first_failure: bool = True):
    """Run pytest on ``tests`` against the SPIR-V in ``spv``. Returns (status, failed node ids,
    seconds, output tail); status is ``passed``, ``failed``, ``timeout`` or ``error``."""
    env = dict(os.environ)
    env["VKVOL_SPV_DIR"] = str(spv)
    env["VKVOL_VALIDATION"] = "1"
    env["VKVOL_PIPELINE_CACHE"] = "0"  # no pipeline cache shared between builds
    cmd = [sys.executable, "-m", "pytest", "-q", "-rf", "-p", "no:cacheprovider", *tests]
    if first_failure:
        cmd.append("-x")
    for node in deselect:
        cmd += ["--deselect", node]
    t0 = time.perf_counter()
    proc = subprocess.Popen(cmd, cwd=ROOT, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                            start_new_session=True)
    try:
        out, _ = proc.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)  # the child pytest and anything it started
        out, _ = proc.communicate()
        return "timeout", [], time.perf_counter() - t0, out[-2000:]
    seconds = time.perf_counter() - t0
    failed = re.findall(r"^(?:FAILED|ERROR) (\S+)", out, re.MULTILINE)
    # pytest: 0 all passed, 1 some failed; 2-5 interrupted, internal error, usage, nothing collected
    status = {0: "passed", 1: "failed"}.get(proc.returncode, "error")
    return status, failed, seconds, out[-2000:]


def _table(rows) -> str:
    head = ("mutation", "file", "result", "s", "caught by")
    widths = [max(len(str(r[i])) for r in [head, *rows]) for i in range(len(head))]
    line = lambda r: "  ".join(str(c).ljust(w) for c, w in zip(r, widths)).rstrip()
    return "\n".join([line(head), line(["-" * w for w in widths]), *map(line, rows)])


def trial(mutations, tests, timeout: float = 900.0, baseline: bool = True, keep: bool = False, log=print):
    """Run every mutation; returns a list of dicts (name, file, status, seconds, caught_by, detail)."""
    cs = _compile_shaders_module()
    scratch = Path(tempfile.mkdtemp(prefix="vkvol-mutate-"))
    results = []
    try:
        deselect = []
        if baseline:
            status, detail = make_scratch(scratch, cs)
            if status != "ok":
                sys.exit(f"mutate: the unmutated glsl/ does not build: {detail}")
            status, failed, seconds, out = run_tests(scratch / "spv", tests, [], timeout, first_failure=False)
            if status == "failed" and failed:
                print(f"mutate: WARNING: {len(failed)} test(s) fail without any mutation; deselected from the "
                      "trial:", file=sys.stderr)
                for node in failed:
                    print(f"mutate:   {node}", file=sys.stderr)
                deselect = failed
            elif status != "passed":
                sys.exit(f"mutate: the baseline run ({status}) did not pass:\n{out}")
            log(f"mutate: baseline {seconds:.1f} s")
        for m in mutations:
            status, detail = make_scratch(scratch, cs, m)
            caught, seconds = "", 0.0
            if status == "ok":
                status, failed, seconds, out = run_tests(scratch / "spv", tests, deselect, timeout)
                status = {"failed": "killed", "passed": "survived"}.get(status, status)
                caught = failed[0] if failed else ""
                if status == "error":
                    detail = out
            if status in ("missing", "ambiguous"):
                print(f"mutate: ERROR: mutation {m.name}: {detail}; update tools/mutate.py's MUTATIONS",
                      file=sys.stderr)
            elif status in ("no-compile", "error"):
                print(f"mutate: ERROR: mutation {m.name}: {status}\n{detail}", file=sys.stderr)
            else:
                log(f"mutate: {m.name}: {status} ({seconds:.1f} s){' by ' + caught if caught else ''}")
            results.append({"name": m.name, "file": m.file, "status": status, "seconds": seconds,
                            "caught_by": caught, "detail": detail})
    finally:
        if keep:
            log(f"mutate: scratch kept in {scratch}")
        else:
            shutil.rmtree(scratch, ignore_errors=True)
    return results


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--tests", nargs="+", default=list(DEFAULT_TESTS), metavar="TEST",
                    help="test files or node ids to run (default: %(default)s)")
    ap.add_argument("--only", action="append", metavar="NAME", help="run only this mutation (repeatable)")
    ap.add_argument("--list", action="store_true", help="list the mutations and whether each applies to glsl/")
    ap.add_argument("--fail-on-survivor", action="store_true", help="exit 1 when any mutation survives")
    ap.add_argument("--no-baseline", action="store_true", help="skip the unmutated run")
    ap.add_argument("--timeout", type=float, default=900.0, metavar="S", help="seconds per test run (default 900)")
    ap.add_argument("--keep", action="store_true", help="keep the scratch folder")
    args = ap.parse_args(argv)

    by_name = {m.name: m for m in MUTATIONS}
    unknown = [n for n in args.only or () if n not in by_name]
    if unknown:
        ap.error(f"unknown mutation {', '.join(unknown)}; --list shows them")
    chosen = [by_name[n] for n in args.only] if args.only else list(MUTATIONS)

    if args.list:
        bad = 0
        for m in chosen:
            found = locate(m, ROOT / "glsl")
            bad += found != "ok"
            print(f"{m.name:28} {m.file:24} {found:9} {m.why}")
        return 2 if bad else 0

    results = trial(chosen, args.tests, timeout=args.timeout, baseline=not args.no_baseline, keep=args.keep)
    print()
    print(_table([(r["name"], r["file"], r["status"], f"{r['seconds']:.1f}", r["caught_by"]) for r in results]))
    counts = {s: sum(r["status"] == s for r in results) for s in dict.fromkeys(r["status"] for r in results)}
    print("\n" + ", ".join(f"{n} {s}" for s, n in counts.items()))
    if any(r["status"] in STATUS_BAD for r in results):
        print("mutate: some mutations could not be tried (see above)", file=sys.stderr)
        return 2
    if args.fail_on_survivor and counts.get("survived"):
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
