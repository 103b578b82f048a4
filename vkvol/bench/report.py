"""``vkvol bench`` reports: the terminal table, Markdown, JSON and the run's git provenance.

The formats read only the report dict that :func:`vkvol.bench.harness.run_benchmark` returns (schema in
docs/benchmarks.md): no renderer, no device, so a report saved as JSON can be formatted again.
"""

from __future__ import annotations

import json
import subprocess
from pathlib import Path

import numpy as np

from ..util import atomic


def json_safe(obj):
    """JSON-safe copy: numpy scalars to Python, NaN and infinities to None."""
    if isinstance(obj, dict):
        return {str(k): json_safe(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [json_safe(v) for v in obj]
    if isinstance(obj, (bool, np.bool_)):
        return bool(obj)
    if isinstance(obj, (int, np.integer)):
        return int(obj)
    if isinstance(obj, (float, np.floating)):
        return float(obj) if np.isfinite(obj) else None
    return obj


def _git(*args) -> str | None:
    try:
        out = subprocess.run(["git", *args], cwd=Path(__file__).resolve().parent, capture_output=True,
                             text=True, timeout=10)
    except (OSError, subprocess.SubprocessError):
        return None
    return out.stdout if out.returncode == 0 else None


def git_commit() -> tuple[str | None, bool | None]:
    """(commit, dirty) of the checkout vkvol runs from: dirty when tracked files differ from the
    commit; (None, None) when it is not a git checkout or git is missing."""
    sha = (_git("rev-parse", "HEAD") or "").strip()
    if len(sha) != 40:
        return None, None
    status = _git("status", "--porcelain", "--untracked-files=no")
    return sha, (bool(status.strip()) if status is not None else None)


def _f(value, spec: str, scale: float | None = None) -> str:
    if value is None:
        return "-"
    return format(value if scale is None else value * scale, spec)


def _row_cells(row: dict) -> list[str]:
    g, acc, fps = row["gpu_ms"], row["accuracy"], row["fetches_per_shaded_sample"]
    march = row["efficiency"]["march"]
    ang = acc["angular_error_deg"] or {}
    return [
        row["mode"],
        f"{_f(g['median'], '.1f')} [{_f(g['min'], '.1f')}-{_f(g['max'], '.1f')}]",
        _f(row["wall_ms"]["median"], ".1f"),
        _f(row["samples_per_second"], ".3g", 1e-6),
        _f(row["shaded_samples_per_second"], ".3g", 1e-6),
        f"{_f(fps['measured'], '.2f')} ({_f(fps['theoretical'], 'd')})",
        f"{row['memory']['volume_bytes_per_voxel']:.3g}",
        _f(row["precompute_ms"], ".1f"),
        "/".join(_f(ang.get(k), ".2f") for k in ("mean", "p95", "max")),
        _f(acc["image_rmse"], ".4f"),
        _f(acc["image_psnr_db"], ".1f"),
        _f(row["efficiency"]["ratio"], ".0%"),
        f"{_f(march['ratio'], '.0%')} ({_f(march['gpu_ms']['median'], '.0f')} ms)",
    ]


HEADERS = ["mode", "GPU ms med [min-max]", "wall ms", "Msamples/s", "Mshaded/s", "fetch/shaded (theory)",
           "B/voxel", "precompute ms", "angle deg mean/p95/max", "RMSE", "PSNR dB", "efficiency",
           "march eff. (ms)"]


def _scene_title(report: dict, name: str) -> str:
    s = report["scenes"][name]
    what = f"iso {s['iso']:g}" if s["iso"] is not None else f"DVR, TF {s['tf']}"
    return f"{name} ({what}, {'x'.join(map(str, s['dims']))} {s['format']})"


def format_table(report: dict) -> str:
    """The terminal table: one block per scene, a row per mode."""
    lines = [f"device: {report['device']['name']} (driver {report['device']['driver_version']}), "
             f"{report['settings']['size'][0]}x{report['settings']['size'][1]}, "
             f"{report['settings']['repeat']} timed frames"]
    lines.append("probe (raw trilinear fetches/s): " + ", ".join(
        f"{fmt} {_f(p['fetches_per_second'], '.3g')}" for fmt, p in report["probe"].items()))
    for name in report["scenes"]:
        rows = [_row_cells(r) for r in report["results"] if r["scene"] == name]
        widths = [max(len(h), *(len(c[i]) for c in rows)) for i, h in enumerate(HEADERS)]
        lines += ["", _scene_title(report, name)]
        lines.append("  ".join(h.ljust(w) for h, w in zip(HEADERS, widths)))
        lines += ["  ".join(c.ljust(w) for c, w in zip(cells, widths)) for cells in rows]
    return "\n".join(lines) + "\n"


def format_markdown(report: dict) -> str:
    """A Markdown report: device, settings, probe and one table per scene."""
    st, dev = report["settings"], report["device"]
    out = ["# vkvol bench", "",
           f"- device: {dev['name']}, driver {dev['driver_version']}, Vulkan {dev['api_version']}",
           f"- vkvol {report['vkvol_version']}, commit {report['git_commit'] or 'unknown'}"
           f"{' with local changes' if report.get('git_dirty') else ''}, {report['created']}",
           f"- image {st['size'][0]}x{st['size'][1]}, phantoms {st['volume_size']}^3, step {st['step']} voxels, "
           f"{st['warmup']} warm-up + {st['repeat']} timed frames, validation {'on' if st['validation'] else 'off'}",
           f"- reference: {st['reference']['gradient']} at step / {st['reference']['step_divisor']}", "",
           "| probe format | fetches/s |", "|---|---|"]
    out += [f"| {fmt} | {_f(p['fetches_per_second'], '.3g')} |" for fmt, p in report["probe"].items()]
    for name in report["scenes"]:
        out += ["", f"## {_scene_title(report, name)}", "",
                "| " + " | ".join(HEADERS) + " |", "|" + "---|" * len(HEADERS)]
        out += ["| " + " | ".join(_row_cells(r)) + " |" for r in report["results"] if r["scene"] == name]
    return "\n".join(out) + "\n"


def write_json(path, report: dict) -> None:
    """Write the report as JSON (indented, no NaN: :func:`json_safe` turned those into null), atomically."""
    atomic.write_text(path, json.dumps(report, indent=2, allow_nan=False) + "\n", "bench JSON")


def write_markdown(path, report: dict) -> None:
    """Write :func:`format_markdown` of the report, atomically."""
    atomic.write_text(path, format_markdown(report), "bench Markdown")
