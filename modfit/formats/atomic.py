"""Write a file all at once or not at all.

:func:`atomic_write` gives an open file; :func:`atomic_path` gives a temporary
path for writers that take a file name (netCDF, say). Either way the file
appears at ``path`` only complete.
"""

from __future__ import annotations

import contextlib
import os
import tempfile
from collections.abc import Iterator
from typing import IO, Any


@contextlib.contextmanager
def atomic_write(path: str | os.PathLike, mode: str = "w", **open_kwargs: Any) -> Iterator[IO]:
    """Open a temporary file beside ``path`` and move it onto ``path`` on success.

    The data goes to a temporary file in the same folder; when the ``with``
    block ends without an exception it is flushed, fsync'ed and moved onto
    ``path`` with :func:`os.replace` (atomic on POSIX and Windows). If the
    block raises, the temporary file is removed and an existing file at
    ``path`` is left untouched.

    Parameters
    ----------
    path : str or os.PathLike
        The file to write.
    mode : str, default "w"
        ``"w"`` (text) or ``"wb"`` (binary).
    **open_kwargs
        Passed to :func:`open` (e.g. ``encoding``, ``newline``). Text mode
        defaults to UTF-8 and ``newline=""``, so what is written is what
        ends up in the file.

    Yields
    ------
    file object
        The open temporary file.

    Examples
    --------
    >>> with atomic_write("out.csv") as f:  # doctest: +SKIP
    ...     f.write("a,b\\n")
    """
    if mode not in ("w", "wb"):
        raise ValueError(f"atomic_write: mode must be 'w' or 'wb', got {mode!r}")
    if "b" not in mode:
        open_kwargs.setdefault("encoding", "utf-8")
        open_kwargs.setdefault("newline", "")
    with atomic_path(path) as tmp, open(tmp, mode, **open_kwargs) as f:
        yield f
        f.flush()
        os.fsync(f.fileno())


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike) -> Iterator[str]:
    """A temporary path beside ``path``, moved onto ``path`` when the block ends well.

    For writers that take a file name. If the block raises, the temporary
    file is removed and an existing file at ``path`` is left untouched; the
    permissions of a replaced file are kept.
    """
    path = os.fspath(path)
    folder = os.path.dirname(os.path.abspath(path))
    fd, tmp = tempfile.mkstemp(prefix=f".{os.path.basename(path)}.", suffix=".tmp", dir=folder)
    os.close(fd)
    try:
        yield tmp
        if os.path.exists(path):
            # keep the permissions of the file being replaced
            with contextlib.suppress(OSError):
                os.chmod(tmp, os.stat(path).st_mode & 0o7777)
        else:
            umask = os.umask(0)
            os.umask(umask)
            os.chmod(tmp, 0o666 & ~umask)
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(OSError):
            os.remove(tmp)
        raise


def write_frame_csv(frame, path: str | os.PathLike, *, index: bool = False,
                    float_format: str | None = None) -> None:
    """Write a pandas DataFrame as CSV, atomically (:func:`atomic_write`)."""
    with atomic_write(path, "w") as f:
        frame.to_csv(f, index=index, float_format=float_format)
