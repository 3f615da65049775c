"""Dtype policy. jifem never flips global JAX flags at import; entry points call these."""

from __future__ import annotations

import jax


def enable_x64(enabled: bool = True) -> None:
    """Switch JAX to float64 (called by the CLI, the tests and the notebooks, never at import).

    The inverse fits and the eigenvalue gaps are ill-conditioned (condition numbers of 1e3-1e8 are
    normal here), so float32 gives wrong gaps in about 1 % of layouts; use float64 for numerics.
    """
    jax.config.update("jax_enable_x64", bool(enabled))


def x64_enabled() -> bool:
    """Whether float64 is on."""
    return bool(jax.config.read("jax_enable_x64"))
