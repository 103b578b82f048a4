"""The viewer in a real browser: a Jupyter server on localhost runs a notebook that makes a
Viewer of a phantom; headless Chromium (driven by selenium) shows its jupyter_rfb widget. The
widget shows `vkvol render` of the notebook's scene (within 2 codes); a drag across it turns
the picture as the orbit says (180 degrees per widget width: the render of that camera, which
differs from the opposite turn's), a wheel notch zooms by 1.1 and refines when the wheel
rests, and the TF control changes the picture to the preset's.

Needs Debian's chromium and chromium-driver and the jupyterlab, jupyter_rfb, ipywidgets,
selenium and Pillow Python packages (tools/setup.sh installs them); each one absent skips with a
line naming it. Slow (a browser and a Jupyter server start).
"""

from __future__ import annotations

import io
import json
import os
import re
import shutil
import socket
import subprocess
import sys
import time

import numpy as np
import pytest

pytestmark = pytest.mark.slow

CHROMIUM, CHROMEDRIVER = shutil.which("chromium"), shutil.which("chromedriver")
if CHROMIUM is None or CHROMEDRIVER is None:
    pytest.skip("chromium or chromedriver is not installed (Debian packages chromium, chromium-driver)",
                allow_module_level=True)
for _module, _package in (("jupyterlab", "jupyterlab"), ("jupyter_rfb", "jupyter_rfb"),
                          ("ipywidgets", "ipywidgets"), ("selenium", "selenium"), ("PIL", "Pillow")):
    pytest.importorskip(_module, reason=f"{_package} is not installed (pip install {_package})")

from PIL import Image  # noqa: E402
from selenium import webdriver  # noqa: E402
from selenium.webdriver.chrome.service import Service  # noqa: E402
from selenium.webdriver.common.action_chains import ActionChains  # noqa: E402
from selenium.webdriver.common.actions.wheel_input import ScrollOrigin  # noqa: E402
from selenium.webdriver.common.by import By  # noqa: E402
from selenium.webdriver.support.ui import Select, WebDriverWait  # noqa: E402

from vkvol.util.imageio import display_pixels, read_image  # noqa: E402

CAMERA, TARGET = (-60.0, 20.0, 30.0), (6.0, 10.0, 15.5)  # off-centre: an orbit moves the sphere
VOLUME = "phantom:sphere:32"
TOKEN = "vkvol-test"
INSET = 4
DEBUG = os.environ.get("VKVOL_TEST_DEBUG_PNG")
CELL = (f"import vkvol\n"
        f"v = vkvol.Viewer({VOLUME!r}, canvas='jupyter', size=(160, 120), camera_pos={CAMERA!r}, "
        f"camera_target={TARGET!r})\n"
        f"v")


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture
def browser(tmp_path):
    """A Jupyter server with the notebook, and headless Chromium on it; yields the driver."""
    work, home = tmp_path / "work", tmp_path / "home"
    work.mkdir()
    home.mkdir()
    nb = {"cells": [{"cell_type": "code", "execution_count": None, "metadata": {}, "outputs": [], "source": CELL}],
          "metadata": {"kernelspec": {"display_name": "Python 3", "language": "python", "name": "python3"}},
          "nbformat": 4, "nbformat_minor": 5}
    (work / "viewer.ipynb").write_text(json.dumps(nb))
    env = {**os.environ, "HOME": str(home), "JUPYTER_CONFIG_DIR": str(home / "config"),
           "JUPYTER_RUNTIME_DIR": str(home / "runtime"), "IPYTHONDIR": str(home / "ipython"), "SE_OFFLINE": "true"}
    port = free_port()
    log = open(tmp_path / "jupyter.log", "w")
    server = subprocess.Popen([sys.executable, "-m", "jupyterlab", "--no-browser", "--ip=127.0.0.1", f"--port={port}",
                               f"--IdentityProvider.token={TOKEN}", f"--ServerApp.root_dir={work}",
                               "--expose-app-in-browser", "--allow-root"],
                              env=env, stdout=log, stderr=subprocess.STDOUT)
    driver = None
    try:
        t0 = time.monotonic()
        while True:
            try:
                socket.create_connection(("127.0.0.1", port), timeout=1).close()
                break
            except OSError:
                assert server.poll() is None and time.monotonic() - t0 < 120, (tmp_path / "jupyter.log").read_text()
                time.sleep(0.3)
        options = webdriver.ChromeOptions()
        options.binary_location = CHROMIUM
        for arg in ("--headless=new", "--no-sandbox", "--disable-dev-shm-usage", "--window-size=1000,900",
                    f"--user-data-dir={home / 'chromium'}"):
            options.add_argument(arg)
        driver = webdriver.Chrome(service=Service(CHROMEDRIVER), options=options)
        driver.get(f"http://127.0.0.1:{port}/lab/tree/viewer.ipynb?token={TOKEN}")
        yield driver
    finally:
        if driver is not None:
            driver.quit()
        server.terminate()
        server.wait(timeout=60)
        log.close()


KERNEL_IDLE = ("const w = window.jupyterapp && window.jupyterapp.shell.currentWidget;"
               "const k = w && w.sessionContext && w.sessionContext.session && w.sessionContext.session.kernel;"
               "return !!k && k.status === 'idle';")


def shot(img, size) -> np.ndarray:
    """The widget's picture: the screenshot of its <img> less the border around the frame."""
    pic = np.asarray(Image.open(io.BytesIO(img.screenshot_as_png)).convert("RGB")).astype(float)
    top, left = (pic.shape[0] - size[1]) // 2, (pic.shape[1] - size[0]) // 2
    return pic[top:top + size[1], left:left + size[0]]


def expected(tmp_path, size, *flags) -> np.ndarray:
    """`vkvol render` of the notebook's scene at the viewer's render size, as display codes."""
    out = tmp_path / f"ref{len(list(tmp_path.glob('ref*.exr')))}.exr"
    proc = subprocess.run([sys.executable, "-m", "vkvol.cli", "render", VOLUME, "--size", f"{size[0]}x{size[1]}",
                           "--camera-pos", ",".join(map(repr, CAMERA)), "--camera-target", ",".join(map(repr, TARGET)),
                           *flags, "-o", str(out)], capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    return display_pixels(read_image(out)).astype(float)


def orbited(dx_px: float, width: float) -> str:
    """--camera-pos after a left drag of ``dx_px`` to the right on a canvas ``width`` wide:
    the azimuth about the target (up +z) falls by 180 degrees per width."""
    offset = np.subtract(CAMERA, TARGET)
    r = np.linalg.norm(offset)
    az = np.arctan2(offset[1], offset[0]) - np.radians(180.0 * dx_px / width)
    el = np.arcsin(offset[2] / r)
    pos = np.asarray(TARGET) + r * np.array([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)])
    return ",".join(repr(float(v)) for v in pos)


def status(driver) -> str:
    labels = [e.text for e in driver.find_elements(By.CSS_SELECTOR, ".widget-label") if e.text.startswith("vkvol")]
    return labels[-1] if labels else ""


def settle(img, size, target, timeout=60.0) -> float:
    """Poll the widget until it shows ``target`` within 2 codes (jupyter_rfb sends JPEG while
    frames come and a lossless PNG once they rest), away from its rounded corners; returns the
    largest code difference."""
    t0 = time.monotonic()
    while True:
        pic = shot(img, size)
        inner = (slice(INSET, -INSET), slice(INSET, -INSET))  # the widget rounds its corners
        diff = np.abs(pic - target)
        if DEBUG:
            Image.fromarray(np.concatenate([pic, target, np.minimum(diff * 8, 255)], 1).astype(np.uint8)).save(DEBUG)
        d = float(diff[inner].max())
        if d <= 2 or time.monotonic() - t0 > timeout:
            return d
        time.sleep(0.3)


def test_notebook_widget_orbits_and_follows_the_tf_control(browser, tmp_path):
    driver = browser
    WebDriverWait(driver, 120).until(lambda d: d.execute_script(KERNEL_IDLE))
    driver.execute_script("window.jupyterapp.commands.execute('notebook:run-all-cells')")
    img = WebDriverWait(driver, 180).until(lambda d: d.find_elements(By.CSS_SELECTOR, "img.renderview-view"))[0]
    WebDriverWait(driver, 180).until(lambda d: " full " in status(d))
    # The viewer renders at the size the browser reports for the widget (inside its border).
    size = w, h = tuple(int(v) for v in re.search(r"(\d+)x(\d+) full", status(driver)).groups())
    first = expected(tmp_path, size)
    assert first.max() > 100
    d = settle(img, size, first)
    assert d <= 2, d  # the widget shows the render

    # A left drag of 48 pixels to the right, through the browser's pointer events.
    actions = ActionChains(driver)
    actions.move_to_element_with_offset(img, -40, 0).click_and_hold()
    for _ in range(8):
        actions.move_by_offset(6, 0).pause(0.05)
    actions.release().perform()
    right = expected(tmp_path, size, "--camera-pos", orbited(48.0, w))
    left = expected(tmp_path, size, "--camera-pos", orbited(-48.0, w))
    assert np.abs(right - left).mean() > 5 and np.abs(right - first).mean() > 5
    d = settle(img, size, right)
    assert d <= 2, d

    # One wheel notch toward the screen over the widget (Chromium: deltaY -100): 1.1 times
    # closer; the refined frame comes from a timer on the kernel's event loop once the wheel rests.
    ActionChains(driver).scroll_from_origin(ScrollOrigin.from_element(img), 0, -100).perform()
    pos = np.asarray(TARGET) + (np.asarray([float(v) for v in orbited(48.0, w).split(",")]) - TARGET) / 1.1
    closer = ",".join(repr(float(v)) for v in pos)
    zoomed = expected(tmp_path, size, "--camera-pos", closer)
    assert np.abs(zoomed - right).mean() > 5
    d = settle(img, size, zoomed)
    assert d <= 2, d

    # The TF control: the first dropdown of the widget.
    tf = driver.find_elements(By.CSS_SELECTOR, ".widget-dropdown select")[0]
    Select(tf).select_by_visible_text("hot")
    hot = expected(tmp_path, size, "--camera-pos", closer, "--tf", "hot")
    assert np.abs(hot - zoomed).mean() > 5
    d = settle(img, size, hot)
    assert d <= 2, d
