"""Tests for vkvol.bench.harness: the ``--quick`` preset end to end (schema and sanity of every figure,
never timings), plus the pure helpers against known answers and the one-line argument errors."""

import json
import sys

import numpy as np
import OpenImageIO as oiio
import pytest

from vkvol.bench import harness as bench
from vkvol.cli import main as cli
from vkvol.rendering.probes import PROBE_FORMATS
from vkvol.bench.harness import QUICK, SCHEMA, angular_error_deg, image_error, parse_scenes, run_benchmark, theoretical_fetches
from vkvol.bench.plot import draw_label, label_height, sheet_size
from vkvol.contract.modes import GRADIENTS as GRADIENT_MODES

SCENES = ["marschner-lobb", "sphere", "head"]
# Fetches per shaded sample, the sample's own fetch included, with one headlight (Blinn).
EXPECTED_FETCHES = {"central": 7, "forward": 4, "backward": 4, "central4": 13, "precomputed": 1,
                    "precomputed16": 1, "directional-forward": 3, "directional-backward": 3,
                    "directional-central": 5, "trilinear": 9, "encoded": 2}
ROW_KEYS = {"scene", "mode", "gpu_ms", "wall_ms", "counters", "samples_per_second", "shaded_samples_per_second",
            "fetches_per_shaded_sample", "memory", "precompute_ms", "accuracy", "efficiency"}


@pytest.fixture(scope="module")
def quick_run(tmp_path_factory):
    """One ``vkvol bench --quick --validate`` run into a temporary folder: (report, folder,
    frames), the frames being the images the run measured (``{scene: {"reference": rgba, mode:
    rgba}}``), taken from ``run_benchmark`` on their way to the contact sheet."""
    out = tmp_path_factory.mktemp("bench")
    seen = {}

    def spy(*args, **kwargs):
        report, frames = run_benchmark(*args, **kwargs)
        seen["frames"] = frames
        return report, frames

    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(bench, "run_benchmark", spy)
        rc = cli.main(["bench", "--quick", "--validate", "--json", str(out / "b.json"),
                       "--markdown", str(out / "b.md"), "--sheet", str(out / "sheet.png")])
    assert rc == 0
    return json.loads((out / "b.json").read_text()), out, seen["frames"]


@pytest.fixture(scope="module")
def quick(quick_run):
    """The quick run's (report, folder)."""
    return quick_run[:2]


def _rows(report, scene=None):
    return {(r["scene"], r["mode"]): r for r in report["results"] if scene in (None, r["scene"])}


def test_schema_and_settings(quick):
    """The JSON names its schema, device, versions and every setting of the quick preset, holds a
    probe for every format with positive throughput, and has exactly one complete row per scene and
    mode with ``repeat`` finite, positive GPU and wall times. Efficiency is the frame's fetch rate
    over the probe of the format it fetches (the gradient texture's in the precomputed modes), and
    the march efficiency the same for the frame without empty-space skipping."""
    report, _ = quick
    assert report["schema"] == SCHEMA
    assert report["device"]["name"] and report["device"]["driver_version"] and report["vkvol_version"]
    assert "git_commit" in report and "git_dirty" in report
    st = report["settings"]
    assert st["modes"] == list(GRADIENT_MODES) and st["scenes"] == SCENES
    assert tuple(st["size"]) == QUICK["size"] and st["volume_size"] == QUICK["volume_size"]
    assert st["repeat"] == QUICK["repeat"] and st["quick"] is True and st["validation"] is True
    assert set(report["probe"]) == set(PROBE_FORMATS)
    assert all(p["fetches_per_second"] > 0 for p in report["probe"].values())
    rows = _rows(report)
    assert set(rows) == {(s, m) for s in SCENES for m in GRADIENT_MODES}
    for row in rows.values():
        assert set(row) == ROW_KEYS
        for key in ("gpu_ms", "wall_ms"):
            assert len(row[key]["samples"]) == QUICK["repeat"]
            assert 0 < row[key]["min"] <= row[key]["median"] <= row[key]["max"]
        assert row["samples_per_second"] > 0
        eff, march = row["efficiency"], row["efficiency"]["march"]
        assert 0 < eff["ratio"] and eff["probe_format"] in PROBE_FORMATS
        assert eff["fetches"] == row["counters"]["fetches"]
        assert eff["ratio"] == pytest.approx(eff["fetches"] / (row["gpu_ms"]["median"] / 1e3)
                                             / report["probe"][eff["probe_format"]]["fetches_per_second"])
        # The plain march (no empty-space skipping) takes at least the samples the skipping one does.
        assert march["probe_format"] == eff["probe_format"] and march["fetches"] >= eff["fetches"]
        assert len(march["gpu_ms"]["samples"]) == QUICK["march_repeat"] and 0 < march["ratio"]
        expected = {"precomputed": "rgba8", "precomputed16": "rgba16f"}.get(row["mode"],
                                                                          report["scenes"][row["scene"]]["format"])
        assert eff["probe_format"] == expected


def test_fetches_per_shaded_sample_are_exact(quick):
    """The shader's counters give exactly the formula's fetches per shaded sample for every mode
    and scene (central 7, forward/backward 4, central4 13, precomputed 1, trilinear 9, encoded 2, directional 3 or 5 with a
    headlight); mode none shades nothing and reports null."""
    report, _ = quick
    for (scene, mode), row in _rows(report).items():
        c, f = row["counters"], row["fetches_per_shaded_sample"]
        assert c["rays"] > 0 and c["samples"] > 0 and c["fetches"] >= c["samples"], (scene, mode)
        if mode == "none":
            assert c["shaded"] == 0 and f["measured"] is None and f["theoretical"] is None
            continue
        assert c["shaded"] > 0, (scene, mode)
        assert f["theoretical"] == EXPECTED_FETCHES[mode] == theoretical_fetches(mode)
        assert c["shaded_fetches"] == EXPECTED_FETCHES[mode] * c["shaded"], (scene, mode)
        assert f["measured"] == EXPECTED_FETCHES[mode]
        assert row["shaded_samples_per_second"] > 0


def test_accuracy_figures(quick):
    """On the sphere central differences are within a few degrees of the analytic normal (mean
    < 1, p95 < 3), RGBA8-precomputed gradients are worse than central ones; modes without a normal
    and the head (no analytic field) report null with a reason; every mode has a finite image
    RMSE against the reference, which itself is within 1 degree on the sphere."""
    report, _ = quick
    rows = _rows(report)
    central = rows["sphere", "central"]["accuracy"]["angular_error_deg"]
    assert central["mean"] < 1.0 and central["p95"] < 3.0 and central["pixels"] > 100
    assert central["mean"] <= central["p95"] <= central["max"]
    assert rows["sphere", "precomputed"]["accuracy"]["angular_error_deg"]["mean"] > central["mean"]
    assert report["scenes"]["sphere"]["reference"]["angular_error_deg"]["mean"] < 1.0
    assert report["scenes"]["head"]["reference"]["angular_error_deg"] is None
    for (scene, mode), row in rows.items():
        acc = row["accuracy"]
        assert acc["image_rmse"] > 0 and acc["image_psnr_db"] == pytest.approx(-20 * np.log10(acc["image_rmse"]))
        no_normal = mode == "none" or mode.startswith("directional") or scene == "head"
        assert (acc["angular_error_deg"] is None) == no_normal, (scene, mode)
        assert bool(acc["angular_error_null_reason"]) == no_normal, (scene, mode)
    assert "directional" in rows["sphere", "directional-central"]["accuracy"]["angular_error_null_reason"]
    assert "analytic" in rows["head", "central"]["accuracy"]["angular_error_null_reason"]


def test_image_error_is_the_rmse_of_the_measured_frames(quick_run):
    """Each row's image RMSE is, recomputed here in numpy from the frames the run measured, the
    root mean square over pixels and R, G, B of the difference between the mode's frame and its
    scene's reference, both premultiplied linear RGB over black clipped to [0, 1] (alpha left
    out); PSNR is 20 log10(1 / RMSE). To 1e-9 relative, every scene and mode. The reference at a
    quarter of the step with central4 gradients differs from every mode's frame, and central4 at
    the mode's step is closer to it than the unshaded mode none on the analytic phantoms."""
    report, _, frames = quick_run
    rows = _rows(report)
    for (scene, mode), row in rows.items():
        ref = np.clip(np.nan_to_num(frames[scene]["reference"][..., :3].astype(np.float64)), 0, 1)
        img = np.clip(np.nan_to_num(frames[scene][mode][..., :3].astype(np.float64)), 0, 1)
        rmse = np.sqrt(np.mean((img - ref) ** 2))
        assert 0 < rmse < 0.5, (scene, mode)
        acc = row["accuracy"]
        assert acc["image_rmse"] == pytest.approx(rmse, rel=1e-9), (scene, mode)
        assert acc["image_psnr_db"] == pytest.approx(20 * np.log10(1 / rmse), rel=1e-9), (scene, mode)
    for scene in ("sphere", "marschner-lobb"):
        assert rows[scene, "central4"]["accuracy"]["image_rmse"] < rows[scene, "none"]["accuracy"]["image_rmse"]


def test_memory_and_precompute(quick):
    """Precomputed gradients add an RGBA8 image (4 bytes per voxel) or an RGBA16F one (8) to the
    value image, exactly where the driver does not pad the value image (48^3 float phantoms) and at
    least that otherwise; encoded adds an R16 image (at least 2 bytes per voxel: lavapipe pads
    16-bit 3D images); other modes add nothing. Only precomputed modes report a positive
    precomputation time."""
    report, _ = quick
    for (scene, mode), row in _rows(report).items():
        mem, voxels = row["memory"], report["scenes"][scene]["voxels"]
        per_voxel = {"precomputed": 4, "precomputed16": 8, "encoded": 2}.get(mode, 0)
        assert mem["volume_bytes"] == mem["value_bytes"] + mem["gradient_bytes"]
        assert mem["tf_bytes"] > 0 and mem["output_bytes"] >= 16 * QUICK["size"][0] * QUICK["size"][1]
        if mem["value_bytes"] == 4 * voxels and mode != "encoded":  # unpadded float32
            assert mem["gradient_bytes"] == per_voxel * voxels, (scene, mode)
            assert mem["volume_bytes_per_voxel"] == 4 + per_voxel
        else:
            assert mem["gradient_bytes"] >= per_voxel * voxels, (scene, mode)
        if per_voxel:
            assert row["precompute_ms"] > 0
        else:
            assert row["precompute_ms"] is None and mem["gradient_bytes"] == 0


def test_markdown_and_sheet(quick):
    """The Markdown report has a section per scene and a row for every mode; the contact sheet
    PNG has the documented size for 10 modes, 3 scenes and 96x96 tiles."""
    report, out = quick
    md = (out / "b.md").read_text()
    for scene in SCENES:
        assert f"## {scene} " in md
    for mode in GRADIENT_MODES:
        assert md.count(f"| {mode} |") == len(SCENES)
    spec = oiio.ImageInput.open(str(out / "sheet.png")).spec()
    assert (spec.width, spec.height) == sheet_size(len(GRADIENT_MODES), len(SCENES), QUICK["size"])
    assert not [p for p in out.iterdir() if p.name.startswith(".")]  # no temporaries left


def test_angular_error_and_image_error_known_answers():
    """angular_error_deg returns the rotation angle of a unit vector rotated by known angles
    (1e-9 deg, including 0 and 180); image_error gives RMSE 0.1 and PSNR 20 dB for a constant
    0.1 offset, and clips to [0, 1] first."""
    angles = np.array([0.0, 1e-4, 0.5, 30.0, 90.0, 179.0, 180.0])
    t = np.radians(angles)
    a = np.tile([1.0, 0.0, 0.0], (len(t), 1))
    b = np.stack([np.cos(t), np.sin(t), np.zeros_like(t)], axis=-1)
    np.testing.assert_allclose(angular_error_deg(a, b), angles, atol=1e-9)
    ref = np.zeros((4, 5, 4), np.float32)
    img = ref.copy()
    img[..., :3] = 0.1
    rmse, psnr = image_error(img, ref)
    assert rmse == pytest.approx(0.1, rel=1e-6) and psnr == pytest.approx(20.0, rel=1e-6)
    img[..., :3] = 5.0  # clipped to 1
    assert image_error(img, ref)[0] == pytest.approx(1.0)
    assert image_error(ref, ref) == (0.0, None)


def test_label_font_draws_glyphs():
    """A '-' is one row of 5 ink pixels at scale 1 (tiles under 320 px) and 4x that area at
    scale 2; text wraps onto the band's lines instead of running off the tile."""
    one = draw_label(96, "-")
    assert one.shape == (label_height(96), 96) and one.sum() == 5 and np.count_nonzero(one.any(axis=1)) == 1
    assert draw_label(320, "-").sum() == 20
    long = draw_label(96, "directional-backward")
    assert np.count_nonzero(long[:, -6:]) == 0  # nothing touches the right edge
    assert np.count_nonzero(long.any(axis=1)) > 7  # on two lines


@pytest.mark.parametrize("argv, words", [
    (["--modes", "central,bogus"], "unknown gradient mode 'bogus'"),
    (["--scenes", "teapot"], "unknown scene 'teapot'"),
    (["--scenes", "head:iso"], "no analytic iso value"),
    (["--size", "0x64"], "--size: image size must be between"),
    (["--size", "big"], "--size must be WxH"),
    (["--repeat", "0"], "--repeat must be at least 1"),
    (["--volume-size", "1"], "--volume-size must be between 2"),
    (["--step", "0"], "--step must be between"),
    (["--json", "/nonexistent-dir/x.json"], "cannot write --json /nonexistent-dir/x.json: directory /nonexistent-dir "
                                            "does not exist"),
    (["--markdown", "/"], "cannot write --markdown /: it is a directory"),
    (["--plot", "chart.bmp"], "cannot write --plot chart.bmp: unknown extension '.bmp'; use .png, .pdf, .svg"),
    (["--sheet", "/nonexistent-dir/s.png"], "cannot write --sheet /nonexistent-dir/s.png: directory"),
    (["--sheet", "sheet.jpg"], "cannot write --sheet sheet.jpg: unknown extension '.jpg'"),
])
def test_bad_arguments_are_one_line_errors(argv, words, capsys):
    """Bad arguments fail before any rendering with exit code 2 and one line naming the flag."""
    assert cli.main(["bench", "--quick"] + argv) == 2
    err = capsys.readouterr().err.strip()
    assert words in err and "\n" not in err


def test_plot_without_matplotlib_says_what_to_install(monkeypatch, tmp_path, capsys):
    """--plot with matplotlib missing fails up front with one line telling to install vkvol[plot]."""
    monkeypatch.setitem(sys.modules, "matplotlib", None)  # makes ``import matplotlib`` raise ImportError
    assert cli.main(["bench", "--quick", "--plot", str(tmp_path / "p.png")]) == 2
    err = capsys.readouterr().err.strip()
    assert "pip install 'vkvol[plot]'" in err and "\n" not in err


def test_scene_specs():
    """Analytic phantoms default to iso and accept :dvr; the head is DVR; duplicates collapse."""
    specs = parse_scenes("sphere,sphere:dvr,head,sphere:iso")
    assert [(s.volume, s.mode, s.name) for s in specs] == [
        ("sphere", "iso", "sphere"), ("sphere", "dvr", "sphere:dvr"), ("head", "dvr", "head")]
