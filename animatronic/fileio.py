"""Atomic file writes: a reader never sees a half-written file, and a crash loses nothing.

The new content goes to a temporary file in the same folder, is flushed and fsynced, then
renamed over the target (``os.replace`` is atomic on POSIX), and the folder is fsynced.
Inside :func:`all_or_nothing` the renames wait for the end of the block, so a command
with several outputs (a CSV and its plot, a video and its regions) writes all or none.
"""

from __future__ import annotations

import contextvars
import errno
import fcntl
import os
import stat
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import IO, Any

from animatronic.errors import UserError

__all__ = [
    "atomic_write", "atomic_write_bytes", "atomic_write_text", "check_output_path", "check_output_folder",
    "check_input_file", "read_user_text", "file_sha256", "all_or_nothing", "HangupSafe",
    "temporary_beside", "remove_stale_temporaries",
]

#: Renames waiting for the end of :func:`all_or_nothing`: ``(open file or None, tmp, target)``.
_STAGED: contextvars.ContextVar[list[tuple[IO[Any] | None, Path, Path]] | None] = contextvars.ContextVar("staged", default=None)


@contextmanager
def all_or_nothing(*, own: bool = False) -> Iterator[None]:
    """Atomic writes inside this block replace their targets only when it ends well.

    A command with several outputs writes each to its temporary file as usual; if a later
    one fails (a full disk, Ctrl-C), every temporary file is removed and no target has
    changed. The temporary files stay open and locked until the end, so no other save
    takes them for leftovers. A nested block joins the outer one; when it fails, its own
    temporary files are removed at once. With ``own`` it renames at its own end (a
    command that reads back what it wrote).
    """
    outer = _STAGED.get()
    if outer is not None and not own:
        start = len(outer)
        try:
            yield
        except BaseException:
            _discard(outer[start:])
            del outer[start:]
            raise
        return
    staged: list[tuple[IO[Any] | None, Path, Path]] = []
    token: contextvars.Token[list[tuple[IO[Any] | None, Path, Path]] | None] | None = _STAGED.set(staged)
    done = 0
    try:
        yield
        _STAGED.reset(token)  # type: ignore[arg-type]
        token = None
        # The renames, inside the try: a signal (SIGTERM, SIGHUP) between the end of the
        # block and a rename must still remove the temporary files not yet renamed.
        for fh, tmp, target in staged:
            os.replace(tmp, target)
            done += 1
            if fh is not None:
                fh.close()
    except BaseException:
        _discard(staged[done:])
        raise
    finally:
        if token is not None:
            _STAGED.reset(token)
    for folder in {t.parent if str(t.parent) else Path(".") for _, _, t in staged}:
        _fsync_folder(folder)


def _discard(staged: list[tuple[IO[Any] | None, Path, Path]]) -> None:
    for fh, tmp, _ in staged:
        if fh is not None:
            try:
                fh.close()
            except OSError:
                pass
        tmp.unlink(missing_ok=True)


def _fsync_folder(folder: Path) -> None:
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


def file_kind(mode: int) -> str:
    """A file type in words: ``"a FIFO"``, ``"a character device"``, ..."""
    for test, name in (
        (stat.S_ISDIR, "a folder"), (stat.S_ISFIFO, "a FIFO (named pipe)"), (stat.S_ISCHR, "a character device"),
        (stat.S_ISBLK, "a block device"), (stat.S_ISSOCK, "a socket"),
    ):
        if test(mode):
            return name
    return "not a regular file"


def _os_reason(exc: OSError) -> str:
    if exc.errno == errno.ELOOP:
        return "a symlink loop"
    if exc.errno == errno.ENAMETOOLONG:
        return "file name too long"
    return exc.strerror or str(exc)


def check_input_file(path: str | os.PathLike[str], *, what: str, max_bytes: int | None = None) -> Path:
    """A user's input file must be a regular file (not a FIFO, device, folder, loop).

    Opening a FIFO would wait forever for a writer and ``/dev/zero`` never ends, so the
    kind of file is checked before anything reads it. Returns the path.

    Raises
    ------
    UserError
        Naming the file and what it is instead (``what``: ``"audio file"``, ...).
    """
    p = Path(path)
    try:
        st = os.stat(p)
    except FileNotFoundError:
        if p.is_symlink():
            raise UserError(f"{what} is a symlink to a file that does not exist", file=p) from None
        raise UserError(f"{what} not found", file=p) from None
    except OSError as exc:
        raise UserError(f"cannot open {what}: {_os_reason(exc)}", file=p) from None
    if not stat.S_ISREG(st.st_mode):
        kind = file_kind(st.st_mode)
        raise UserError(f"is {kind}, expected a {what} (a regular file)", file=p)
    if max_bytes is not None and st.st_size > max_bytes:
        raise UserError(f"{what} is {_size(st.st_size)}, more than the limit of {_size(max_bytes)}", file=p)
    return p


def _size(n: int) -> str:
    return f"{n / 1024 / 1024:.1f} MiB" if n >= 1024 * 1024 else f"{n} bytes"


#: Room that the temporary sibling ``.NAME.XXXXXXXX.tmp`` needs beyond the name itself.
_TMP_EXTRA = len(".") + len(".XXXXXXXX") + len(".tmp")


def through_links(path: Path) -> Path:
    """Where a write to ``path`` goes: the file a symlink names (followed to the end, also
    when it does not exist yet), else ``path``. A save through ``current.show ->
    v3.show`` updates v3.show, as the shell's ``>`` and editors do; it used to replace
    the link by a file and leave v3.show as it was."""
    if os.path.islink(path):
        return Path(os.path.realpath(path))
    return path


def check_output_path(path: str | os.PathLike[str], *, protect: tuple[Path | None, ...] = ()) -> Path:
    """Validate an output path before any work is done, so a bad one costs nothing.

    Checks that the folder exists and can take a new file (by creating and removing a
    temporary one: permissions, read-only mounts, ``/proc`` and ``/sys`` all show there),
    that the name is not too long for the folder's file system (with room for the
    temporary sibling of the atomic write), that the path is not a folder or a special
    file (a device, a FIFO: an atomic write would replace it), and that it is not one of
    the ``protect`` files (for example the show being rendered).

    Raises
    ------
    UserError
        Naming the path and what is wrong with it.
    """
    text = os.fspath(path)
    if not text:
        raise UserError("output path is empty, expected a file name")
    out = Path(text)
    if text.endswith("/"):
        raise UserError("output path ends with '/', expected a file name", file=out)
    real = through_links(out)  # a symlink: the checks are of the file it names
    parent = real.parent if str(real.parent) else Path(".")
    try:
        pst = os.stat(parent)
    except FileNotFoundError:
        raise UserError(f"output folder {str(parent)!r} does not exist", file=out) from None
    except OSError as exc:
        raise UserError(f"output folder {str(parent)!r}: {_os_reason(exc)}", file=out) from None
    if not stat.S_ISDIR(pst.st_mode):
        raise UserError(f"{str(parent)!r} is not a folder", file=out)
    try:
        name_max = os.pathconf(parent, "PC_NAME_MAX")
    except (OSError, ValueError):
        name_max = 255
    size = len(os.fsencode(real.name))
    if size + _TMP_EXTRA > name_max:
        raise UserError(f"file name is {size} bytes long; the folder takes at most {name_max - _TMP_EXTRA}", file=out)
    try:
        st: os.stat_result | None = os.stat(out)
    except FileNotFoundError:
        st = None
    except OSError as exc:
        raise UserError(f"cannot write: {_os_reason(exc)}", file=out) from None
    if st is not None and stat.S_ISDIR(st.st_mode):
        raise UserError("output path is a folder, expected a file name", file=out)
    if st is not None and not stat.S_ISREG(st.st_mode):
        raise UserError(f"output path is {file_kind(st.st_mode)}, expected a regular file", file=out)
    for p in protect:
        if p is None:
            continue
        try:
            same = out.resolve() == Path(p).resolve()
        except (OSError, RuntimeError):  # RuntimeError: a symlink loop (Python < 3.13)
            same = False
        if same:
            raise UserError(f"refusing to overwrite the input file {str(p)!r}", file=out)
    try:
        fd, probe = tempfile.mkstemp(prefix=f".{real.name}.", suffix=".tmp", dir=parent)
    except OSError as exc:
        raise UserError(f"cannot write in folder {str(parent)!r}: {_os_reason(exc)}", file=out) from None
    try:
        os.close(fd)
    finally:
        os.unlink(probe)  # also when a signal lands here
    return out


def check_output_folder(path: str | os.PathLike[str]) -> Path:
    """Validate an output *folder* (which may not exist yet) before any work is done.

    Raises
    ------
    UserError
        The path is a file or a special file, its parent does not exist, or a file cannot
        be made there.
    """
    text = os.fspath(path)
    if not text:
        raise UserError("output folder is empty, expected a folder name")
    out = Path(text)
    try:
        st: os.stat_result | None = os.stat(out)
    except FileNotFoundError:
        st = None
    except OSError as exc:
        raise UserError(f"cannot make this folder: {_os_reason(exc)}", file=out) from None
    if st is not None:
        if not stat.S_ISDIR(st.st_mode):
            raise UserError("output path exists and is not a folder", file=out)
        check_output_path(out / "report.json")
        return out
    parent = out.parent if str(out.parent) else Path(".")
    check_output_path(parent / out.name)
    return out


def exists(path: str | os.PathLike[str]) -> bool:
    """``Path.exists`` that says False instead of raising for a name too long or a
    symlink loop (the checks that follow say what is wrong)."""
    try:
        os.stat(path)
    except (OSError, ValueError):
        return False
    return True


@contextmanager
def atomic_write(path: str | os.PathLike[str], mode: str = "wb", *, staged: bool = True) -> Iterator[IO[Any]]:
    """Open a temporary file beside ``path``; on success it replaces ``path`` atomically.

    On an exception (Ctrl-C and the signals the CLI turns into exits included) the
    temporary file is removed and ``path`` is left as it was. The temporary file is
    locked while it is written, so a later save can tell the leftovers of a killed save
    (unlocked) from another save in progress, and removes them. Inside
    :func:`all_or_nothing` the rename waits for the end of that block (unless ``staged``
    is False: a cache file is no output of the command).

    Raises
    ------
    UserError
        The file cannot be created or written (a full disk, a read-only folder).
    """
    target = through_links(Path(path))  # a symlink's file is written, the link stays
    folder = target.parent if str(target.parent) else Path(".")
    remove_stale_temporaries(target)
    try:
        fd, tmp = tempfile.mkstemp(prefix=_tmp_prefix(target), suffix=".tmp", dir=folder)
    except OSError as exc:
        raise UserError(f"cannot write: {_os_reason(exc)}", file=target) from None
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError:
        pass  # a file system without locks: the temporary file is still removed on errors
    stage = _STAGED.get() if staged else None
    kept = False
    fh: IO[Any] | None = None
    try:
        fh = os.fdopen(fd, mode) if "b" in mode else os.fdopen(fd, mode, encoding="utf-8", newline="")
        yield fh
        fh.flush()
        os.fsync(fh.fileno())
        if target.exists():
            # Keep the user's permissions on the file we replace.
            os.chmod(tmp, target.stat().st_mode & 0o7777)
        else:
            _give_default_mode(tmp)
        if stage is not None:
            stage.append((fh, Path(tmp), target))  # renamed (and closed) at the end of the block
            kept = True
            return
        # Renamed while still open and locked: no other save can take it for a leftover.
        os.replace(tmp, target)
    except BaseException as exc:
        if fh is not None:
            try:
                fh.close()
            except OSError:
                pass  # the flush of a full disk: the file goes anyway
        else:
            os.close(fd)
        try:
            os.unlink(tmp)
        except FileNotFoundError:
            pass
        if isinstance(exc, OSError) and not isinstance(exc, BlockingIOError):
            raise UserError(f"cannot write: {_os_reason(exc)}", file=target) from None
        raise
    finally:
        if fh is not None and not kept and not fh.closed:
            fh.close()
    _fsync_folder(folder)


def _looks_like_text(data: bytes, encoding: str) -> bool:
    """Does ``data`` (with its byte-order mark) read as mostly ASCII text in ``encoding``?
    (A TOML file is; binary data that happens to start like a BOM is not.)"""
    try:
        text = data[:4096 - 4096 % 4].decode(encoding.lower().replace("-", ""), errors="strict")
    except UnicodeDecodeError:
        return False
    text = text.lstrip("\ufeff")
    plain = sum(c.isascii() and (c.isprintable() or c in "\t\r\n") for c in text)
    return bool(text) and plain >= 0.9 * len(text)


def _tmp_prefix(target: Path, name_max: int = 255) -> str:
    """``.NAME.``, the start of a temporary file's name; for a name too long to take the
    temporary suffix within a folder entry (a 250-byte show name: its save failed with
    'file name too long'), a shortened name and a hash of the whole one."""
    raw = os.fsencode(target.name)
    if len(raw) + _TMP_EXTRA <= name_max:
        return f".{target.name}."
    import hashlib

    keep = raw[: name_max - _TMP_EXTRA - 10]
    return f".{os.fsdecode(keep)}~{hashlib.sha256(raw).hexdigest()[:8]}."


def _give_default_mode(path: str | os.PathLike[str]) -> None:
    """mkstemp makes 0600; a new file gets what open() would give it (0666 less the umask)."""
    umask = os.umask(0)
    os.umask(umask)
    os.chmod(path, 0o666 & ~umask)


@contextmanager
def temporary_beside(path: str | os.PathLike[str], *, staged: bool = True) -> Iterator[Path]:
    """A temporary file beside ``path`` for a writer that opens files by name (OpenCV,
    ffmpeg): ``.NAME.XXXXXXXX.tmp.SUFFIX``, so that its suffix still names the format. When
    the block ends well it replaces ``path`` — now, or at the end of the enclosing
    :func:`all_or_nothing` block (unless ``staged`` is False); on an exception it is removed
    and ``path`` is left as it was. Locked until renamed, like :func:`atomic_write`'s, and
    the leftovers of a killed run are removed first (:func:`remove_stale_temporaries`).

    Raises
    ------
    UserError
        The file cannot be created (a full disk, a read-only folder).
    """
    target = through_links(Path(path))
    folder = target.parent if str(target.parent) else Path(".")
    remove_stale_temporaries(target)
    end = ".tmp" + target.suffix
    try:
        fd, name = tempfile.mkstemp(prefix=_tmp_prefix(target, 255 - len(os.fsencode(target.suffix))), suffix=end, dir=folder)
    except OSError as exc:
        raise UserError(f"cannot write: {_os_reason(exc)}", file=target) from None
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError:
        pass  # a file system without locks
    lock = os.fdopen(fd, "rb")  # holds the lock until the rename
    tmp = Path(name)
    try:
        yield tmp
        if target.exists():
            os.chmod(tmp, target.stat().st_mode & 0o7777)
        else:
            _give_default_mode(tmp)
        stage = _STAGED.get() if staged else None
        if stage is not None:
            stage.append((lock, tmp, target))  # renamed (and unlocked) at the end of the block
            return
        os.replace(tmp, target)
        lock.close()
    except BaseException:
        lock.close()
        tmp.unlink(missing_ok=True)
        raise


def remove_stale_temporaries(path: str | os.PathLike[str]) -> list[Path]:
    """Remove the ``.NAME.XXXXXXXX.tmp`` siblings of ``path`` that a killed save left.

    A temporary file that another process is writing is locked (see
    :func:`atomic_write`) and is left alone. Returns the files removed.
    """
    target = Path(path)
    folder = target.parent if str(target.parent) else Path(".")
    removed: list[Path] = []
    try:
        names = os.listdir(folder)
    except OSError:
        return removed
    # A save's ``.NAME.XXXXXXXX.tmp``; a video's ``.NAME.XXXXXXXX.tmp.mp4`` (OpenCV picks the
    # container by the suffix; see :func:`temporary_beside`).
    kinds = [(_tmp_prefix(target), ".tmp")]
    if target.suffix:
        kinds.append((_tmp_prefix(target, 255 - len(os.fsencode(target.suffix))), ".tmp" + target.suffix))
    for name in names:
        if not any(name.startswith(prefix) and name.endswith(end) and len(name) == len(prefix) + 8 + len(end)
                   for prefix, end in kinds):
            continue
        p = folder / name
        try:
            fd = os.open(p, os.O_RDONLY | os.O_NOFOLLOW | os.O_NONBLOCK)
        except OSError:
            continue
        try:
            if not stat.S_ISREG(os.fstat(fd).st_mode):
                continue
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except OSError:
                continue  # a save in progress
            os.unlink(p)
            removed.append(p)
        except OSError:
            pass
        finally:
            os.close(fd)
    return removed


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

    Only regular files up to :data:`~animatronic.limits.MAX_FILE_BYTES` are read (a FIFO
    would block, ``/dev/zero`` never ends).

    Raises
    ------
    UserError
        Naming the file: not found, a folder or special file, too large, not text, or
        unreadable; ``what`` says what kind of file was expected (``"show file"``).
    """
    from animatronic.limits import MAX_FILE_BYTES

    p = check_input_file(path, what=what, max_bytes=MAX_FILE_BYTES)
    try:
        with open(p, "rb") as fh:
            data = fh.read(MAX_FILE_BYTES + 1)
    except OSError as exc:
        raise UserError(f"cannot read {what}: {_os_reason(exc)}", file=p) from None
    if len(data) > MAX_FILE_BYTES:
        raise UserError(f"{what} is more than the limit of {_size(MAX_FILE_BYTES)}", file=p)
    for bom, name in ((b"\xff\xfe\x00\x00", "UTF-32"), (b"\x00\x00\xfe\xff", "UTF-32"), (b"\xff\xfe", "UTF-16"),
                      (b"\xfe\xff", "UTF-16")):
        if data.startswith(bom) and _looks_like_text(data, name):
            raise UserError(f"the {what} is in {name} (Windows editors call it 'Unicode'); save it as UTF-8", file=p)
    if encoding.lower().replace("-", "") == "utf8" and data.startswith(b"\xef\xbb\xbf"):
        data = data[3:]  # the byte-order mark some Windows editors put first: not part of the text
    try:
        text = data.decode(encoding)
    except UnicodeDecodeError as exc:
        line = data[: exc.start].count(b"\n") + 1
        raise UserError(f"not a text file (expected a {what} in {encoding.upper()}): byte {exc.start}", file=p, line=line) from None
    # Universal newlines, as read_text gives.
    return text.replace("\r\n", "\n").replace("\r", "\n")


class HangupSafe:
    """A text stream whose writes never raise: after the terminal is gone (EIO) or the
    pipe closed, the rest is dropped (a report; a full-screen program's screen) instead of
    ending the show early or stalling the program. Anything else is the stream's own."""

    def __init__(self, stream: Any) -> None:
        self._s = stream

    def write(self, text: str) -> int:
        try:
            return int(self._s.write(text))
        except (OSError, ValueError):
            return len(text)

    def flush(self) -> None:
        try:
            self._s.flush()
        except (OSError, ValueError):
            pass

    def isatty(self) -> bool:
        try:
            return bool(self._s.isatty())
        except (OSError, ValueError):
            return False

    def __getattr__(self, name: str) -> Any:
        return getattr(self._s, name)
