"""The paper's section-by-section solve (Section 4.2): each member alone, in turn.

Starting from the supports, each member is solved on its own, with the dof already known (the
supports and the end values of the members solved before it) as its boundary condition. Errors of
earlier members are passed on, so they accumulate along the frame; the global solve
(:func:`jifem.inverse.assembly.solve_global`) balances all members at once. For one member the two
coincide. A member whose 12 dof are all known when its turn comes (a closing member of a loop) adds
nothing.
"""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np

from jifem._typing import Array, ArrayLike
from jifem.frame import Frame
from jifem.inverse.assembly import InverseSystem
from jifem.inverse.elements import spd_solve

__all__ = ["sequential_order", "sequential_blocks", "solve_sequential"]


def sequential_order(frame: Frame) -> np.ndarray:
    """Order in which members are solved: breadth first from the supported nodes (build time).

    Returns:
      int array (n_members,).

    Raises:
      ValueError: when no node is supported, or members are not connected to a support.
    """
    fixed = np.asarray(frame.fixed, bool)
    members = np.asarray(frame.members)
    reached = set(np.flatnonzero(fixed.any(axis=1)).tolist())
    if not reached:
        raise ValueError("the sequential solve needs a supported node to start from; the frame has "
                         "no supports")
    order, todo = [], list(range(members.shape[0]))
    while todo:
        step = [m for m in todo if members[m, 0] in reached or members[m, 1] in reached]
        if not step:
            raise ValueError(f"member(s) {todo} are not connected to a support: the sequential "
                             "solve cannot reach them")
        for m in step:
            order.append(m)
            reached.update(members[m].tolist())
            todo.remove(m)
    return np.asarray(order, int)


def sequential_blocks(frame: Frame, dofs: np.ndarray, order: np.ndarray):
    """(member, unknown local dof, known local dof) per step, numpy, build time."""
    known = np.asarray(frame.fixed, bool).ravel().copy()
    blocks = []
    for m in order:
        d = dofs[m]
        unk = np.flatnonzero(~known[d])
        kn = np.flatnonzero(known[d])
        blocks.append((int(m), unk, kn))
        known[d] = True
    return blocks


def solve_sequential(system: InverseSystem, dofs: np.ndarray, blocks, n_dof: int,
                     F: ArrayLike) -> tuple[Array, Array]:
    """Member by member: K_uu u_u = f_u - K_uk u_k for the still-unknown dof u of each member.

    Args:
      system: element matrices (global axes); dofs: (n_members, 12);
      blocks: from :func:`sequential_blocks`; F: (n_members, 12, n_in) element right-hand sides.

    Returns:
      (G, cond): G (n_dof, n_in); cond () the worst scaled condition number of the member blocks
      (inf when one is singular, e.g. a member hanging from a pin).
    """
    F = jnp.asarray(F)
    G = jnp.zeros((n_dof, F.shape[-1]), F.dtype)
    conds = []
    for m, unk, kn in blocks:
        if unk.size == 0:
            continue
        k = system.k[m]
        kuu = k[np.ix_(unk, unk)]
        rhs = F[m][unk]
        if kn.size:
            rhs = rhs - k[np.ix_(unk, kn)] @ G[dofs[m][kn]]
        x, c = spd_solve(kuu, rhs)
        conds.append(c)
        G = G.at[dofs[m][unk]].set(x)
    cond = jnp.max(jnp.stack(conds)) if conds else jnp.asarray(1.0, F.dtype)
    return G, cond
