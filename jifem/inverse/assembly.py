"""Global inverse assembly over a frame, supports, the global solve, and output points.

Everything here is linear in the station section strains, so it works on *maps*: ``E`` of shape
(n_members, n_stations, 6, n_in) says how the station section strains of every member follow from
some input vector (grating strains, or the station strains themselves); the solve returns the
matrices G (n_dof, n_in) and G_points (n_points, 6, n_in) with u = G @ input. Topology (dof
numbering, free dof) is numpy, fixed at build time; numerics are jnp (jit/vmap/grad-able).
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from jifem._typing import Array, ArrayLike
from jifem.frame import Frame, member_axes, member_dofs
from jifem.inverse.elements import (ElementMatrices, element_matrices, interior_rows,
                                    strain_weights, transformation)


class InverseSystem(NamedTuple):
    """Condensed inverse elements of a frame, rotated to global axes.

    Attributes:
      k: (n_members, 12, 12) element k^e in global axes.
      s: (n_members, 12, n_stations, 6) element map from station strains to f^e, global axes.
      T: (n_members, 12, 12) rotations, local = T @ global.
      local: tuple of one :class:`ElementMatrices` per member (local axes, for the interior).
      cond: (n_members,) condition numbers of the scaled interior blocks.
    """

    k: Array
    s: Array
    T: Array
    local: tuple
    cond: Array


def element_system(frame: Frame, elements, stations: ArrayLike,
                   station_weights: ArrayLike | None = None) -> InverseSystem:
    """Condensed element matrices of every member of ``frame`` in global axes (pure jnp).

    Args:
      frame: the inverse frame, one inverse element per member.
      elements: per-member element names (``"end"``/``"distributed"``), a static sequence.
      stations: (n_members, n_stations) station positions as fractions of each member's length.
      station_weights: optional (n_members, n_stations) weights c_i, mm (default L / n).
    """
    length, rot = member_axes(frame)
    w = strain_weights(frame.section)  # (n_members, 6)
    stations = jnp.asarray(stations, length.dtype)
    n_members = frame.n_members
    T = transformation(rot)  # (n_members, 12, 12)
    local = [None] * n_members
    for kind in sorted(set(elements)):
        idx = np.array([m for m in range(n_members) if elements[m] == kind])
        cw = None if station_weights is None else jnp.asarray(station_weights)[idx]
        fn = jax.vmap(lambda L, st, ww, c: element_matrices(kind, L, st, ww, c),
                      in_axes=(0, 0, 0, None if cw is None else 0))
        em = fn(length[idx], stations[idx], w[idx], cw)
        for j, m in enumerate(idx):
            local[m] = jax.tree_util.tree_map(lambda a: a[j], em)
    k_loc = jnp.stack([em.k for em in local])  # (n_members, 12, 12)
    s_loc = jnp.stack([em.s for em in local])  # (n_members, 12, n_st, 6)
    k = jnp.einsum("mai,mab,mbj->mij", T, k_loc, T)
    s = jnp.einsum("mai,maxk->mixk", T, s_loc)
    return InverseSystem(k=k, s=s, T=T, local=tuple(local),
                         cond=jnp.stack([em.cond for em in local]))


def member_loads(system: InverseSystem, E: ArrayLike) -> Array:
    """Element right-hand sides as maps of the input: (n_members, 12, n_in) in global axes."""
    return jnp.einsum("mixk,mxkn->min", system.s, jnp.asarray(E))


def assemble(system: InverseSystem, dofs: np.ndarray, n_dof: int, F: ArrayLike) -> tuple[Array, Array]:
    """Global K (n_dof, n_dof) and right-hand-side map (n_dof, n_in) from the member pieces."""
    F = jnp.asarray(F)
    K = jnp.zeros((n_dof, n_dof), system.k.dtype).at[dofs[:, :, None], dofs[:, None, :]].add(system.k)
    R = jnp.zeros((n_dof, F.shape[-1]), F.dtype).at[dofs].add(F)
    return K, R


def scaled_cond(K: ArrayLike) -> Array:
    """Condition number of the Jacobi-scaled symmetric matrix K (inf when singular); ()."""
    K = jnp.asarray(K)
    dg = jnp.diagonal(K)
    d = jnp.where(dg > 0, 1.0 / jnp.sqrt(jnp.where(dg > 0, dg, 1.0)), 0.0)
    ev = jnp.linalg.eigvalsh(K * d[:, None] * d[None, :])
    tiny = ev[-1] * jnp.finfo(K.dtype).eps * K.shape[-1]
    return jnp.where(ev[0] > tiny, ev[-1] / jnp.where(ev[0] > tiny, ev[0], 1.0), jnp.inf)


def solve_global(system: InverseSystem, dofs: np.ndarray, free: np.ndarray, n_dof: int,
                 F: ArrayLike) -> tuple[Array, Array]:
    """All members at once: assemble, drop the supported dof (prescribed zero), solve.

    Returns:
      (G, cond): G (n_dof, n_in) with nodal dof = G @ input (supported rows zero); cond () of the
      scaled reduced K (inf for a frame left with rigid-body modes).
    """
    K, R = assemble(system, dofs, n_dof, F)
    Kff = K[np.ix_(free, free)]
    cond = scaled_cond(Kff)
    Gf = jnp.linalg.solve(Kff, R[free])
    return jnp.zeros_like(R).at[free].set(Gf), cond


def point_operator(frame: Frame, system: InverseSystem, elements, dofs: np.ndarray,
                   G: ArrayLike, E: ArrayLike, point_member: np.ndarray,
                   point_xi: ArrayLike) -> Array:
    """Displacements at points inside members, interpolated with the element shape functions.

    Args:
      G: (n_dof, n_in) nodal map; E: (n_members, n_stations, 6, n_in) station-strain map.
      point_member: (n_points,) member of each point (numpy); point_xi: (n_points,) x / L.

    Returns:
      (n_points, 6, n_in) in global axes: (u, v, w, theta_x, theta_y, theta_z) = G_p @ input.
    """
    G, E = jnp.asarray(G), jnp.asarray(E)
    length, rot = member_axes(frame)
    point_xi = jnp.asarray(point_xi, G.dtype)
    rows = []
    for p, m in enumerate(np.asarray(point_member, int)):
        Na, Ne = interior_rows(elements[m], point_xi[p], length[m], system.local[m])
        a = system.T[m] @ G[dofs[m]]  # (12, n_in) local nodal dof
        u_loc = Na @ a + jnp.einsum("dxk,xkn->dn", Ne, E[m])  # (6, n_in)
        R = rot[m].T
        rows.append(jnp.concatenate([R @ u_loc[:3], R @ u_loc[3:]], axis=0))
    if not rows:
        return jnp.zeros((0, 6, G.shape[-1]), G.dtype)
    return jnp.stack(rows)


def frame_numbering(frame: Frame) -> tuple[np.ndarray, np.ndarray, int]:
    """(dofs (n_members, 12), free (n_free,), n_dof) at build time."""
    free = np.flatnonzero(~np.asarray(frame.fixed, bool).ravel())
    return member_dofs(frame), free, frame.n_dof
