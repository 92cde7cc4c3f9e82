"""Atomic file writes: a reader never sees a half-written file, and a crash loses nothing.

The new content goes to a temporary file in the same folder, is flushed and fsynced, then
renamed over the target (``os.replace`` is atomic on POSIX), and the folder is fsynced.
"""

from __future__ import annotations

import os
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import IO, Any

from animatronic.errors import UserError

__all__ = ["atomic_write", "atomic_write_bytes", "atomic_write_text", "check_output_path"]


def check_output_path(path: str | os.PathLike[str], *, protect: tuple[Path, ...] = ()) -> Path:
    """Validate an output path before any work is done.

    Raises :class:`UserError` when the folder does not exist, the path is a folder, or
    the path is one of the ``protect`` files (for example the show being rendered).
    """
    out = Path(path)
    parent = out.parent if str(out.parent) else Path(".")
    if not parent.exists():
        raise UserError(f"output folder {str(parent)!r} does not exist", file=out)
    if not parent.is_dir():
        raise UserError(f"{str(parent)!r} is not a folder", file=out)
    if out.is_dir():
        raise UserError("output path is a folder, expected a file name", file=out)
    for p in protect:
        try:
            same = out.resolve() == Path(p).resolve()
        except OSError:
            same = False
        if same:
            raise UserError(f"refusing to overwrite the input file {str(p)!r}", file=out)
    return out


@contextmanager
def atomic_write(path: str | os.PathLike[str], mode: str = "wb") -> Iterator[IO[Any]]:
    """Open a temporary file beside ``path``; on success it replaces ``path`` atomically.

    On an exception the temporary file is removed and ``path`` is left as it was.
    """
    target = Path(path)
    folder = target.parent if str(target.parent) else Path(".")
    fd, tmp = tempfile.mkstemp(prefix=f".{target.name}.", suffix=".tmp", dir=folder)
    try:
        fh: IO[Any]
        with (os.fdopen(fd, mode) if "b" in mode else os.fdopen(fd, mode, encoding="utf-8", newline="")) as fh:
            yield fh
            fh.flush()
            os.fsync(fh.fileno())
        if target.exists():
            # Keep the user's permissions on the file we replace.
            os.chmod(tmp, target.stat().st_mode & 0o7777)
        else:
            # mkstemp makes 0600; a new file gets what open() would give it.
            umask = os.umask(0)
            os.umask(umask)
            os.chmod(tmp, 0o666 & ~umask)
        os.replace(tmp, target)
    except BaseException:
        try:
            os.unlink(tmp)
        except FileNotFoundError:
            pass
        raise
    try:
        dir_fd = os.open(folder, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(dir_fd)
    except OSError:
        pass
    finally:
        os.close(dir_fd)


def atomic_write_bytes(path: str | os.PathLike[str], data: bytes) -> None:
    """Write ``data`` to ``path`` atomically."""
    with atomic_write(path, "wb") as fh:
        fh.write(data)


def atomic_write_text(path: str | os.PathLike[str], text: str) -> None:
    """Write ``text`` (UTF-8) to ``path`` atomically."""
    atomic_write_bytes(path, text.encode("utf-8"))


def file_sha256(path: str | os.PathLike[str], *, chunk: int = 1 << 20) -> str:
    """Hex SHA-256 of a file's content, read in chunks (bounded memory)."""
    import hashlib

    h = hashlib.sha256()
    with open(path, "rb") as fh:
        while block := fh.read(chunk):
            h.update(block)
    return h.hexdigest()


def read_user_text(path: str | os.PathLike[str], *, what: str, encoding: str = "utf-8") -> str:
    """Read a user's text file (show, rig, regions, labels, ...).

    Raises
    ------
    UserError
        Naming the file: not found, a folder, not text, or unreadable; ``what`` says what
        kind of file was expected (``"show file"``, ``"rig file"``).
    """
    p = Path(path)
    try:
        return p.read_text(encoding=encoding)
    except FileNotFoundError:
        raise UserError(f"{what} not found", file=p) from None
    except IsADirectoryError:
        raise UserError(f"is a folder, expected a {what}", file=p) from None
    except UnicodeDecodeError:
        raise UserError(f"not a text file (expected a {what})", file=p) from None
    except OSError as exc:
        raise UserError(f"cannot read {what}: {exc.strerror}", file=p) from None
