"""Factor once, solve many: the forward linear-elastic frame solve.

Supports are homogeneous (frame.fixed dof held at zero). Rather than gathering the free dof (a
shape that depends on the data), the supported rows and columns of K are replaced by a scaled
identity, so the whole model is a fixed-shape pytree and :func:`solve` jits, vmaps over load
cases and differentiates with respect to geometry and properties.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
import jax.scipy.linalg as jsl
import numpy as np

from jifem._typing import Array, ArrayLike
from jifem.forward.assembly import (Loads, assemble_loads, check_frame, member_equivalent_loads,
                                    scatter_stiffness)
from jifem.forward.element import member_stiffness
from jifem.frame import Frame, member_axes, member_dofs

__all__ = ["ForwardModel", "ForwardSolution", "continuations", "factor", "build_model",
           "solve_vectors", "solve", "field_coefficients", "solve_frame", "solve_batch"]


class ForwardModel(NamedTuple):
    """A checked, factored frame (a pytree of arrays).

    Attributes:
      frame: the :class:`~jifem.frame.Frame`.
      K: (n_dof, n_dof) assembled stiffness without supports.
      chol: (n_dof, n_dof) lower Cholesky factor of K with the supported rows/columns replaced by a
        scaled identity.
      k_local: (n_members, 12, 12) member stiffnesses in local axes.
      T: (n_members, 12, 12) member rotations, ``u_local = T u_global``.
      length: (n_members,) member lengths, mm.
      rot: (n_members, 3, 3) local axes (rows) in global axes.
      next_member: (n_members,) int, the member continuing this one straight on at its end node
        (same direction, same local y, same radius), or -1.
      prev_member: (n_members,) int, the member this one continues straight on at its start node,
        or -1. Used for the two sides of a site at a node (see jifem.forward.recovery).
    """

    frame: Frame
    K: Array
    chol: Array
    k_local: Array
    T: Array
    length: Array
    rot: Array
    next_member: Array
    prev_member: Array


class ForwardSolution(NamedTuple):
    """Result of :func:`solve` (add a leading axis to every field for a batch of load cases).

    Attributes:
      displacements: (n_nodes, 6) nodal (u, v, w, theta_x, theta_y, theta_z), global axes, mm, rad.
      reactions: (n_nodes, 6) support reactions, global axes, N and N*mm; zero at free dof.
      end_forces: (n_members, 12) forces and moments that the nodes exert ON each member at its
        start (first 6) and end (last 6), local axes: ``k_local u_local - f_eq_local``.
      local_dofs: (n_members, 12) end displacements and rotations in local axes.
      member_load: (n_members, 3) uniform member loads in local axes, N/mm.
      field_coeffs: (n_members, 24, 5) the exact fields along each member as polynomials in the
        local x, ``field_coeffs[m] @ (1, x, x^2, x^3, x^4)``: rows 0-2 local (u, v, w), 3-5 local
        rotations, 6-11 section forces (N, Qy, Qz, Mx, My, Mz), 12-17 section strains e1..e6,
        18-20 global displacement, 21-23 global rotation (see jifem.forward.recovery).
    """

    displacements: Array
    reactions: Array
    end_forces: Array
    local_dofs: Array
    member_load: Array
    field_coeffs: Array


def continuations(frame: Frame, tol: float = 1e-9) -> tuple[np.ndarray, np.ndarray]:
    """Straight continuations of each member at its end and start node (numpy, build time).

    Returns:
      (next_member, prev_member), int arrays (n_members,), -1 where there is none.
    """
    members = np.asarray(frame.members)
    length, rot = member_axes(frame, np)
    R = np.broadcast_to(np.asarray(frame.section.R, float), (members.shape[0],))
    nxt = -np.ones(members.shape[0], np.int64)
    prv = -np.ones(members.shape[0], np.int64)
    for m in range(members.shape[0]):
        cand = np.flatnonzero(members[:, 0] == members[m, 1])
        for c in cand:
            if (rot[c, 0] @ rot[m, 0] > 1 - tol and rot[c, 1] @ rot[m, 1] > 1 - tol
                    and abs(R[c] - R[m]) <= tol * R[m]):
                nxt[m] = c
                if prv[c] < 0:
                    prv[c] = m
                break
    return nxt, prv


@jax.jit
def factor(frame: Frame, next_member: ArrayLike | None = None,
           prev_member: ArrayLike | None = None) -> ForwardModel:
    """Assemble and Cholesky-factor the stiffness with the supports applied (jit-able and
    differentiable; no checks: use :func:`build_model` for a frame not yet checked).

    Args:
      frame: the frame.
      next_member, prev_member: (n_members,) straight continuations (see
        :func:`continuations`); default none (-1), so sites at nodes see one side only.

    Returns:
      :class:`ForwardModel`.
    """
    k_local, k_global, T = member_stiffness(frame)
    K = scatter_stiffness(frame, k_global)  # (n_dof, n_dof)
    fixed = jnp.asarray(frame.fixed).reshape(-1)
    scale = jnp.mean(jnp.abs(jnp.diag(K)))
    keep = ~fixed
    Kr = jnp.where(keep[:, None] & keep[None, :], K, 0.0) + jnp.diag(jnp.where(fixed, scale, 0.0))
    length, rot = member_axes(frame)
    n_members = jnp.shape(frame.members)[0]
    none = -jnp.ones((n_members,), jnp.int32)
    nxt = none if next_member is None else jnp.asarray(next_member, jnp.int32)
    prv = none if prev_member is None else jnp.asarray(prev_member, jnp.int32)
    return ForwardModel(frame=frame, K=K, chol=jnp.linalg.cholesky(Kr), k_local=k_local, T=T,
                        length=length, rot=rot, next_member=nxt, prev_member=prv)


def build_model(frame: Frame) -> ForwardModel:
    """Check the frame (numpy, raises) and factor its stiffness.

    Args:
      frame: a :class:`~jifem.frame.Frame` (from :func:`jifem.frame.make_frame`).

    Returns:
      :class:`ForwardModel`.

    Raises:
      ValueError: see :func:`jifem.forward.assembly.check_frame` (unused node, zero-length member,
        bad orientation or properties, mechanism).

    Examples:
      >>> from jifem.forward import build_model, solve
      >>> from jifem.paper import cantilever_loads, paper_cantilever
      >>> frame = paper_cantilever(10)
      >>> sol = solve(build_model(frame), cantilever_loads(frame, "A"))
      >>> round(float(sol.displacements[-1, 1]), 2)
      -14.73
    """
    check_frame(frame)
    nxt, prv = continuations(frame)
    return factor(frame, nxt, prv)


@jax.jit
def solve_vectors(model: ForwardModel, f: ArrayLike) -> Array:
    """Displacements for global load vectors (equivalent member loads already included).

    Args:
      model: :class:`ForwardModel`.
      f: (n_dof,) or (n_loads, n_dof) loads, N and N*mm.

    Returns:
      Displacements of the shape of ``f``: zero at supported dof, mm and rad.
    """
    f = jnp.asarray(f)
    fixed = jnp.asarray(model.frame.fixed).reshape(-1)
    rhs = jnp.where(fixed, 0.0, f)
    u = jsl.cho_solve((model.chol, True), rhs.T).T
    return jnp.where(fixed, 0.0, u)


@jax.jit
def solve(model: ForwardModel, loads: Loads) -> ForwardSolution:
    """Solve one load case (jit-able; ``jax.vmap(solve, (None, 0))`` for a batch of cases).

    Args:
      model: :class:`ForwardModel` from :func:`build_model`.
      loads: :class:`~jifem.forward.assembly.Loads` (nodal (n_nodes, 6), member_uniform
        (n_members, 3)).

    Returns:
      :class:`ForwardSolution`.

    References:
      docs/reference.md sections 1 and 7.
    """
    frame = model.frame
    q_local, f_eq_local, _ = member_equivalent_loads(frame, loads.member_uniform)
    f = assemble_loads(frame, loads)  # (n_dof,)
    u = solve_vectors(model, f)  # (n_dof,)
    fixed = jnp.asarray(frame.fixed).reshape(-1)
    reactions = jnp.where(fixed, model.K @ u - f, 0.0)
    u_loc = jnp.einsum("mij,mj->mi", model.T, u[member_dofs(frame, jnp)])  # (n_members, 12)
    end_forces = jnp.einsum("mij,mj->mi", model.k_local, u_loc) - f_eq_local  # (n_members, 12)
    n_nodes = jnp.shape(frame.nodes)[0]
    coeffs = field_coefficients(frame, model.rot, end_forces, u_loc, q_local)
    return ForwardSolution(displacements=u.reshape(n_nodes, 6),
                           reactions=reactions.reshape(n_nodes, 6),
                           end_forces=end_forces, local_dofs=u_loc, member_load=q_local,
                           field_coeffs=coeffs)


def _field_pattern() -> np.ndarray:
    """Constant (18, 5, 15, 7) map: field row r, power k of x, load/dof p, stiffness reciprocal j.

    p = (F1x, F1y, F1z, M1x, M1y, M1z, u1, v1, w1, tx1, ty1, tz1, qx, qy, qz) (start-end forces
    on the member, start dof, uniform load; local axes); j = (1, 1/EA, 1/k2yGA, 1/k2zGA, 1/GJ,
    1/EIy, 1/EIz). Rows: u, v, w, theta_x, theta_y, theta_z, N, Qy, Qz, Mx, My, Mz, e1..e6.
    """
    F1x, F1y, F1z, M1x, M1y, M1z, u1, v1, w1, tx1, ty1, tz1, qx, qy, qz = range(15)
    ONE, EA, GAY, GAZ, GJ, EIY, EIZ = range(7)
    terms = {  # (row, power): [(p, j, coefficient)]
        (0, 0): [(u1, ONE, 1)], (0, 1): [(F1x, EA, -1)], (0, 2): [(qx, EA, -1 / 2)],
        (1, 0): [(v1, ONE, 1)], (1, 1): [(F1y, GAY, -1), (tz1, ONE, 1)],
        (1, 2): [(qy, GAY, -1 / 2), (M1z, EIZ, -1 / 2)], (1, 3): [(F1y, EIZ, 1 / 6)],
        (1, 4): [(qy, EIZ, 1 / 24)],
        (2, 0): [(w1, ONE, 1)], (2, 1): [(F1z, GAZ, -1), (ty1, ONE, -1)],
        (2, 2): [(qz, GAZ, -1 / 2), (M1y, EIY, 1 / 2)], (2, 3): [(F1z, EIY, 1 / 6)],
        (2, 4): [(qz, EIY, 1 / 24)],
        (3, 0): [(tx1, ONE, 1)], (3, 1): [(M1x, GJ, -1)],
        (4, 0): [(ty1, ONE, 1)], (4, 1): [(M1y, EIY, -1)], (4, 2): [(F1z, EIY, -1 / 2)],
        (4, 3): [(qz, EIY, -1 / 6)],
        (5, 0): [(tz1, ONE, 1)], (5, 1): [(M1z, EIZ, -1)], (5, 2): [(F1y, EIZ, 1 / 2)],
        (5, 3): [(qy, EIZ, 1 / 6)],
    }
    forces = {  # N, Qy, Qz, Mx, My (= int sigma z dA), Mz (= int sigma y dA): [(power, p, coeff)]
        6: [(0, F1x, -1), (1, qx, -1)], 7: [(0, F1y, -1), (1, qy, -1)],
        8: [(0, F1z, -1), (1, qz, -1)], 9: [(0, M1x, -1)],
        10: [(0, M1y, -1), (1, F1z, -1), (2, qz, -1 / 2)],
        11: [(0, M1z, 1), (1, F1y, -1), (2, qy, -1 / 2)],
    }
    # e = (N/EA, My/EIy, Mz/EIz, Qz/k2zGA, Qy/k2yGA, Mx/GJ)
    strain_of = {12: (6, EA), 13: (10, EIY), 14: (11, EIZ), 15: (8, GAZ), 16: (7, GAY), 17: (9, GJ)}
    S = np.zeros((18, 5, 15, 7))
    for (r, k), lst in terms.items():
        for pi, j, c in lst:
            S[r, k, pi, j] += c
    for r, lst in forces.items():
        for k, pi, c in lst:
            S[r, k, pi, ONE] += c
    for r, (fr, j) in strain_of.items():
        for k, pi, c in forces[fr]:
            S[r, k, pi, j] += c
    return S


_FIELD_PATTERN = _field_pattern()


def field_coefficients(frame: Frame, rot: ArrayLike, end_forces: ArrayLike, local_dofs: ArrayLike,
                       q_local: ArrayLike) -> Array:
    """Polynomial coefficients of the exact member fields (equilibrium of the part [0, x], then
    integration of the section strains from the start node; see jifem.forward.recovery).

    Args:
      frame: the frame (section and material per member).
      rot: (n_members, 3, 3) local axes.
      end_forces: (n_members, 12) local end forces on the members.
      local_dofs: (n_members, 12) local end displacements.
      q_local: (n_members, 3) local uniform loads, N/mm.

    Returns:
      (n_members, 24, 5), see :class:`ForwardSolution`.
    """
    n = jnp.shape(frame.members)[0]
    b = lambda v: jnp.broadcast_to(jnp.asarray(v), (n,))  # noqa: E731
    sec, mat = frame.section, frame.material
    E, G, A = b(mat.E), b(mat.G), b(sec.A)
    recip = jnp.stack([jnp.ones_like(E), 1 / (E * A), 1 / (b(sec.k2y) * G * A),
                       1 / (b(sec.k2z) * G * A), 1 / (G * b(sec.J)), 1 / (E * b(sec.Iy)),
                       1 / (E * b(sec.Iz))], axis=1)  # (n, 7)
    p = jnp.concatenate([jnp.asarray(end_forces)[:, :6], jnp.asarray(local_dofs)[:, :6],
                         jnp.asarray(q_local)], axis=1)  # (n, 15)
    local = jnp.einsum("rkpj,np,nj->nrk", _FIELD_PATTERN, p, recip)  # (n, 18, 5)
    rot = jnp.asarray(rot)
    disp_g = jnp.einsum("mji,mjk->mik", rot, local[:, 0:3])
    rot_g = jnp.einsum("mji,mjk->mik", rot, local[:, 3:6])
    return jnp.concatenate([local, disp_g, rot_g], axis=1)


def solve_frame(frame: Frame, loads: Loads) -> ForwardSolution:
    """Check, factor and solve in one call (build time; use :func:`build_model` + :func:`solve`
    to factor once)."""
    return solve(build_model(frame), loads)


def solve_batch(model: ForwardModel, loads: Loads) -> ForwardSolution:
    """Solve a batch of load cases (one factorisation): every field of ``loads`` with a leading
    (n_loads,) axis; every field of the result gets it too."""
    return jax.vmap(solve, in_axes=(None, 0))(model, loads)
