"""Property-based fuzz of ``vkvol render``: the command line and scene files built from the
schema's own fields with hostile values (negatives, NaN, inf, huge, empty, junk text).

Contract, for every run of ``vkvol.cli.main`` in-process on an 8^3 sphere at 8x8: the exit status
is 0 or 2, stderr holds at most one line and never a traceback; a run that fails leaves no file
at all, one that succeeds exactly the image asked for, and never a temporary file. Kept small
(60 examples each, no deadline) so that the default suite stays quick.
"""

from __future__ import annotations

import contextlib
import io
import json
import os
import tempfile
from pathlib import Path

import pytest

pytest.importorskip("hypothesis")
from hypothesis import HealthCheck, given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

from vkvol.cli import main as cli
from vkvol.config import schema, scenefile  # noqa: E402

FUZZ = settings(max_examples=60, deadline=None, database=None,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much])
BASE = ["render", "phantom:sphere:8", "--size", "8x8"]
# Fixed by the harness (what to render, where to write), or a cost rather than a behaviour to
# fuzz: a large turntable or cube face is slow, not wrong; --progress draws a bar on stderr.
FIXED = {"volume", "output", "size", "scene", "save_scene", "progress", "validate", "turntable", "env_size"}
FIELDS = [f for f in schema.RENDER_FIELDS if f.name not in FIXED and f.flags]

JUNK = st.sampled_from(["", " ", "-", "--", "nan", "-nan", "inf", "-inf", "1e309", "-1e309", "0", "-0",
                        "1e-300", "x", ",", ":", "1,2", "-1,2,3", "1x1", "0:0,1:1", "headlight", "é", "%d",
                        "a\x0bb", "a\nb", "\x00", "\u2028"])
ANY_FLOAT = st.floats(allow_nan=True, allow_infinity=True)
HOSTILE_NUMBER = st.one_of(ANY_FLOAT.map(repr),
                           st.integers(-10**30, 10**30).map(str), JUNK)
# Plausible values twice over, so that about half the runs get past the flags to a render.
PLAIN_NUMBER = st.one_of(st.floats(-4, 4).map(lambda v: f"{v:.3g}"), st.floats(0.05, 1).map(lambda v: f"{v:.3g}"),
                         st.integers(-3, 40).map(str))
NUMBER = st.one_of(PLAIN_NUMBER, PLAIN_NUMBER, HOSTILE_NUMBER)
SPEC_TEXT = st.text(alphabet="0123456789.,:-+eE=abcdhilnoprtx", max_size=24)
SPECS = {  # plausible text of the flags whose value is a small language of its own
    "light": ["headlight", "headlight:0.5", "directional:1,0,0:0.8", "directional:0,0,0",
              "point:-1,2,3:2:att=1,0,0", "point:1,1,1:camera"],
    "iso": ["0.5", "-1:1,0,0,1", "0.3,0.6", "0.5:1,1,1,2", "99999"],
    "opacity": ["0:0,1:1", "0:0,0.3:0,0.5:0.8,1:1", "1:1,0:0", "0:0"],
    "gradient_opacity": ["0:0,0.05:1", "0:1", "-1:0,1:1"],
    "tf2d_box": ["0,1,0.05,10:1,0.9,0.8,0.3", "0,1,0,1:1,1,1,1", "1,0,0,1:1,1,1,1"],
    "tf": ["hot", "grayscale", "ct-bone", "nosuch.json"],
    "env": ["white", "sky", "nosuch"],
    "cmap": ["viridis", "nosuch"],
    "aov": ["normal", "depth,alpha", "bogus"],
    "dtype": ["uint16", "float32", "int128"],
    "tf2d": ["nosuch.png"],
}


def _text_for(field: schema.Field):
    """Flag text for ``field``: mostly plausible, often hostile."""
    if field.kind in ("int", "float"):
        return NUMBER
    if field.kind == "numbers":
        n = st.sampled_from([field.count, field.count, field.count, field.count - 1, field.count + 1])
        vector = n.flatmap(lambda k: st.lists(NUMBER, min_size=k, max_size=k)).map(field.sep.join)
        return st.one_of(vector, vector, JUNK)
    if field.choices:
        return st.one_of(st.sampled_from(field.choices), JUNK)
    if field.name in SPECS:
        return st.one_of(st.sampled_from(SPECS[field.name]), st.sampled_from(SPECS[field.name]), SPEC_TEXT, JUNK)
    return st.one_of(SPEC_TEXT, JUNK)


@st.composite
def command_lines(draw):
    fields = draw(st.lists(st.sampled_from(FIELDS), max_size=4, unique_by=lambda f: f.name))
    argv = []
    for field in fields:
        if field.kind == "bool":
            argv.append(draw(st.sampled_from([f for f in (*field.flags, field.off_flag) if f])))
            continue
        text = draw(_text_for(field))
        argv += [f"{field.flag}={text}"] if draw(st.booleans()) else [field.flag, text]
    return argv


def _run(argv, folder: Path):
    """``cli.main(argv)`` in ``folder``: (exit status, stdout, stderr)."""
    out, err = io.StringIO(), io.StringIO()
    with contextlib.chdir(folder), contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        try:
            code = cli.main(argv)
        except SystemExit as exc:  # argparse: 2 for a bad command line, 0 for --help
            code = exc.code
    return code, out.getvalue(), err.getvalue()


def _check(code, stdout, stderr, folder: Path, inputs=()):
    assert code in (0, 2), (code, stderr)
    assert "Traceback" not in stderr, stderr
    assert len([line for line in stderr.splitlines() if line.strip()]) <= 1, stderr
    left = sorted(p.name for p in folder.iterdir() if p.name not in inputs)
    if code == 0 and "usage:" not in stdout:  # a value such as -h asks for the help
        assert left == ["o.png"], left
    else:
        assert left == [], left


@FUZZ
@given(command_lines())
def test_fuzzed_command_lines_exit_0_or_2_with_one_line(extra):
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        code, out, err = _run([*BASE, *extra, "-o", str(folder / "o.png")], folder)
        _check(code, out, err, folder)


TOML_SCALAR = st.one_of(st.booleans(), st.integers(-2**63, 2**63 - 1), ANY_FLOAT, st.text(max_size=12), JUNK)
TOML_VALUE = st.one_of(TOML_SCALAR, st.lists(TOML_SCALAR, max_size=4))
SCENE_FIELDS = [f for f in schema.scene_fields().values() if f.name not in FIXED]


def _scene_value(field: schema.Field):
    """A scene file's value for ``field``: plausible (a native of the right shape, or the flag's
    text) twice as often as any TOML value at all."""
    plausible = _text_for(field)
    if field.kind == "numbers":
        number = st.one_of(st.integers(-10, 40), st.floats(-4, 4), ANY_FLOAT)
        plausible = st.one_of(plausible, st.lists(number, min_size=field.count, max_size=field.count))
    elif field.kind in ("int", "float"):
        plausible = st.one_of(st.integers(-3, 40), st.floats(-4, 4), ANY_FLOAT)
    elif field.kind == "bool":
        plausible = st.booleans()
    return st.one_of(plausible, plausible, TOML_VALUE)


@st.composite
def scenes(draw):
    fields = draw(st.lists(st.sampled_from(SCENE_FIELDS), max_size=4, unique_by=lambda f: f.name))
    table = {f.name: draw(_scene_value(f)) for f in fields}
    if draw(st.booleans()):
        table[draw(st.sampled_from(["azimut", "camera-pos", "Size", ""]))] = 1  # unknown keys
    return table, draw(st.sampled_from([".toml", ".json"]))


@FUZZ
@given(scenes())
def test_fuzzed_scene_files_exit_0_or_2_with_one_line(scene):
    table, ext = scene
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        path = folder / f"s{ext}"
        text = scenefile.to_toml(table) if ext == ".toml" else json.dumps(table)  # JSON: NaN as NaN
        path.write_text(text, encoding="utf-8")
        code, out, err = _run([*BASE, "--scene", str(path), "-o", str(folder / "o.png")], folder)
        _check(code, out, err, folder, inputs={path.name})
        assert path.read_text(encoding="utf-8") == text
        assert os.listdir(folder)  # the scene is still there
