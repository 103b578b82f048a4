"""Identical scenes give identical bytes in every image format: no write time in the files
(OpenImageIO stamps EXR and TIFF with the current DateTime unless told otherwise)."""

from __future__ import annotations

import time

import numpy as np
import pytest

from vkvol.cli import main as cli
from vkvol.util.imageio import read_metadata, write_image

FORMATS = (".png", ".exr", ".tif")


def _frame():
    rng = np.random.default_rng(3)
    rgba = rng.random((5, 7, 4), dtype=np.float32)
    rgba[..., :3] *= rgba[..., 3:]
    return rgba


def _write_all(folder, rgba, **kw):
    folder.mkdir()
    for ext in FORMATS:
        aov = {"Z": np.arange(35, dtype=np.float32).reshape(5, 7)} if ext == ".exr" else None
        write_image(folder / f"f{ext}", rgba, aov=aov, metadata={"vkvol:scene": '{"step": 0.5}'}, **kw)
    return {ext: (folder / f"f{ext}").read_bytes() for ext in FORMATS}


def test_two_writes_of_one_image_are_byte_identical(tmp_path):
    """The same pixels and metadata written twice, more than a second apart (DateTime's
    resolution), give the same bytes in PNG, EXR (with an AOV) and TIFF, and no file holds a
    DateTime attribute."""
    first = _write_all(tmp_path / "a", _frame())
    time.sleep(1.05)
    second = _write_all(tmp_path / "b", _frame())
    for ext in FORMATS:
        assert "DateTime" not in read_metadata(tmp_path / "a" / f"f{ext}"), ext
        assert first[ext] == second[ext], ext


@pytest.mark.parametrize("ext", [".exr", ".tif"])
def test_a_callers_datetime_is_written_as_given(tmp_path, ext):
    """Leaving the write time out does not drop a DateTime the caller asks for."""
    stamp = "2020:01:02 03:04:05"
    write_image(tmp_path / f"f{ext}", _frame(), metadata={"DateTime": stamp})
    assert read_metadata(tmp_path / f"f{ext}")["DateTime"] == stamp


def test_two_identical_renders_write_identical_files(tmp_path, capsys):
    """``vkvol render`` of one scene twice gives byte-identical PNG, EXR (with AOVs) and TIFF files."""
    base = ["render", "phantom:sphere:16", "--size", "16x12", "--mode", "iso", "--iso", "0.5"]
    files = {}
    for run in ("a", "b"):
        (tmp_path / run).mkdir()
        for ext in FORMATS:
            aov = ["--aov", "normal,depth"] if ext == ".exr" else []
            assert cli.main([*base, *aov, "-o", str(tmp_path / run / f"s{ext}")]) == 0
            files[run, ext] = (tmp_path / run / f"s{ext}").read_bytes()
        if run == "a":
            time.sleep(1.05)
    capsys.readouterr()
    for ext in FORMATS:
        assert files["a", ext] == files["b", ext], ext
