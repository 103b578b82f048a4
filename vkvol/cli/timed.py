"""The timed child process of ``vkvol bench --ttfp`` (:mod:`vkvol.bench.ttfp`): the real command
run in-process, with timers wrapped around the steps it takes.

Started as ``python -c 'import time; w, c = time.time(), time.process_time(); ...;
from vkvol.cli.timed import child_main; sys.exit(child_main(w, c))' OUT.json render ARGS...``;
importing this module is the ``import_vkvol`` step (it imports what ``vkvol render`` does)."""

from __future__ import annotations

import json
import os
import sys
import time
from pathlib import Path

from ..bench.ttfp import LAUNCH
from ..rendering import executors, programs, renderer
from . import video
from . import commands  # noqa: F401  (what `render` imports: timed as import_vkvol)
from . import main as cli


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
    (run by :func:`vkvol.bench.ttfp.run_ttfp`); ``start_wall``/``start_cpu`` are taken before
    vkvol is imported."""
    out, argv = sys.argv[1], sys.argv[2:]
    # Interpreter start: wall from the parent's launch, CPU of this process until then.
    stages = {"python_start": [start_wall - float(os.environ.get(LAUNCH, start_wall)), start_cpu]}
    stages["import_vkvol"] = [time.time() - start_wall, time.process_time() - start_cpu]
    t, c = time.perf_counter(), time.process_time()
    from .. import gpu  # the Vulkan binding, timed on its own (import vkvol never loads libvulkan)
    stages["import_vulkan"] = [time.perf_counter() - t, time.process_time() - c]
    depth: list = []
    for owner, name, key in ((gpu.Context, "__init__", "instance_device"), (gpu.Program, "__init__", "pipelines"),
                             (gpu.Program, "pipeline", "pipelines"), (renderer.Renderer, "upload", "upload"),
                             (executors.Executors, "run_brick_ranges", "brick_pass"),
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
    choose = programs.Programs.raycast_program

    def choose_and_note(self, constants):
        # which ray caster the first frame used: raycast.spv or a lean module (layout.LEAN_MODULES)
        program = choose(self, constants)
        written.setdefault("raycast_module", next((k for k, v in self.programs.items() if v is program),
                                                  "raycast.spv"))
        return program

    programs.Programs.raycast_program = choose_and_note
    code = cli.main(argv)
    end = time.time()
    record = {"code": code, "stages": stages, "end": end,
              "first_pixel": written.get("first_pixel"), "raycast_module": written.get("raycast_module")}
    Path(out).write_text(json.dumps(record))
    return code
