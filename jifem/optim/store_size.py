"""The program store's size limit: the least recently used files go first.

The store (:mod:`jifem.optim.stored`) keeps one file per compiled program (``*.exe``) and per
set-up value (``*.pkl``, about 25 MB for a robust model's draws), keyed by every argument, so
each distinct search a user runs adds files. After each file it writes, the store calls
:func:`prune`: while the folder's files exceed the limit, the one used longest ago (its
modification time, renewed by :func:`touch` on every load) is deleted, with the record of
use beside it (``<file>.next``, :mod:`jifem.optim.prefetch`). A deleted file is only built
again the next time it is needed.

The limit is ``$JIFEM_STORE_MAX_MB`` megabytes (default :data:`DEFAULT_MAX_MB`; ``0`` or a
negative value: no limit). JAX's own compilation cache beside it is left to JAX
(``jax_compilation_cache_max_size``).
"""

from __future__ import annotations

import os

__all__ = ["DEFAULT_MAX_MB", "MAX_ENV", "SUFFIXES", "max_bytes", "prune", "touch"]

#: The store's default limit, MB (about 40 robust models' set-up and their programs).
DEFAULT_MAX_MB = 1024
#: The environment variable that sets the limit, MB.
MAX_ENV = "JIFEM_STORE_MAX_MB"
#: The files the store writes (nothing else in the folder is ever deleted).
SUFFIXES = (".exe", ".pkl")


def max_bytes() -> int | None:
    """The store's limit in bytes from ``$JIFEM_STORE_MAX_MB``, or None (no limit).

    Raises:
      ValueError: the variable is not a number (its value named).
    """
    raw = os.environ.get(MAX_ENV, "").strip()
    if not raw:
        return DEFAULT_MAX_MB * 2**20
    try:
        mb = float(raw)
    except ValueError:
        raise ValueError(f"{MAX_ENV}={raw!r} is not a number of megabytes") from None
    return None if mb <= 0 else int(mb * 2**20)


def touch(path: str) -> None:
    """Mark ``path`` as used now (its modification time), so :func:`prune` keeps it longest."""
    try:
        os.utime(path)
    except OSError:
        pass  # read-only store: the order is only a preference


def prune(folder: str, limit: int | None = None, keep: str | None = None) -> list[str]:
    """Delete the least recently used store files of ``folder`` until they fit ``limit``.

    Args:
      folder: the store folder. limit: bytes; None: :func:`max_bytes` (which may say none).
      keep: a path never deleted (the file just written), even if it alone exceeds the limit.

    Returns:
      The deleted paths, oldest first.
    """
    limit = max_bytes() if limit is None else limit
    if limit is None:
        return []
    files = []
    try:
        names = os.listdir(folder)
    except OSError:
        return []
    for name in names:
        if not name.endswith(SUFFIXES):
            continue
        path = os.path.join(folder, name)
        try:
            st = os.stat(path)
        except OSError:
            continue  # removed meanwhile by another process
        files.append((st.st_mtime, path, st.st_size))
    total = sum(size for _, _, size in files)
    deleted = []
    keep = os.path.abspath(keep) if keep else None
    for _, path, size in sorted(files):
        if total <= limit:
            break
        if keep and os.path.abspath(path) == keep:
            continue
        try:
            os.remove(path)
        except OSError:
            continue
        try:  # the order of use recorded beside it (jifem.optim.prefetch), if any
            os.remove(f"{path}.next")
        except OSError:
            pass
        total -= size
        deleted.append(path)
    return deleted
