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
from jifem.frame import Frame, member_axes, transformation
from jifem.inverse.elements import element_matrices, shape_rows, spd_solve, strain_weights

__all__ = ["InverseSystem", "kind_index", "element_system", "member_loads", "assemble",
           "solve_global", "point_rows", "reading_residuals", "add_readings", "data_terms",
           "point_operator"]


class InverseSystem(NamedTuple):
    """Condensed inverse elements of a frame, rotated to global axes.

    Attributes:
      k: (n_members, 12, 12) element k^e in global axes.
      s: (n_members, 12, n_stations, 6) element map from station strains to f^e, global axes.
      T: (n_members, 12, 12) rotations, local = T @ global.
      local: {kind: :class:`ElementMatrices` batched over that kind's members (local axes, for
        the interior dof)}, in member order.
    """

    k: Array
    s: Array
    T: Array
    local: dict


def _batch_elements(kind, length, stations, weights, station_weights):
    return jax.vmap(lambda L, st, w, c: element_matrices(kind, L, st, w, c))(
        length, stations, weights, station_weights)


def kind_index(elements) -> dict:
    """{kind: indices of the members of that element kind}, kinds sorted (build time)."""
    return {k: np.array([m for m, e in enumerate(elements) if e == k]) for k in sorted(set(elements))}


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
    if station_weights is None:
        station_weights = length[:, None] * jnp.ones_like(stations) / stations.shape[1]
    station_weights = jnp.asarray(station_weights, length.dtype)
    T = transformation(rot)  # (n_members, 12, 12)
    local, order, ks, ss = {}, [], [], []
    for kind, idx in kind_index(elements).items():
        em = _batch_elements(kind, length[idx], stations[idx], w[idx], station_weights[idx])
        local[kind] = em
        order.append(idx)
        ks.append(em.k), ss.append(em.s)
    inv = np.argsort(np.concatenate(order))
    k_loc = jnp.concatenate(ks)[inv]  # (n_members, 12, 12)
    s_loc = jnp.concatenate(ss)[inv]  # (n_members, 12, n_st, 6)
    k = jnp.einsum("mai,mab,mbj->mij", T, k_loc, T)
    s = jnp.einsum("mai,maxk->mixk", T, s_loc)
    return InverseSystem(k=k, s=s, T=T, local=local)


def member_loads(system: InverseSystem, E: ArrayLike) -> Array:
    """Element right-hand sides as maps of the input: (n_members, 12, n_in) in global axes."""
    return jnp.einsum("mixk,mxkn->min", system.s, jnp.asarray(E))


def assemble(system: InverseSystem, dofs: np.ndarray, n_dof: int, F: ArrayLike) -> tuple[Array, Array]:
    """Global K (n_dof, n_dof) and right-hand-side map (n_dof, n_in) from the member pieces."""
    F = jnp.asarray(F)
    K = jnp.zeros((n_dof, n_dof), system.k.dtype).at[dofs[:, :, None], dofs[:, None, :]].add(system.k)
    R = jnp.zeros((n_dof, F.shape[-1]), F.dtype).at[dofs].add(F)
    return K, R


def solve_global(system: InverseSystem, dofs: np.ndarray, free: np.ndarray, n_dof: int,
                 F: ArrayLike) -> tuple[Array, Array]:
    """All members at once: assemble, drop the supported dof (prescribed zero), solve.

    Returns:
      (G, cond): G (n_dof, n_in) with nodal dof = G @ input (supported rows zero); cond () an
      estimate for the scaled reduced K (inf for a frame left with rigid-body modes).
    """
    K, R = assemble(system, dofs, n_dof, F)
    Gf, cond = spd_solve(K[np.ix_(free, free)], R[free])
    return jnp.zeros_like(R).at[free].set(Gf), cond


def point_rows(frame: Frame, system: InverseSystem, elements, point_member: np.ndarray,
               point_xi: ArrayLike) -> tuple[Array, Array]:
    """The element shape functions at points inside members, condensed, in global axes.

    Args:
      point_member: (n_points,) member of each point (numpy); point_xi: (n_points,) x / L.

    Returns:
      (Na, Ne): Na (n_points, 6, 12) and Ne (n_points, 6, n_stations, 6) with the point's global
      (u, v, w, theta_x, theta_y, theta_z) = Na @ a + einsum(Ne, e) for the member's nodal dof a
      (global axes) and its station section strains e (the interior dof recovered from both).
    """
    point_member = np.asarray(point_member, int)
    n_st = system.s.shape[2]
    Na_all = jnp.zeros((point_member.size, 6, 12), system.k.dtype)
    Ne_all = jnp.zeros((point_member.size, 6, n_st, 6), system.k.dtype)
    if point_member.size == 0:
        return Na_all, Ne_all
    length, rot = member_axes(frame)
    point_xi = jnp.asarray(point_xi, system.k.dtype)
    for kind, idx in kind_index(elements).items():
        pos = {int(m): j for j, m in enumerate(idx)}
        sel = np.flatnonzero(np.isin(point_member, idx))
        if sel.size == 0:
            continue
        pm = point_member[sel]
        j = np.array([pos[int(m)] for m in pm])
        em = jax.tree_util.tree_map(lambda a: a[j], system.local[kind])
        N, _ = shape_rows(kind, point_xi[sel], length[pm])  # (n_p, 6, nq)
        Na = N[:, :, :12] - jnp.einsum("pdb,pba->pda", N[:, :, 12:], em.r_a)
        Ne = jnp.einsum("pdb,pbxk->pdxk", N[:, :, 12:], em.r_e)
        R = jnp.swapaxes(rot[pm], -1, -2)  # local -> global
        zero = jnp.zeros_like(R)
        R6 = jnp.concatenate([jnp.concatenate([R, zero], -1), jnp.concatenate([zero, R], -1)], -2)
        Na_all = Na_all.at[sel].set(jnp.einsum("pde,pea,pab->pdb", R6, Na, system.T[pm]))
        Ne_all = Ne_all.at[sel].set(jnp.einsum("pde,pexk->pdxk", R6, Ne))
    return Na_all, Ne_all


def reading_residuals(system: InverseSystem, frame: Frame, elements, E: ArrayLike,
                      sensor_member: np.ndarray, sensor_xi: ArrayLike, rows: ArrayLike,
                      columns: np.ndarray) -> tuple[Array, Array]:
    """The residual of every point reading as maps: d_j . u(x_j) - r_j = h_j . a - q_j . input.

    Args:
      E: (n_members, n_stations, 6, n_in) station-strain map; sensor_member: (n,) numpy;
        sensor_xi: (n,) x / L; rows: (n, 6) (:func:`jifem.sensors.reading_rows`); columns:
        (n,) numpy, the input column of each reading.

    Returns:
      (h (n, 12) on the member's nodal dof a, global axes; q (n, n_in) = pick - d . Ne E).
    """
    E, rows = jnp.asarray(E), jnp.asarray(rows)
    Na, Ne = point_rows(frame, system, elements, sensor_member, sensor_xi)
    h = jnp.einsum("pd,pda->pa", rows, Na)  # (n, 12)
    g = jnp.einsum("pd,pdxk,pxkn->pn", rows, Ne, E[sensor_member])  # (n, n_in)
    pick = jnp.zeros_like(g).at[np.arange(sensor_member.size), np.asarray(columns)].set(1.0)
    return h, pick - g


def add_readings(system: InverseSystem, F: ArrayLike, frame: Frame, elements, E: ArrayLike,
                 sensor_member: np.ndarray, sensor_xi: ArrayLike, rows: ArrayLike,
                 weights: ArrayLike, columns: np.ndarray) -> tuple[InverseSystem, Array]:
    """Add point readings to the functional: one more squared residual per reading.

    A reading r_j = d_j . u(x_j) (d_j from :func:`jifem.sensors.reading_rows`) adds
    lambda_j (d_j . (Na a + Ne e) - r_j)^2 to the functional of its member, with the nodal dof a
    and the station strains e of that member; its k^e gains lambda h h^T (h = Na^T d) and its f^e
    lambda h (r_j - d . Ne e) as maps of the input (:func:`reading_residuals`), so the assembly
    and both solves are the strain functional's own.

    Args:
      F: (n_members, 12, n_in) element right-hand-side maps; E: (n_members, n_stations, 6, n_in).
      sensor_member: (n,) numpy; sensor_xi: (n,) x / L; rows: (n, 6); weights: (n,) lambda_j.
      columns: (n,) numpy, the input column of each reading.

    Returns:
      (system with k augmented, F augmented).
    """
    sensor_member = np.asarray(sensor_member, int)
    if sensor_member.size == 0:
        return system, jnp.asarray(F)
    weights = jnp.asarray(weights)
    h, q = reading_residuals(system, frame, elements, E, sensor_member, sensor_xi, rows, columns)
    k = system.k.at[sensor_member].add(weights[:, None, None] * h[:, :, None] * h[:, None, :])
    F = jnp.asarray(F).at[sensor_member].add(weights[:, None, None] * h[:, :, None]
                                             * q[:, None, :])
    return system._replace(k=k), F


def data_terms(frame: Frame, system: InverseSystem, elements, stations: ArrayLike,
               station_weights: ArrayLike) -> Array:
    """The condensed elements' data terms: (n_members, n_stations, 6, n_stations, 6).

    An element's functional of its station strains e after its interior dof are condensed is
    a^T k a - 2 a^T s e + e^T D e with D = diag(w_k c_i) - S_b^T K_bb^-1 S_b (S_b the interior
    rows of the load map; :func:`jifem.inverse.elements.element_matrices`): what the
    functional's minimum keeps of e, which the solve needs when some station strains are
    unknowns (a fit under-determined by its gratings).
    """
    length, _ = member_axes(frame)
    w = strain_weights(frame.section)  # (n_members, 6)
    stations = jnp.asarray(stations, length.dtype)
    cw = jnp.asarray(station_weights, length.dtype)[:, :, None] * w[:, None, :]  # (m, n, 6)
    n_m, n_st = stations.shape
    out = jnp.zeros((n_m, n_st, 6, n_st, 6), length.dtype)
    eye = jnp.eye(n_st * 6, dtype=length.dtype).reshape(n_st, 6, n_st, 6)
    for kind, idx in kind_index(elements).items():
        _, B = jax.vmap(lambda st, L: shape_rows(kind, st, L))(stations[idx], length[idx])
        Sb = jnp.einsum("mik,mikb->mbik", cw[idx], B[:, :, :, 12:])  # (m, nb, n, 6)
        D = (eye[None] * cw[idx][:, :, :, None, None]
             - jnp.einsum("mbik,mbjl->mikjl", Sb, system.local[kind].r_e))
        out = out.at[idx].set(D)
    return out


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
    point_member = np.asarray(point_member, int)
    if point_member.size == 0:
        return jnp.zeros((0, 6, G.shape[-1]), G.dtype)
    Na, Ne = point_rows(frame, system, elements, point_member, point_xi)
    return (jnp.einsum("pda,pan->pdn", Na, G[dofs[point_member]])
            + jnp.einsum("pdxk,pxkn->pdn", Ne, E[point_member]))
