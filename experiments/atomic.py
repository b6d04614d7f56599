"""Write output files all at once or not at all.

A result file that is half written (the run was interrupted, the writer raised
half way through) looks like a result and is worse than no file. Every writer
of the project therefore writes into a temporary file next to the target and
renames it onto the target only when the content is complete; ``os.replace``
within one directory is atomic, so a reader sees either the old file or the
new one, never a mixture.
"""

from __future__ import annotations

import json
import os
import secrets
import stat
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["atomic_write", "atomic_write_bytes", "atomic_write_json", "atomic_write_text"]

_TEMP_ATTEMPTS = 100


def _check_directory(directory: Path) -> None:
    """Raise a clear error naming ``directory`` unless files can be created in it.

    Without this check the failure would surface as an error about a temporary
    file name the caller never chose.
    """
    if not directory.exists():
        raise FileNotFoundError(f"output directory does not exist: {directory}")
    if not directory.is_dir():
        raise NotADirectoryError(f"output directory is not a directory: {directory}")
    if not os.access(directory, os.W_OK | os.X_OK):
        raise PermissionError(f"output directory is not writable: {directory}")


def _create_temp_file(path: Path) -> Path:
    """Create a new, empty, hidden temporary file next to ``path``.

    The file is created with mode 0o666 filtered by the process umask, as an
    ordinary ``open(path, "w")`` would (``tempfile.mkstemp`` would give 0o600,
    and the renamed result file would then be unreadable to everyone else).
    """
    for _ in range(_TEMP_ATTEMPTS):
        candidate = path.with_name(f".{path.name}.{secrets.token_hex(6)}.tmp")
        try:
            fd = os.open(candidate, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666)
        except FileExistsError:
            continue
        os.close(fd)
        return candidate
    raise FileExistsError(f"could not create a temporary file next to {path}")


def _fsync(path: Path) -> None:
    """Flush the file's content to the disk before it is renamed into place.

    Otherwise a crash shortly after the rename may leave an empty target.
    """
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def atomic_write(path: Path, write: Callable[[Path], None]) -> Path:
    """Produce ``path`` by ``write(tmp_path)`` and an atomic rename.

    Parameters
    ----------
    path
        The file to create or replace.
    write
        Called once with the path of a new, empty temporary file in the same
        directory as ``path``; it must leave the complete content there (it may
        open, truncate or overwrite the file, but must not delete it).

    Returns
    -------
    Path
        ``path``.

    Raises
    ------
    FileNotFoundError, NotADirectoryError, PermissionError
        If the directory of ``path`` does not exist, is not a directory or is
        not writable; the message names the directory.
    IsADirectoryError
        If ``path`` itself is a directory.

    Notes
    -----
    On any exception raised by ``write`` or by the rename, including
    ``KeyboardInterrupt``, the temporary file is removed, the exception
    propagates, and an existing ``path`` is left untouched. A replaced file
    keeps its permission bits.
    """
    path = Path(path)
    _check_directory(path.parent)
    if path.is_dir():
        raise IsADirectoryError(f"output path is a directory: {path}")
    tmp = _create_temp_file(path)
    try:
        write(tmp)
        _fsync(tmp)
        if path.exists():
            os.chmod(tmp, stat.S_IMODE(path.stat().st_mode))
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    return path


def atomic_write_text(path: Path, text: str, encoding: str = "utf-8") -> Path:
    """Write ``text`` to ``path`` atomically, with its newlines unchanged.

    Parameters
    ----------
    path
        The file to create or replace.
    text
        The complete content.
    encoding
        Text encoding, UTF-8 by default (the labels are Chinese).

    Returns
    -------
    Path
        ``path``.
    """

    def write(tmp: Path) -> None:
        with open(tmp, "w", encoding=encoding, newline="") as stream:
            stream.write(text)

    return atomic_write(path, write)


def atomic_write_bytes(path: Path, data: bytes) -> Path:
    """Write ``data`` to ``path`` atomically (e.g. a PNG drawn in another process).

    Parameters
    ----------
    path
        The file to create or replace.
    data
        The complete content.

    Returns
    -------
    Path
        ``path``.
    """
    return atomic_write(path, lambda tmp: tmp.write_bytes(data))


def _json_default(obj: Any) -> Any:
    """Convert the numpy values ``json`` does not know into plain Python ones."""
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, np.generic):
        return obj.item()
    raise TypeError(f"object of type {type(obj).__name__} is not JSON serializable")


def atomic_write_json(path: Path, obj: Any) -> Path:
    """Write ``obj`` as indented JSON to ``path`` atomically.

    Parameters
    ----------
    path
        The file to create or replace.
    obj
        JSON-compatible data; numpy arrays and numpy scalars are accepted and
        converted to lists and Python numbers.

    Returns
    -------
    Path
        ``path``.

    Raises
    ------
    ValueError
        If ``obj`` contains NaN or an infinity: they are not JSON, and a result
        file must not hide a failed computation behind them.
    TypeError
        If ``obj`` contains something that is not JSON-serializable.

    Notes
    -----
    Floats are written with ``repr``, the shortest text that reads back to the
    same double, so no precision is lost. Non-ASCII text is written as is
    (UTF-8), the indent is 2 and the file ends with a newline.
    """
    text = json.dumps(obj, indent=2, ensure_ascii=False, allow_nan=False, default=_json_default)
    return atomic_write_text(path, text + "\n")
