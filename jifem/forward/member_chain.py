"""The forward mesh under an inverse frame: one :class:`~jifem.forward.recovery.Chain` through the
fine members of every inverse (coarse) member, in coarse member order.

A grating on coarse member m at x (mm) then sits at s = ``offsets[m] + x`` along the chain, the
position the Monte-Carlo chain (:mod:`jifem.uncertainty.sampling`) reads the forward fields
at. For a straight spar split into sections (the wing) the chain is the spar, root to tip; for one member
it is the cantilever. A position moved past a coarse member's end continues on the chain's next
piece: along a continuous spar that is the same spar; between unconnected members it is not, so
keep the axial bounds plus the misplacement inside the members (the default bounds, 0.2 L to
0.8 L, with the paper's 0.05 L do).
"""

from __future__ import annotations

import numpy as np
import jax.numpy as jnp

from jifem.forward.recovery import Chain, make_chain
from jifem.frame import Frame, member_axes

__all__ = ["fine_members_along", "member_chain", "subdivide"]


def fine_members_along(fine: Frame, coarse: Frame, m: int, tol: float = 1e-7) -> np.ndarray:
    """Fine members lying on coarse member ``m``'s axis, ordered from its start (numpy).

    Raises:
      ValueError: when they do not cover the coarse member end to end.
    """
    Lc, rc = member_axes(coarse, np)
    nodes_c, nodes_f = np.asarray(coarse.nodes), np.asarray(fine.nodes)
    conn_f = np.asarray(fine.members)
    scale = max(float(np.ptp(nodes_f, axis=0).max()), 1.0)
    p0 = nodes_c[np.asarray(coarse.members)[m, 0]]
    ex = rc[m, 0]

    def along(p):
        rel = p - p0
        proj = rel @ ex
        return proj, np.linalg.norm(rel - np.outer(proj, ex), axis=1)

    a, da = along(nodes_f[conn_f[:, 0]])
    b, db = along(nodes_f[conn_f[:, 1]])
    on = ((da <= tol * scale) & (db <= tol * scale) & (a >= -tol * scale) & (b >= a)
          & (b <= Lc[m] + tol * scale))
    idx = np.flatnonzero(on)
    idx = idx[np.argsort(a[idx])]
    if idx.size == 0 or abs(a[idx[0]]) > tol * scale or abs(b[idx[-1]] - Lc[m]) > tol * scale:
        raise ValueError(f"inverse member {m}: the forward frame has no chain of members along it "
                         "from its first node to its second")
    return idx


def member_chain(fine: Frame, coarse: Frame) -> tuple[Chain, np.ndarray]:
    """The chain through the fine members of every coarse member, and each coarse member's
    start along it (build time).

    Args:
      fine: the forward mesh. coarse: the inverse frame its sites refer to.

    Returns:
      (chain, offsets): :class:`~jifem.forward.recovery.Chain`; (n_coarse,) offsets, mm.

    Raises:
      ValueError: a coarse member without fine members along it, or fine pieces that turn or
        change their local y (checked per coarse member by
        :func:`~jifem.forward.recovery.make_chain`).
    """
    parts, offsets, pos = [], [], 0.0
    for m in range(coarse.n_members):
        idx = fine_members_along(fine, coarse, m)
        make_chain(fine, idx)  # collinear, same local y, end -> start
        parts.append(idx)
        offsets.append(pos)
        pos += float(np.sum(np.asarray(member_axes(fine, np)[0])[idx]))
    members = np.concatenate(parts)
    length = np.asarray(member_axes(fine, np)[0])[members]
    chain = Chain(members=jnp.asarray(members, jnp.int32),
                  offsets=jnp.asarray(np.concatenate([[0.0], np.cumsum(length)])))
    return chain, np.asarray(offsets)


def subdivide(frame: Frame, elements) -> Frame:
    """Every member of ``frame`` cut into equal elements (new nodes appended; build time).

    Args:
      frame: a frame. elements: elements per member, one number or one per member.

    Returns:
      The finer :class:`~jifem.frame.Frame`, members in order (member k's pieces first to last,
      then member k + 1's), same sections, materials, orientations and supports.
    """
    n = np.broadcast_to(np.asarray(elements, int), (frame.n_members,))
    if np.any(n < 1):
        raise ValueError(f"elements per member must be >= 1, got {n.tolist()}")
    nodes = [np.asarray(frame.nodes, float)]
    next_node = frame.n_nodes
    conn, src = [], []
    for k, (a, b) in enumerate(np.asarray(frame.members)):
        pa, pb = nodes[0][a], nodes[0][b]
        inner = [pa + (pb - pa) * j / n[k] for j in range(1, n[k])]
        chain = [int(a)] + list(range(next_node, next_node + len(inner))) + [int(b)]
        next_node += len(inner)
        if inner:
            nodes.append(np.asarray(inner))
        conn += list(zip(chain[:-1], chain[1:]))
        src += [k] * int(n[k])
    src = np.asarray(src)
    sec = type(frame.section)(**{f: np.asarray(getattr(frame.section, f))[src]
                                 for f in frame.section.__dataclass_fields__})
    mat = type(frame.material)(**{f: np.broadcast_to(np.asarray(getattr(frame.material, f)),
                                                     (frame.n_members,))[src]
                                  for f in frame.material.__dataclass_fields__})
    fixed = np.zeros((next_node, 6), bool)
    fixed[:frame.n_nodes] = np.asarray(frame.fixed)
    return Frame(nodes=np.concatenate(nodes), members=np.asarray(conn, np.int64),
                 orientation=np.asarray(frame.orientation)[src], section=sec, material=mat,
                 fixed=fixed)
