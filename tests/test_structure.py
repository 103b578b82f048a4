"""House rules that a change can silently break, checked on the source of vkvol/:

- only vkvol/gpu/ talks to Vulkan, and importing vkvol does not load libvulkan;
- the wings of docs/architecture.md (one table, read here) import only downward, with no import
  circle among modules, counting imports inside functions;
- an import inside a function is there for an optional dependency and says which in a comment;
- no private name crosses a module (``from m import _x`` or ``obj._x`` of another module's object);
- the tree stays small: at most 8 modules at the top, none over 600 lines, no function over 80.

Every rule is a function of (package folder, wing table), so ``test_the_rules_catch_*`` can show
each one failing on a small package made for the purpose.
"""

from __future__ import annotations

import ast
import re
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
PKG = ROOT / "vkvol"
ARCHITECTURE = ROOT / "docs" / "architecture.md"

MAX_TOP_MODULES = 8          # besides __init__, __main__ and errors
MAX_MODULE_LINES = 600
MAX_FUNCTION_LINES = 80
# Packages vkvol needs (pyproject's dependencies) and the standard library are never optional:
# importing them inside a function hides nothing but a slower import.
REQUIRED = {"numpy", "OpenImageIO", "tqdm", "vulkan"} | set(sys.stdlib_module_names)


# --- reading the source -----------------------------------------------------------------------

def read_wings(text: str) -> dict[str, int]:
    """wing name -> floor, from the table between ``<!-- wings`` and ``<!-- /wings -->``."""
    block = text.split("<!-- wings", 1)[1].split("<!-- /wings -->", 1)[0]
    wings = {}
    for line in block.splitlines():
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        if len(cells) < 2 or not cells[0].isdigit():
            continue
        for name in re.findall(r"`([a-z_]+)`", cells[1]):
            wings[name] = int(cells[0])
    return wings


@dataclass(frozen=True)
class Import:
    source: str       # importing module
    target: str       # imported module (the longest dotted prefix that is a module of the package)
    line: int
    in_function: bool
    commented: bool   # a comment on the line or on one of the two lines above


def module_name(pkg: Path, path: Path) -> str:
    parts = list(path.relative_to(pkg.parent).with_suffix("").parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def modules(pkg: Path) -> dict[str, Path]:
    return {module_name(pkg, p): p for p in sorted(pkg.rglob("*.py"))}


def _resolve(module: str, is_package: bool, node: ast.ImportFrom) -> str:
    if node.level == 0:
        return node.module or ""
    parts = module.split(".")
    if not is_package:
        parts = parts[:-1]
    parts = parts[: len(parts) - (node.level - 1)]
    return ".".join(parts + ([node.module] if node.module else []))


def _walk(tree):
    """(node, inside a function) for every node."""
    stack = [(tree, False)]
    while stack:
        node, inside = stack.pop()
        yield node, inside
        deeper = inside or isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.Lambda))
        stack.extend((child, deeper) for child in ast.iter_child_nodes(node))


def imports(pkg: Path) -> tuple[list[Import], list[tuple[str, int, str]]]:
    """Every import of a package module (any depth), and every import of anything else made inside
    a function: (module, line, imported name)."""
    mods = modules(pkg)
    root = pkg.name
    inner, outer_in_functions = [], []
    for name, path in mods.items():
        text = path.read_text()
        lines = text.splitlines()
        tree = ast.parse(text, filename=str(path))
        for node, inside in _walk(tree):
            if isinstance(node, ast.Import):
                targets = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom):
                base = _resolve(name, path.name == "__init__.py", node)
                targets = [f"{base}.{a.name}" if f"{base}.{a.name}" in mods else base for a in node.names]
            else:
                continue
            around = lines[max(0, node.lineno - 3): node.end_lineno]
            commented = any("#" in line for line in around)
            for target in targets:
                if target.split(".")[0] != root:
                    if inside and (name, node.lineno, target, commented) not in outer_in_functions:
                        outer_in_functions.append((name, node.lineno, target, commented))
                    continue
                while target not in mods and "." in target:
                    target = target.rsplit(".", 1)[0]
                imp = Import(name, target, node.lineno, inside, commented)
                if target != name and imp not in inner:
                    inner.append(imp)
    return inner, outer_in_functions


def wing_of(module: str, wings: dict[str, int]) -> str | None:
    parts = module.split(".")
    if len(parts) == 1:
        return "face"
    if parts[1] == "__main__":
        return "cli"
    return parts[1] if parts[1] in wings else None


# --- the rules --------------------------------------------------------------------------------

def unplaced_modules(pkg: Path, wings: dict[str, int]) -> list[str]:
    return [m for m in modules(pkg) if wing_of(m, wings) is None]


def upward_imports(pkg: Path, wings: dict[str, int]) -> list[str]:
    """Imports from a wing to one on its own floor (another wing) or above."""
    bad = []
    for imp in imports(pkg)[0]:
        a, b = wing_of(imp.source, wings), wing_of(imp.target, wings)
        if a is None or b is None or a == b:
            continue
        if wings[b] >= wings[a]:
            bad.append(f"{imp.source}:{imp.line} ({a}, floor {wings[a]}) imports {imp.target} "
                       f"({b}, floor {wings[b]})")
    return bad


def import_circles(pkg: Path) -> list[list[str]]:
    """Strongly connected groups of two or more modules (Tarjan), counting every import."""
    graph: dict[str, set[str]] = {m: set() for m in modules(pkg)}
    for imp in imports(pkg)[0]:
        graph[imp.source].add(imp.target)
    index, low, stack, on, out, counter = {}, {}, [], set(), [], [0]

    def visit(v):
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on.add(v)
        for w in graph[v]:
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            group = []
            while True:
                w = stack.pop()
                on.discard(w)
                group.append(w)
                if w == v:
                    break
            if len(group) > 1:
                out.append(sorted(group))

    for v in graph:
        if v not in index:
            visit(v)
    return out


def hidden_imports(pkg: Path) -> list[str]:
    """Imports inside functions that are not there for an optional dependency named in a comment:
    any of a required package or the standard library, any without a comment."""
    inner, outer = imports(pkg)
    bad = [f"{i.source}:{i.line} imports {i.target} inside a function with no comment saying why"
           for i in inner if i.in_function and not i.commented]
    for module, line, target, commented in outer:
        top = target.split(".")[0]
        if top in REQUIRED or top == "__future__":
            bad.append(f"{module}:{line} imports {target} (required or standard) inside a function")
        elif not commented:
            bad.append(f"{module}:{line} imports {target} inside a function with no comment saying why")
    return bad


def _defined_private_names(tree) -> set[str]:
    names = set()
    for node in ast.walk(tree):
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)):
            names.add(node.name)
        elif isinstance(node, ast.Attribute) and isinstance(node.ctx, ast.Store):
            names.add(node.attr)
        elif isinstance(node, ast.Name) and isinstance(node.ctx, ast.Store):
            names.add(node.id)
        elif isinstance(node, ast.AnnAssign) and isinstance(node.target, ast.Name):
            names.add(node.target.id)
        elif isinstance(node, (ast.Import, ast.ImportFrom)):
            names |= {a.asname or a.name for a in node.names}
    return {n for n in names if n.startswith("_")}


NAMEDTUPLE_API = {"_replace", "_asdict", "_fields", "_make"}   # public despite the underscore


def _private(name: str) -> bool:
    return (name.startswith("_") and not (name.startswith("__") and name.endswith("__"))
            and name not in NAMEDTUPLE_API)


def private_crossings(pkg: Path, allowed: dict[str, str] | None = None) -> list[str]:
    """``from m import _x`` of a package module, and ``obj._x`` where no ``_x`` is defined in the
    module that reads it (so it belongs to another module's object). ``allowed`` maps
    "module:attr" to the reason a third-party private name must be read."""
    allowed = allowed or {}
    mods = modules(pkg)
    bad = []
    for name, path in mods.items():
        tree = ast.parse(path.read_text(), filename=str(path))
        own = _defined_private_names(tree)
        for node in ast.walk(tree):
            if isinstance(node, ast.ImportFrom):
                base = _resolve(name, path.name == "__init__.py", node)
                if base.split(".")[0] == pkg.name:
                    bad += [f"{name}:{node.lineno} imports {base}.{a.name}" for a in node.names
                            if _private(a.name) and f"{base}.{a.name}" not in mods]
            elif isinstance(node, ast.Attribute) and _private(node.attr) and node.attr not in own:
                if f"{name}:{node.attr}" not in allowed:
                    bad.append(f"{name}:{node.lineno} reads .{node.attr} of another module's object")
    return bad


def top_modules(pkg: Path) -> list[str]:
    return sorted(p.stem for p in pkg.glob("*.py") if p.stem not in ("__init__", "__main__", "errors"))


def long_modules(pkg: Path) -> list[str]:
    return [f"{m}: {len(p.read_text().splitlines())} lines" for m, p in modules(pkg).items()
            if len(p.read_text().splitlines()) > MAX_MODULE_LINES]


def long_functions(pkg: Path) -> list[str]:
    bad = []
    for m, p in modules(pkg).items():
        for node in ast.walk(ast.parse(p.read_text())):
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                n = node.end_lineno - node.lineno + 1
                if n > MAX_FUNCTION_LINES:
                    bad.append(f"{m}.{node.name} (line {node.lineno}): {n} lines")
    return bad


# Third-party private names vkvol must read, each with its reason. Keep this short.
THIRD_PARTY_PRIVATE = {
    "vkvol.viewer.interactive:_process_events":
        "rendercanvas has no public call that flushes queued events of an offscreen canvas",
    "vkvol.viewer.interactive:_repr_mimebundle_": "IPython's display protocol (a public protocol name)",
}


# --- the house ---------------------------------------------------------------------------------

@pytest.fixture(scope="module")
def wings():
    return read_wings(ARCHITECTURE.read_text())


def test_every_module_belongs_to_a_wing(wings):
    assert {"gpu", "rendering", "cli", "face"} <= set(wings)
    assert unplaced_modules(PKG, wings) == []


def test_wings_import_only_downward(wings):
    assert upward_imports(PKG, wings) == []


def test_no_import_circle():
    assert import_circles(PKG) == []


def test_imports_inside_functions_are_for_optional_dependencies():
    assert hidden_imports(PKG) == []


def test_no_private_name_crosses_a_module():
    assert private_crossings(PKG, THIRD_PARTY_PRIVATE) == []


def test_the_tree_stays_small():
    assert len(top_modules(PKG)) <= MAX_TOP_MODULES, top_modules(PKG)
    assert long_modules(PKG) == []
    assert long_functions(PKG) == []


def test_tests_mirror_the_wings(wings):
    """tests/<wing>/ per wing (plus tests/tools/ for the scripts); no test file loose at the top
    but this one."""
    folders = {p.name for p in (ROOT / "tests").iterdir() if p.is_dir() and not p.name.startswith((".", "_"))}
    assert folders - {"tools"} <= set(wings), folders - set(wings)
    loose = sorted(p.name for p in (ROOT / "tests").glob("test_*.py"))
    assert loose == ["test_structure.py"]


def _imports_of(path: Path) -> set[str]:
    tree = ast.parse(path.read_text(), filename=str(path))
    out = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out |= {a.name.split(".")[0] for a in node.names}
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            out.add(node.module.split(".")[0])
    return out


def test_only_gpu_package_imports_vulkan():
    """Every module outside vkvol/gpu/ is free of ``import vulkan`` (at any depth in the file)."""
    offenders = [str(p.relative_to(PKG)) for p in PKG.rglob("*.py")
                 if "gpu" not in p.relative_to(PKG).parts and "vulkan" in _imports_of(p)]
    assert offenders == []
    assert any("vulkan" in _imports_of(p) for p in (PKG / "gpu").glob("*.py"))


def test_importing_vkvol_does_not_load_vulkan():
    """``import vkvol`` (and building volumes, phantoms, TFs) leaves the vulkan binding unloaded."""
    code = ("import sys, vkvol; vkvol.phantom('sphere', 8); vkvol.TransferFunction.preset('default'); "
            "print('vulkan' in sys.modules, 'vkvol.gpu' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.split() == ["False", "False"]


# --- the rules catch what they are for ---------------------------------------------------------

TABLE = """<!-- wings -->
| floor | wing | holds |
| --- | --- | --- |
| 0 | `errors` | |
| 1 | `low` | |
| 2 | `high` | |
<!-- /wings -->"""


def _package(tmp_path: Path, files: dict[str, str]) -> Path:
    pkg = tmp_path / "pkg"
    for rel, text in {"__init__.py": "", "errors.py": "", "low/__init__.py": "", "high/__init__.py": "",
                      **files}.items():
        (pkg / rel).parent.mkdir(parents=True, exist_ok=True)
        (pkg / rel).write_text(text)
    return pkg


def test_the_rules_catch_an_upward_import(tmp_path):
    wings = read_wings(TABLE)
    pkg = _package(tmp_path, {"low/a.py": "def f():\n    from ..high import b\n", "high/b.py": "from ..low import a\n"})
    up = upward_imports(pkg, wings)
    assert len(up) == 1 and "pkg.low.a" in up[0] and "pkg.high.b" in up[0]
    assert import_circles(pkg) == [["pkg.high.b", "pkg.low.a"]]
    assert any("pkg.low.a" in h for h in hidden_imports(pkg))          # hidden in a function, uncommented
    ok = _package(tmp_path / "ok", {"low/a.py": "X = 1\n", "high/b.py": "from ..low import a\n"})
    assert upward_imports(ok, wings) == [] and import_circles(ok) == [] and hidden_imports(ok) == []


def test_the_rules_catch_a_circle_inside_a_wing_and_the_face(tmp_path):
    wings = read_wings(TABLE)
    pkg = _package(tmp_path, {"low/a.py": "from . import c\n", "low/c.py": "from . import a\n",
                              "high/b.py": "import pkg\n", "high/d.py": "from pkg.high import b\n"})
    assert import_circles(pkg) == [["pkg.low.a", "pkg.low.c"]]
    assert any("imports pkg " in u or u.endswith("imports pkg (face, floor 3)") for u in
               upward_imports(pkg, {**wings, "face": 3}))


def test_the_rules_catch_private_names_and_size(tmp_path):
    pkg = _package(tmp_path, {
        "low/a.py": "_hidden = 1\n\nclass A:\n    def __init__(self):\n        self._own = 2\n",
        "high/b.py": ("from ..low.a import _hidden\nfrom ..low.a import A\n\n"
                      "def f(a: A):\n    return a._own + A()._own\n" + "\n".join(f"# {i}" for i in range(700))),
        "high/c.py": "def g():\n" + "    x = 1\n" * 90, "high/d.py": "import json\n\ndef h():\n    import json\n"})
    crossings = private_crossings(pkg)
    assert any("_hidden" in c for c in crossings) and sum("._own" in c for c in crossings) == 2
    assert long_modules(pkg) == ["pkg.high.b: 705 lines"]
    assert long_functions(pkg) == ["pkg.high.c.g (line 1): 91 lines"]
    assert any("json" in h for h in hidden_imports(pkg))
