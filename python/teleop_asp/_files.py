"""Opening files that may be hostile or careless: only regular files, read within a bound.

``open("/dev/zero").read()`` reads until memory runs out and ``open(fifo)`` blocks until a
writer comes; both are refused here before anything is read. The caller turns the
:class:`UnsafeFileError` raised here into its own error (``ConfigError`` for a scenario file,
``InputError`` for a saved run).
"""

from __future__ import annotations

import os
import stat
from pathlib import Path
from typing import BinaryIO

__all__ = ["UnsafeFileError", "open_regular", "read_bounded"]


class UnsafeFileError(Exception):
    """A file that is not a regular file, or larger than allowed; the message says which."""


def open_regular(path: str | os.PathLike[str]) -> BinaryIO:
    """Open a regular file for reading, in binary mode.

    The path is checked with :func:`os.stat` before it is opened (a FIFO would block
    ``open``), and the open file again with :func:`os.fstat` (a file swapped in between);
    it is opened non-blocking where the platform has ``O_NONBLOCK``, so that neither check
    can hang.

    Parameters
    ----------
    path : str or os.PathLike
        The file.

    Returns
    -------
    BinaryIO
        The open file; the caller closes it.

    Raises
    ------
    UnsafeFileError
        If ``path`` is not a regular file (a directory, a FIFO, a device, a socket).
    OSError
        If it cannot be opened (``FileNotFoundError``, ``PermissionError``, ...).
    """
    p = Path(path)
    mode = os.stat(p).st_mode
    if not stat.S_ISREG(mode):
        raise UnsafeFileError(f"{p} is not a regular file ({_kind(mode)})")
    nonblock = getattr(os, "O_NONBLOCK", 0)  # POSIX; Windows has no FIFOs to hang on
    fd = os.open(p, os.O_RDONLY | nonblock | getattr(os, "O_BINARY", 0))
    try:
        mode = os.fstat(fd).st_mode
        if not stat.S_ISREG(mode):
            raise UnsafeFileError(f"{p} is not a regular file ({_kind(mode)})")
        if nonblock:
            os.set_blocking(fd, True)
        return os.fdopen(fd, "rb")
    except BaseException:
        os.close(fd)
        raise


def read_bounded(path: str | os.PathLike[str], limit: int) -> bytes:
    """The whole content of a regular file of at most ``limit`` bytes.

    The size is checked with :func:`os.fstat` before reading, and at most ``limit + 1``
    bytes are read, so that a file that grows meanwhile is refused too.

    Parameters
    ----------
    path : str or os.PathLike
        The file.
    limit : int
        Largest size allowed, in bytes.

    Returns
    -------
    bytes

    Raises
    ------
    UnsafeFileError
        If the file is not a regular file or is larger than ``limit``.
    OSError
        If it cannot be opened or read.
    """
    with open_regular(path) as f:
        size = os.fstat(f.fileno()).st_size
        if size > limit:
            raise UnsafeFileError(f"{path} is {size} bytes, more than the limit of {limit}")
        data = f.read(limit + 1)
    if len(data) > limit:
        raise UnsafeFileError(f"{path} grew past the limit of {limit} bytes while it was read")
    return data


def _kind(mode: int) -> str:
    for test, what in (
        (stat.S_ISDIR, "a directory"),
        (stat.S_ISFIFO, "a FIFO"),
        (stat.S_ISCHR, "a character device"),
        (stat.S_ISBLK, "a block device"),
        (stat.S_ISSOCK, "a socket"),
    ):
        if test(mode):
            return what
    return "not a plain file"
