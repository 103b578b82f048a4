"""``vkvol bench --ttfp``: the time to first pixel of ``vkvol render``, and where it goes.

Each run is a fresh process running the real command (``vkvol.cli.main(["render", ...])``), with
timers wrapped around the steps it takes: interpreter start, imports (vkvol, then the Vulkan
binding), the scene (arguments, volume, settings), instance and device, shader modules and
pipelines, the volume's upload, the brick pass, the frame, the PNG, the renderer's close (which
saves the pipeline cache) and the interpreter's exit. The first pixel is the written PNG. A
first, untimed run warms Mesa's shader disk cache (``~/.cache/mesa_shader_cache`` unless
``MESA_SHADER_CACHE_DIR`` says otherwise), which is what a user's second command finds; lavapipe
keeps nothing in a ``VkPipelineCache`` (docs/performance.md), so the disk cache is the only one
that counts on it.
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
_LAUNCH = "VKVOL_TTFP_LAUNCH"


def _timed(owner, name: str, totals: dict, key: str, depth: list) -> None:
    """Wrap ``owner.name`` so that its outermost calls add their wall and CPU time to
    ``totals[key]`` ([wall, cpu]) and count as nested time of any enclosing timed call (which then
    reports only its own)."""
    original = getattr(owner, name)

    def wrapper(*args, **kwargs):
        t0, c0 = time.perf_counter(), time.process_time()
        depth.append([0.0, 0.0])
        try:
            return original(*args, **kwargs)
        finally:
            inner = depth.pop()
            dt, dc = time.perf_counter() - t0, time.process_time() - c0
            total = totals.setdefault(key, [0.0, 0.0])
            total[0] += dt - inner[0]
            total[1] += dc - inner[1]
            if depth:
                depth[-1][0] += dt
                depth[-1][1] += dc

    setattr(owner, name, wrapper)


def child_main(start_wall: float, start_cpu: float) -> int:
    """The timed process: ``python -c '...; child_main(wall, cpu)' OUT.json render ARGS...``
    (run by :func:`run_ttfp`); ``start_wall``/``start_cpu`` are taken before vkvol is imported."""
    out, argv = sys.argv[1], sys.argv[2:]
    # Interpreter start: wall from the parent's launch, CPU of this process until then.
    stages = {"python_start": [start_wall - float(os.environ.get(_LAUNCH, start_wall)), start_cpu]}
    from ..cli import main as cli, commands
    from ..util import video
    from ..render import renderer  # noqa: F401  (commands: what `render` imports)
    stages["import_vkvol"] = [time.time() - start_wall, time.process_time() - start_cpu]
    t, c = time.perf_counter(), time.process_time()
    from .. import gpu
    stages["import_vulkan"] = [time.perf_counter() - t, time.process_time() - c]
    depth: list = []
    for owner, name, key in ((gpu.Context, "__init__", "instance_device"), (gpu.Program, "__init__", "pipelines"),
                             (gpu.Program, "pipeline", "pipelines"), (renderer.Renderer, "upload", "upload"),
                             (renderer.Renderer, "_run_brick_ranges", "brick_pass"),
                             (renderer.Renderer, "render", "frame"), (video.ImageFrames, "add", "png"),
                             (video.ImageFrames, "close", "png"), (renderer.Renderer, "close", "close"),
                             (cli, "main", "scene")):
        _timed(owner, name, stages, key, depth)
    written = {}
    add = video.ImageFrames.add

    def add_and_mark(self, *args, **kwargs):
        add(self, *args, **kwargs)
        written.setdefault("first_pixel", time.time())

    video.ImageFrames.add = add_and_mark
    choose = renderer.Renderer._raycast_program

    def choose_and_note(self, constants):
        # which ray caster the first frame used: raycast.spv or a lean module (layout.LEAN_MODULES)
        program = choose(self, constants)
        written.setdefault("raycast_module", next((k for k, v in self._programs.items() if v is program),
                                                  "raycast.spv"))
        return program

    renderer.Renderer._raycast_program = choose_and_note
    code = cli.main(argv)
    end = time.time()
    record = {"code": code, "stages": stages, "end": end,
              "first_pixel": written.get("first_pixel"), "raycast_module": written.get("raycast_module")}
    Path(out).write_text(json.dumps(record))
    return code


def _run_once(argv: list, out_json: str) -> tuple[dict, float]:
    env = dict(os.environ)
    env[_LAUNCH] = repr(time.time())
    launch = float(env[_LAUNCH])
    stub = ("import time; w, c = time.time(), time.process_time(); import sys; "
            "from vkvol.bench.ttfp import child_main; sys.exit(child_main(w, c))")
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
