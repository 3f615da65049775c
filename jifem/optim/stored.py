"""Compiled programs stored across processes: a second ``jifem place`` loads the search's
executables instead of tracing, lowering and compiling them again (docs/placement.md).

:func:`stored` wraps a module-level ``jax.jit`` function. While a store folder is set
(:func:`jifem.config.enable_program_store`, which the command line switches on beside the
persistent compilation cache), a call looks up its executable by a key of everything the program
depends on: the function's qualified name, the static arguments, the pytree structure and the
shape, dtype and weak type of every array argument (functions in it by module, qualified
name and closure; numpy arrays in static data by dtype, shape and a hash of their bytes), the
jax and jaxlib versions, the backend, its devices, float64, ``XLA_FLAGS`` and a hash of jifem's
own sources (any edit of the package invalidates every stored program). A hit is loaded with
``jax.experimental.serialize_executable.deserialize_and_load``; a miss is lowered, compiled and
written (atomically); a file that cannot be read is compiled again and replaced. Calls that
cannot be keyed safely (a static argument, pytree node or closure value without a stable name,
a sharding, several processes) and calls with no store set go to the plain jit.

:func:`stored_value` does the same for the set-up a search builds from its inputs (a problem's
forward solutions, a robust model's draws and baseline statistics): data, not programs. Its key
is the function's qualified name, the structure of every argument (static data by name or value)
and the dtype, shape and bytes of every array in them, with the same versions, backend, float64
and source hash; the value is pickled beside the programs (``*.pkl``) and loaded instead of built.

The folder is kept under ``$JIFEM_STORE_MAX_MB`` (default 1024 MB): after each file written, the
least recently used files go first (:mod:`jifem.optim.store_size`).

A process's first use of a stored file also notes it for :mod:`jifem.optim.prefetch`: the
files the last process used after its first one are loaded ahead by a thread, on the core the
search leaves free, and a call finds its program loaded (or waits for the load under way).

Beside the files, ``<module.qualname>.seconds`` records what each program and value cost, so
that a paced search (:func:`pending`) knows before a call what it will take: its compilation
(lines ``key seconds chars``; a value's build, ``chars`` 0), its first run in a process
(``key run seconds``) and the load of its file (``key load seconds bytes``).
"""

from __future__ import annotations

import contextlib
import functools
import hashlib
import inspect
import os
import pickle
import sys
import time

import jax
import numpy as np

from jifem import config
from jifem.optim import prefetch, store_size

__all__ = ["stored", "program_key", "stored_value", "value_key", "pending", "recorded_run",
           "DEFAULT_COMPILE_SECONDS", "DEFAULT_SECONDS_PER_CHAR", "DEFAULT_LOAD_SECONDS_PER_BYTE",
           "DEFAULT_VALUE_LOAD_SECONDS_PER_BYTE", "DEFAULT_BUILD_SECONDS"]

_LOADED: dict[str, object] = {}  # key -> executable, this process
_SEEN: set[str] = set()  # keys run by the plain jit in this process (no store set)
#: function name -> {key: (compile s, characters of its StableHLO; 0: not known)}
_SECONDS: dict[str, dict[str, tuple[float, int]]] = {}
_SOURCE_HASH: list[str] = []
#: function name -> {key: seconds of its first run in a process (the last recorded)}
_RUNS: dict[str, dict[str, float]] = {}
#: function name -> seconds per byte of loading its stored file (the last recorded)
_LOAD_RATE: dict[str, float] = {}
_RAN: set[str] = set()  # keys run in this process (their run is the pacer's to measure)
_PROGRAMS: set[str] = set()  # names of the functions :func:`stored` wraps (their load rates pool)

#: Seconds assumed for compiling a program when nothing has been compiled yet, neither in the
#: store nor in this process (one mid-sized search program on the 2 loaded cores).
DEFAULT_COMPILE_SECONDS = 3.0
#: Seconds per character of StableHLO assumed when no compilation has been recorded (the search's
#: programs compiled at 13-54 us a character on the loaded 2 cores).
DEFAULT_SECONDS_PER_CHAR = 60e-6
#: Seconds per byte of loading a stored program when no load has been recorded (a 1.3 MB
#: swarm program loaded in 1.35 s at load average 12 on the 2 cores, 0.4 s at load 4).
DEFAULT_LOAD_SECONDS_PER_BYTE = 1e-6
#: The same for a stored value (a 25 MB robust model unpickled in 0.09-0.13 s at load 12).
DEFAULT_VALUE_LOAD_SECONDS_PER_BYTE = 1e-8
#: Seconds assumed for building a set-up value when no build has been recorded (built cold, with
#: its programs compiled: the tube's forward solutions 10 s, a robust model 13-19 s, load 10).
DEFAULT_BUILD_SECONDS = 20.0


def _source_hash() -> str:
    """sha256 of every .py file of the jifem package (computed once per process)."""
    if not _SOURCE_HASH:
        root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
        h = hashlib.sha256()
        for folder, dirs, files in sorted(os.walk(root)):
            dirs.sort()
            for name in sorted(files):
                if name.endswith(".py"):
                    path = os.path.join(folder, name)
                    h.update(os.path.relpath(path, root).encode())
                    with open(path, "rb") as f:
                        h.update(f.read())
        _SOURCE_HASH.append(h.hexdigest())
    return _SOURCE_HASH[0]


def _environment() -> tuple:
    import jaxlib  # noqa: PLC0415

    devices = jax.devices()
    return (jax.__version__, jaxlib.__version__, jax.default_backend(),
            devices[0].device_kind, len(devices), config.x64_enabled(),
            os.environ.get("XLA_FLAGS", ""), _source_hash())


def _describe(obj, depth: int = 0) -> str | None:
    """A text naming ``obj`` the same way in every process (functions by module, qualified name,
    closure and defaults), or None when it has no such name (an arbitrary object)."""
    if depth > 8:
        return None
    if obj is None or isinstance(obj, (bool, int, float, str, bytes)):
        return repr(obj)
    if isinstance(obj, np.generic):
        return f"{obj.dtype}({obj.item()!r})"
    if isinstance(obj, np.ndarray):  # static data (a plan's index arrays): by value
        if obj.dtype == object:
            return None
        digest = hashlib.sha256(np.ascontiguousarray(obj).tobytes()).hexdigest()[:32]
        return f"ndarray({obj.dtype},{obj.shape},{digest})"
    if isinstance(obj, type):
        return f"{obj.__module__}.{obj.__qualname__}"
    if isinstance(obj, functools.partial):
        parts = [obj.func, obj.args, tuple(sorted(obj.keywords.items()))]
        texts = [_describe(x, depth + 1) for x in parts]
        return None if None in texts else f"partial({','.join(texts)})"
    if inspect.isfunction(obj):
        parts = [c.cell_contents for c in (obj.__closure__ or ())] + list(obj.__defaults__ or ())
        texts = [_describe(x, depth + 1) for x in parts]
        if None in texts:
            return None
        return f"{obj.__module__}.{obj.__qualname__}({','.join(texts)})"
    if isinstance(obj, (tuple, list)):
        texts = [_describe(x, depth + 1) for x in obj]
        name = type(obj).__qualname__
        return None if None in texts else f"{name}({','.join(texts)})"
    if isinstance(obj, dict):
        texts = [_describe(x, depth + 1) for kv in sorted(obj.items(), key=repr) for x in kv]
        return None if None in texts else f"dict({','.join(texts)})"
    if callable(obj) and hasattr(obj, "__module__") and hasattr(obj, "__qualname__"):
        return f"{obj.__module__}.{obj.__qualname__}"  # a builtin (jnp.max, ...)
    return None


def _tree_text(tree) -> str | None:
    """:func:`_describe` of a pytree structure (node types, their static data, children)."""
    data = tree.node_data()
    if data is None:
        return "*"
    kind, aux = data
    texts = [_describe(kind), _describe(aux)] + [_tree_text(c) for c in tree.children()]
    return None if None in texts else f"{texts[0]}[{texts[1]}]({','.join(texts[2:])})"


def program_key(name: str, statics: dict, dynamic: dict) -> str | None:
    """The store key of one call (hex), or None when it cannot be keyed safely.

    Args:
      name: the function's qualified name.
      statics: static argument name -> value (each must have a stable name: :func:`_describe`).
      dynamic: the other arguments by name (a pytree: structure with its functions named by
        module, qualified name and closure; shapes, dtypes, weak types).
    """
    leaves, tree = jax.tree_util.tree_flatten(dynamic)
    parts = [_describe(statics), _tree_text(tree)]
    if None in parts:
        return None
    avals = tuple(str(jax.typeof(leaf)) for leaf in leaves)
    h = hashlib.sha256()
    for part in (name, *parts, repr(avals), repr(_environment())):
        h.update(part.encode())
    return h.hexdigest()


_PREPARED: list[bool] = []


def _prepare() -> None:
    """Set up what a loaded CPU executable calls but only lowering would set up: LAPACK's
    function table (a stored program with an eig custom call segfaults without it). As
    ``jax.export`` does before it runs a deserialized program; where that private hook is
    missing, by lowering a small eigvals (0.5-1 s more of a command on the loaded 2 cores)."""
    if _PREPARED:
        return
    if jax.default_backend() == "cpu":
        try:
            from jax._src.lax import linalg  # noqa: PLC0415

            linalg.initialize_lapack()
        except (ImportError, AttributeError):
            import jax.numpy as jnp  # noqa: PLC0415

            jax.jit(jnp.linalg.eigvals).lower(jnp.eye(2))  # initializes jaxlib's LAPACK table
    _PREPARED.append(True)


def _load(path: str, in_tree, name: str | None = None):
    """The executable stored at ``path`` (taken from :mod:`jifem.optim.prefetch` where its
    thread loaded it: only the wait for it counts as compilation); its load's seconds per byte
    recorded for ``name``."""
    from jax.experimental import serialize_executable as se  # noqa: PLC0415

    ahead = prefetch.take(path)
    if ahead is not None:
        parts, seconds, waited = ahead
        store_size.touch(path)
        config.add_compile_seconds(waited)
        if name is not None:
            _record_load(os.path.dirname(path), name, path, seconds)
        return prefetch.assemble(parts, in_tree)
    _prepare()
    t = time.perf_counter()
    with open(path, "rb") as f:
        payload, out_tree = pickle.load(f)
    store_size.touch(path)
    exe = se.deserialize_and_load(payload, in_tree, out_tree)
    config.add_compile_seconds(time.perf_counter() - t)  # a pace leaves it out, as a compile
    if name is not None:
        _record_load(os.path.dirname(path), name, path, time.perf_counter() - t)
    return exe


def _save(path: str, compiled) -> None:
    """The executable and its output structure (the input structure is the caller's: its
    functions, e.g. an objective's closure, need not pickle)."""
    from jax.experimental import serialize_executable as se  # noqa: PLC0415

    payload, _, out_tree = se.serialize(compiled)
    blob = pickle.dumps((payload, out_tree))
    tmp = f"{path}.{os.getpid()}.tmp"
    with open(tmp, "wb") as f:
        f.write(blob)
    os.replace(tmp, path)
    store_size.prune(os.path.dirname(path), keep=path)


class _Probe(Exception):
    """Raised by a stored call under :func:`pending`: the seconds it would need first."""

    def __init__(self, seconds: float):
        super().__init__(seconds)
        self.seconds = seconds


_PROBING: list[float | None] = [None]  # while probing: the seconds left (:func:`pending`)
_PROBING_RUN: list[bool] = [False]  # while probing for a recorded run (:func:`recorded_run`)


def pending(thunk, within: float = float("inf")) -> float:
    """Seconds that the first stored program or value ``thunk()`` calls needs before it returns
    beyond what this process has measured, without running it (``thunk`` is stopped at that
    call): its compilation where it is neither compiled in this process nor stored (an
    estimate, the module docstring), or the load of its stored file (the file's size at the
    last recorded load rate of the same function, else :data:`DEFAULT_LOAD_SECONDS_PER_BYTE`),
    plus, where it has not run in this process yet, its recorded first run (the same key's,
    else the same function's slowest; 0 when never recorded); 0 where it ran in this process
    already (a pacer measures its next run) and where ``thunk`` calls nothing stored or the
    call cannot be keyed (the plain jit's, unknown). A stored value (:func:`stored_value`):
    its load, or its recorded build.

    Args:
      thunk: a call of one stored program, e.g. ``lambda: maxmin_continue(state, ...)``; a unit
        of several programs is the sum of one thunk each.
      within: the seconds left for it (s): a function never compiled is lowered and estimated
        by its size, unless the records' estimate already exceeds them (then it is skipped
        anyway, and nothing is lowered).
    """
    _PROBING[0] = float(within)
    try:
        thunk()
    except _Probe as probe:
        return float(probe.seconds)
    finally:
        _PROBING[0] = None
    return 0.0


def recorded_run(thunk) -> float:
    """Seconds of the recorded first run (in this process or an earlier one) of the first
    stored program ``thunk()`` calls, without running it; 0 where none is recorded, or where
    ``thunk`` calls nothing stored or the call cannot be keyed. A pace for work whose program
    has not run yet in a search (:func:`jifem.placement.stages.epigraph_polish`)."""
    _PROBING[0], _PROBING_RUN[0] = float("inf"), True
    try:
        thunk()
    except _Probe as probe:
        return float(probe.seconds)
    finally:
        _PROBING[0], _PROBING_RUN[0] = None, False
    return 0.0


_READ: dict[str, bool] = {}


def _read_seconds(folder: str | None) -> None:
    """Merge the store's records (``<module.qualname>.seconds``: lines ``key seconds chars``,
    ``key run seconds``, ``key load seconds bytes``) into :data:`_SECONDS`, :data:`_RUNS` and
    :data:`_LOAD_RATE` (once per process and folder; the records of this process win)."""
    if folder is None or _READ.get(folder):
        return
    _READ[folder] = True
    try:
        names = [e.name for e in os.scandir(folder) if e.name.endswith(".seconds")]
    except OSError:
        return
    for file in names:
        try:
            with open(os.path.join(folder, file)) as f:
                rows = [line.split() for line in f]
        except OSError:
            continue
        name = file[:-len(".seconds")]
        times = _SECONDS.setdefault(name, {})
        runs, rates = {}, []
        for row in rows:
            try:
                if row[1] == "run":
                    runs[row[0]] = float(row[2])
                elif row[1] == "load":
                    rates.append(float(row[2]) / max(float(row[3]), 1.0))
                else:
                    times.setdefault(row[0], (float(row[1]), int(row[2])))
            except (IndexError, ValueError):
                continue  # a torn line
        for k, v in runs.items():  # the last line of a key is its last run
            _RUNS.setdefault(name, {}).setdefault(k, v)
        if rates:
            _LOAD_RATE.setdefault(name, rates[-1])


def _estimate(folder: str | None, name: str, key: str,
              default: float | None = None) -> float:
    """Compile seconds of ``name``'s program ``key`` by the records: its own, else the slowest
    of the same function's, else of any function's, else ``default``
    (:data:`DEFAULT_COMPILE_SECONDS`; a value's build: :data:`DEFAULT_BUILD_SECONDS`)."""
    _read_seconds(folder)
    own = _SECONDS.get(name, {})
    if key[:40] in own:
        return own[key[:40]][0]
    if own:
        return max(v for v, _ in own.values())
    every = [v for times in _SECONDS.values() for v, _ in times.values()]
    return max(every) if every else (DEFAULT_COMPILE_SECONDS if default is None else default)


def _by_size(chars: int) -> float:
    """Compile seconds of a program of ``chars`` characters of StableHLO at the slowest rate
    recorded (s per character), else :data:`DEFAULT_SECONDS_PER_CHAR`."""
    rates = [v / n for times in _SECONDS.values() for v, n in times.values() if n > 0]
    return chars * (max(rates) if rates else DEFAULT_SECONDS_PER_CHAR)


def _append(folder: str | None, name: str, line: str) -> None:
    if folder is None:
        return
    try:
        with open(os.path.join(folder, f"{name}.seconds"), "a") as f:  # one short append
            f.write(line + "\n")
    except OSError:
        pass  # a read-only or full disk: the estimate stays in this process


def _record(folder: str | None, name: str, key: str, seconds: float, chars: int = 0) -> None:
    _SECONDS.setdefault(name, {})[key[:40]] = (seconds, chars)
    _append(folder, name, f"{key[:40]} {seconds:.3f} {chars}")


def _record_run(folder: str | None, name: str, key: str, seconds: float) -> None:
    _RAN.add(key)
    _RUNS.setdefault(name, {})[key[:40]] = seconds
    _append(folder, name, f"{key[:40]} run {seconds:.4f}")


def _record_load(folder: str | None, name: str, path: str, seconds: float) -> None:
    try:
        size = os.path.getsize(path)
    except OSError:
        return
    _LOAD_RATE[name] = seconds / max(size, 1)
    _append(folder, name, f"{os.path.basename(path)[-44:-4]} load {seconds:.4f} {size}")


def _run_estimate(name: str, key: str) -> float:
    """Seconds of the first run of ``name``'s program ``key`` in this process: 0 where it ran
    already, else its recorded run, else the same function's slowest, else 0."""
    if key in _RAN:
        return 0.0
    runs = _RUNS.get(name, {})
    if key[:40] in runs:
        return runs[key[:40]]
    return max(runs.values(), default=0.0)


def _load_estimate(name: str, path: str, default: float, pool=()) -> float:
    """Seconds of loading the stored file ``path`` of ``name``: its size at the last recorded
    rate of ``name``; where ``name`` has none (its file was written but never loaded yet), the
    slowest recorded rate among the functions in ``pool``; else ``default`` s per byte. (A
    program's load rate varies little between programs, 1.1-2.2e-7 s a byte on the quiet 2
    cores, while the default is a loaded machine's: a 2 MB epigraph piece never loaded was taken
    for 2 s and skipped by a 5-s search whose loads took 0.03-0.1 s.)"""
    try:
        size = os.path.getsize(path)
    except OSError:
        return 0.0
    rate = _LOAD_RATE.get(name)
    if rate is None:
        rate = max((_LOAD_RATE[n] for n in pool if n in _LOAD_RATE), default=default)
    return size * rate


@contextlib.contextmanager
def _no_persistent_cache():
    """Compile past JAX's persistent compilation cache: on CPU an executable read back from it
    serialises without its kernels, and loading that file fails in the next process ("Function
    wrapped_slice not found"), so a stored program is always compiled afresh. (JAX decides once
    per process whether the cache is used; that decision is switched off meanwhile. Where the
    private names are missing, it compiles as usual.)"""
    try:
        from jax._src import compilation_cache as cc  # noqa: PLC0415

        saved = (cc._cache_checked, cc._cache_used)
        lock = cc._cache_initialized_mutex
    except (ImportError, AttributeError):
        yield
        return
    with lock:
        cc._cache_checked, cc._cache_used = True, False
    try:
        yield
    finally:
        with lock:
            cc._cache_checked, cc._cache_used = saved


_LOWERED: dict[str, object] = {}  # key -> lowered program, lowered by pending, not compiled yet


def stored(jitted, fun, static_argnames=()):
    """``jitted`` (``jax.jit(fun, static_argnames=...)``) with its executables stored.

    Args:
      jitted: the jit-wrapped function (called when nothing is stored).
      fun: the Python function it wraps (its signature and qualified name).
      static_argnames: the names ``jitted`` treats as static.
    """
    signature = inspect.signature(fun)
    name = f"{fun.__module__}.{fun.__qualname__}"
    _PROGRAMS.add(name)
    static = frozenset(static_argnames)

    def keyed(args, kwargs):
        bound = signature.bind(*args, **kwargs)
        statics = {k: v for k, v in bound.arguments.items() if k in static}
        dynamic = {k: v for k, v in bound.arguments.items() if k not in static}
        if statics.get("sharding") is not None or jax.process_count() > 1:
            return bound, dynamic, None
        return bound, dynamic, program_key(name, statics, dynamic)

    def file_of(folder, key):
        return os.path.join(folder, f"{fun.__name__.strip('_')}-{key[:40]}.exe")

    def probe(folder, within, args, kwargs):
        """Raise what this call would need first (:func:`pending`)."""
        bound, _, key = keyed(args, kwargs)
        if key is None:
            raise _Probe(0.0)
        _read_seconds(folder)
        if _PROBING_RUN[0]:
            raise _Probe(_RUNS.get(name, {}).get(key[:40], 0.0))
        run = _run_estimate(name, key)
        if key in _LOADED or key in _SEEN:
            raise _Probe(run)
        if folder is None:
            raise _Probe(_estimate(None, name, key) + run)
        path = file_of(folder, key)
        if os.path.exists(path):
            load = _load_estimate(name, path, DEFAULT_LOAD_SECONDS_PER_BYTE, _PROGRAMS)
            raise _Probe(prefetch.seconds_left(path, load) + run)
        guess = _estimate(folder, name, key)
        if _SECONDS.get(name) or guess > within:
            raise _Probe(guess + run)
        # a function never compiled: lowered now (kept for its call), estimated by its size
        lowered = _LOWERED.get(key) or jitted.lower(**bound.arguments)
        _LOWERED[key] = lowered
        raise _Probe(_by_size(len(lowered.as_text())) + run)

    @functools.wraps(fun)
    def call(*args, **kwargs):
        folder = config.program_store_dir()
        if _PROBING[0] is not None:
            probe(folder, _PROBING[0], args, kwargs)
        if folder is None:  # the plain jit; its keys and compile seconds kept for pending
            _, _, key = keyed(args, kwargs)
            if key is None or key in _SEEN:
                return jitted(*args, **kwargs)
            t, before = time.perf_counter(), config.compile_seconds()
            out = jax.block_until_ready(jitted(*args, **kwargs))  # the first run, timed
            _SEEN.add(key)
            compiled = config.compile_seconds() - before
            _record(None, name, key, compiled)
            _record_run(None, name, key, max(time.perf_counter() - t - compiled, 0.0))
            return out
        bound, dynamic, key = keyed(args, kwargs)
        if key is None:
            return jitted(*args, **kwargs)
        exe = _LOADED.get(key)
        if exe is None:
            path = file_of(folder, key)
            prefetch.used(path, _prepare)  # the files the last process used next: loaded ahead
            try:
                in_tree = jax.tree_util.tree_structure(((), dynamic))
                exe = _load(path, in_tree, name) if os.path.exists(path) else None
            except Exception as err:  # noqa: BLE001 (stale or truncated: compile again)
                print(f"jifem: stored program {path} unreadable ({type(err).__name__}); "
                      "compiling it again", file=sys.stderr)
                exe = None
            if exe is None:
                t = time.perf_counter()
                lowered = _LOWERED.pop(key, None) or jitted.lower(**bound.arguments)
                with _no_persistent_cache():
                    exe = lowered.compile()
                seconds = time.perf_counter() - t
                try:
                    os.makedirs(folder, exist_ok=True)
                    _save(path, exe)
                except Exception as err:  # noqa: BLE001 (a read-only or full disk: run on)
                    print(f"jifem: could not store {path} ({type(err).__name__}: {err})",
                          file=sys.stderr)
                _read_seconds(folder)
                _record(folder, name, key, seconds, len(lowered.as_text()))
            _LOADED[key] = exe
        if key in _RAN:
            return exe(**dynamic)
        t = time.perf_counter()
        out = jax.block_until_ready(exe(**dynamic))  # the first run in this process, timed
        _record_run(folder, name, key, time.perf_counter() - t)
        return out

    return call


def _leaf_text(leaf) -> str | None:
    """An array leaf by dtype, shape and a hash of its bytes (a PRNG key by its implementation
    and data); any other leaf by :func:`_describe`."""
    if isinstance(leaf, jax.Array) and jax.dtypes.issubdtype(leaf.dtype, jax.dtypes.prng_key):
        return f"key({jax.random.key_impl(leaf)},{_describe(np.asarray(jax.random.key_data(leaf)))})"
    if isinstance(leaf, (jax.Array, np.ndarray)):
        return _describe(np.asarray(leaf))
    return _describe(leaf)


def value_key(name: str, arguments: dict) -> str | None:
    """The store key of one build-time call (hex), by the value of every argument, or None when
    one cannot be named stably (:func:`_describe`).

    Args:
      name: the function's qualified name.
      arguments: argument name -> value (pytrees of arrays and plain values).
    """
    leaves, tree = jax.tree_util.tree_flatten(arguments)
    parts = [_tree_text(tree), *(_leaf_text(leaf) for leaf in leaves)]
    if None in parts:
        return None
    h = hashlib.sha256()
    for part in (name, *parts, repr(_environment())):
        h.update(part.encode())
    return h.hexdigest()


def stored_value(fun):
    """``fun``, a build-time function of arrays and plain values (no side effects), with its
    results stored across processes while a store folder is set (as :func:`stored`: keyed by
    :func:`value_key`; a file that cannot be read is built again and replaced; a call that
    cannot be keyed, or with several processes, builds as usual). Its builds' and loads'
    seconds are recorded for :func:`pending`."""
    signature = inspect.signature(fun)
    name = f"{fun.__module__}.{fun.__qualname__}"

    def keyed(folder, args, kwargs):
        if folder is None or jax.process_count() > 1:
            return None, None
        bound = signature.bind(*args, **kwargs)
        bound.apply_defaults()
        key = value_key(name, dict(bound.arguments))
        if key is None:
            return None, None
        return key, os.path.join(folder, f"{fun.__name__.strip('_')}-{key[:40]}.pkl")

    def build(folder, key, args, kwargs):
        t = time.perf_counter()
        out = fun(*args, **kwargs)
        _record(folder, name, key or name, time.perf_counter() - t)
        return out

    @functools.wraps(fun)
    def call(*args, **kwargs):
        folder = config.program_store_dir()
        key, path = keyed(folder, args, kwargs)
        if _PROBING[0] is not None:  # pending: its load, or its build by the records
            if path is not None and os.path.exists(path):
                raise _Probe(_load_estimate(name, path, DEFAULT_VALUE_LOAD_SECONDS_PER_BYTE))
            raise _Probe(_estimate(folder, name, key or name, DEFAULT_BUILD_SECONDS))
        if path is None:
            return build(None, key, args, kwargs)
        if os.path.exists(path):
            try:
                t = time.perf_counter()
                with open(path, "rb") as f:
                    out = pickle.load(f)
                store_size.touch(path)
                _record_load(folder, name, path, time.perf_counter() - t)
                return out
            except Exception as err:  # noqa: BLE001 (stale or truncated: build again)
                print(f"jifem: stored value {path} unreadable ({type(err).__name__}); building "
                      "it again", file=sys.stderr)
        _read_seconds(folder)
        out = build(folder, key, args, kwargs)
        try:
            os.makedirs(folder, exist_ok=True)
            tmp = f"{path}.{os.getpid()}.tmp"
            with open(tmp, "wb") as f:
                pickle.dump(out, f, protocol=pickle.HIGHEST_PROTOCOL)
            os.replace(tmp, path)
            store_size.prune(folder, keep=path)
        except Exception as err:  # noqa: BLE001 (a read-only or full disk: run on)
            print(f"jifem: could not store {path} ({type(err).__name__}: {err})", file=sys.stderr)
        return out

    return call
