"""Safe output files: refuse special targets, write through a temporary file and rename.

Every file the ``vehid`` command line writes (the CSV of ``vehid simulate``, the tables and
figures of ``vehid report``, the outputs of ``vehid reproduce``) goes through this module:

- :func:`check_output_path` refuses an existing target that is not a regular file — a
  directory, a device (``/dev/full``, ``/dev/null``), a FIFO, a socket, a symlink to any of
  those, or a dangling symlink — with a one-line :class:`OutputPathError` (a ValueError).
- :func:`atomic_write_text`, :func:`atomic_write_bytes` and :func:`atomic_path` (a context
  manager yielding a temporary path, for libraries that write by file name such as
  matplotlib's ``savefig``) write into a temporary file in the target's directory and rename
  it onto the target only when complete: the target is either the old file or the whole new
  one, never a partial file, and an error leaves no temporary file behind.

Symlinks to regular files are followed: the file the link points to receives the new
content (the temporary file is made in *its* directory and renamed onto it) and the link
itself is kept, which is what writing through ``open(path, "w")`` does. A new file gets the
permissions ``0o666`` minus the umask; a replaced file keeps its permission bits.

The check is repeated just before the rename, so a target that turns into a special file
while the data are being written is still refused (a remaining race between that second
check and the rename is inherent to POSIX rename and not guarded against).
"""

from __future__ import annotations

import os
import stat
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

__all__ = [
    "OutputPathError",
    "atomic_path",
    "atomic_write_bytes",
    "atomic_write_text",
    "check_output_dir",
    "check_output_path",
]


class OutputPathError(ValueError):
    """An output path that vehid refuses to write; the message is one line."""

    def __init__(self, message: str) -> None:
        super().__init__(" ".join(str(message).split()))


def _kind(mode: int) -> str:
    """A short description of a file type."""
    if stat.S_ISREG(mode):
        return "a regular file"
    if stat.S_ISDIR(mode):
        return "a directory"
    if stat.S_ISCHR(mode):
        return "a character device"
    if stat.S_ISBLK(mode):
        return "a block device"
    if stat.S_ISFIFO(mode):
        return "a FIFO (named pipe)"
    if stat.S_ISSOCK(mode):
        return "a socket"
    return "not a regular file"


def _name(path: Any, what: str) -> str:
    if isinstance(path, bool) or not isinstance(path, (str, os.PathLike)):
        raise OutputPathError(f"{what} must be a str or os.PathLike path, got {path!r}")
    name = os.fspath(path)
    if not isinstance(name, str):
        raise OutputPathError(f"{what} must be a str path, got {name!r}")
    if not name or "\x00" in name:
        raise OutputPathError(f"{what} must be a non-empty path without NUL bytes, got {name!r}")
    return name


def check_output_path(path: str | os.PathLike[str], *, what: str = "output file") -> Path:
    """Check that ``path`` may be written as a regular file; return the file to replace.

    Parameters
    ----------
    path : str or path-like
        The output file. It may not exist yet (its directory must exist), or be a regular
        file, or a symlink (possibly through several links) to a regular file.
    what : str
        How error messages name the path, e.g. ``"--out"``.

    Returns
    -------
    Path
        The absolute path of the file that will be replaced: ``path`` itself, or for a
        symlink the regular file it resolves to.

    Raises
    ------
    OutputPathError
        (a ValueError) if ``path`` is empty, holds a NUL byte, or exists and is not a regular
        file (directory, device, FIFO, socket, a symlink to one of those, or a dangling
        symlink), or if its directory does not exist or is not a directory.
    """
    name = _name(path, what)
    target = Path(os.path.abspath(name))
    try:
        st = os.lstat(target)
    except (FileNotFoundError, NotADirectoryError):
        st = None
    except OSError as exc:
        raise OutputPathError(f"{what} {name!r}: cannot inspect it: {exc.strerror}") from exc
    if st is not None and stat.S_ISLNK(st.st_mode):
        resolved = Path(os.path.realpath(target))
        try:
            st = os.stat(resolved)
        except OSError as exc:
            raise OutputPathError(
                f"{what} {name!r} is a symlink to {str(resolved)!r}, which does not exist or "
                "cannot be reached; refusing to write through it"
            ) from exc
        if not stat.S_ISREG(st.st_mode):
            raise OutputPathError(
                f"{what} {name!r} is a symlink to {_kind(st.st_mode)} ({str(resolved)!r}), "
                "not a regular file; refusing to replace it"
            )
        target = resolved
    elif st is not None and not stat.S_ISREG(st.st_mode):
        raise OutputPathError(
            f"{what} {name!r} exists and is {_kind(st.st_mode)}, not a regular file; "
            "refusing to replace it"
        )
    parent = target.parent
    if not parent.is_dir():
        raise OutputPathError(
            f"{what} {name!r}: directory {str(parent)!r} does not exist or is not a directory"
        )
    return target


def check_output_dir(path: str | os.PathLike[str], *, what: str = "output folder") -> Path:
    """Check that ``path`` is, or can be created as, a folder for output files.

    Nothing is created: the folder is made when the first file is written. Call this before
    long computations so that a bad ``--out`` fails at once.

    Parameters
    ----------
    path : str or path-like
        The output folder: an existing directory (or a symlink to one), or a path that does
        not exist yet whose nearest existing ancestor is a directory.
    what : str
        How error messages name the path, e.g. ``"--out"``.

    Returns
    -------
    Path
        The absolute path.

    Raises
    ------
    OutputPathError
        (a ValueError) if ``path`` is empty, holds a NUL byte, or it or an ancestor exists and
        is not a directory.
    """
    name = _name(path, what)
    target = Path(os.path.abspath(name))
    for p in (target, *target.parents):
        try:
            st = os.stat(p)
        except (FileNotFoundError, NotADirectoryError):
            if os.path.lexists(p):
                raise OutputPathError(
                    f"{what} {name!r}: {str(p)!r} is a dangling symlink; refusing to write "
                    "through it"
                ) from None
            continue
        except OSError as exc:
            raise OutputPathError(f"{what} {name!r}: cannot inspect {str(p)!r}: "
                                  f"{exc.strerror}") from exc
        if not stat.S_ISDIR(st.st_mode):
            where = "exists and" if p == target else f"has {str(p)!r}, which"
            raise OutputPathError(
                f"{what} {name!r} {where} is {_kind(st.st_mode)}, not a directory"
            )
        break
    return target


def _umask() -> int:
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


def _mode_for(target: Path) -> int:
    try:
        return stat.S_IMODE(os.stat(target).st_mode)
    except OSError:
        return 0o666 & ~_umask()


@contextmanager
def atomic_path(
    path: str | os.PathLike[str], *, what: str = "output file"
) -> Iterator[Path]:
    """Yield a temporary path next to ``path``; rename it onto ``path`` on success.

    Write the whole output to the yielded path (for example ``fig.savefig(tmp)``). When the
    ``with`` block ends normally the temporary file is flushed to disk and renamed onto the
    target; when it raises (including KeyboardInterrupt) the temporary file is removed and
    the target is left as it was.

    Parameters
    ----------
    path : str or path-like
        The output file; checked with :func:`check_output_path`.
    what : str
        How error messages name the path.

    Yields
    ------
    Path
        A new empty file in the target's directory, named ``.<name>.<random>.tmp<suffix>``
        where ``<suffix>`` is the target's own suffix (``.png``), so libraries that pick the
        format from the name pick the right one.

    Raises
    ------
    OutputPathError
        If the target is refused (before anything is written, or just before the rename).
    OSError
        If the temporary file cannot be created, written or renamed (nothing is left).
    """
    target = check_output_path(path, what=what)
    fd, tmp_name = tempfile.mkstemp(
        prefix=f".{target.name}.", suffix=f".tmp{target.suffix}", dir=target.parent
    )
    os.close(fd)
    tmp = Path(tmp_name)
    try:
        yield tmp
        if not tmp.is_file():
            raise OSError(f"{what} {os.fspath(path)!r}: the temporary file {tmp_name!r} vanished")
        os.chmod(tmp, _mode_for(target))
        with open(tmp, "rb+") as fh:
            os.fsync(fh.fileno())
        again = check_output_path(path, what=what)
        os.replace(tmp, again)
    except BaseException:
        try:
            os.unlink(tmp)
        except FileNotFoundError:
            pass
        raise


def atomic_write_bytes(
    path: str | os.PathLike[str], data: bytes, *, what: str = "output file"
) -> Path:
    """Write ``data`` to ``path`` through a temporary file and a rename.

    Parameters
    ----------
    path : str or path-like
        The output file; see :func:`check_output_path`.
    data : bytes
        The whole content.
    what : str
        How error messages name the path.

    Returns
    -------
    Path
        The file written (for a symlink, the regular file it points to).

    Raises
    ------
    OutputPathError
        If the target is refused (nothing is written).
    OSError
        If writing fails (no partial or temporary file is left).
    """
    if not isinstance(data, (bytes, bytearray, memoryview)):
        raise TypeError(f"data must be bytes, got {type(data).__name__}")
    with atomic_path(path, what=what) as tmp:
        with open(tmp, "wb") as fh:
            fh.write(data)
        target = check_output_path(path, what=what)
    return target


def atomic_write_text(
    path: str | os.PathLike[str], text: str, *, encoding: str = "utf-8",
    what: str = "output file",
) -> Path:
    """Write ``text`` to ``path`` through a temporary file and a rename.

    Line endings are written as given (no newline translation), so a CSV built with ``\\n``
    stays ``\\n`` on every platform.

    Parameters
    ----------
    path : str or path-like
        The output file; see :func:`check_output_path`.
    text : str
        The whole content.
    encoding : str
        Text encoding (default UTF-8).
    what : str
        How error messages name the path.

    Returns
    -------
    Path
        The file written (for a symlink, the regular file it points to).

    Raises
    ------
    OutputPathError
        If the target is refused (nothing is written).
    OSError
        If writing fails (no partial or temporary file is left).
    """
    if not isinstance(text, str):
        raise TypeError(f"text must be a str, got {type(text).__name__}")
    return atomic_write_bytes(path, text.encode(encoding), what=what)
