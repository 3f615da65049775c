"""Stored programs loaded ahead, on another core, in the order the last process used them.

A stored program (:mod:`jifem.optim.stored`) is loaded from its file on its first call in a
process: 0.03-0.5 s a program on the 2 cores (a gap search's epigraph piece is a 2 MB file,
0.4-0.5 s), and a search calls its programs one after the other, each load waiting for the
work before it. Loading releases the interpreter's lock and the searches keep one core busy,
so a thread can load the next programs while the current one runs.

Which programs come next is what the last process did: when a process first uses a stored
file (loads or compiles it), it is appended to this process's order; at exit the order is
written beside the process's first file (``<file>.next``, one file name a line, this process's
order first, then the earlier record's other names, at most :data:`MAX_FOLLOWERS`). When a
later process first uses a file that has such a record, a daemon thread loads the files it
names, in order, that are in the folder and not loaded yet. A file the thread has not started
is loaded by its caller as before; one it is loading is waited for (the wait counted as
compilation, :func:`jifem.config.add_compile_seconds`). A record that names a file no longer
there, or a file that fails to load, is only skipped: the caller loads or compiles it itself.

Set ``JIFEM_PREFETCH=0`` to switch this off.
"""

from __future__ import annotations

import atexit
import io
import os
import pickle
import threading
import time

__all__ = ["MAX_FOLLOWERS", "ENV", "enabled", "used", "take", "seconds_left", "write_order"]

#: At most this many names in a ``.next`` record.
MAX_FOLLOWERS = 64
#: The environment variable that switches prefetching off (``0``).
ENV = "JIFEM_PREFETCH"

_ORDER: list[str] = []  # paths first used in this process, in order
_USED: set[str] = set()
_LOCK = threading.Lock()
_CV = threading.Condition(_LOCK)
#: path -> state: "queued", "taken" (its caller loads it), ("running", t0), ("done", parts,
#: seconds) or ("failed",)
_STATE: dict[str, object] = {}
_QUEUE: list[str] = []
_THREAD: list[threading.Thread] = []
_ATEXIT: list[bool] = []


def enabled() -> bool:
    """Whether prefetching is on (``$JIFEM_PREFETCH`` is not ``0``)."""
    return os.environ.get(ENV, "1").strip() != "0"


def _deserialize(path: str):
    """The loaded parts of the stored file ``path``: what
    :func:`jax.experimental.serialize_executable.deserialize_and_load` builds before it needs
    the input structure (which only the caller has)."""
    import jax  # noqa: PLC0415
    from jax.experimental import serialize_executable as se  # noqa: PLC0415

    with open(path, "rb") as f:
        payload, out_tree = pickle.load(f)
    backend = jax.devices()[0].client
    unloaded, args_info_flat, no_kwargs = se._JaxPjrtUnpickler(  # noqa: SLF001
        io.BytesIO(payload), backend, backend.devices()).load()
    return unloaded.load(), args_info_flat, no_kwargs, out_tree


def assemble(parts, in_tree):
    """The executable from :func:`_deserialize`'s parts and the caller's input structure."""
    import jax  # noqa: PLC0415

    loaded, args_info_flat, no_kwargs, out_tree = parts
    return jax.stages.Compiled(loaded, [], in_tree.unflatten(args_info_flat), out_tree,
                               no_kwargs=no_kwargs)


def _work() -> None:
    while True:
        with _CV:
            while _QUEUE and _STATE.get(_QUEUE[0]) != "queued":
                _QUEUE.pop(0)
            if not _QUEUE:
                _THREAD.clear()
                return
            path = _QUEUE.pop(0)
            t0 = time.perf_counter()
            _STATE[path] = ("running", t0)
        try:
            parts = _deserialize(path)
            state = ("done", parts, time.perf_counter() - t0)
        except Exception:  # noqa: BLE001 (its caller loads or compiles it itself)
            state = ("failed",)
        with _CV:
            _STATE[path] = state
            _CV.notify_all()


def _followers(path: str) -> list[str]:
    try:
        with open(f"{path}.next") as f:
            names = [line.strip() for line in f if line.strip()]
    except OSError:
        return []
    folder = os.path.dirname(path)
    return [os.path.join(folder, n) for n in names[:MAX_FOLLOWERS]]


def used(path: str, prepare=None) -> None:
    """Note the first use of the stored file ``path`` in this process, and queue the files the
    last process used after it (its ``.next`` record) for the thread. ``prepare``: called once
    before the thread starts (what a loaded program needs set up first)."""
    if path in _USED:
        return
    _USED.add(path)
    _ORDER.append(path)
    if not _ATEXIT:
        _ATEXIT.append(True)
        atexit.register(write_order)
    if not enabled():
        return
    later = [p for p in _followers(path) if p not in _USED and os.path.exists(p)]
    with _CV:
        later = [p for p in later if p not in _STATE]
        if not later:
            return
        for p in later:
            _STATE[p] = "queued"
        _QUEUE.extend(later)
        if _THREAD:
            return
        if prepare is not None:
            prepare()
        thread = threading.Thread(target=_work, name="jifem-prefetch", daemon=True)
        _THREAD.append(thread)
    thread.start()


def take(path: str):
    """(parts, seconds the thread spent loading, seconds waited here) of a prefetched file, or
    None where its caller is to load it itself (never queued, not started yet, or failed)."""
    with _CV:
        state = _STATE.get(path)
        if state in (None, "taken", ("failed",)):
            return None
        if state == "queued":
            _STATE[path] = "taken"
            return None
        t = time.perf_counter()
        while _STATE[path][0] == "running":
            _CV.wait()
        state = _STATE[path]
        waited = time.perf_counter() - t
        _STATE[path] = "taken"
    if state[0] != "done":
        return None
    return state[1], state[2], waited


def seconds_left(path: str, estimate: float) -> float:
    """Seconds before the file ``path`` is loaded, for a caller that would need ``estimate``
    to load it itself: 0 where the thread has loaded it, what is left of ``estimate`` where
    it is loading it, else ``estimate``."""
    with _LOCK:
        state = _STATE.get(path)
    if isinstance(state, tuple) and state[0] == "done":
        return 0.0
    if isinstance(state, tuple) and state[0] == "running":
        return max(estimate - (time.perf_counter() - state[1]), 0.0)
    return estimate


def write_order() -> None:
    """Write this process's order of first use beside its first file (``<file>.next``), the
    earlier record's other names after it. Called at exit; a read-only store is left as is."""
    if len(_ORDER) < 2:
        return
    first = _ORDER[0]
    folder = os.path.dirname(first)
    names = [os.path.basename(p) for p in _ORDER[1:] if os.path.dirname(p) == folder]
    names += [os.path.basename(p) for p in _followers(first)
              if os.path.basename(p) not in names and p != first]
    tmp = f"{first}.next.{os.getpid()}.tmp"
    try:
        with open(tmp, "w") as f:
            f.write("".join(f"{n}\n" for n in names[:MAX_FOLLOWERS]))
        os.replace(tmp, f"{first}.next")
    except OSError:
        pass
