"""A bounded folder of cache files: where it is, how to write into it safely, how it is kept small.

Knows nothing about what the files hold (``ground_truth.py`` names, writes and checks its own);
it gives every cache of the package the same three guarantees:

- **Safe writes** (:func:`write_atomically`): a file is written under a temporary name unique to
  the writer (process id and a random UUID) in the same folder, then renamed into place with
  ``os.replace``, which is atomic. Any number of threads or processes may write the same file at
  once: each succeeds, and a reader sees one complete version, never half of one. Nothing is
  fsync'ed: a file left damaged by a power cut is caught by the reader's checks and recomputed.
- **A bound** (:func:`evict_least_recently_used`): after a write, the least recently used files
  are removed until the folder's total is at most the limit; the file just written is never
  removed, so a limit smaller than one file keeps exactly that one. "Used" is the file's
  modification time, which a successful read refreshes (:func:`mark_used`); access times are
  not used, since many file systems are mounted ``noatime``. Files of other processes count too.
- **The limit** (:func:`max_bytes`): ``DEFAULT_MAX_BYTES`` (1 GB) unless the environment
  variable ``TACTILE_ENV_CACHE_MAX_BYTES`` or a function argument says otherwise.

The folder is ``$TACTILE_ENV_CACHE_DIR`` if set, else ``~/.cache/tactile_env``.
"""

from __future__ import annotations

import contextlib
import io
import os
import uuid
from collections.abc import Callable
from pathlib import Path
from typing import TypedDict

from tactile_env.validation import check_integer

DEFAULT_MAX_BYTES = 1_000_000_000  # 1 GB: about 9,400 benchmark scans (0.106 MB each at 2.5 mm)
MAX_BYTES_VARIABLE = "TACTILE_ENV_CACHE_MAX_BYTES"
DIR_VARIABLE = "TACTILE_ENV_CACHE_DIR"


def default_cache_dir() -> Path:
    """Where cache files are stored between processes: ``$TACTILE_ENV_CACHE_DIR`` or ``~/.cache/tactile_env``."""
    configured = os.environ.get(DIR_VARIABLE)
    return Path(configured) if configured else Path.home() / ".cache" / "tactile_env"


def max_bytes(value: int | None = None) -> int:
    """The cache's size limit [bytes]: ``value`` if given, else ``$TACTILE_ENV_CACHE_MAX_BYTES``, else 1 GB.

    Raises:
        ValueError: ``value`` or the environment variable is not a non-negative whole number of bytes.
    """
    if value is not None:
        return check_integer("the cache size limit [bytes]", value, 0)
    configured = os.environ.get(MAX_BYTES_VARIABLE)
    if configured is None:
        return DEFAULT_MAX_BYTES
    try:
        parsed = int(configured.strip())
    except ValueError:
        parsed = -1
    if parsed < 0:
        raise ValueError(
            f"{MAX_BYTES_VARIABLE} must be a non-negative whole number of bytes "
            f"(for example 1000000000 for 1 GB), got {configured!r}"
        )
    return parsed


def write_atomically(path: Path, write: Callable[[io.BufferedWriter], object]) -> None:
    """Create or replace ``path`` with what ``write`` writes into the binary stream it is given.

    Args:
        path: the file to write.
        write: writes the file's content into the stream; its return value (a byte count, say)
            is ignored.

    Raises:
        OSError: the write or the rename failed; the temporary file is then removed.
    """
    path.parent.mkdir(parents=True, exist_ok=True)
    # Unique per writer: two writers of one path never write into the same temporary file.
    # A leading dot and a .tmp suffix keep it out of the cache's glob while it is being written.
    temporary = path.with_name(f".{path.name}.{os.getpid()}.{uuid.uuid4().hex}.tmp")
    # O_EXCL so a name clash fails instead of sharing; mode 0o666 so the umask applies as for open().
    descriptor = os.open(temporary, os.O_WRONLY | os.O_CREAT | os.O_EXCL | getattr(os, "O_BINARY", 0), 0o666)
    try:
        with os.fdopen(descriptor, "wb") as stream:
            write(stream)
        os.replace(temporary, path)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(temporary)
        raise


def mark_used(path: Path) -> None:
    """Record that ``path`` was just read, so eviction keeps it longest (its modification time becomes now)."""
    # A read-only cache still serves reads; it only loses the recency.
    with contextlib.suppress(OSError):
        os.utime(path)


def _entries(folder: Path, pattern: str) -> list[tuple[int, str, int]]:
    """(modification time [ns], name, size [bytes]) of the files matching ``pattern``, oldest first."""
    entries = []
    for path in folder.glob(pattern):
        try:
            status = path.stat()
        except OSError:  # removed by another process since the listing
            continue
        entries.append((status.st_mtime_ns, path.name, status.st_size))
    return sorted(entries)


def evict_least_recently_used(folder: Path, pattern: str, limit_bytes: int, keep: Path) -> list[Path]:
    """Remove the least recently used files matching ``pattern`` until their total is at most ``limit_bytes``.

    Args:
        folder: the cache folder.
        pattern: a glob of the cache's file names, e.g. ``"ground_truth_*.npz"``.
        limit_bytes: the bound on the total size of the matching files [bytes].
        keep: the file just written; never removed, even when it alone exceeds the bound.

    Returns:
        The files removed, least recently used first.
    """
    entries = _entries(folder, pattern)
    total_bytes = sum(size for _, _, size in entries)
    removed = []
    for _, name, size in entries:
        if total_bytes <= limit_bytes:
            break
        if name == keep.name:
            continue
        path = folder / name
        try:
            path.unlink()
        except FileNotFoundError:  # another process evicted it first: it no longer counts either
            pass
        except OSError:  # cannot be removed (permissions): it still takes space, try the next one
            continue
        else:
            removed.append(path)
        total_bytes -= size
    return removed


class FolderInfo(TypedDict):
    """A cache folder's state (:func:`folder_info`).

    Attributes:
        cache_dir: the folder.
        n_files: the files of the cache in it.
        total_bytes: their total size [bytes].
        max_bytes: the folder's limit [bytes].
    """

    cache_dir: Path
    n_files: int
    total_bytes: int
    max_bytes: int


def folder_info(folder: Path, pattern: str, limit_bytes: int) -> FolderInfo:
    """The files matching ``pattern`` in ``folder``.

    Args:
        folder: the cache folder; a missing one is empty.
        pattern: the glob of the cache's files.
        limit_bytes: the folder's limit, reported as ``max_bytes`` [bytes].

    Returns:
        The folder, its file count, their total size and the limit.
    """
    entries = _entries(folder, pattern)
    return {
        "cache_dir": folder,
        "n_files": len(entries),
        "total_bytes": sum(size for _, _, size in entries),
        "max_bytes": limit_bytes,
    }


def remove_files(folder: Path, pattern: str) -> int:
    """Remove the files matching ``pattern`` in ``folder``.

    Args:
        folder: the cache folder.
        pattern: the glob of the cache's files.

    Returns:
        How many files were removed.
    """
    removed = 0
    for path in folder.glob(pattern):
        with contextlib.suppress(FileNotFoundError):
            path.unlink()
            removed += 1
    return removed
