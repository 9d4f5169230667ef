"""Reading an ``.npz`` archive that may be hostile: every size is checked before it is read.

``numpy.load`` trusts the archive: a 1 MB zip of zeros that declares 2 GB is inflated whole,
and an ``.npy`` header that claims a shape of 10¹⁰ allocates that many items before it
finds the data missing. :class:`Archive` reads the zip's directory first and refuses the
whole archive if the uncompressed sizes it declares add up to more than a limit; each
member is read only if its declared size is within the caller's limit for it, and only if
its ``.npy`` header describes exactly the bytes the member holds (``zipfile`` never inflates
past the declared size). Object arrays (pickles) are refused.
"""

from __future__ import annotations

import math
import zipfile
import zlib
from contextlib import AbstractContextManager
from pathlib import Path
from typing import Any, Literal

import numpy as np
import numpy.typing as npt

from ._files import UnsafeFileError, open_regular

__all__ = ["NPY_HEADER_MAX", "Archive", "BadArchiveError"]

#: Largest ``.npy`` header read, bytes (NumPy's own default limit is 10 000).
NPY_HEADER_MAX = 10_000
#: Most members of an archive (a simulated run holds some 70).
MAX_MEMBERS = 10_000
_CHUNK = 1 << 20

# What zipfile and zlib raise for a damaged archive or member; RuntimeError for an
# encrypted member, NotImplementedError for an unknown compression method.
_ZIP_ERRORS = (
    zipfile.BadZipFile,
    zlib.error,
    EOFError,
    ValueError,
    OSError,
    RuntimeError,
    NotImplementedError,
)


class BadArchiveError(Exception):
    """The archive, or one of its members, is not what it must be; the message says why."""


class Archive(AbstractContextManager["Archive"]):
    """An ``.npz`` file opened for bounded reading; use it as a context manager.

    Parameters
    ----------
    path : str or Path
        A regular file (a FIFO or a device is refused before it is read).
    max_bytes : int
        Largest total of the uncompressed sizes the zip's directory declares.

    Attributes
    ----------
    names : list of str
        The members' names without ``.npy``, in the archive's order.

    Raises
    ------
    BadArchiveError
        If the file is not a regular file, not a zip, a single ``.npy`` array, or its
        directory declares more than ``max_bytes``, more than :data:`MAX_MEMBERS` members,
        a member that is not ``.npy`` or a name twice.
    OSError
        If the file cannot be opened.
    """

    def __init__(self, path: str | Path, max_bytes: int) -> None:
        try:
            self._file = open_regular(path)
        except UnsafeFileError as exc:
            raise BadArchiveError(str(exc)) from exc
        try:
            if self._file.read(6) == b"\x93NUMPY":
                raise BadArchiveError("a single .npy array, not an .npz archive")
            self._file.seek(0)
            try:
                self._zip = zipfile.ZipFile(self._file)
            except _ZIP_ERRORS as exc:
                raise BadArchiveError(f"not a zip archive: {exc or type(exc).__name__}") from exc
            infos = self._zip.infolist()
            if len(infos) > MAX_MEMBERS:
                raise BadArchiveError(f"{len(infos)} members, more than {MAX_MEMBERS}")
            total = sum(i.file_size for i in infos)
            if total > max_bytes:
                raise BadArchiveError(
                    f"its members would take {total} bytes uncompressed, more than the "
                    f"limit of {max_bytes}"
                )
            self._members: dict[str, zipfile.ZipInfo] = {}
            for info in infos:
                if info.is_dir() or not info.filename.endswith(".npy"):
                    raise BadArchiveError(f"member {info.filename!r} is not an .npy array")
                name = info.filename[: -len(".npy")]
                if name in self._members:
                    raise BadArchiveError(f"member {info.filename!r} appears twice")
                self._members[name] = info
        except BaseException:
            self.close()
            raise
        self.names = list(self._members)

    def __exit__(self, *exc: object) -> None:
        self.close()

    def close(self) -> None:
        """Close the zip and the file."""
        z = getattr(self, "_zip", None)
        if z is not None:
            z.close()
        self._file.close()

    def size(self, name: str) -> int:
        """The uncompressed size the directory declares for a member, bytes.

        Parameters
        ----------
        name : str
            One of :attr:`names`.

        Returns
        -------
        int
        """
        return int(self._members[name].file_size)

    def read(self, name: str, limit: int) -> npt.NDArray[Any]:
        """One member as an array, if its declared size is at most ``limit`` bytes.

        Parameters
        ----------
        name : str
            One of :attr:`names`.
        limit : int
            Largest uncompressed size of the member allowed (its ``.npy`` header included),
            bytes; checked against the directory before anything is inflated.

        Returns
        -------
        numpy.ndarray
            A new, writeable array with the member's dtype, shape and bytes.

        Raises
        ------
        BadArchiveError
            If the member is larger than ``limit``, damaged, truncated, an object array, or
            its header does not describe exactly the bytes that follow it.
        """
        info = self._members[name]
        if info.file_size > limit:
            raise BadArchiveError(
                f"member {name!r} would take {info.file_size} bytes uncompressed, more "
                f"than the {limit} a run can hold there"
            )
        try:
            with self._zip.open(info) as m:
                shape, fortran, dtype = _header(m)
                if dtype.hasobject:
                    raise BadArchiveError(f"member {name!r} is an object array (a pickle)")
                count = math.prod(shape)
                nbytes = count * dtype.itemsize
                if nbytes != info.file_size - m.tell():
                    raise BadArchiveError(
                        f"member {name!r}: its header describes {nbytes} bytes of data, the "
                        f"member holds {info.file_size - m.tell()}"
                    )
                buf = bytearray(nbytes)
                got = 0
                while got < nbytes:
                    chunk = m.read(min(nbytes - got, _CHUNK))
                    if not chunk:
                        raise BadArchiveError(f"member {name!r} is truncated")
                    buf[got : got + len(chunk)] = chunk
                    got += len(chunk)
        except BadArchiveError:
            raise
        except _ZIP_ERRORS as exc:
            raise BadArchiveError(
                f"unreadable member {name!r}: {exc or type(exc).__name__}"
            ) from exc
        order: Literal["C", "F"] = "F" if fortran else "C"
        out: npt.NDArray[Any]
        if nbytes == 0:
            out = np.ndarray(shape, dtype=dtype, order=order)
        else:
            out = np.frombuffer(buf, dtype=dtype, count=count).reshape(shape, order=order)
        return out


def _header(m: Any) -> tuple[tuple[int, ...], bool, np.dtype[Any]]:
    fmt = np.lib.format
    version = fmt.read_magic(m)
    if version == (1, 0):
        shape, fortran, dtype = fmt.read_array_header_1_0(m, max_header_size=NPY_HEADER_MAX)
    elif version == (2, 0):
        shape, fortran, dtype = fmt.read_array_header_2_0(m, max_header_size=NPY_HEADER_MAX)
    else:
        raise BadArchiveError(f".npy format version {version} is not read")
    return tuple(int(d) for d in shape), bool(fortran), np.dtype(dtype)
