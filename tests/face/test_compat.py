"""The 0.1 module paths keep working for one release (vkvol/compat.py), each name resolving to the
very object at its new home with a DeprecationWarning, and CHANGELOG.md lists every moved name."""

from __future__ import annotations

import importlib
import re
import subprocess
import sys
from pathlib import Path

import pytest

import vkvol
from vkvol.compat import MOVED, OldModule

CHANGELOG = Path(__file__).resolve().parents[2] / "CHANGELOG.md"
ENTRIES = [(old, name, new) for old, table in MOVED.items() for new, names in table.items() for name in names]


def test_every_moved_name_is_in_the_changelog():
    rows = {}
    for line in CHANGELOG.read_text().splitlines():
        m = re.match(r"\| `([\w.]+)` \| (.+) \| `([\w.]+)` \|$", line)
        if m:
            for name in re.findall(r"`(\w+)`", m.group(2)):
                rows[(m.group(1), name)] = m.group(3)
    assert len(ENTRIES) > 400
    assert {(o, n): w for o, n, w in ENTRIES} == rows


@pytest.mark.parametrize("old", sorted(MOVED))
def test_old_paths_resolve_to_the_new_objects(old):
    """A 0.1 module that is no module now (``vkvol.renderer``) or a 0.1 module that is a package
    now (``vkvol.scene``) answers each moved name with the new home's object and a warning; a
    module that still exists (``vkvol.viewer.interactive``) lost the names, which live at their
    new homes (the changelog says where)."""
    module = importlib.import_module(old)
    aliased = isinstance(module, OldModule) or "__getattr__" in vars(module)
    for new, names in MOVED[old].items():
        home = importlib.import_module(new)
        for name in names:
            assert hasattr(home, name), (new, name)
            if aliased and name not in vars(module):
                with pytest.warns(DeprecationWarning, match=re.escape(f"{new}.{name}")):
                    assert getattr(module, name) is getattr(home, name)


def test_the_readme_paths_and_from_imports_work_in_a_fresh_process():
    """What README.md and 0.1 scripts wrote: attribute paths off ``vkvol`` and ``from`` imports."""
    code = ("import warnings; warnings.simplefilter('error', DeprecationWarning)\n"
            "import vkvol\n"
            "from vkvol.rendering.compositing import composite_segments\n"
            "from vkvol.frame.diagnostics import blank_reasons\n"
            "warnings.simplefilter('ignore', DeprecationWarning)\n"
            "assert vkvol.compositing.composite_segments is composite_segments\n"
            "assert vkvol.diagnostics.blank_reasons is blank_reasons\n"
            "from vkvol.renderer import Renderer, default_camera\n"
            "from vkvol.formats.nrrd import read\n"
            "from vkvol.scene import Camera\n"
            "from vkvol.bench import interleaved_ratios\n"
            "import vkvol.layout as layout\n"
            "assert Renderer is vkvol.Renderer and default_camera is vkvol.default_camera\n"
            "assert Camera is vkvol.Camera and layout.SPEC\n"
            "import sys; print('vulkan' in sys.modules)\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    assert out.stdout.split() == ["False"]


def test_an_unknown_old_name_is_an_attribute_error():
    with pytest.raises(AttributeError):
        vkvol.compositing.no_such_name
    with pytest.raises(ModuleNotFoundError):
        importlib.import_module("vkvol.no_such_module")
