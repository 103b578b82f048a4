"""tools/*.py as modules for the tests that check them (the tools are scripts, not a package)."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

TOOLS = Path(__file__).resolve().parent.parent / "tools"


def load_tool(name: str):
    """``tools/<name>.py`` loaded as module ``vkvol_tools_<name>``. It is registered in
    ``sys.modules`` before it runs because dataclasses look their module up there; the caller
    may pop it afterwards."""
    spec = importlib.util.spec_from_file_location(f"vkvol_tools_{name}", TOOLS / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module
    try:
        spec.loader.exec_module(module)
    except BaseException:
        sys.modules.pop(spec.name, None)
        raise
    return module
