"""Safe files: every output of relnav is written through this module, every
input file is opened after :func:`check_input_file`.

Outputs
    * :func:`atomic_file` writes into a temporary file beside the target,
      flushes and ``fsync``\\ s it and renames it into place: an interrupted
      command leaves the old file, or nothing, never a partial one.
    * :func:`atomic_folder` does the same for a folder (``simulate``,
      ``import``): the folder is built under a temporary name and renamed.
    * Both hold an exclusive lock (``fcntl.flock`` on ``.NAME.lock`` beside
      the target) while writing, so a second writer of the same output fails
      at once with one line instead of mixing its rows into the first's.
    * :func:`refuse_inputs` refuses an output that resolves (following
      symbolic links, and hard links by inode) to one of the command's
      inputs.

Inputs
    :func:`check_input_file` refuses what is not a regular file (a folder, a
    FIFO, ``/dev/zero``) before it is opened, and reports a dangling
    symbolic link as such, not as a missing file.
"""

from __future__ import annotations

import contextlib
import errno
import os
import shutil
import stat
import tempfile
from collections.abc import Iterable, Iterator
from pathlib import Path
from typing import IO

from relnav.errors import RelnavError

try:  # POSIX; on other systems outputs are still atomic, just not locked
    import fcntl
except ImportError:  # pragma: no cover - Windows
    fcntl = None  # type: ignore[assignment]

__all__ = [
    "atomic_file",
    "atomic_folder",
    "check_input_file",
    "input_exists",
    "log_inputs",
    "refuse_inputs",
    "save_figure",
    "write_text",
]


# --------------------------------------------------------------------------
# Inputs
# --------------------------------------------------------------------------


def input_exists(path: str | os.PathLike[str]) -> bool:
    """Whether ``path`` is there at all: a dangling symbolic link counts
    (reading it then says it is dangling, rather than "missing")."""
    path = Path(path)
    return path.exists() or path.is_symlink()


def check_input_file(path: str | os.PathLike[str], what: str = "file") -> None:
    """Raise a one-line :class:`RelnavError` unless ``path`` is a regular file.

    ``what`` names the expected file in the message ("a CSV file").
    """
    path = Path(path)
    try:
        info = path.stat()
    except FileNotFoundError:
        if path.is_symlink():
            raise RelnavError(
                f"dangling symbolic link (to {os.readlink(path)!s}, which does not exist)", path
            ) from None
        raise RelnavError("file not found", path) from None
    except OSError as exc:
        raise RelnavError(f"cannot read: {exc.strerror}", path) from None
    if stat.S_ISDIR(info.st_mode):
        raise RelnavError(f"is a folder, expected a {what}", path)
    if not stat.S_ISREG(info.st_mode):
        kind = (
            "a FIFO"
            if stat.S_ISFIFO(info.st_mode)
            else "a device"
            if stat.S_ISCHR(info.st_mode) or stat.S_ISBLK(info.st_mode)
            else "a socket"
            if stat.S_ISSOCK(info.st_mode)
            else "not a regular file"
        )
        raise RelnavError(f"is {kind}, expected a {what} (a regular file)", path)


LOG_FILES = ("rig.yaml", "truth.csv")
"""Files of a log folder besides its stream CSVs."""


def log_inputs(folder: str | os.PathLike[str], streams: Iterable[str]) -> list[Path]:
    """The files a command reads from a log folder (those that exist)."""
    folder = Path(folder)
    names = [*LOG_FILES, *(f"{name}.csv" for name in streams)]
    return [folder / name for name in names if (folder / name).exists()]


def _identity(path: Path) -> tuple[int, int] | None:
    try:
        info = path.stat()
    except OSError:
        return None
    return info.st_dev, info.st_ino


def refuse_inputs(
    out: str | os.PathLike[str], inputs: Iterable[str | os.PathLike[str]], option: str = "--out"
) -> None:
    """Raise when the output ``out`` is one of ``inputs`` (or a folder holding one).

    The comparison follows symbolic links (``os.path.realpath``) and catches
    hard links by device and inode.
    """
    out = Path(out)
    real_out = Path(os.path.realpath(out))
    out_id = _identity(out)
    for item in inputs:
        item = Path(item)
        real_in = Path(os.path.realpath(item))
        same = real_in == real_out or (out_id is not None and out_id == _identity(item))
        if same:
            raise RelnavError(
                f"{option} {out} is an input of this command ({item}): refusing to replace it",
                out,
            )
        if real_out in real_in.parents and real_out.is_dir():
            raise RelnavError(
                f"{option} {out} holds an input of this command ({item}): refusing to replace it",
                out,
            )


# --------------------------------------------------------------------------
# Outputs
# --------------------------------------------------------------------------


@contextlib.contextmanager
def _locked(target: Path) -> Iterator[None]:
    """An exclusive, non-blocking lock on ``target``'s lock file."""
    if fcntl is None:  # pragma: no cover
        yield
        return
    lock_path = target.parent / f".{target.name}.lock"
    while True:
        fd = os.open(lock_path, os.O_RDWR | os.O_CREAT, 0o644)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError as exc:
            os.close(fd)
            if exc.errno in (errno.EAGAIN, errno.EACCES, errno.EWOULDBLOCK):
                raise RelnavError(
                    "another relnav command is writing this output now (locked); "
                    "wait for it or choose another path",
                    target,
                ) from None
            raise
        # The lock file may have been removed by the writer before us between
        # our open and our lock: then lock the file now at the path instead.
        if _same_fd(fd, lock_path):
            break
        os.close(fd)
    try:
        yield
    finally:
        with contextlib.suppress(OSError):
            os.unlink(lock_path)
        os.close(fd)


def _same_fd(fd: int, path: Path) -> bool:
    info = os.fstat(fd)
    return _identity(path) == (info.st_dev, info.st_ino)


@contextlib.contextmanager
def atomic_file(
    path: str | os.PathLike[str],
    *,
    inputs: Iterable[str | os.PathLike[str]] = (),
    option: str = "--out",
    mode: str = "w",
) -> Iterator[IO]:
    """Open a temporary file beside ``path`` for writing; on success it is
    fsync'ed and renamed to ``path``, on any error (Ctrl-C too) removed.

    Raises:
        RelnavError: ``path`` is one of ``inputs``, is a folder, or another
            command holds its lock.
    """
    path = Path(path)
    refuse_inputs(path, inputs, option)
    if path.is_dir():
        raise RelnavError(f"{option} is a folder, expected a file path", path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with _locked(path):
        fd, tmp_name = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
        tmp = Path(tmp_name)
        try:
            kwargs = {} if "b" in mode else {"encoding": "utf-8", "newline": "\n"}
            with os.fdopen(fd, mode, **kwargs) as stream:
                yield stream
                stream.flush()
                os.fsync(stream.fileno())
            os.chmod(tmp, 0o644 & ~_umask())
            os.replace(tmp, path)
            _fsync_folder(path.parent)
        except BaseException:
            with contextlib.suppress(OSError):
                tmp.unlink()
            raise


@contextlib.contextmanager
def atomic_folder(
    path: str | os.PathLike[str],
    *,
    inputs: Iterable[str | os.PathLike[str]] = (),
    option: str = "--out",
    replaceable: Iterable[str] = (),
) -> Iterator[Path]:
    """Build a folder under a temporary name beside ``path``; on success it
    replaces ``path``, on any error it is removed.

    An existing ``path`` is replaced only when it holds nothing but names in
    ``replaceable`` (a previous output of the same kind); otherwise the
    command stops before writing, so no user file is ever deleted.
    """
    path = Path(path)
    refuse_inputs(path, inputs, option)
    allowed = set(replaceable)
    if path.exists() or path.is_symlink():
        if not path.is_dir():
            raise RelnavError(f"{option} exists and is not a folder", path)
        foreign = sorted(child.name for child in path.iterdir() if child.name not in allowed)
        if foreign:
            shown = ", ".join(foreign[:3]) + (", ..." if len(foreign) > 3 else "")
            raise RelnavError(
                f"{option} already holds {shown}, which this command does not write "
                "(remove it or write elsewhere)",
                path,
            )
    path.parent.mkdir(parents=True, exist_ok=True)
    with _locked(path):
        tmp = Path(tempfile.mkdtemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent))
        try:
            yield tmp
            for child in tmp.rglob("*"):
                if child.is_file():
                    with open(child, "rb") as stream:
                        os.fsync(stream.fileno())
            os.chmod(tmp, 0o755 & ~_umask())
            old = None
            if path.exists():
                old = Path(
                    tempfile.mkdtemp(prefix=f".{path.name}.", suffix=".old", dir=path.parent)
                )
                os.replace(path, old / "previous")
            os.replace(tmp, path)
            _fsync_folder(path.parent)
            if old is not None:
                shutil.rmtree(old, ignore_errors=True)
        except BaseException:
            shutil.rmtree(tmp, ignore_errors=True)
            raise


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def _fsync_folder(folder: Path) -> None:
    with contextlib.suppress(OSError):
        fd = os.open(folder, os.O_RDONLY)
        try:
            os.fsync(fd)
        finally:
            os.close(fd)


def write_text(
    path: str | os.PathLike[str],
    text: str,
    *,
    inputs: Iterable[str | os.PathLike[str]] = (),
    option: str = "--out",
) -> Path:
    """Write ``text`` to ``path`` atomically (see :func:`atomic_file`)."""
    with atomic_file(path, inputs=inputs, option=option) as stream:
        stream.write(text)
    return Path(path)


def save_figure(figure: object, path: str | os.PathLike[str], **options: object) -> Path:
    """``figure.savefig`` (matplotlib) into ``path`` atomically, as PNG."""
    with atomic_file(path, mode="wb") as stream:
        figure.savefig(stream, format="png", **options)  # type: ignore[attr-defined]
    return Path(path)
