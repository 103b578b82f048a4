"""The ``vkvol`` command: render, view, batch, bench, info. Parses argv (:mod:`vkvol.config.parser`),
runs the command's body and turns what escapes it into one line and an exit status."""

from __future__ import annotations

import os
import signal
import sys
import threading
import traceback

from ..bench.harness import bench_command
from ..config.parser import build_parser, given_options, join_signed_values, parse, scene_fields
from ..errors import VkvolError, one_line
from . import commands


def main(argv=None) -> int:
    """Run the ``vkvol`` command line (``argv`` default: ``sys.argv[1:]``); returns the exit status."""
    ap = build_parser()
    argv = join_signed_values(sys.argv[1:] if argv is None else list(map(str, argv)))
    args = parse(ap, argv)
    if args.command is None:
        ap.print_help()
        return 2
    previous = _catch_termination()
    try:
        if args.command == "render":
            code = commands.render_command(args, scene_fields(), given_options(argv))
        elif args.command == "view":
            # rendercanvas and glfw (the "view" extra): the viewer loads only for `vkvol view`, as
            # vkvol.Viewer does, so the other commands neither need the extra nor wait for it
            from ..viewer.command import view_command
            code = view_command(args, scene_fields(), given_options(argv))
        elif args.command == "batch":
            code = commands.batch_command(args)
        elif args.command == "bench":
            code = bench_command(args)
        else:
            code = commands.info_command(args)
        sys.stdout.flush()  # here, not at exit, so a reader that left is caught below
        return code
    except VkvolError as exc:
        if args.debug:
            traceback.print_exc()
        print(f"vkvol: error: {one_line(exc)}", file=sys.stderr)
        return 2
    except Terminated as exc:
        print(f"vkvol: terminated by {signal.Signals(exc.signum).name}", file=sys.stderr)
        return 128 + exc.signum
    except KeyboardInterrupt:
        print("vkvol: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:
        # The reader of stdout left (`vkvol info | head`): stop quietly, as a killed-by-SIGPIPE
        # command would, and keep Python from complaining again while it flushes stdout at exit.
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 128 + signal.SIGPIPE
    except Exception as exc:  # a bug in vkvol: one line unless --debug
        if args.debug or os.environ.get("VKVOL_DEBUG"):
            traceback.print_exc()
        print(f"vkvol: internal error: {type(exc).__name__}: {one_line(exc)} "
              "(rerun with --debug and report it)", file=sys.stderr)
        return 1
    finally:
        _restore_handlers(previous)


class Terminated(KeyboardInterrupt):
    """SIGTERM or SIGHUP, raised in the main thread where the signal found it. A KeyboardInterrupt,
    so that every clean-up Ctrl-C gets (a video's temporary removed, the GPU released) runs the
    same; :func:`main` exits 128 + the signal's number (143, 129)."""

    def __init__(self, signum: int):
        super().__init__(signum)
        self.signum = signum


TERMINATING_SIGNALS = tuple(getattr(signal, name) for name in ("SIGTERM", "SIGHUP") if hasattr(signal, name))


def _terminate(signum, frame):
    # One clean-up is enough: a second signal must not interrupt it (the process is ending anyway).
    for sig in TERMINATING_SIGNALS:
        signal.signal(sig, signal.SIG_IGN)
    raise Terminated(signum)


def _catch_termination() -> dict:
    """Turn SIGTERM and SIGHUP into :class:`Terminated` while a command runs; returns the
    handlers to restore. Signal handlers belong to the main thread: elsewhere nothing changes."""
    if threading.current_thread() is not threading.main_thread():
        return {}
    return {sig: signal.signal(sig, _terminate) for sig in TERMINATING_SIGNALS}


def _restore_handlers(previous: dict) -> None:
    for sig, handler in previous.items():
        signal.signal(sig, handler if handler is not None else signal.SIG_DFL)


if __name__ == "__main__":
    sys.exit(main())
