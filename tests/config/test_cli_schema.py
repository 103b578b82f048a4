"""The render settings' schema (vkvol.config.schema) and the command line generated from it.

Contracts: every render flag comes from one schema record, with the argparse destination, default
and scene key that record names, and no private argparse API anywhere in vkvol/; vector flags take
a negative first number; an out-of-range value gets one line naming the flag and its range (exit
2, no warning, no traceback, no file); errors point at the right ``--help``; scene files are
checked against the same ranges."""

from __future__ import annotations

import ast
import json
import subprocess
import sys
from pathlib import Path

import pytest

from vkvol.cli import main as cli, commands
from vkvol.config import parser, schema, scenefile
from vkvol.errors import VkvolError

PKG = Path(__file__).resolve().parents[2] / "vkvol"
TINY = ["phantom:sphere:8", "--size", "8x8", "--no-jitter"]


def run(*args, cwd=None):
    return subprocess.run([sys.executable, "-m", "vkvol", *map(str, args)], capture_output=True, text=True,
                          cwd=cwd, timeout=300)


def one_error_line(returncode, stderr) -> str:
    assert returncode == 2, (returncode, stderr)
    lines = [line for line in stderr.splitlines() if line.strip()]
    assert len(lines) == 1, stderr
    assert "Traceback" not in stderr and "Warning" not in stderr, stderr
    return lines[0]


def parsed(monkeypatch, argv) -> dict:
    """The render settings ``cli.main(argv)`` hands the render command (nothing is rendered)."""
    seen = {}

    def capture(args, fields, given):
        seen.update(vars(args))
        return 0

    monkeypatch.setattr(commands, "render_command", capture)
    assert cli.main(argv) == 0
    return seen


# -- the schema is the one declaration ------------------------------------------------------------

def test_render_destinations_and_defaults_are_the_schema():
    """``vkvol render`` parses into exactly the schema's fields (plus the command and --debug),
    each defaulting to the schema's default; the scene keys are the fields marked scene, the
    volume first and the image size and background last."""
    args = vars(parser.build_parser().parse_args(["render"]))
    assert set(args) == {f.name for f in schema.RENDER_FIELDS} | {"command", "debug"}
    for field in schema.RENDER_FIELDS:
        assert args[field.name] == field.default, field.name
    keys = list(schema.scene_fields())
    assert keys[0] == "volume" and keys[-2:] == ["size", "background"]
    assert set(keys) == {f.name for f in schema.RENDER_FIELDS if f.scene}
    assert set(parser.NOT_SCENE) == {f.name for f in schema.RENDER_FIELDS if not f.scene} | {"debug"}


def test_no_private_argparse_api_in_vkvol():
    """No module reads argparse internals (``_actions``, ``_SubParsersAction``,
    ``_option_string_actions`` ...): every ``argparse.X`` and ``parser._X`` attribute used is public;
    vkvol.config.schema imports neither argparse nor the CLI."""
    offenders = []
    for path in PKG.rglob("*.py"):
        for node in ast.walk(ast.parse(path.read_text(), filename=str(path))):
            if isinstance(node, ast.Attribute) and node.attr.startswith("_") and not node.attr.startswith("__"):
                if node.attr in ("_actions", "_option_string_actions", "_subparsers", "_defaults",
                                 "_mutually_exclusive_groups", "_action_groups", "_registries"):
                    offenders.append(f"{path.name}:{node.lineno} .{node.attr}")
                if isinstance(node.value, ast.Name) and node.value.id == "argparse":
                    offenders.append(f"{path.name}:{node.lineno} argparse.{node.attr}")
    assert offenders == []
    tree = ast.parse((PKG / "config" / "schema.py").read_text())
    imported = {a.name for n in ast.walk(tree) if isinstance(n, ast.Import) for a in n.names}
    imported |= {n.module or "" for n in ast.walk(tree) if isinstance(n, ast.ImportFrom)}
    assert not {"argparse", "cli", "vkvol.cli"} & imported


def test_given_options_are_the_flags_on_the_command_line():
    """given_options: the destinations the command line sets, a default-valued flag included."""
    given = parser.given_options(["render", "x.npy", "--fov", "30", "--one-sided", "--light", "headlight"])
    assert {"volume", "fov", "two_sided", "light"} <= given
    assert not {"azimuth", "step", "size", "tf"} & given


# -- issue 12, item 7: a negative first number --------------------------------------------------------

VECTORS = [f for f in schema.RENDER_FIELDS if f.kind == "numbers"]


@pytest.mark.parametrize("field", VECTORS, ids=lambda f: f.flag)
@pytest.mark.parametrize("spelling", ["space", "equals"])
def test_every_vector_flag_takes_a_negative_first_number(monkeypatch, capsys, field, spelling):
    """``--camera-pos -3,-6,-9`` (and ``--camera-pos=-3,-6,-9``) parse to the numbers, for every
    vector flag of the schema; one that takes positive numbers only (``--spacing``, ``--size``)
    says so in one line instead of argparse's "expected one argument"."""
    values = [-3 * (k + 1) for k in range(field.count)]
    text = field.sep.join(map(str, values))
    argv = ["render", *([f"{field.flag}={text}"] if spelling == "equals" else [field.flag, text])]
    if field.range is None:
        want = tuple(float(v) if field.element is float else v for v in values)
        assert parsed(monkeypatch, argv)[field.name] == want
        return
    with pytest.raises(SystemExit) as exc:
        cli.main(argv)
    line = one_error_line(exc.value.code, capsys.readouterr().err)
    assert field.flag in line and field.range.describe() in line and "expected" not in line, line


def test_negative_values_of_scalars_abbreviations_and_repeatable_iso(monkeypatch):
    """Negative scientific notation for a scalar, an abbreviated flag (argparse's unique prefix),
    ``--iso -500:1,0,0`` and ``--range -1000,400`` after other flags all parse."""
    got = parsed(monkeypatch, ["render", "x.npy", "--azimuth", "-1e1", "--camera-p", "-127,500,400",
                               "--iso", "-500:1,0,0", "--iso", "-2.5", "--range", "-1000,400",
                               "--elevation", "-.5"])
    assert got["azimuth"] == -10.0 and got["camera_pos"] == (-127.0, 500.0, 400.0)
    assert got["iso"] == ["-500:1,0,0", "-2.5"] and got["range"] == (-1000.0, 400.0)
    assert got["elevation"] == -0.5 and got["volume"] == "x.npy"


def test_a_missing_value_is_still_reported(capsys):
    """``--camera-pos --fov 30``: the next flag is not swallowed as the value."""
    with pytest.raises(SystemExit) as exc:
        cli.main(["render", "--camera-pos", "--fov", "30"])
    assert exc.value.code == 2
    assert "--camera-pos" in capsys.readouterr().err


def test_negative_camera_position_renders(tmp_path):
    """A render from ``--camera-pos -40,-30,20`` (world coordinates below zero) writes its image."""
    out = tmp_path / "o.png"
    proc = run("render", *TINY, "--camera-pos", "-40,-30,20", "--camera-target", "-0.5,0,0", "-o", out)
    assert proc.returncode == 0, proc.stderr
    assert out.is_file()


# -- issue 12, item 8: out of range is one line naming the flag and its range ---------------------------

@pytest.mark.parametrize("args, words", [
    (["--fov", "0"], ["--fov", "> 0", "< 180"]),
    (["--size", "-5x10"], ["--size", "from 1 to 16384", "-5x10"]),
    (["--env-intensity", "-1"], ["--env-intensity", ">= 0"]),
    (["--env-blur", "5"], ["--env-blur", "from 0 to 1"]),
])
def test_out_of_range_values_are_one_line_naming_flag_and_range(tmp_path, args, words):
    """Each: exit 2, one line on stderr naming the flag and its allowed range, no numpy warning
    and no traceback, nothing written."""
    proc = run("render", "phantom:sphere:8", *args, "-o", tmp_path / "o.png")
    line = one_error_line(proc.returncode, proc.stderr)
    for w in words:
        assert w in line, line
    assert list(tmp_path.iterdir()) == []


RANGED = [f for f in schema.RENDER_FIELDS if f.range is not None and f.flags]


def _outside(field) -> str:
    r = field.range
    v = r.lo - 1 if r.lo is not None else r.hi + 1
    v = int(v) if field.element is int or field.kind == "int" else v
    if field.kind == "numbers":
        return field.sep.join([str(v)] * field.count)
    return str(v)


@pytest.mark.parametrize("field", RANGED, ids=lambda f: f.flag)
def test_every_ranged_flag_rejects_a_value_outside_its_range(capsys, field):
    """For every flag with a range in the schema, a value just outside it is one line that names
    the flag and the range in the schema's words, exit 2; NaN and inf are refused by every float."""
    for text in [_outside(field)] + (["nan", "inf"] if field.kind == "float" else []):
        with pytest.raises(SystemExit) as exc:
            cli.main(["render", f"{field.flag}={text}"])
        line = one_error_line(exc.value.code, capsys.readouterr().err)
        assert field.flag in line and field.range.describe() in line, line


# -- issue 12, items 10 and 11 ----------------------------------------------------------------------

def test_no_jitter_help_says_samples_sit_mid_segment(capsys):
    """--no-jitter's help states the convention the shader implements: j = 0.5, the middle of each
    step segment; not "exactly at the volume"."""
    with pytest.raises(SystemExit):
        cli.main(["render", "--help"])
    text = " ".join(capsys.readouterr().out.split())
    start = text.index("--no-jitter ")
    help_text = text[start:start + 200]
    assert "j = 0.5" in help_text and "middle" in help_text
    assert "exactly at the volume" not in text


@pytest.mark.parametrize("argv, see", [
    (["--bogus"], "(see vkvol --help)"),
    (["render", "--bogus"], "(see vkvol render --help)"),
    (["info", "a", "b"], "(see vkvol info --help)"),
])
def test_argument_errors_point_at_the_right_help(capsys, argv, see):
    """An argument error ends with the command's own --help, the program name once."""
    with pytest.raises(SystemExit) as exc:
        cli.main(argv)
    line = one_error_line(exc.value.code, capsys.readouterr().err)
    assert line.endswith(see) and "vkvol vkvol" not in line, line


@pytest.mark.parametrize("argv", [["render", "--tf", "a\x0bb\nc"], ["render", "--mode", "x\u2028y"],
                                  ["render", "--bogus\x1dflag"]])
def test_an_error_quoting_a_line_break_stays_one_line(capsys, tmp_path, argv):
    """A message that quotes the user's text escapes its line breaks and other unprintable
    characters (``\\x0b``, ``\\n``, ``\\u2028``): still one line."""
    try:
        code = cli.main([*argv, *TINY[1:], "-o", str(tmp_path / "o.png")])
    except SystemExit as exc:
        code = exc.code
    line = one_error_line(code, capsys.readouterr().err)
    assert "\\x0b" in line or "\\u2028" in line or "\\x1d" in line, line
    assert list(tmp_path.iterdir()) == []


def test_info_takes_an_optional_volume_file():
    """``vkvol info FILE`` parses FILE into ``volume_file``; plain ``vkvol info`` leaves it None."""
    assert parser.build_parser().parse_args(["info", "scan.nrrd"]).volume_file == "scan.nrrd"
    assert parser.build_parser().parse_args(["info"]).volume_file is None


# -- scene files by the same schema ---------------------------------------------------------------

def test_scene_values_are_checked_against_the_schema_ranges(tmp_path):
    """A scene file's value outside a field's range is one error naming the file, the key and the
    range; a JSON integer too large for a float, too."""
    fields = schema.scene_fields()
    for text, words in [('fov = 0\n', ["fov", "> 0"]), ('size = [8, -1]\n', ["size", "from 1 to 16384"]),
                        ('env_blur = 5.0\n', ["env_blur", "from 0 to 1"]),
                        ('step = nan\n', ["step", "finite"])]:
        (tmp_path / "s.toml").write_text(text)
        with pytest.raises(VkvolError) as exc:
            scenefile.load(tmp_path / "s.toml", fields)
        assert "s.toml" in str(exc.value) and all(w in str(exc.value) for w in words), str(exc.value)
    (tmp_path / "s.json").write_text('{"zoom": 1%s}' % ("0" * 400))
    with pytest.raises(VkvolError, match="zoom"):
        scenefile.load(tmp_path / "s.json", fields)


def test_a_scene_written_by_the_previous_version_loads(tmp_path):
    """A scene as vkvol 0.x wrote it (every key, defaults included, lists for vectors) loads to the
    values the flags would give."""
    old = {"volume": "phantom:sphere:16", "spacing": None, "origin": None, "shape": None, "dtype": None,
           "endian": "little", "frame": 0, "mode": "dvr", "tf": "hot", "opacity": "0:0,1:1", "range": [0.0, 1.0],
           "auto": False, "step": 0.5, "iso": ["0.5"], "ert": 0.99, "seed": 3, "no_jitter": True,
           "azimuth": -33.0, "camera_pos": None, "up": [0.0, 0.0, 1.0], "fov": 30.0, "gradient": "central4",
           "gradient_step": 1.0, "gradient_threshold": 0.001, "gradient_of": "value", "ka": 0.1, "kd": 0.7,
           "ks": 0.5, "shininess": 12.0, "specular": "blinn", "light": ["headlight:0.5"], "fill": False,
           "two_sided": False, "env": "white", "env_intensity": 0.4, "env_rotate": 0.0,
           "env_up": [0.0, 0.0, 1.0], "env_blur": 0.0, "env_background": False, "env_emission": False,
           "env_size": 8, "precision": "auto", "size": [20, 16], "background": [0.1, 0.2, 0.3]}
    (tmp_path / "old.json").write_text(json.dumps(old))
    got = scenefile.load(tmp_path / "old.json", schema.scene_fields())
    assert got["size"] == (20, 16) and got["range"] == (0.0, 1.0) and got["azimuth"] == -33.0
    assert got["two_sided"] is False and got["light"] == ["headlight:0.5"] and "spacing" not in got


def test_path_tracing_flags_have_their_own_help_group():
    """--spp, --bounces, --albedo and --env-sampling belong to --mode pathtrace, not to the
    shadows (issue 25): ``vkvol render --help`` lists them under "path tracing"."""
    from vkvol.config.parser import build_parser
    sub = next(a for a in build_parser()._actions if a.dest == "command").choices["render"]
    groups = {g.title: {o for a in g._group_actions for o in a.option_strings} for g in sub._action_groups}
    assert {"--spp", "--bounces", "--albedo", "--env-sampling"} <= groups["path tracing"]
    assert not {"--spp", "--bounces", "--albedo", "--env-sampling"} & groups["shadows"]
