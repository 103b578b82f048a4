"""``vkvol bench --ttfp``: the time to first pixel of ``vkvol render``, and where it goes.

Each run is a fresh process running the real command (``vkvol.cli.main(["render", ...])``, in
:mod:`vkvol.cli.timed`), with timers wrapped around the steps it takes: interpreter start, imports
(vkvol, then the Vulkan binding), the scene (arguments, volume, settings), instance and device,
shader modules and pipelines, the volume's upload, the brick pass, the frame, the PNG, the
renderer's close (which saves the pipeline cache) and the interpreter's exit. The first pixel is
the written PNG. A first, untimed run warms Mesa's shader disk cache
(``~/.cache/mesa_shader_cache`` unless ``MESA_SHADER_CACHE_DIR`` says otherwise), which is what a
user's second command finds; lavapipe keeps nothing in a ``VkPipelineCache``
(docs/performance.md), so the disk cache is the only one that counts on it.
"""

from __future__ import annotations

import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from ..errors import VkvolError

#: Issue 13's target for the time to first pixel on a warm Mesa shader cache.
TARGET_S = 0.5
#: The steps, in the order a run takes them (seconds each in ``stages_s``).
STAGES = ("python_start", "import_vkvol", "import_vulkan", "scene", "instance_device", "pipelines", "upload",
          "brick_pass", "frame", "png", "close", "exit")
#: The JSON keys of :func:`run_ttfp`'s report.
REPORT_KEYS = ("target_s", "met", "runs", "argv", "mesa_shader_cache", "first_pixel_s", "process_s", "stages_s",
               "stages_cpu_s", "device", "raycast_module")
#: The environment variable that carries the launch time to the timed child (vkvol.cli.timed).
LAUNCH = "VKVOL_TTFP_LAUNCH"


def _run_once(argv: list, out_json: str) -> tuple[dict, float]:
    env = dict(os.environ)
    env[LAUNCH] = repr(time.time())
    launch = float(env[LAUNCH])
    stub = ("import time; w, c = time.time(), time.process_time(); import sys; "
            "from vkvol.cli.timed import child_main; sys.exit(child_main(w, c))")
    proc = subprocess.run([sys.executable, "-c", stub, out_json, *argv],
                          env=env, capture_output=True, text=True)
    done = time.time()
    if proc.returncode != 0 or not Path(out_json).is_file():
        raise VkvolError(f"--ttfp: vkvol {' '.join(argv)} failed: {proc.stderr.strip().splitlines()[-1:]}")
    record = json.loads(Path(out_json).read_text())
    record["stages"]["exit"] = [done - record["end"], None]  # the interpreter's teardown: wall only
    record["process"] = done - launch
    record["first_pixel"] = record["first_pixel"] - launch
    # `wrote out.png (512x512, 0.41 s, llvmpipe (LLVM 15.0.6, 256 bits))`: the device is the last item.
    line = proc.stdout.strip().splitlines()[-1] if proc.stdout.strip() else ""
    record["device"] = line.split(" s, ", 1)[1][:-1] if " s, " in line else ""
    return record, done - launch


def run_ttfp(runs: int = 5, argv: list | None = None) -> dict:
    """Time ``vkvol render`` (default: the default scene, head 512x512, to a temporary PNG) in
    ``runs`` fresh processes after one warm-up process; medians in seconds."""
    with tempfile.TemporaryDirectory(prefix="vkvol-ttfp-") as tmp:
        argv = list(argv) if argv else ["render", "-o", os.path.join(tmp, "ttfp.png")]
        out_json = os.path.join(tmp, "stages.json")
        _run_once(argv, out_json)  # warm: Mesa's shader disk cache, the OS file cache
        records = [_run_once(argv, out_json)[0] for _ in range(runs)]
    first = statistics.median(r["first_pixel"] for r in records)
    cache = "disabled" if os.environ.get("MESA_SHADER_CACHE_DISABLE", "").lower() in ("1", "true") else "warm"
    return {
        "target_s": TARGET_S,
        "met": first <= TARGET_S,
        "runs": runs,
        "argv": argv,
        "mesa_shader_cache": cache,
        "first_pixel_s": {"median": first, "samples": [r["first_pixel"] for r in records]},
        "process_s": {"median": statistics.median(r["process"] for r in records),
                      "samples": [r["process"] for r in records]},
        "stages_s": {k: statistics.median(r["stages"].get(k, [0.0])[0] for r in records) for k in STAGES},
        # CPU seconds of the process (all its threads: lavapipe renders on several) in each step:
        # steadier than wall time on a loaded machine.
        "stages_cpu_s": {k: (statistics.median(r["stages"].get(k, [0.0, 0.0])[1] for r in records)
                             if k != "exit" else None) for k in STAGES},
        "device": records[0]["device"],
        # the ray caster's .spv: raycast.spv, or a lean one (layout.LEAN_MODULES) for a plain scene
        "raycast_module": records[0].get("raycast_module"),
    }


def format_ttfp(report: dict) -> str:
    """The report as a short table."""
    lines = [f"time to first pixel (vkvol {' '.join(report['argv'])}), {report['runs']} processes, "
             f"Mesa shader cache {report['mesa_shader_cache']}:",
             f"  first pixel {report['first_pixel_s']['median']:.3f} s (target {report['target_s']} s: "
             f"{'met' if report['met'] else 'missed'}), whole process {report['process_s']['median']:.3f} s, "
             f"ray caster {report['raycast_module']}"]
    lines.append(f"  {'step':16s} {'wall ms':>8s} {'CPU ms':>8s}")
    for k in STAGES:
        cpu = report["stages_cpu_s"][k]
        lines.append(f"  {k:16s} {report['stages_s'][k] * 1e3:8.1f} {'-' if cpu is None else f'{cpu * 1e3:.1f}':>8s}")
    return "\n".join(lines) + "\n"
