"""House rules that a change can silently break: only vkvol/gpu/ talks to Vulkan, and importing
vkvol does not load libvulkan."""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

PKG = Path(__file__).resolve().parent.parent / "vkvol"


def _imports(path: Path) -> set[str]:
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
                 if "gpu" not in p.relative_to(PKG).parts and "vulkan" in _imports(p)]
    assert offenders == []
    assert any("vulkan" in _imports(p) for p in (PKG / "gpu").glob("*.py"))


def test_importing_vkvol_does_not_load_vulkan():
    """``import vkvol`` (and building volumes, phantoms, TFs) leaves the vulkan binding unloaded."""
    code = ("import sys, vkvol; vkvol.phantom('sphere', 8); vkvol.TransferFunction.preset('default'); "
            "print('vulkan' in sys.modules, 'vkvol.gpu' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.split() == ["False", "False"]
