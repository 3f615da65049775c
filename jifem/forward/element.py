"""The exact two-node, 12-dof 3D Timoshenko beam element of the forward (reference) model.

Local dof order of one member: (u1, v1, w1, theta_x1, theta_y1, theta_z1, u2, ..., theta_z2),
all right-handed about the member's local axes (x along the member, y, z from
:func:`jifem.frame.member_axes`). With the kinematics of docs/reference.md section 1 (u_x = u + z theta_y -
y theta_z), the Euler-Bernoulli limits are v' = theta_z and w' = -theta_y.

Shear parameters, one per bending plane:

* x-y plane (v, theta_z, Iz, shear force Qy, factor k2y): Phi_y = 12 E Iz / (k2y G A L^2);
* x-z plane (w, theta_y, Iy, shear force Qz, factor k2z): Phi_z = 12 E Iy / (k2z G A L^2).

The stiffness is the exact one of the Timoshenko beam (shape functions that solve the homogeneous
equations), so nodal displacements are exact for nodal loads; with the fixed-end forces below
they are exact for uniform member loads too.

References:
  Przemieniecki, Theory of Matrix Structural Analysis (1968), sec. 5.6; Zhao et al. 2018, eqs. 1-3.
"""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np

from jifem._typing import Array, ArrayLike
from jifem.frame import Frame, member_axes, transformation
from jifem.materials import Material
from jifem.sections import CrossSection

__all__ = ["shear_parameters", "local_stiffness", "local_equivalent_loads", "member_stiffness"]


def shear_parameters(length: ArrayLike, section: CrossSection,
                     material: Material) -> tuple[Array, Array]:
    """Timoshenko shear parameters (Phi_y, Phi_z) of members.

    Args:
      length: member length L, mm; shape (...,).
      section: section properties, fields broadcastable to (...,).
      material: material, fields broadcastable to (...,).

    Returns:
      (phi_y, phi_z), dimensionless, shape (...,): Phi_y = 12 E Iz / (k2y G A L^2) for bending in
      the x-y plane and Phi_z = 12 E Iy / (k2z G A L^2) for the x-z plane.
    """
    L = jnp.asarray(length)
    GA = material.G * section.A
    phi_y = 12.0 * material.E * section.Iz / (section.k2y * GA * L**2)
    phi_z = 12.0 * material.E * section.Iy / (section.k2z * GA * L**2)
    return phi_y, phi_z


def _stiffness_pattern() -> np.ndarray:
    """Constant (12, 12, 10) map from the ten stiffness terms to the local matrix entries."""
    # terms: 0 EA/L, 1 GJ/L, 2 a, 3 a L, 4 a L^2, 5 a Phi_y L^2, 6 b, 7 b L, 8 b L^2, 9 b Phi_z L^2
    # with a = E Iz / ((1 + Phi_y) L^3) (x-y plane: v 1, 7; theta_z 5, 11) and
    # b = E Iy / ((1 + Phi_z) L^3) (x-z plane: w 2, 8; theta_y 4, 10; the 6L terms change sign
    # because w' = -theta_y).
    upper = [  # (i, j, {term: coefficient})
        (0, 0, {0: 1}), (6, 6, {0: 1}), (0, 6, {0: -1}),
        (3, 3, {1: 1}), (9, 9, {1: 1}), (3, 9, {1: -1}),
        (1, 1, {2: 12}), (1, 5, {3: 6}), (1, 7, {2: -12}), (1, 11, {3: 6}),
        (5, 5, {4: 4, 5: 1}), (5, 7, {3: -6}), (5, 11, {4: 2, 5: -1}),
        (7, 7, {2: 12}), (7, 11, {3: -6}), (11, 11, {4: 4, 5: 1}),
        (2, 2, {6: 12}), (2, 4, {7: -6}), (2, 8, {6: -12}), (2, 10, {7: -6}),
        (4, 4, {8: 4, 9: 1}), (4, 8, {7: 6}), (4, 10, {8: 2, 9: -1}),
        (8, 8, {6: 12}), (8, 10, {7: 6}), (10, 10, {8: 4, 9: 1}),
    ]
    S = np.zeros((12, 12, 10))
    for i, j, coeffs in upper:
        for term, c in coeffs.items():
            S[i, j, term] = S[j, i, term] = c
    return S


_K_PATTERN = _stiffness_pattern()


def local_stiffness(length: ArrayLike, section: CrossSection, material: Material) -> Array:
    """Exact Timoshenko stiffness of one member in local axes.

    Args:
      length: member length L, mm; shape (...,) (scalar for one member).
      section: section of the member(s), fields broadcastable to (...,).
      material: material of the member(s), fields broadcastable to (...,).

    Returns:
      Symmetric (..., 12, 12) stiffness, N/mm, N, N*mm (mixed by dof), in the local dof order of the
      module docstring.
    """
    L = jnp.asarray(length)
    E, G = material.E, material.G
    phi_y, phi_z = shear_parameters(L, section, material)
    ea = E * section.A / L
    gj = G * section.J / L
    a = E * section.Iz / ((1.0 + phi_y) * L**3)  # x-y plane: v (1, 7), theta_z (5, 11)
    b = E * section.Iy / ((1.0 + phi_z) * L**3)  # x-z plane: w (2, 8), theta_y (4, 10)
    L2 = L * L
    terms = jnp.stack([ea, gj, a, a * L, a * L2, a * phi_y * L2, b, b * L, b * L2, b * phi_z * L2],
                      axis=-1)
    return jnp.einsum("ijs,...s->...ij", _K_PATTERN, terms)


# (12, 3) maps of (qx, qy, qz) to the equivalent nodal forces (times L/2) and moments (times L^2/12)
_Q_FORCE = np.zeros((12, 3))
_Q_FORCE[[0, 1, 2, 6, 7, 8], [0, 1, 2, 0, 1, 2]] = 1.0
_Q_MOMENT = np.zeros((12, 3))
_Q_MOMENT[[4, 5, 10, 11], [2, 1, 2, 1]] = (-1.0, 1.0, 1.0, -1.0)


def local_equivalent_loads(length: ArrayLike, q_local: ArrayLike) -> Array:
    """Equivalent nodal loads of a uniform member load, local axes (exact for Timoshenko).

    The loads are minus the end reactions of the member clamped at both ends. For a uniform load
    the clamped-clamped end moments are q L^2 / 12 whatever the shear stiffness (the rotation
    vanishes at both ends, so the integral of M / EI over the member does), so they equal the
    Euler-Bernoulli values.

    Args:
      length: member length L, mm; shape (...,).
      q_local: uniform load per unit length (qx, qy, qz) in local axes, N/mm; shape (..., 3).

    Returns:
      (..., 12) nodal forces (N) and moments (N*mm) to add to the load vector, local dof order.
    """
    L = jnp.asarray(length)[..., None]
    q = jnp.asarray(q_local)
    return (q @ _Q_FORCE.T) * (L / 2) + (q @ _Q_MOMENT.T) * (L * L / 12)


def member_stiffness(frame: Frame) -> tuple[Array, Array, Array]:
    """Local and global stiffness of every member, and their transformations.

    Args:
      frame: the frame.

    Returns:
      (k_local, k_global, T): (n_members, 12, 12) each; ``k_global = T^T k_local T``.
    """
    length, rot = member_axes(frame)
    k_local = local_stiffness(length, frame.section, frame.material)  # (n_members, 12, 12)
    T = transformation(rot)  # (n_members, 12, 12)
    k_global = jnp.einsum("mji,mjk,mkl->mil", T, k_local, T)
    return k_local, k_global, T
