"""tools/peers.py renders each peer once per timed frame and checks that it drew vkvol's scene.

The contract (STYLE.md "Honest peers", issue 13): every timed frame of every peer holds exactly
one render, counted where the peer's renderer starts one (VTK: the render window's StartEvent;
pygfx and vkvol: calls of the renderer's ``render``), and each peer's frames resemble its vkvol
baseline's (SSIM >= peers.SSIM_MIN, RMSE <= peers.RMSE_MAX). A peer that breaks either is
reported invalid and gets no ratio. The tests also show that the counting and the likeness check
catch the mistakes they exist for: vtkWindowToImageFilter's second render, a second canvas draw,
an upside-down frame.

The peers (VTK, pygfx) are in the ``test`` extras, so these tests run wherever the suite does and
fail, not skip, when the peers are missing. Small scene: 64^3 field, 64x64 image, 2 frames.
"""

from __future__ import annotations

import json

import numpy as np
import pytest
from tool_modules import load_tool

FIELD, IMAGE, FRAMES = 64, (64, 64), 2


peers = load_tool("peers")


@pytest.fixture(scope="module")
def scene():
    return peers.reference_scene(FIELD, image=IMAGE)


def _start(scene, *names):
    """The named peers, each of which must start: they are installed with the test extras."""
    started = peers.start_peers(scene, names)
    missing = [n for n in names if n not in started]
    if missing:
        pytest.fail(f"peer(s) {', '.join(missing)} did not start (see the output above); the test "
                    "extras install them: pip install -e '.[test]'")
    return started


def _run(started, frames=FRAMES):
    try:
        results = peers.run_frames(started, frames, warmup=1)
    finally:
        for peer in started.values():
            peer.close()
    peers.judge(results)
    return results


def test_every_peer_renders_once_per_timed_frame_and_draws_vkvols_scene(tmp_path):
    """The whole harness as the CLI runs it: all five peers, each valid, with a ratio."""
    out = tmp_path / "peers.json"
    rc = peers.main(["--frames", str(FRAMES), "--warmup", "1", "--size", str(FIELD),
                     "--image", "x".join(map(str, IMAGE)), "--json", str(out)])
    report = json.loads(out.read_text())
    assert set(report["peers"]) == set(peers.PEERS), "a peer did not start; see the output above"
    for name, r in report["peers"].items():
        assert r["renders"] == [1] * FRAMES, (name, r["renders"])
        assert r["status"] == "valid", (name, r["problems"])
        if name in peers.BASELINE:
            assert r["ssim"] >= peers.SSIM_MIN and r["rmse"] <= peers.RMSE_MAX, (name, r["ssim"], r["rmse"])
            assert r["ratio"] is not None and r["ratio"] > 0
    assert rc == 0


def test_window_to_image_filter_counts_as_a_second_render(scene):
    """vtkWindowToImageFilter renders the window again on Update() unless ShouldRerenderOff():
    the StartEvent count of that frame is 2, and the harness calls the peer invalid."""
    started = _start(scene, "vkvol", "vtk-cpu")
    import vtk  # after _start, whose failure says how to install it
    peer = started["vtk-cpu"]
    grab = vtk.vtkWindowToImageFilter()
    grab.SetInput(peer.win)
    grab.ReadFrontBufferOff()
    peer.renders.take()
    peer.frame(0)
    grab.Update()
    assert peer.renders.take() == 2
    grab.ShouldRerenderOff()
    peer.frame(0)
    grab.Modified()
    grab.Update()
    assert peer.renders.take() == 1

    grab.ShouldRerenderOn()
    frame = peer.frame

    def frame_as_the_old_harness(k):  # the pixels through the filter, as tools/peers.py once did
        image = frame(k)
        grab.Modified()
        grab.Update()
        return image

    peer.frame = frame_as_the_old_harness
    r = _run(started)["vtk-cpu"]
    assert r["renders"] == [2] * FRAMES
    assert r["status"] == "invalid" and r["ratio"] is None
    assert "renders per timed frame" in r["problems"][0]


def test_a_second_pygfx_draw_is_counted(scene):
    """Each canvas draw calls the renderer's render once; drawing twice counts 2."""
    peer = _start(scene.closed(), "pygfx-iso")["pygfx-iso"]
    try:
        peer.renders.take()
        peer.frame(0)
        assert peer.renders.take() == 1
        peer.frame(0)
        peer.canvas.draw()
        assert peer.renders.take() == 2
    finally:
        peer.close()


def test_an_upside_down_frame_is_not_the_same_scene(scene):
    """VTK's row 0 is the bottom: a frame left unflipped is reported invalid, with no ratio."""
    started = _start(scene, "vkvol", "vtk-cpu")
    peer = started["vtk-cpu"]
    frame = peer.frame
    peer.frame = lambda k: frame(k)[::-1]
    r = _run(started)["vtk-cpu"]
    assert r["renders"] == [1] * FRAMES
    assert r["status"] == "invalid" and r["ratio"] is None
    assert r["ssim"] < peers.SSIM_MIN and r["rmse"] > peers.RMSE_MAX
    assert "unlike vkvol's" in r["problems"][0]


def test_ssim_and_rmse_known_answers():
    """SSIM of an image with itself is 1 and RMSE 0; for two constant images the structure and
    contrast terms are 1, so SSIM = (2ab + C1) / (a^2 + b^2 + C1) with C1 = 0.01^2, RMSE = |a - b|."""
    rng = np.random.default_rng(1)
    x = rng.random((40, 50))
    assert peers.ssim(x, x) == pytest.approx(1.0)
    assert peers.rmse(x, x) == 0.0
    a, b = np.full((20, 30), 0.2), np.full((20, 30), 0.6)
    c1 = 0.01 ** 2
    assert peers.ssim(a, b) == pytest.approx((2 * 0.2 * 0.6 + c1) / (0.2 ** 2 + 0.6 ** 2 + c1))
    assert peers.rmse(a, b) == pytest.approx(0.4)
    assert peers.ssim(x, 1.0 - x) < 0.0  # anti-correlated structure


def test_grey_reads_8_bit_and_float_frames_alike():
    rgb = np.array([[[51, 102, 204, 255]]], dtype=np.uint8)
    assert peers.grey(rgb) == pytest.approx(peers.grey(rgb.astype(np.float32) / 255.0))
    assert peers.grey(np.full((1, 1, 4), 2.0, np.float32)) == pytest.approx(1.0)  # clipped


@pytest.mark.parametrize("argv, words", [
    (["--image", "abc"], "--image must be"),
    (["--image", "0x64"], "--image must be"),
    (["--workgroup", "8"], "--workgroup must be WxH"),
    (["--scaling", "64,x"], "--scaling must be sizes"),
    (["--frames", "0"], "--frames must be >= 1"),
    (["--only", "vtk-cpu,nope"], "unknown peer(s) nope"),
])
def test_bad_arguments_are_one_error_line(argv, words, capsys):
    with pytest.raises(SystemExit) as exc:
        peers.main(argv)
    assert exc.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert words in err[-1], err
