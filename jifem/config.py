"""Dtype policy. jifem never flips global JAX flags at import; entry points call these.

JAX is imported by the functions that set its flags, not by this module: the command line
imports it before parsing its arguments.
"""

from __future__ import annotations

import warnings

__all__ = ["Float32Warning", "enable_x64", "x64_enabled", "warn_if_x32", "CACHE_DIR_ENV",
           "NO_CACHE_ENV", "compilation_cache_dir", "enable_compilation_cache",
           "enable_program_store", "program_store_dir", "compile_seconds", "add_compile_seconds"]


class Float32Warning(UserWarning):
    """Numerics that need float64 are about to run in float32 (``jax_enable_x64`` is off)."""


def enable_x64(enabled: bool = True) -> None:
    """Switch JAX to float64 (called by the CLI, the tests and the notebooks, never at import).

    The inverse fits and the eigenvalue gaps are ill-conditioned (condition numbers of 1e3-1e8 are
    normal here), so float32 gives wrong gaps in about 1 % of layouts; use float64 for numerics.
    """
    import jax  # noqa: PLC0415

    jax.config.update("jax_enable_x64", bool(enabled))


def x64_enabled() -> bool:
    """Whether float64 is on."""
    import jax  # noqa: PLC0415

    return bool(jax.config.read("jax_enable_x64"))


def warn_if_x32(where: str, stacklevel: int = 3) -> bool:
    """Warn (:class:`Float32Warning`) when float64 is off; returns whether it warned.

    Called where float32 changes the answer (building a model or an inverse operator, the
    placement criteria): e.g. the README's cantilever tip v is -14.2508 mm in float32 instead of
    -14.7325 mm. Python's default warning filter shows it once per calling line.

    Args:
      where: the public function that needs float64, for the message.
      stacklevel: passed to :func:`warnings.warn`; the default points at the caller of the
        function that calls this one.
    """
    if x64_enabled():
        return False
    warnings.warn(f"{where} runs in float32 because float64 is off; the inverse fits are "
                  "ill-conditioned and float32 results can be off by several percent: call "
                  "jifem.config.enable_x64() first", Float32Warning, stacklevel=stacklevel)
    return True


#: Environment variables of the persistent compilation cache (docs/placement.md).
CACHE_DIR_ENV = "JIFEM_CACHE_DIR"
NO_CACHE_ENV = "JIFEM_NO_CACHE"


def compilation_cache_dir() -> str | None:
    """Folder of jifem's persistent compilation cache, or None when it is switched off.

    ``$JIFEM_CACHE_DIR`` if set (``off``, ``0``, ``none`` or empty: off); else
    ``$XDG_CACHE_HOME/jifem`` or ``~/.cache/jifem``. ``JIFEM_NO_CACHE=1`` switches it off.
    """
    import os  # noqa: PLC0415

    if os.environ.get(NO_CACHE_ENV, "").strip() not in ("", "0"):
        return None
    env = os.environ.get(CACHE_DIR_ENV)
    if env is not None:
        return None if env.strip().lower() in ("", "off", "0", "none") else os.path.expanduser(env)
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return os.path.join(base, "jifem")


def enable_compilation_cache(path: str | None = None) -> str | None:
    """Switch on JAX's persistent compilation cache (called by the CLI, never at import).

    A second identical command then loads its compiled programs instead of compiling them again.
    Every program is cached, however quick its compilation or small its executable
    (``jax_persistent_cache_min_compile_time_secs = 0``, ``..._min_entry_size_bytes = -1``).

    Args:
      path: cache folder; None: :func:`compilation_cache_dir` (which may say off).

    Returns:
      The folder used, or None when the cache is off.
    """
    path = compilation_cache_dir() if path is None else path
    if path is None:
        return None
    import jax  # noqa: PLC0415

    jax.config.update("jax_compilation_cache_dir", path)
    jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.0)
    jax.config.update("jax_persistent_cache_min_entry_size_bytes", -1)
    return path


_COMPILE_EVENTS = ("/jax/core/compile/jaxpr_trace_duration",
                   "/jax/core/compile/jaxpr_to_mlir_module_duration",
                   "/jax/core/compile/backend_compile_duration")
_compile_seconds = [0.0]
_listening = [False]


def compile_seconds() -> float:
    """Seconds JAX has spent tracing, lowering and compiling (or loading from the persistent
    cache) since the first call of this function in the process (JAX's monitoring events), and
    the loads of stored programs (:func:`add_compile_seconds`): the command line's
    ``compile_seconds``, and what a deadline's pace leaves out
    (:func:`jifem.placement.stages.pacer`)."""
    if not _listening[0]:
        import jax  # noqa: PLC0415

        def listen(event, duration, **kwargs):
            if event in _COMPILE_EVENTS:
                _compile_seconds[0] += float(duration)

        jax.monitoring.register_event_duration_secs_listener(listen)
        _listening[0] = True
    return _compile_seconds[0]


def add_compile_seconds(seconds: float) -> None:
    """Count ``seconds`` (s) of getting a program ready that JAX's events do not see (a stored
    program's load, :mod:`jifem.optim.stored`) in :func:`compile_seconds`."""
    compile_seconds()
    _compile_seconds[0] += float(seconds)


_PROGRAM_STORE: list[str | None] = [None]


def enable_program_store(path: str | None) -> str | None:
    """Store the search's compiled programs under ``path`` (``jifem.optim.stored``; the command
    line passes ``<compilation cache>/programs``); None switches the store off. Returns ``path``.
    """
    _PROGRAM_STORE[0] = path
    return path


def program_store_dir() -> str | None:
    """The folder of :func:`enable_program_store`, or None (off: the default)."""
    return _PROGRAM_STORE[0]
