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
  vkvol render -o head.png                         the built-in MRI head, shaded
  vkvol render phantom:marschner-lobb:128 --mode iso --iso 0.5 -o ml.png
  vkvol render scan.nrrd --tf ct-bone --gradient central4 --light headlight --fill -o bone.png
  vkvol render phantom:sphere --mode mip --tf grayscale --ortho 80 -o mip.exr
  vkvol render vol.raw --shape 256,256,128 --dtype uint16 --spacing 0.5,0.5,1 -o vol.png
"""


class _Parser(argparse.ArgumentParser):
    """argparse that reports a bad command line as one line and exit code 2."""

    def error(self, message):
        self.exit(2, f"vkvol: error: {message} (see vkvol {self.prog.split()[-1]} --help)\n")


def _floats(n: int, what: str):
    def parse(text: str):
        try:
            vals = tuple(float(v) for v in text.split(","))
        except ValueError:
            raise argparse.ArgumentTypeError(f"{what} must be {n} comma-separated numbers, got {text!r}")
        if len(vals) != n:
            raise argparse.ArgumentTypeError(f"{what} must be {n} comma-separated numbers, got {text!r}")
        return vals
    return parse


def _size(text: str):
    try:
        w, h = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"size must be WxH, e.g. 512x512, got {text!r}")
    if w <= 0 or h <= 0:
        raise argparse.ArgumentTypeError(f"size must be positive, got {text!r}")
    return w, h


def _ints(n: int, what: str):
    def parse(text: str):
        try:
            vals = tuple(int(v) for v in text.split(","))
        except ValueError:
            raise argparse.ArgumentTypeError(f"{what} must be {n} comma-separated integers, got {text!r}")
        if len(vals) != n:
            raise argparse.ArgumentTypeError(f"{what} must be {n} comma-separated integers, got {text!r}")
        return vals
    return parse


def add_scene_arguments(p: argparse.ArgumentParser) -> None:
    """Flags shared by render and bench-like commands: volume, TF, camera, shading, lights."""
    g = p.add_argument_group("volume")
    g.add_argument("volume", nargs="?", default=None,
                   help="volume file (.npy/.npz/.nrrd/.nii/.vti/.raw/.tif or a DICOM folder) or "
                        "phantom:NAME[:SIZE] (head, sphere, marschner-lobb, torus); default: the MRI head")
    g.add_argument("--spacing", type=_floats(3, "--spacing"), help="voxel spacing sx,sy,sz (overrides the file)")
    g.add_argument("--origin", type=_floats(3, "--origin"), help="world position of voxel 0,0,0")
    g.add_argument("--shape", type=_ints(3, "--shape"), help="raw files: voxel counts X,Y,Z")
    g.add_argument("--dtype", help="raw files: voxel type, e.g. uint16")
    g.add_argument("--endian", choices=("little", "big"), default="little", help="raw files: byte order")
    g.add_argument("--frame", type=int, default=0, help="4D NIfTI: which volume")

    g = p.add_argument_group("classification")
    g.add_argument("--mode", default="dvr", choices=("dvr", "mip", "minip", "average", "iso"))
    g.add_argument("--tf", default=None, help="transfer-function preset or ParaView JSON file (default: default)")
    g.add_argument("--range", type=_floats(2, "--range"), metavar="LO,HI",
                   help="value window the TF spans (default: the TF's domain, else the data range)")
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
    g.add_argument("--camera-pos", type=_floats(3, "--camera-pos"), metavar="X,Y,Z")
    g.add_argument("--camera-target", type=_floats(3, "--camera-target"), metavar="X,Y,Z")
    g.add_argument("--up", type=_floats(3, "--up"), metavar="X,Y,Z", help="camera up (default 0,0,1)")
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
    g.add_argument("--env-up", type=_floats(3, "--env-up"), default=(0.0, 0.0, 1.0), metavar="X,Y,Z",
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
    ap = _Parser(prog="vkvol", description="Volume ray casting with Vulkan compute shaders.")
    ap.add_argument("--version", action="version", version=f"vkvol {__version__}")
    ap.add_argument("--debug", action="store_true", help="show tracebacks")
    sub = ap.add_subparsers(dest="command", parser_class=_Parser, metavar="{render,bench,info}")

    r = sub.add_parser("render", help="render a volume to an image",
                       formatter_class=argparse.RawDescriptionHelpFormatter, epilog=RENDER_EXAMPLES,
                       description="Render a volume (or the built-in MRI head) to PNG, EXR or TIFF.")
    r.add_argument("-o", "--output", default=DEFAULT_OUTPUT, help=f"output .png/.exr/.tif (default {DEFAULT_OUTPUT})")
    r.add_argument("--size", type=_size, default=(512, 512), help="WxH (default 512x512)")
    r.add_argument("--background", type=_floats(3, "--background"), default=(0.0, 0.0, 0.0),
                   metavar="R,G,B", help="linear background colour for PNG/TIFF (default black)")
    r.add_argument("--aov", help="extra EXR channels: any of normal,position,depth,alpha")
    r.add_argument("--debug", action="store_true", default=argparse.SUPPRESS, help=argparse.SUPPRESS)
    add_scene_arguments(r)

    b = sub.add_parser("bench", help="compare gradient modes on speed, memory and accuracy",
                       description="Compare gradient modes side by side (see docs/benchmarks.md).")
    from .bench import add_arguments as add_bench_arguments
    add_bench_arguments(b)
    b.add_argument("--debug", action="store_true", default=argparse.SUPPRESS, help=argparse.SUPPRESS)

    i = sub.add_parser("info", help="print the Vulkan device, limits and versions")
    i.add_argument("--validate", action="store_true")
    i.add_argument("--debug", action="store_true", default=argparse.SUPPRESS, help=argparse.SUPPRESS)
    return ap


def main(argv=None) -> int:
    ap = build_parser()
    args = ap.parse_args(argv)
    if args.command is None:
        ap.print_help()
        return 2
    try:
        if args.command == "render":
            from .commands import render_command
            return render_command(args)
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
