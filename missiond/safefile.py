"""Opening a file named by untrusted input: once, without races, bounded.

The file is opened exactly once (``O_NONBLOCK``, so a FIFO or a device never blocks the
opening thread; ``O_NOFOLLOW`` under allowed directories, so a final symbolic link is
refused), then what was opened is checked: a regular file (``fstat``), no larger than the
limit (before a byte is read), and, with allowed directories, its real path as the kernel
knows it for that descriptor lies inside one of them. A path swapped between a check and
the open therefore cannot make the read reach a file outside.

Writing an output (``write_atomically``) goes through a temporary file renamed into place, so
a half-written file is never left behind under the name asked for.
"""

from __future__ import annotations

import os
import stat
from collections.abc import Callable, Sequence
from pathlib import Path

from planners.errors import InputError

_KINDS = (
    (stat.S_ISDIR, "a directory"),
    (stat.S_ISFIFO, "a FIFO"),
    (stat.S_ISCHR, "a character device"),
    (stat.S_ISBLK, "a block device"),
    (stat.S_ISSOCK, "a socket"),
)


MAX_SHOWN_PATH_CHARS = 160


def shown(path: str) -> str:
    """A path as messages show it: control characters escaped, so a message stays one line,
    and a very long one cut in the middle, so it stays short."""
    if len(path) > MAX_SHOWN_PATH_CHARS:
        path = path[:100] + "..." + path[-(MAX_SHOWN_PATH_CHARS - 103):]
    return path if path.isprintable() else repr(path)[1:-1]


def _fd_real_path(fd: int, path: str) -> Path:
    """The real path of an open descriptor (Linux: ``/proc/self/fd``); elsewhere the
    resolved name, accepted only when it is the same inode as the descriptor."""
    try:
        return Path(os.readlink(f"/proc/self/fd/{fd}"))
    except OSError:
        real = Path(path).resolve()
        st, fst = os.stat(real), os.fstat(fd)
        if (st.st_dev, st.st_ino) != (fst.st_dev, fst.st_ino):
            raise InputError(f"{shown(path)}: changed while it was opened") from None
        return real


def open_bounded(path: str, what: str, max_bytes: int,
                 allowed_dirs: Sequence[str | os.PathLike[str]] | None = None) -> int:
    """A read-only descriptor of the regular file ``path`` of at most ``max_bytes``; with
    ``allowed_dirs`` the opened file must lie inside one of them. Every refusal is one
    ``InputError`` line naming the path and ``what`` (never its content). The caller closes
    the descriptor."""
    flags = os.O_RDONLY | os.O_NONBLOCK | getattr(os, "O_CLOEXEC", 0)
    if allowed_dirs is not None:
        flags |= getattr(os, "O_NOFOLLOW", 0)
    try:
        fd = os.open(path, flags)
    except FileNotFoundError:
        raise InputError(f"{shown(path)}: no such {what} file") from None
    except IsADirectoryError:
        raise InputError(f"{shown(path)}: is a directory, expected a {what} file") from None
    except OSError as exc:
        if allowed_dirs is not None and os.path.islink(path):
            raise InputError(f"{shown(path)}: is a symbolic link; a {what} file is read "
                             "only as a regular file") from None
        raise InputError(f"{shown(path)}: cannot read {what} file ({exc.strerror})") from None
    try:
        st = os.fstat(fd)
        if not stat.S_ISREG(st.st_mode):
            kind = next((name for test, name in _KINDS if test(st.st_mode)), "not a regular file")
            raise InputError(f"{shown(path)}: is {kind}, expected a regular {what} file")
        if st.st_size > max_bytes:
            raise InputError(f"{shown(path)}: {what} file of {st.st_size} bytes is above the "
                             f"limit {max_bytes} bytes")
        if allowed_dirs is not None:
            real = _fd_real_path(fd, path)
            roots = [Path(d).resolve() for d in allowed_dirs]
            if not any(real.is_relative_to(r) for r in roots):
                dirs = ", ".join(shown(str(r)) for r in roots) or "none"
                raise InputError(f"{shown(path)}: {what} outside the allowed directories "
                                 f"({dirs})")
        os.set_blocking(fd, True)
        return fd
    except BaseException:
        os.close(fd)
        raise


def read_bounded(path: str, what: str, max_bytes: int,
                 allowed_dirs: Sequence[str | os.PathLike[str]] | None = None) -> bytes:
    """The bytes of a file opened by ``open_bounded``; a file that grows past ``max_bytes``
    while it is read is refused too (at most ``max_bytes + 1`` bytes are ever held)."""
    fd = open_bounded(path, what, max_bytes, allowed_dirs)
    with os.fdopen(fd, "rb") as fh:
        data = fh.read(max_bytes + 1)
    if len(data) > max_bytes:
        raise InputError(f"{shown(path)}: {what} file is above the limit {max_bytes} bytes")
    return data


def read_bounded_text(path: str, what: str, max_bytes: int,
                      allowed_dirs: Sequence[str | os.PathLike[str]] | None = None) -> str:
    """``read_bounded`` decoded as UTF-8."""
    data = read_bounded(path, what, max_bytes, allowed_dirs)
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise InputError(f"{shown(path)}: cannot read {what} file ({exc.reason} at byte "
                         f"{exc.start})") from None


def write_atomically(path: str, write: Callable[[str], None], *, what: str = "",
                     suffix: str = "") -> None:
    """``write(tmp)`` to a temporary file beside ``path`` (named ``path.tmpPID`` + ``suffix``),
    then rename it to ``path``; the temporary file is removed whatever happens. An OSError
    becomes an InputError naming ``path`` (and ``what`` was written)."""
    tmp = f"{path}.tmp{os.getpid()}{suffix}"
    try:
        write(tmp)
        os.replace(tmp, path)
    except OSError as exc:
        thing = f" {what}" if what else ""
        raise InputError(f"{path}: cannot write{thing} ({exc.strerror})") from None
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)
