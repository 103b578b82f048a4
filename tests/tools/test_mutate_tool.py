"""tools/mutate.py's mechanics on tiny targets (the trial itself is run by hand; see the tool):
every listed text still occurs once in glsl/, a mutation is compiled into a scratch spv/ that
the tests really load (VKVOL_SPV_DIR), the working tree is left alone, and the exit status says
what happened."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest
from tool_modules import load_tool

ROOT = Path(__file__).resolve().parents[2]
SLAB_TEST = "tests/rendering/test_pinned.py::test_slab_alpha_counts_the_samples_at_any_step[0.1-0.3]"


@pytest.fixture(scope="module")
def mutate():
    module = load_tool("mutate")
    try:
        yield module
    finally:
        sys.modules.pop(module.__name__, None)


def test_every_mutation_text_occurs_once_in_glsl(mutate):
    """Each mutation's original text occurs exactly once in its file of the current glsl/ (a
    refactor that moves one must update tools/mutate.py, or the trial would skip it)."""
    where = {m.name: mutate.locate(m, ROOT / "glsl") for m in mutate.MUTATIONS}
    assert where == {name: "ok" for name in where}
    assert len(set(where)) == len(mutate.MUTATIONS) >= 8


def test_kill_and_survive_through_the_scratch_spirv():
    """Two mutations against one slab test at step 0.3: pow(t, 1/step) is killed (the test reads
    the scratch SPIR-V: with the tree's it would pass), a blur mutation that slab cannot see
    survives, and --fail-on-survivor makes that exit 1. The mutated text never reaches the tree."""
    cmd = [sys.executable, str(ROOT / "tools" / "mutate.py"), "--no-baseline", "--fail-on-survivor",
           "--only", "opacity-pow-inverse", "--only", "env-blur-ignored", "--tests", SLAB_TEST]
    proc = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=300)
    out = proc.stdout + proc.stderr
    assert proc.returncode == 1, out
    assert "opacity-pow-inverse: killed" in out and SLAB_TEST in out, out
    assert "env-blur-ignored: survived" in out, out
    assert "1 killed, 1 survived" in out, out
    assert "pow(t, 1.0 / step)" not in (ROOT / "glsl" / "raycast.comp").read_text()


def test_missing_text_is_an_error(mutate, monkeypatch, capsys):
    """A mutation whose text is not in glsl/ is reported by name, loudly, and exits 2 without
    running any test; --list says the same."""
    ghost = mutate.Mutation("ghost", "raycast.comp", "this text is in no shader", "x", "a stale entry")
    monkeypatch.setattr(mutate, "MUTATIONS", (ghost,))
    rc = mutate.main(["--only", "ghost", "--no-baseline", "--tests", SLAB_TEST])
    out = capsys.readouterr()
    assert rc == 2
    assert "ERROR: mutation ghost" in out.err and "occurs nowhere" in out.err
    assert "ghost" in out.out and "missing" in out.out
    assert mutate.main(["--list"]) == 2
    assert "missing" in capsys.readouterr().out
