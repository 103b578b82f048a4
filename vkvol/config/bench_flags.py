"""The ``vkvol bench`` flags, declared here so that the parser (:mod:`vkvol.config.parser`) holds
every command's flags without importing the bench (:mod:`vkvol.bench.harness` runs it), and the
bench defaults their help names."""

from __future__ import annotations

from ..contract.modes import GRADIENTS
from ..sources.phantoms import ANALYTIC

DEFAULT_SCENES = ("marschner-lobb", "sphere", "head")
DEFAULT_STEP = 0.5


def add_arguments(p) -> None:
    """Add the ``vkvol bench`` flags to an argparse parser."""
    p.add_argument("--modes", metavar="LIST",
                   help=f"comma-separated gradient modes (default: all: {', '.join(GRADIENTS)})")
    p.add_argument("--scenes", metavar="LIST",
                   help=f"comma-separated NAME[:iso|:dvr] from head, {', '.join(ANALYTIC)} "
                        f"(default {','.join(DEFAULT_SCENES)})")
    p.add_argument("--size", metavar="WxH", help="image WxH (default 512x512; --quick 96x96)")
    p.add_argument("--volume-size", metavar="N",
                   help="voxels per axis of the analytic phantoms (default 256; --quick 48)")
    p.add_argument("--repeat", metavar="K", help="timed frames after one warm-up (default 10; --quick 2)")
    p.add_argument("--step", metavar="S", default=str(DEFAULT_STEP),
                   help=f"ray step in voxels (default {DEFAULT_STEP})")
    p.add_argument("--quick", action="store_true", help="small sizes for a smoke test (96x96, 48^3, 2 frames)")
    p.add_argument("--json", metavar="OUT.json", help="write all figures as JSON (schema in docs/benchmarks.md)")
    p.add_argument("--markdown", metavar="OUT.md", help="write the tables as Markdown")
    p.add_argument("--plot", metavar="OUT.png",
                   help="chart of GPU time vs error per mode: .png, .pdf or .svg (needs vkvol[plot])")
    p.add_argument("--sheet", metavar="OUT.png", help="contact sheet of all modes with error heat maps")
    p.add_argument("--shadows", action="store_true",
                   help="instead: time --shadows none/rays/volume on the head and measure light volumes "
                        "against shadow rays (docs/shadows.md)")
    p.add_argument("--ttfp", action="store_true",
                   help="instead: time `vkvol render` (the default scene) from launch to the written PNG in "
                        "--repeat fresh processes (default 5) on a warm Mesa shader cache, step by step "
                        "(docs/performance.md)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar on stderr")
    p.add_argument("--validate", action="store_true", help="run with the Vulkan validation layer")
