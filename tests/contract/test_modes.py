"""The mode tables of vkvol/contract/modes.py are the one source of every fact about a mode: the CLI's
choices, the bench's expected fetch counts, the renderer's checks and the GLSL predicates all
come from them, and this file proves each derivation."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from vkvol.bench import harness as bench
from vkvol.contract import layout, modes
from vkvol.config.parser import build_parser

ROOT = Path(__file__).resolve().parents[2]

# The fetch counts of each estimator's formula, written out from the formulas themselves
# (README table): the sample's own fetch plus the taps. Directional: per light, one tap along
# l and one along the Blinn half vector (two each for the central form).
FORMULA_FETCHES = {"none": None, "central": 1 + 6, "forward": 1 + 3, "backward": 1 + 3, "central4": 1 + 12,
                   "precomputed": 1, "precomputed16": 1, "directional-forward": 1 + 2,
                   "directional-backward": 1 + 2, "directional-central": 1 + 4, "trilinear": 1 + 8, "encoded": 1 + 1}


def test_table_holds_every_shader_enum_once():
    assert sorted(int(g.enum) for g in modes.GRADIENTS.values()) == sorted(int(m) for m in layout.GradientMode)
    assert sorted(int(m.enum) for m in modes.RENDER_MODES.values()) == sorted(int(m) for m in layout.RenderMode)
    for name, g in modes.GRADIENTS.items():
        assert g.enum.name.lower().replace("_", "-") == name


def test_cli_gradient_and_mode_choices_are_the_tables():
    """Every table name is accepted by --gradient / --mode and a name outside it is refused."""
    parser = build_parser()
    for name in modes.GRADIENTS:
        assert parser.parse_args(["render", "--gradient", name]).gradient == name
    for name in modes.RENDER_MODES:
        assert parser.parse_args(["render", "--mode", name]).mode == name
    with pytest.raises(SystemExit):
        parser.parse_args(["render", "--gradient", "sobel"])


def test_bench_expected_fetches_come_from_the_table():
    for name, g in modes.GRADIENTS.items():
        assert bench.theoretical_fetches(name) == g.fetches_per_shaded_sample(1) == FORMULA_FETCHES[name]
    assert bench.theoretical_fetches("directional-central", n_lights=3) == 1 + 4 * 3


def _macro(text: str, name: str):
    body = re.search(rf"#define {name}\(m\) \((.*)\)\n", text).group(1)
    return lambda m: eval(body.replace("||", " or ").replace("(m)", str(int(m))))  # noqa: S307


def test_glsl_predicates_are_generated_from_the_table():
    """glsl/include/modes.glsl is what modes.py generates, and its predicates hold exactly for
    the table's directional / precomputed / compositing modes."""
    text = (ROOT / "glsl" / "include" / "modes.glsl").read_text()
    assert text == modes.glsl_header()
    directional, precomputed = _macro(text, "GRADIENT_IS_DIRECTIONAL"), _macro(text, "GRADIENT_IS_PRECOMPUTED")
    for g in modes.GRADIENTS.values():
        assert directional(g.enum) == g.directional
        assert precomputed(g.enum) == (g.precomputed_format is not None and not g.encoded)
    composites = _macro(text, "RENDER_COMPOSITES")
    for m in modes.RENDER_MODES.values():
        assert composites(m.enum) == m.composites
    shaders = "".join(p.read_text() for p in (ROOT / "glsl").rglob("*.glsl") if p.name != "layout.glsl")
    shaders += "".join(p.read_text() for p in (ROOT / "glsl").glob("*.comp"))
    assert not re.search(r"GRADIENT_MODE\s*[<>]=?\s*GRADIENT_", shaders), "a shader relies on the enum's order"


def test_readme_gradient_table_lists_the_table_in_order():
    rows = re.findall(r"^\| `([a-z0-9-]+)` \|", (ROOT / "README.md").read_text(), flags=re.M)
    assert rows == list(modes.GRADIENTS)
