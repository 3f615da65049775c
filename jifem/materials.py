"""Isotropic linear-elastic material (MPa)."""

from __future__ import annotations

import dataclasses
import math

import jax

from jifem._typing import Array

__all__ = ["Material", "isotropic"]


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class Material:
    """Isotropic material.

    Attributes:
      E: Young's modulus, MPa.
      nu: Poisson's ratio, dimensionless, in (-1, 0.5).
      G: shear modulus, MPa (E / (2 (1 + nu)) unless given).
    """

    E: Array | float
    nu: Array | float
    G: Array | float


def isotropic(E: float, nu: float, G: float | None = None) -> Material:
    """Build a :class:`Material`, checking the values.

    Args:
      E: Young's modulus, MPa, > 0.
      nu: Poisson's ratio, in (-1, 0.5).
      G: shear modulus, MPa; default E / (2 (1 + nu)). The paper uses G = E / 2.6 (nu = 0.3).

    Raises:
      ValueError: on a non-positive or non-finite modulus or nu outside (-1, 0.5).

    Examples:
      >>> isotropic(75000.0, 0.3).G
      28846.15384615384...
    """
    E, nu = float(E), float(nu)
    if not math.isfinite(E) or E <= 0:
        raise ValueError(f"Young's modulus E must be positive and finite, got {E} MPa")
    if not math.isfinite(nu) or not -1.0 < nu < 0.5:
        raise ValueError(f"Poisson's ratio nu must lie in (-1, 0.5), got {nu}")
    if G is None:
        G = E / (2.0 * (1.0 + nu))
    G = float(G)
    if not math.isfinite(G) or G <= 0:
        raise ValueError(f"shear modulus G must be positive and finite, got {G} MPa")
    return Material(E=E, nu=nu, G=G)
