"""Cross-sections of circular members: thin/thick-walled tubes and solid rods (mm)."""

from __future__ import annotations

import dataclasses
import math

import jax

from jifem._typing import Array

__all__ = ["K2_THIN_TUBE", "K2_THICK_TUBE", "K2_SOLID", "CrossSection", "tube", "solid_circle"]

#: Shear correction factors k^2 (docs/reference.md section 1; paper Section 3, after Gherlone et al.).
K2_THIN_TUBE = 0.531
K2_THICK_TUBE = 0.62
K2_SOLID = 0.887


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class CrossSection:
    """Section properties of a circular member, principal axes y, z.

    Attributes:
      A: area, mm^2.
      Iy: second moment about local y, mm^4 (bending in the x-z plane, e2 = theta_y').
      Iz: second moment about local z, mm^4 (bending in the x-y plane, e3 = -theta_z').
      J: torsion constant, mm^4 (polar moment for a circle).
      k2y: shear factor of the shear force Qy (strain e5), dimensionless.
      k2z: shear factor of the shear force Qz (strain e4), dimensionless.
      R: outer radius, mm: where the gratings sit.
      t: wall thickness, mm (t = R for a solid rod).
    """

    A: Array | float
    Iy: Array | float
    Iz: Array | float
    J: Array | float
    k2y: Array | float
    k2z: Array | float
    R: Array | float
    t: Array | float

    @property
    def r_mean(self):
        """Mean wall radius R - t/2, mm (thin-wall shear flow)."""
        return self.R - 0.5 * self.t


def _check_positive(name: str, value: float) -> float:
    value = float(value)
    if not math.isfinite(value) or value <= 0:
        raise ValueError(f"{name} must be positive and finite, got {value}")
    return value


def tube(R: float, t: float, k2: float | None = None) -> CrossSection:
    """Hollow circular tube of outer radius R and wall thickness t.

    Args:
      R: outer radius, mm.
      t: wall thickness, mm, 0 < t < R.
      k2: shear factor k^2 for both planes; default 0.531 (thin wall, t/R <= 0.2) or 0.62
        (thick wall), as in the paper.

    Raises:
      ValueError: if R or t is not positive, or t >= R (use :func:`solid_circle`).

    Examples:
      >>> s = tube(13.0, 1.5)
      >>> round(float(s.A), 4), s.k2y
      (115.4535, 0.531)
    """
    R = _check_positive("outer radius R", R)
    t = _check_positive("wall thickness t", t)
    if t >= R:
        raise ValueError(f"wall thickness t={t} mm must be smaller than the radius R={R} mm; "
                         "use solid_circle() for a solid rod")
    if k2 is None:
        k2 = K2_THIN_TUBE if t / R <= 0.2 else K2_THICK_TUBE
    k2 = _check_positive("shear factor k2", k2)
    ri = R - t
    A = math.pi * (R**2 - ri**2)
    I = math.pi / 4.0 * (R**4 - ri**4)
    return CrossSection(A=A, Iy=I, Iz=I, J=2.0 * I, k2y=k2, k2z=k2, R=R, t=t)


def solid_circle(R: float, k2: float = K2_SOLID) -> CrossSection:
    """Solid circular rod of radius R (mm; k^2 = 0.887 by default, unit-free).

    Raises:
      ValueError: if R or k2 is not positive.
    """
    R = _check_positive("radius R", R)
    k2 = _check_positive("shear factor k2", k2)
    I = math.pi / 4.0 * R**4
    return CrossSection(A=math.pi * R**2, Iy=I, Iz=I, J=2.0 * I, k2y=k2, k2z=k2, R=R, t=R)
