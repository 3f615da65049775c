"""Dtype policy. jifem never flips global JAX flags at import; entry points call these."""

from __future__ import annotations

import warnings

import jax


class Float32Warning(UserWarning):
    """Numerics that need float64 are about to run in float32 (``jax_enable_x64`` is off)."""


def enable_x64(enabled: bool = True) -> None:
    """Switch JAX to float64 (called by the CLI, the tests and the notebooks, never at import).

    The inverse fits and the eigenvalue gaps are ill-conditioned (condition numbers of 1e3-1e8 are
    normal here), so float32 gives wrong gaps in about 1 % of layouts; use float64 for numerics.
    """
    jax.config.update("jax_enable_x64", bool(enabled))


def x64_enabled() -> bool:
    """Whether float64 is on."""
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
