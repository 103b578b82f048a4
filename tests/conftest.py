"""Shared fixtures: one validated renderer per test session, and helpers for GPU tests.

Every GPU test runs with the Khronos validation layer (VKVOL_VALIDATION=1 is set by
tools/test.sh; the fixture turns it on regardless) and fails on any validation error: the
renderer raises DeviceError on the first one.
"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

import pytest

os.environ.setdefault("VKVOL_VALIDATION", "1")
# Tests must not write into the user's cache folder: the pipeline cache goes to a temporary one.
os.environ.setdefault("VKVOL_PIPELINE_CACHE", tempfile.mkdtemp(prefix="vkvol-test-cache-"))

SHARED_DATA = Path(__file__).resolve().parent.parent.parent / "shared" / "data"


@pytest.fixture(scope="session")
def renderer():
    import vkvol
    r = vkvol.Renderer(validation=True)
    yield r
    messages = list(r.ctx.messages)
    r.close()  # raises DeviceError if destroying the device reported leaks
    assert not [m for level, m in messages if level == "error"]


@pytest.fixture
def shared_data() -> Path:
    if not SHARED_DATA.is_dir():
        pytest.skip(f"shared data folder {SHARED_DATA} is absent")
    return SHARED_DATA
