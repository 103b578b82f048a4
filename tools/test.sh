#!/usr/bin/env bash
# Set up (idempotent), check that spv/ matches glsl/, and run the test suite with the Vulkan
# validation layer on. Extra arguments go to pytest.
set -euo pipefail
cd "$(dirname "$0")/.."
bash tools/setup.sh
.venv/bin/python tools/compile_shaders.py --check
export VKVOL_VALIDATION=1
exec .venv/bin/python -m pytest "$@"
