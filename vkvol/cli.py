"""The ``vkvol`` command: render, bench, info. Argument parsing only; no math in here."""

from __future__ import annotations

import argparse
import os
import sys
import traceback

from . import __version__
from .errors import VkvolError

DEFAULT_OUTPUT = "vkvol.png"

RENDER_EXAMPLES = """\
examples:
  vkvol render -o head.png                             the built-in MRI head, shaded
  vkvol render phantom:marschner-lobb:128 --mode iso --iso 0.5 -o ml.png
  vkvol render scan.nrrd --tf ct-bone --gradient central4 --light headlight --fill -o bone.png
  vkvol render phantom:sphere --mode mip --tf grayscale --ortho 80 -o mip.exr
  vkvol render vol.raw --shape 256,256,128 --dtype uint16 --spacing 0.5,0.5,1 -o vol.png
  vkvol render scan.nii --auto --cmap magma --opacity 0:0,0.3:0,0.5:0.8,1:1 -o scan.png

turntables and videos (the volume is uploaded once; each frame turns the camera 360/N degrees):
  vkvol render --turntable 36 -o frames/head_%03d.png  head_000.png .. head_035.png
  vkvol render --turntable 72 --fps 24 -o head.mp4     needs pip install 'vkvol[video]'
  vkvol render --turntable 36 -o head.gif

scenes (.toml or .json files holding the flags by long name, dashes as underscores):
  vkvol render scan.nii --auto --save-scene scan.toml -o scan.png
  vkvol render --scene scan.toml --azimuth 120 -o side.png   flags given win over the file
  vkvol render --scene scan.png -o again.png           every image vkvol writes carries its scene

  a scene file, e.g. scan.toml (relative paths are relative to the file):
    volume = "scan.nii"
    cmap = "magma"
    opacity = "0:0,0.3:0,0.5:0.8,1:1"
    size = [256, 256]
    light = ["headlight", "directional:1,0,0:0.5"]
    no_jitter = true
"""

BENCH_EXAMPLES = """\
examples:
  vkvol bench --quick                                  a smoke test of every gradient mode
  vkvol bench --modes central,central4,precomputed --scenes sphere:iso,head
  vkvol bench --json bench.json --markdown bench.md --sheet sheet.png
"""

INFO_EXAMPLES = """\
examples:
  vkvol info               the device, its limits, and the versions of vkvol's dependencies
  vkvol info --validate    the same with the Vulkan validation layer (checks that it is installed)
"""

MAIN_EXAMPLES = """\
examples:
  vkvol render -o head.png      render the built-in MRI head
  vkvol render --help           every render option, with examples
  python -m vkvol info          the same as vkvol info

exit status: 0 done, 2 bad input (one line on stderr says what to fix), 1 a bug in vkvol, 130 interrupted
"""

# Render flags that say where and how to write, not what to render: they stay out of scenes.
NOT_SCENE = ("output", "aov", "turntable", "fps", "progress", "scene", "save_scene", "validate", "debug")


class _Parser(argparse.ArgumentParser):
    """argparse that reports a bad command line as one line and exit code 2."""

    def error(self, message):
        self.exit(2, f"vkvol: error: {message} (see vkvol {self.prog.split()[-1]} --help)\n")


class Numbers:
    """argparse type: ``count`` numbers in one argument (``1,1,2``; sizes ``512x512``).

    ``count``, ``element`` and ``describe`` also tell :mod:`vkvol.scenefile` what a scene file's
    value for the flag looks like (a list of ``count`` numbers, or this same text).
    """

    def __init__(self, count: int, element: type = float, flag: str = "", sep: str = ",",
                 positive: bool = False):
        self.count, self.element, self.flag, self.sep, self.positive = count, element, flag, sep, positive
        self.words = "integers" if element is int else "numbers"
        self.describe = ("[width, height] or 'WxH', e.g. [512, 512]" if sep == "x"
                         else f"a list of {count} {self.words}")

    def __call__(self, text: str):
        hint = (f"size must be WxH, e.g. 512x512, got {text!r}" if self.sep == "x"
                else f"{self.flag} must be {self.count} comma-separated {self.words}, got {text!r}")
        try:
            vals = tuple(self.element(v) for v in str(text).lower().split(self.sep))
        except ValueError:
            raise argparse.ArgumentTypeError(hint) from None
        if len(vals) != self.count:
            raise argparse.ArgumentTypeError(hint)
        if self.positive and min(vals) <= 0:
            raise argparse.ArgumentTypeError(f"size must be positive, got {text!r}")
        return vals


def _frames(text: str) -> int:
    try:
        n = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a whole number of frames, got {text!r}") from None
    if n < 1:
        raise argparse.ArgumentTypeError(f"must be at least 1 frame, got {n}")
    return n


def add_scene_arguments(p: argparse.ArgumentParser) -> None:
    """Flags shared by render and bench-like commands: volume, TF, camera, shading, lights."""
    g = p.add_argument_group("volume")
    g.add_argument("volume", nargs="?", default=None,
                   help="volume file (.npy/.npz/.nrrd/.nii/.vti/.raw/.tif or a DICOM folder) or "
                        "phantom:NAME[:SIZE] (head, sphere, marschner-lobb, torus); default: the MRI head")
    g.add_argument("--spacing", type=Numbers(3, float, "--spacing"), metavar="SX,SY,SZ",
                   help="voxel spacing (overrides the file)")
    g.add_argument("--origin", type=Numbers(3, float, "--origin"), metavar="X,Y,Z",
                   help="world position of voxel 0,0,0")
    g.add_argument("--shape", type=Numbers(3, int, "--shape"), metavar="X,Y,Z", help="raw files: voxel counts")
    g.add_argument("--dtype", help="raw files: voxel type, e.g. uint16")
    g.add_argument("--endian", choices=("little", "big"), default="little", help="raw files: byte order")
    g.add_argument("--frame", type=int, default=0, help="4D NIfTI: which volume")

    g = p.add_argument_group("classification")
    g.add_argument("--mode", default="dvr", choices=("dvr", "mip", "minip", "average", "iso"))
    colors = g.add_mutually_exclusive_group()
    colors.add_argument("--tf", default=None,
                        help="transfer-function preset or ParaView JSON file (default: default)")
    colors.add_argument("--cmap", metavar="NAME",
                        help="colours from a matplotlib colour map, e.g. viridis, magma, bone (needs "
                             "matplotlib); opacity from --opacity, default a ramp 0:0,1:1")
    g.add_argument("--opacity", metavar="X:A,...",
                   help="opacity points x:a (x in the window, 0..1), e.g. 0:0,0.3:0,0.5:0.8,1:1; "
                        "replaces the opacity of --tf or --cmap")
    tf2d = g.add_mutually_exclusive_group()
    tf2d.add_argument("--tf2d", metavar="FILE.png|FILE.exr",
                      help="2D transfer function over (value, gradient magnitude) painted as an RGBA "
                           "image: columns the window 0..1 left to right, rows |grad u| from 0 at the "
                           "bottom to --tf2d-max at the top; colour sRGB-decoded for 8/16-bit files, "
                           "alpha (opacity per voxel) as stored; replaces --tf for DVR samples")
    tf2d.add_argument("--tf2d-box", action="append", metavar="U0,U1,M0,M1:R,G,B,A",
                      help="repeatable: a 2D transfer function of boxes over u (window 0..1) and "
                           "|grad u| (window widths per voxel), later boxes over earlier ones, "
                           "e.g. 0,1,0.05,10:1,0.9,0.8,0.3 keeps only edges")
    g.add_argument("--tf2d-max", type=float, metavar="M",
                   help="|grad u| of the top row of --tf2d / the table of --tf2d-box (default: the "
                        "99th percentile of the volume's |grad u|)")
    g.add_argument("--range", type=Numbers(2, float, "--range"), metavar="LO,HI",
                   help="value window the TF spans (default: the TF's domain, else the data range)")
    g.add_argument("--auto", action="store_true",
                   help="window from the histogram: from the Otsu threshold between background and "
                        "material to the data maximum, so the background is clear and the TF spans "
                        "the material; --range wins over it")
    g.add_argument("--step", type=float, default=0.5, help="ray step in voxels (default 0.5)")
    g.add_argument("--iso", action="append", metavar="V[:r,g,b[,a]]",
                   help="iso value(s) in data units; repeatable; V1,V2 or V:r,g,b,a")
    g.add_argument("--ert", type=float, default=0.99, help="early ray termination alpha (default 0.99)")
    g.add_argument("--seed", type=int, default=0, help="jitter seed")
    g.add_argument("--no-jitter", action="store_true", help="start every ray exactly at the volume")

    g = p.add_argument_group("camera")
    g.add_argument("--azimuth", type=float, default=None, help="orbit azimuth in degrees (default 60)")
    g.add_argument("--elevation", type=float, default=None, help="orbit elevation in degrees (default 20)")
    g.add_argument("--zoom", type=float, default=None, help="orbit zoom (>1 is closer)")
    g.add_argument("--camera-pos", type=Numbers(3, float, "--camera-pos"), metavar="X,Y,Z")
    g.add_argument("--camera-target", type=Numbers(3, float, "--camera-target"), metavar="X,Y,Z")
    g.add_argument("--up", type=Numbers(3, float, "--up"), metavar="X,Y,Z", help="camera up (default 0,0,1)")
    proj = g.add_mutually_exclusive_group()
    proj.add_argument("--fov", type=float, default=30.0, help="vertical field of view in degrees")
    proj.add_argument("--ortho", type=float, metavar="HEIGHT", help="orthographic with this world height")

    g = p.add_argument_group("shading")
    g.add_argument("--gradient", default="central",
                   choices=("none", "central", "forward", "backward", "central4", "precomputed",
                            "precomputed16", "directional-forward", "directional-backward",
                            "directional-central"),
                   help="gradient estimation (default central)")
    g.add_argument("--gradient-step", type=float, default=1.0, help="difference step h in voxels")
    g.add_argument("--gradient-threshold", type=float, default=1e-3,
                   help="|grad| below which samples stay unlit (windowed units per voxel)")
    g.add_argument("--gradient-of", choices=("value", "opacity"), default="value")
    g.add_argument("--gradient-opacity", metavar="M:F,...",
                   help="modulate opacity by a piecewise-linear g(|grad|), e.g. 0:0,0.05:1")
    g.add_argument("--ka", type=float, default=0.1)
    g.add_argument("--kd", type=float, default=0.7)
    g.add_argument("--ks", type=float, default=0.2)
    g.add_argument("--shininess", type=float, default=32.0)
    g.add_argument("--specular", choices=("blinn", "phong"), default="blinn")
    g.add_argument("--light", action="append", metavar="SPEC",
                   help="repeatable: headlight[:I] | directional:dx,dy,dz[:I][:r,g,b][:camera] | "
                        "point:x,y,z[:I][:att=c,l,q] (default: one headlight)")
    g.add_argument("--lights", choices=("none",), help="no Blinn/Phong lights (environment only)")
    g.add_argument("--fill", action="store_true", help="add a dim fill light from the upper left")
    sided = g.add_mutually_exclusive_group()
    sided.add_argument("--two-sided", dest="two_sided", action="store_true", default=True)
    sided.add_argument("--one-sided", dest="two_sided", action="store_false")

    g = p.add_argument_group("environment")
    g.add_argument("--env", help="environment: sky, studio, white, a lat-long/cross image or a folder of faces")
    g.add_argument("--env-intensity", type=float, default=1.0)
    g.add_argument("--env-rotate", type=float, default=0.0, help="degrees about the up axis")
    g.add_argument("--env-up", type=Numbers(3, float, "--env-up"), default=(0.0, 0.0, 1.0), metavar="X,Y,Z",
                   help="world direction of the environment's up (default 0,0,1)")
    g.add_argument("--env-blur", type=float, default=0.0, help="reflection roughness 0..1 (mip level)")
    g.add_argument("--env-background", action="store_true", help="show the environment behind the volume")
    g.add_argument("--env-emission", action="store_true",
                   help="add environment light as emission onto the TF colour (classic) instead of "
                        "lighting the material")
    g.add_argument("--env-size", type=int, default=128, help="cube face size for loaded environments")

    g = p.add_argument_group("device")
    g.add_argument("--validate", action="store_true", help="run with the Vulkan validation layer")
    g.add_argument("--precision", choices=("auto", "half"), default="auto",
                   help="half: float volumes as R16F (faster on a CPU, less precise)")


def build_parser() -> argparse.ArgumentParser:
    ap = _Parser(prog="vkvol", description="Volume ray casting with Vulkan compute shaders.",
                 formatter_class=argparse.RawDescriptionHelpFormatter, epilog=MAIN_EXAMPLES)
    ap.add_argument("--version", action="version", version=f"vkvol {__version__}")
    ap.add_argument("--debug", action="store_true", help="show tracebacks")
    sub = ap.add_subparsers(dest="command", parser_class=_Parser, metavar="{render,bench,info}")

    r = sub.add_parser("render", help="render a volume to an image, a turntable or a video",
                       formatter_class=argparse.RawDescriptionHelpFormatter, epilog=RENDER_EXAMPLES,
                       description="Render a volume (or the built-in MRI head) to PNG, EXR or TIFF,\n"
                                   "or a turntable of it to numbered frames, MP4 or GIF.")
    g = r.add_argument_group("output")
    g.add_argument("-o", "--output", default=DEFAULT_OUTPUT,
                   help=f"output .png/.exr/.tif (default {DEFAULT_OUTPUT}); with --turntable a pattern "
                        "such as frames/f_%%03d.png, or .mp4/.gif")
    g.add_argument("--size", type=Numbers(2, int, sep="x", positive=True), default=(512, 512), metavar="WxH",
                   help="WxH (default 512x512)")
    g.add_argument("--background", type=Numbers(3, float, "--background"), default=(0.0, 0.0, 0.0),
                   metavar="R,G,B", help="linear background colour for PNG/TIFF/video (default black)")
    g.add_argument("--aov", help="extra EXR channels: any of normal,position,depth,alpha")
    g.add_argument("--turntable", type=_frames, metavar="N",
                   help="N frames, the camera's azimuth turning 360/N degrees from one to the next")
    g.add_argument("--fps", type=float, default=24.0, help="frames per second of .mp4/.gif (default 24)")
    g.add_argument("--progress", action=argparse.BooleanOptionalAction, default=None,
                   help="turntable progress bar on stderr: always / never (default: once it runs "
                        "longer than a second)")
    g.add_argument("--scene", metavar="FILE",
                   help="read settings from a .toml/.json scene file or a vkvol image; flags win")
    g.add_argument("--save-scene", metavar="OUT", help="write the effective settings to OUT.toml or OUT.json")
    r.add_argument("--debug", action="store_true", default=argparse.SUPPRESS, help=argparse.SUPPRESS)
    add_scene_arguments(r)

    b = sub.add_parser("bench", help="compare gradient modes on speed, memory and accuracy",
                       formatter_class=argparse.RawDescriptionHelpFormatter, epilog=BENCH_EXAMPLES,
                       description="Compare gradient modes side by side (see docs/benchmarks.md).")
    from .bench import add_arguments as add_bench_arguments
    add_bench_arguments(b)
    b.add_argument("--debug", action="store_true", default=argparse.SUPPRESS, help=argparse.SUPPRESS)

    i = sub.add_parser("info", help="print the Vulkan device, limits and versions",
                       formatter_class=argparse.RawDescriptionHelpFormatter, epilog=INFO_EXAMPLES,
                       description="Print the Vulkan device vkvol would render on, its limits, and\n"
                                   "the versions of vkvol and its dependencies.")
    i.add_argument("--validate", action="store_true", help="load the Vulkan validation layer")
    i.add_argument("--debug", action="store_true", default=argparse.SUPPRESS, help=argparse.SUPPRESS)
    return ap


def _subparsers(ap: argparse.ArgumentParser) -> dict[str, argparse.ArgumentParser]:
    action = next(a for a in ap._actions if isinstance(a, argparse._SubParsersAction))
    return action.choices


def given_options(argv) -> set[str]:
    """The destinations set on the command line itself (not by a default), so that they can win
    over a scene file: the same arguments parsed again with every default suppressed."""
    ap = build_parser()
    for p in [ap, *_subparsers(ap).values()]:
        for action in p._actions:  # argparse has no public way to list or change all defaults
            action.default = argparse.SUPPRESS
    return set(vars(ap.parse_args(argv)))


def scene_fields() -> dict:
    """The keys of a scene file: the render flags, less those in NOT_SCENE; what to render
    (volume first) before how large an image to make of it."""
    from .scenefile import fields_from_parser
    fields = fields_from_parser(_subparsers(build_parser())["render"], exclude=NOT_SCENE)
    image = ("size", "background")
    return {k: fields[k] for k in sorted(fields, key=lambda k: k in image)}


def main(argv=None) -> int:
    """Run the ``vkvol`` command line (``argv`` default: ``sys.argv[1:]``); returns the exit status."""
    ap = build_parser()
    argv = sys.argv[1:] if argv is None else list(map(str, argv))
    args = ap.parse_args(argv)
    if args.command is None:
        ap.print_help()
        return 2
    try:
        if args.command == "render":
            from .commands import render_command
            return render_command(args, scene_fields(), given_options(argv))
        if args.command == "bench":
            from .bench import bench_command
            return bench_command(args)
        from .commands import info_command
        return info_command(args)
    except VkvolError as exc:
        if args.debug:
            traceback.print_exc()
        print(f"vkvol: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("vkvol: interrupted", file=sys.stderr)
        return 130
    except Exception as exc:  # a bug in vkvol: one line unless --debug
        if args.debug or os.environ.get("VKVOL_DEBUG"):
            traceback.print_exc()
        print(f"vkvol: internal error: {type(exc).__name__}: {exc} (rerun with --debug and report it)",
              file=sys.stderr)
        return 1


if __name__ == "__main__":
    sys.exit(main())
