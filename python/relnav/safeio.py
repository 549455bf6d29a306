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
    * :func:`guard_command` checks every output a command is given against
      every input it is given, and the outputs against each other, before
      the command starts (:mod:`relnav.cli` calls it with the command's
      ``OUTPUTS``).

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
    "guard_command",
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


FILE = "file"
"""An output that is one file."""
FOLDER = "folder"
"""An output that is a folder the command builds and replaces as a whole."""
INTO = "into"
"""An output that is a folder the command writes files into (``--plot DIR``)."""

MAX_GUARDED = 10_000
"""Files of an input folder taken as inputs, at most (a dataset is a few
hundred)."""


def _input_files(path: Path) -> list[Path]:
    """The files an input ``path`` stands for: itself, or for a folder its
    log files (``rig.yaml``, ``truth.csv``, the stream CSVs, a frame
    folder's ``frames.csv``; every file of a dataset, the folder of a
    ``MANIFEST.yaml``) and every file in its subfolders (a dataset's logs),
    one level down."""
    if not path.is_dir():
        return [path]
    from relnav.logio import LOG_FOLDER_NAMES

    names = {*LOG_FOLDER_NAMES, "MANIFEST.yaml", "frames.csv"}
    # A dataset's manifest names its logs, which may be files of any name.
    dataset = (path / "MANIFEST.yaml").is_file()
    found = [path]
    with contextlib.suppress(OSError):
        for child in path.iterdir():
            if len(found) >= MAX_GUARDED:
                break
            if child.is_dir():
                with contextlib.suppress(OSError):
                    found.extend(item for item in child.iterdir() if item.is_file())
            elif dataset or child.name in names:
                found.append(child)
    return found[:MAX_GUARDED]


def _paths(value: object) -> list[Path]:
    """The paths an argument names: a path, or a string (``--setpoints`` is
    a file or ``generated``), or a list of them."""
    if isinstance(value, Path):
        return [value]
    if isinstance(value, str) and value:
        return [Path(value)]
    if isinstance(value, (list, tuple)):
        return [path for item in value for path in _paths(item)]
    return []


def _option(dest: str) -> str:
    return f"--{dest.replace('_', '-')}"


def guard_command(values: dict[str, object], outputs: dict[str, str | tuple[str, str]]) -> None:
    """Refuse a command whose outputs would replace one of its inputs or
    each other, before it does any work.

    ``values`` are the parsed arguments (``vars(args)``); ``outputs`` maps
    the names of those that are outputs to their kind (:data:`FILE`,
    :data:`FOLDER`, :data:`INTO`), or to ``(kind, label)`` for a positional
    argument (named ``label`` in messages, not ``--name``). Every other
    path argument that exists is an input (a folder with the files it
    holds, :func:`_input_files`).

    Raises:
        RelnavError: an output is an input or holds one (an :data:`INTO`
            folder may: it only adds files), two outputs are the same path,
            or an output lies inside a folder another output writes.
    """
    inputs: list[Path] = []
    for name, value in values.items():
        if name in outputs:
            continue
        for path in _paths(value):
            with contextlib.suppress(OSError, ValueError):  # a name too long, a NUL
                if input_exists(path):
                    inputs.extend(_input_files(path))
    labels = {
        name: (kind, _option(name)) if isinstance(kind, str) else kind
        for name, kind in outputs.items()
    }
    given = [
        (label, kind, path)
        for name, (kind, label) in labels.items()
        for path in _paths(values.get(name))
    ]
    for option, kind, path in given:
        if kind == INTO:
            # Figures are added to the folder, which may hold inputs; it
            # only must not be an input file itself.
            if not path.is_dir():
                refuse_inputs(path, [item for item in inputs if not item.is_dir()], option)
        else:
            refuse_inputs(path, inputs, option)
    for i, (name, kind, path) in enumerate(given):
        real = Path(os.path.realpath(path))
        for other_name, other_kind, other in given[i + 1 :]:
            other_real = Path(os.path.realpath(other))
            if real == other_real:
                raise RelnavError(
                    f"{name} and {other_name} are the same path: one would replace the other",
                    path,
                )
            for (a, a_kind, a_real), (b, b_real) in (
                ((name, kind, real), (other_name, other_real)),
                ((other_name, other_kind, other_real), (name, real)),
            ):
                if a_kind in (FOLDER, INTO) and a_real in b_real.parents:
                    raise RelnavError(
                        f"{b} lies inside {a}'s folder {a_real}, "
                        "which this command writes: choose a path outside it",
                        b_real,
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
