"""Atomic writes of output files: a file is either complete or absent.

Every file symmo writes (result files, HTML pages, figures) goes through
:func:`atomic_output`: the writer fills a temporary file in the destination
folder, which is renamed onto the destination only once the writer returned
without error. A crash or an exception half-way leaves the previous file (or no
file) in place, never a truncated one.
"""

from __future__ import annotations

import contextlib
import errno
import os
import tempfile
from collections.abc import Iterator
from pathlib import Path

from symmo.errors import OutputPathError


def _current_umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


#: The errors of a write that the file system refused (an OutputPathError, not a crash).
WRITE_ERRNOS = {errno.ENOSPC, errno.EFBIG, errno.EDQUOT, errno.EROFS, errno.EACCES, errno.EPERM, errno.EIO}

# mkstemp creates files readable by the owner only; outputs get the usual mode.
_FILE_MODE = 0o666 & ~_current_umask()


def check_output_path(path: str | os.PathLike, suffixes: tuple[str, ...] = ()) -> Path:
    """Return ``path`` as an absolute :class:`Path` whose folder exists and is writable, or raise.

    Args:
        path: the file to be written.
        suffixes: the file endings allowed (e.g. ``(".png",)``; empty: any).

    Raises:
        OutputPathError: if the folder is missing, is not a folder or is not writable, ``path``
            names an existing folder, or its ending is not one of ``suffixes``.
    """
    _refuse_empty(path)
    target = Path(path).expanduser().absolute()
    if suffixes and target.suffix.lower() not in suffixes:
        allowed, got = " or ".join(suffixes), target.suffix or "none"
        raise OutputPathError(f'Cannot write "{path}": its ending must be {allowed}; got "{got}".')
    folder = target.parent
    if not folder.exists():
        raise OutputPathError(
            f'Cannot write "{path}": the folder "{folder}" does not exist. '
            f'Create it first (mkdir -p "{folder}") or choose an output path in an existing folder.'
        )
    if not folder.is_dir():
        raise OutputPathError(f'Cannot write "{path}": "{folder}" is a file, not a folder.')
    if target.is_dir():
        raise OutputPathError(f'Cannot write "{path}": it is a folder; give a file name inside it instead.')
    if not os.access(folder, os.W_OK):
        raise OutputPathError(f'Cannot write "{path}": the folder "{folder}" is not writable.')
    return target


def check_output_folder(path: str | os.PathLike) -> Path:
    """A folder that exists or can be created (its parent exists and is writable); nothing is created.

    Raises:
        OutputPathError: if ``path`` is a file, or it is missing and cannot be created.
    """
    _refuse_empty(path)
    folder = Path(path).expanduser().absolute()
    if folder.exists() and not folder.is_dir():
        raise OutputPathError(f'Cannot write into "{path}": it is a file, not a folder.')
    probe = folder
    while not probe.exists():
        probe = probe.parent
    if not probe.is_dir() or not os.access(probe, os.W_OK):
        raise OutputPathError(f'Cannot write into "{path}": "{probe}" is not a writable folder.')
    if not folder.exists():  # the file system has the last word (root on a virtual one, a full disk)
        made = make_output_folder(folder, path)
        for created in [made, *made.parents]:
            if created == probe:
                break
            created.rmdir()
    return folder


def make_output_folder(path: str | os.PathLike, given=None) -> Path:
    """Create the output folder ``path`` (and its parents) if missing; returns it.

    Raises:
        OutputPathError: when ``path`` is a file, or the file system refuses the folder (a
            read-only or virtual file system, a full disk), with its reason.
    """
    _refuse_empty(path)
    folder = Path(path).expanduser().absolute()
    if folder.exists() and not folder.is_dir():
        raise OutputPathError(f'Cannot write into "{given or path}": it is a file, not a folder.')
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise OutputPathError(
            f'Cannot create the folder "{given or path}": {exc.strerror or exc}. '
            "Choose another output folder."
        ) from None
    return folder


#: The temporaries of :func:`atomic_output` that exist now (a process cut short removes them).
_OPEN: set[Path] = set()


def remove_open_temporaries() -> None:
    """Delete every temporary file that :func:`atomic_output` has not renamed or removed yet."""
    for tmp in list(_OPEN):
        with contextlib.suppress(OSError):
            tmp.unlink()


def _refuse_empty(path) -> None:
    if not isinstance(path, (str, os.PathLike)) or not str(os.fspath(path)).strip():
        raise OutputPathError(f"an output path must be a nonempty file or folder name; got {path!r}.")


@contextlib.contextmanager
def atomic_output(path: str | os.PathLike, suffix: str | None = None) -> Iterator[Path]:
    """Yield a temporary path next to ``path``; rename it onto ``path`` on success.

    The temporary file lives in the same folder as ``path`` so that the final
    :func:`os.replace` is atomic (same file system). If the body raises, the
    temporary file is deleted and ``path`` is left untouched.

    Args:
        path: the destination file.
        suffix: the temporary file's suffix; defaults to ``path``'s own suffix,
            so that writers that look at the extension (``numpy.savez``,
            ``matplotlib.savefig``) see the right one.

    Yields:
        The temporary file's path (the file exists and is empty).

    Raises:
        OutputPathError: if the destination folder is missing or not writable.

    Example:
        >>> import tempfile, pathlib
        >>> folder = pathlib.Path(tempfile.mkdtemp())
        >>> with atomic_output(folder / "a.txt") as tmp:
        ...     _ = tmp.write_text("done")
        >>> (folder / "a.txt").read_text()
        'done'
    """
    target = check_output_path(path)
    suffix = target.suffix if suffix is None else suffix
    try:
        fd, tmp_name = tempfile.mkstemp(prefix=f".{target.name}.", suffix=f".tmp{suffix}", dir=target.parent)
    except OSError as exc:
        raise OutputPathError(
            f'Cannot write "{path}": the folder "{target.parent}" is not writable ({exc.strerror}). '
            "Choose another output folder or fix its permissions."
        ) from None
    os.close(fd)
    tmp = Path(tmp_name)
    _OPEN.add(tmp)
    os.chmod(tmp, _FILE_MODE)
    try:
        yield tmp
        os.replace(tmp, target)
    except BaseException as exc:
        with contextlib.suppress(FileNotFoundError):
            tmp.unlink()
        if isinstance(exc, OSError) and exc.errno in WRITE_ERRNOS:  # a full disk, a size limit, ...
            raise OutputPathError(
                f'Cannot write "{path}": {exc.strerror or exc}; nothing was written. Free space or '
                "choose another output folder."
            ) from None
        raise
    finally:
        _OPEN.discard(tmp)


def write_text_atomic(path: str | os.PathLike, text: str, encoding: str = "utf-8") -> Path:
    """Write ``text`` to ``path`` atomically and return the absolute path.

    Raises:
        OutputPathError: if the destination folder is missing or not writable.
    """
    with atomic_output(path) as tmp:
        tmp.write_text(text, encoding=encoding)
    return check_output_path(path)


def write_bytes_atomic(path: str | os.PathLike, data: bytes) -> Path:
    """Write ``data`` to ``path`` atomically and return the absolute path.

    Raises:
        OutputPathError: if the destination folder is missing or not writable.
    """
    with atomic_output(path) as tmp:
        tmp.write_bytes(data)
    return check_output_path(path)
