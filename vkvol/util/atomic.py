"""The one way vkvol writes a file: a temporary beside the target, fsync, rename.

Every file kind (images, scene files, transfer functions, bench reports, videos, the pipeline
cache) goes through :func:`write_atomic` (or :class:`PendingFile`, for a video written frame by
frame), so they agree on two things:

* a reader never sees a partial file: the target is replaced by one ``os.replace`` (a rename
  within one directory), and the temporary is removed on any failure;
* permissions are ``0666`` less the process umask (0644 under the usual 022), as ``open()``
  gives; ``mkstemp``'s 0600 would surprise a user who shares renders.

This module imports nothing from vkvol but :mod:`vkvol.errors`, so every layer (gpu/ included)
may use it.
"""

from __future__ import annotations

import os
import uuid
from pathlib import Path
from typing import Callable

from ..errors import VkvolError

FILE_MODE = 0o666  # less the umask, as open() does


def temp_path(path: Path) -> Path:
    """A dot-prefixed unique name beside ``path`` that keeps its extension (OpenImageIO and
    ffmpeg pick the format from it) and stays out of globs while it exists."""
    return path.parent / f".{path.stem}.{uuid.uuid4().hex[:12]}.tmp{path.suffix}"


def _fsync(path: Path) -> None:
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def _set_mode(path: Path) -> None:
    umask = os.umask(0)
    os.umask(umask)
    os.chmod(path, FILE_MODE & ~umask)


class PendingFile:
    """A file written over time (a video, frame by frame) that appears at ``path`` only when
    complete: fill :attr:`tmp`, then :meth:`commit` renames it into place, or :meth:`discard`
    removes it. :func:`write_atomic` is this for a file written in one call.

    Parameters
    ----------
    path : str or os.PathLike
        The target. Its directory must exist.
    what : str
        What the file is, for error messages (``"video"``); default none.

    Raises
    ------
    VkvolError
        The directory is missing.
    """

    def __init__(self, path, what: str = ""):
        self.path = Path(path)
        self.label = f"{what} {self.path}" if what else str(self.path)
        if not self.path.parent.is_dir():
            raise VkvolError(f"cannot write {self.label}: directory {self.path.parent} does not exist; "
                             "create it first")
        self.tmp = temp_path(self.path)

    def commit(self) -> None:
        """Give the finished temporary the one permission, flush it to disk and rename it onto the
        target; on failure the temporary is removed and the target left as it was."""
        try:
            _set_mode(self.tmp)
            _fsync(self.tmp)
            os.replace(self.tmp, self.path)
        except OSError as exc:
            raise VkvolError(f"cannot write {self.label}: {exc.strerror or exc}") from None
        finally:
            self.discard()

    def discard(self) -> None:
        """Remove the temporary (idempotent; nothing to do once committed)."""
        try:
            self.tmp.unlink(missing_ok=True)
        except OSError:
            pass  # the directory refused even the temporary: nothing of ours is there


def write_atomic(path, write: Callable[[Path], None], what: str = "") -> None:
    """Call ``write(tmp)`` to fill a temporary file beside ``path``, then rename it into place.

    Parameters
    ----------
    path : str or os.PathLike
        The target. Its directory must exist.
    write : callable
        Writes the whole file at the path it is given (any library may do the writing).
    what : str
        What the file is, for the error message (``"scene file"``); default none.

    Raises
    ------
    VkvolError
        The directory is missing or the file cannot be written (one line, the OS's reason);
        nothing is left behind and an existing target is untouched.
    """
    pending = PendingFile(path, what)
    try:
        write(pending.tmp)
        pending.commit()
    except OSError as exc:
        raise VkvolError(f"cannot write {pending.label}: {exc.strerror or exc}") from None
    finally:
        pending.discard()  # whatever ``write`` raised, even KeyboardInterrupt


def check_writable(path, what: str = "", extensions=None, hint: str = "") -> Path:
    """Fail early (before minutes of rendering) when ``path`` cannot be written: an extension
    not in ``extensions`` (when given; ``hint`` says which to use), a directory in its place, a
    missing or read-only directory. Returns the path.

    Every message is one line: ``cannot write WHAT PATH: REASON``.
    """
    path = Path(path)
    label = f"{what} {path}" if what else str(path)
    # A folder first: `-o adir` names a folder the user has, not a file of an unknown kind.
    if path.is_dir():
        raise VkvolError(f"cannot write {label}: it is a directory; give a file name")
    if extensions is not None and path.suffix.lower() not in extensions:
        raise VkvolError(f"cannot write {label}: unknown extension {path.suffix!r}"
                         + (f"; use {hint}" if hint else ""))
    if not path.parent.is_dir():
        raise VkvolError(f"cannot write {label}: directory {path.parent} does not exist; create it first")
    if not os.access(path.parent, os.W_OK):
        raise VkvolError(f"cannot write {label}: directory {path.parent} is not writable")
    return path


def write_bytes(path, data: bytes, what: str = "") -> None:
    """Write ``data`` to ``path`` atomically (see :func:`write_atomic`)."""
    write_atomic(path, lambda tmp: tmp.write_bytes(data), what)


def write_text(path, text: str, what: str = "") -> None:
    """Write UTF-8 ``text`` to ``path`` atomically (see :func:`write_atomic`)."""
    write_atomic(path, lambda tmp: tmp.write_text(text, encoding="utf-8"), what)
