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
from jifem.forward.assembly import (Loads, assemble_loads, check_frame, element_dofs,
                                    member_equivalent_loads, np_member_axes)
from jifem.forward.element import member_stiffness
from jifem.frame import Frame, member_axes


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
    """

    displacements: Array
    reactions: Array
    end_forces: Array
    local_dofs: Array
    member_load: Array


def continuations(frame: Frame, tol: float = 1e-9) -> tuple[np.ndarray, np.ndarray]:
    """Straight continuations of each member at its end and start node (numpy, build time).

    Returns:
      (next_member, prev_member), int arrays (n_members,), -1 where there is none.
    """
    members = np.asarray(frame.members)
    length, rot = np_member_axes(frame)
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
    dofs = element_dofs(frame)  # (n_members, 12)
    n_dof = 6 * jnp.shape(frame.nodes)[0]
    K = jnp.zeros((n_dof, n_dof), k_global.dtype).at[dofs[:, :, None], dofs[:, None, :]].add(k_global)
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
      >>> from jifem.forward import paper_cantilever, cantilever_loads, build_model, solve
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
      SPEC sections 1 and 7.
    """
    frame = model.frame
    q_local, f_eq_local, _ = member_equivalent_loads(frame, loads.member_uniform)
    f = assemble_loads(frame, loads)  # (n_dof,)
    u = solve_vectors(model, f)  # (n_dof,)
    fixed = jnp.asarray(frame.fixed).reshape(-1)
    reactions = jnp.where(fixed, model.K @ u - f, 0.0)
    u_loc = jnp.einsum("mij,mj->mi", model.T, u[element_dofs(frame)])  # (n_members, 12)
    end_forces = jnp.einsum("mij,mj->mi", model.k_local, u_loc) - f_eq_local  # (n_members, 12)
    n_nodes = jnp.shape(frame.nodes)[0]
    return ForwardSolution(displacements=u.reshape(n_nodes, 6),
                           reactions=reactions.reshape(n_nodes, 6),
                           end_forces=end_forces, local_dofs=u_loc, member_load=q_local)


def solve_frame(frame: Frame, loads: Loads) -> ForwardSolution:
    """Check, factor and solve in one call (build time; use :func:`build_model` + :func:`solve`
    to factor once)."""
    return solve(build_model(frame), loads)


def solve_batch(model: ForwardModel, loads: Loads) -> ForwardSolution:
    """Solve a batch of load cases (one factorisation): every field of ``loads`` with a leading
    (n_loads,) axis; every field of the result gets it too."""
    return jax.vmap(solve, in_axes=(None, 0))(model, loads)
