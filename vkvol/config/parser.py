"""The ``vkvol`` command line as argparse reads it: the parser of every subcommand, built from the
schema (:mod:`vkvol.config.schema`), and the rewriting of argv it needs. No command runs here:
:mod:`vkvol.cli.main` parses with it and dispatches."""

from __future__ import annotations

import argparse

from ..errors import one_line
from ..version import __version__
from . import schema
from .bench_flags import add_arguments as add_bench_arguments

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
  vkvol info scan.nrrd     also the volume's dimensions, spacing, world origin and axis codes
"""

VIEW_EXAMPLES = """\
examples:
  vkvol view                                           the built-in MRI head in a window
  vkvol view scan.nii --auto --cmap magma              the same flags as vkvol render
  vkvol view --scene scan.toml                         a scene file, or an image vkvol wrote

controls (docs/viewer.md): left drag orbits (the window's width = 180 degrees), right or middle
drag pans, the wheel zooms (1.1 per notch); r reset, m render mode, g gradient mode, t TF preset,
l lights, e environment, s snapshot (vkvol-view-001.png, ... with the scene), q or Esc closes.
The title shows the frame time; while dragging, frames are 1/4 size and refine when idle.
"""

BATCH_EXAMPLES = """\
examples:
  vkvol batch a.toml b.toml -o out/{scene}.png          two scene files, one after another
  vkvol batch head.toml --turntable 36 --workers 2 -o frames/{scene}_{frame:03d}.png
  vkvol batch head.toml --sweep "step=0.25;0.5;1" --scheduler tcp://host:8786
  vkvol batch head.toml --camera-path path.json -o f/{frame:03d}.png   a JSON list of per-frame keys
  vkvol batch *.toml --size 256x256 --workers 4         flags after the scenes override every scene

Each worker keeps one renderer and its last volumes; frames are written on this machine as they
arrive, each file atomically; the images equal a serial render's bit for bit (docs/scaling.md).
"""

#: Render flags that only say where a file goes: `vkvol view` has no output file.
VIEW_EXCLUDED = ("output", "aov", "turntable", "fps", "progress", "save_scene")

MAIN_EXAMPLES = """\
examples:
  vkvol render -o head.png      render the built-in MRI head
  vkvol render --help           every render option, with examples
  python -m vkvol info          the same as vkvol info

exit status: 0 done, 2 bad input (one line on stderr says what to fix), 1 a bug in vkvol, 130 interrupted
"""

#: Render settings that say where and how to write, not what to render: they stay out of scenes.
NOT_SCENE = tuple(f.name for f in schema.RENDER_FIELDS if not f.scene) + ("debug",)


class _Parser(argparse.ArgumentParser):
    """argparse that reports a bad command line as one line and exit code 2."""

    def error(self, message):
        # prog is "vkvol" or "vkvol render": the full command whose --help to read
        self.exit(2, f"vkvol: error: {one_line(message)} (see {self.prog} --help)\n")


def _value_type(field: schema.Field):
    """An argparse ``type`` that parses and checks the flag's text by the schema."""
    def parse(text: str):
        try:
            return field.from_text(text)
        except schema.FieldError as exc:
            raise argparse.ArgumentTypeError(str(exc)) from None
    parse.__name__ = field.name  # argparse names the type in some messages
    return parse


def _help(text: str) -> str:
    return text.replace("%", "%%")  # argparse %-formats help text (%(default)s)


def _add_switch(container, field: schema.Field, default) -> None:
    if field.off_flag is None:
        container.add_argument(*field.flags, dest=field.name, action="store_true", default=default,
                               help=_help(field.help))
    elif field.off_flag == "--no-" + field.flag[2:]:
        container.add_argument(*field.flags, dest=field.name, action=argparse.BooleanOptionalAction,
                               default=default, help=_help(field.help))
    else:  # two spellings, e.g. --two-sided / --one-sided: one or the other
        pair = container.add_mutually_exclusive_group()
        pair.add_argument(*field.flags, dest=field.name, action="store_true", default=default,
                          help=_help(field.help))
        pair.add_argument(field.off_flag, dest=field.name, action="store_false", default=default,
                          help=_help(field.off_help))


def _add_field(container, field: schema.Field, suppress: bool) -> None:
    """One schema field as an argparse argument; ``suppress``: no default, so that only the
    settings given on the command line appear in the parsed namespace."""
    default = argparse.SUPPRESS if suppress else field.default
    if field.kind == "bool":
        return _add_switch(container, field, default)
    kw = dict(default=default, type=_value_type(field), choices=field.choices, metavar=field.metavar,
              help=_help(field.help))
    if not field.flags:
        container.add_argument(field.name, nargs="?", **kw)
    else:
        container.add_argument(*field.flags, dest=field.name,
                               action="append" if field.kind == "strings" else "store", **kw)


def add_scene_arguments(p: argparse.ArgumentParser, fields=schema.RENDER_FIELDS, suppress: bool = False) -> None:
    """The flags of ``fields`` (default: every render setting), in argument groups and
    mutually exclusive groups as the schema arranges them."""
    groups: dict = {}  # group name -> argument group
    exclusive: dict = {}  # exclusive name -> mutually exclusive group
    for field in fields:
        group = groups.get(field.group)
        if group is None:
            group = groups[field.group] = p.add_argument_group(field.group or None)
        if field.exclusive is not None:
            if field.exclusive not in exclusive:
                exclusive[field.exclusive] = group.add_mutually_exclusive_group()
            group = exclusive[field.exclusive]
        _add_field(group, field, suppress)


def _add_debug(p: argparse.ArgumentParser) -> None:
    # The top-level --debug, accepted after the command too (vkvol render ... --debug).
    p.add_argument("--debug", action="store_true", default=argparse.SUPPRESS, help=argparse.SUPPRESS)


def build_parser(suppress: bool = False) -> argparse.ArgumentParser:
    """The ``vkvol`` parser; ``suppress``: render settings get no defaults (see given_options)."""
    ap = _Parser(prog="vkvol", description="Volume ray casting with Vulkan compute shaders.",
                 formatter_class=argparse.RawDescriptionHelpFormatter, epilog=MAIN_EXAMPLES)
    ap.add_argument("--version", action="version", version=f"vkvol {__version__}")
    ap.add_argument("--debug", action="store_true", help="show tracebacks")
    sub = ap.add_subparsers(dest="command", parser_class=_Parser, metavar="{render,view,batch,bench,info}")

    r = sub.add_parser("render", help="render a volume to an image, a turntable or a video",
                       formatter_class=argparse.RawDescriptionHelpFormatter, epilog=RENDER_EXAMPLES,
                       description="Render a volume (or the built-in MRI head) to PNG, EXR or TIFF,\n"
                                   "or a turntable of it to numbered frames, MP4 or GIF.")
    _add_debug(r)
    add_scene_arguments(r, suppress=suppress)

    v = sub.add_parser("view", help="turn a volume with the mouse in a window (needs vkvol[view])",
                       formatter_class=argparse.RawDescriptionHelpFormatter, epilog=VIEW_EXAMPLES,
                       description="Show a volume (or the built-in MRI head) in an interactive window,\n"
                                   "with the settings of vkvol render and its scene files.")
    _add_debug(v)
    v.add_argument("--canvas", default="auto", choices=("auto", "glfw", "qt", "pyside6", "pyqt6", "pyqt5", "wx"),
                   help="the window's toolkit (default: rendercanvas picks, glfw when installed)")
    add_scene_arguments(v, fields=tuple(f for f in schema.RENDER_FIELDS if f.name not in VIEW_EXCLUDED),
                        suppress=suppress)

    bt = sub.add_parser("batch", help="render many scene files, turntables or sweeps, on a Dask cluster",
                        formatter_class=argparse.RawDescriptionHelpFormatter, epilog=BATCH_EXAMPLES,
                        description="Render scene files (or images vkvol wrote) frame by frame, serially\n"
                                    "or on a Dask cluster (--workers N, --scheduler ADDRESS).")
    _add_debug(bt)
    bt.add_argument("scenes", nargs="+", metavar="SCENE", help="a .toml/.json scene file or an image vkvol wrote")
    add_scene_arguments(bt, fields=schema.BATCH_FIELDS)
    add_scene_arguments(bt, fields=tuple(f for f in schema.RENDER_FIELDS if f.scene and f.name != "volume"),
                        suppress=True)

    b = sub.add_parser("bench", help="compare gradient modes on speed, memory and accuracy",
                       formatter_class=argparse.RawDescriptionHelpFormatter, epilog=BENCH_EXAMPLES,
                       description="Compare gradient modes side by side (see docs/benchmarks.md).")
    add_bench_arguments(b)
    _add_debug(b)

    i = sub.add_parser("info", help="print the Vulkan device, limits and versions",
                       formatter_class=argparse.RawDescriptionHelpFormatter, epilog=INFO_EXAMPLES,
                       description="Print the Vulkan device vkvol would render on, its limits, and\n"
                                   "the versions of vkvol and its dependencies; given a volume file,\n"
                                   "also what vkvol reads from it.")
    i.add_argument("volume_file", nargs="?", default=None, metavar="FILE",
                   help="a volume file: also print its dimensions, spacing, world origin and axis codes")
    i.add_argument("--labels", metavar="TABLE|auto", default=None,
                   help="a label colour table (3D Slicer or ITK-SNAP) or auto: print it, and with FILE the "
                        "labels the volume holds and their voxel counts")
    i.add_argument("--validate", action="store_true", help="load the Vulkan validation layer")
    i.add_argument("--device", metavar="N", default=None,
                   help="the Vulkan device to describe: an index listed here, or a name substring")
    _add_debug(i)
    ap.commands = {"render": r, "view": v, "batch": bt, "bench": b, "info": i}  # so that errors can name the command's --help
    return ap


def parse(ap: argparse.ArgumentParser, argv: list[str]) -> argparse.Namespace:
    """``ap.parse_args(argv)``, but an unknown argument after a command is reported by that
    command's parser (argparse hands it up to the top one), so the message names its --help."""
    args, extra = ap.parse_known_args(argv)
    if extra:
        ap.commands.get(args.command, ap).error(f"unrecognized arguments: {' '.join(extra)}")
    if args.command in ("render", "view", "batch"):
        for field in schema.RENDER_FIELDS:
            # argparse drops a value of exactly "--" (--fov=--) and stores [] without calling the
            # type, which the settings would then choke on.
            value = getattr(args, field.name, None)
            if any(isinstance(v, list) for v in (value if field.kind == "strings" and value else [value])):
                ap.commands[args.command].error(f"argument {field.flag}: expected one argument")
    return args


def _option_fields(fields) -> dict[str, schema.Field | None]:
    """Every option string of the render command -> its field (None: takes no value)."""
    options: dict[str, schema.Field | None] = {"-h": None, "--help": None, "--debug": None}
    for field in fields:
        for flag in (*field.flags, *([field.off_flag] if field.off_flag else [])):
            options[flag] = field
    return options


def _resolve(token: str, options: dict):
    """The field of an option token as argparse reads it: an exact option string, or a unique
    prefix of long ones (argparse's abbreviations); None if none, several or a switch."""
    if token in options:
        return options[token]
    if not token.startswith("--"):
        return None
    matches = {id(f): f for o, f in options.items() if o.startswith(token)}
    return next(iter(matches.values())) if len(matches) == 1 else None


def join_signed_values(argv: list[str], fields=schema.RENDER_FIELDS) -> list[str]:
    """``--camera-pos -127,500,400`` -> ``--camera-pos=-127,500,400`` for the render and view commands.

    argparse takes any argument that starts with ``-`` and is not a plain negative number
    (``-127,500,400``, ``-5x10``, ``-1e3``, ``-500:1,0,0``) for a flag and then reports
    "expected one argument"; world coordinates and windows are often negative. Each value of a
    field the schema calls ``signed`` is joined to its flag with ``=``, which argparse always
    takes as the value. Arguments before the command, after ``--`` and of other
    commands are left alone.
    """
    command = next((k for k, a in enumerate(argv) if not a.startswith("-")), None)
    if command is None or argv[command] not in ("render", "view", "batch"):
        return list(argv)
    if argv[command] == "batch":
        fields = tuple(fields) + schema.BATCH_FIELDS
    options = _option_fields(fields)
    out, rest = list(argv[:command + 1]), iter(argv[command + 1:])
    for token in rest:
        out.append(token)
        if token == "--":
            out.extend(rest)
            break
        field = _resolve(token, options) if token.startswith("-") and "=" not in token else None
        if field is None or not field.takes_value:
            continue
        value = next(rest, None)
        if value is None:
            break
        # A value that is itself an option is left for argparse to report as a missing value.
        if field.signed and value.startswith("-") and not value.startswith("--") and value not in options:
            out[-1] = f"{token}={value}"
        else:
            out.append(value)
    return out


def given_options(argv) -> set[str]:
    """The destinations set on the command line itself (not by a default), so that they can win
    over a scene file: the same arguments parsed again by a parser without defaults."""
    return set(vars(parse(build_parser(suppress=True), argv)))


def scene_fields() -> dict:
    """The keys of a scene file (:func:`vkvol.config.schema.scene_fields`)."""
    return schema.scene_fields()
