#!/usr/bin/env bash
# All set-up for vkvol on Debian 12, idempotent: the Debian packages it needs (when missing),
# a virtualenv in .venv/ and vkvol installed into it (editable, with the test and scale extras; the
# test extras include every peer the tests compare with, e.g. mitsuba for tests/lighting/test_mitsuba.py).
# Used by the README's two commands and by .ci/run.
set -euo pipefail
cd "$(dirname "$0")/.."

need=()
# libegl1, libegl-mesa0 and libgl1-mesa-dri: VTK's offscreen EGL on llvmpipe, for tests/bench/test_peers.py.
# xvfb, xdotool and the X libraries glfw loads (libxrandr2 ... libxkbcommon0): `vkvol view` in a
# real window for tests/viewer/test_viewer_desktop.py (PyPI's glfw wheel brings libglfw itself);
# chromium and chromium-driver: the notebook widget in a browser, tests/viewer/test_viewer_notebook.py.
for pkg in mesa-vulkan-drivers libvulkan1 glslang-tools vulkan-validationlayers libegl1 libegl-mesa0 libgl1-mesa-dri \
           xvfb xdotool libx11-6 libx11-xcb1 libxrandr2 libxinerama1 libxcursor1 libxi6 libxkbcommon0 \
           chromium chromium-driver; do
    dpkg-query -W -f='${Status}' "$pkg" 2>/dev/null | grep -q "install ok installed" || need+=("$pkg")
done
# Debian's python3 makes venvs only with python3-venv (ensurepip); other Pythons ship it.
python3 -c "import ensurepip" 2>/dev/null || need+=(python3-venv)
if [ ${#need[@]} -gt 0 ]; then
    sudo=""
    [ "$(id -u)" -eq 0 ] || sudo="sudo"
    echo "setup: installing Debian packages: ${need[*]}"
    $sudo apt-get update -qq
    DEBIAN_FRONTEND=noninteractive $sudo apt-get install -y -qq --no-install-recommends "${need[@]}" >/dev/null
fi

if [ ! -x .venv/bin/python ]; then
    echo "setup: creating .venv"
    python3 -m venv .venv
fi
# Reinstall only when the project's metadata changed since the last set-up.
stamp=.venv/.vkvol-installed
if [ ! -f "$stamp" ] || [ pyproject.toml -nt "$stamp" ]; then
    echo "setup: installing vkvol into .venv"
    .venv/bin/python -m pip install -q --disable-pip-version-check --upgrade pip >/dev/null
    # test: the test tools and every optional reader; scale: zarr and dask sources (issue 16).
    .venv/bin/python -m pip install -q --disable-pip-version-check -e ".[test,scale]"
    touch "$stamp"
fi
