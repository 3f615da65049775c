"""Loads, model checks (numpy, build time) and global assembly (jnp, jit-able) of the forward frame.

Global dof: 6 per node, (u, v, w, theta_x, theta_y, theta_z) in global axes (jifem.frame).
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from jifem._typing import Array, ArrayLike
from jifem.forward.element import local_equivalent_loads, member_stiffness
from jifem.frame import Frame, check_topology, member_axes, member_dofs

__all__ = ["Loads", "make_loads", "rigid_body_modes", "check_frame", "scatter_stiffness",
           "assemble_stiffness", "member_equivalent_loads", "assemble_loads"]


class Loads(NamedTuple):
    """Loads on a frame (a pytree; add a leading axis to every field for a batch).

    Attributes:
      nodal: forces (N) and moments (N*mm) at the nodes, global axes, dof order
        (Fx, Fy, Fz, Mx, My, Mz); shape (n_nodes, 6).
      member_uniform: uniform load per unit length on each member, global axes, N/mm;
        shape (n_members, 3).
    """

    nodal: Array
    member_uniform: Array


def make_loads(frame: Frame, nodal: dict | ArrayLike | None = None,
               member_uniform: dict | ArrayLike | None = None) -> Loads:
    """Build :class:`Loads`, filling zeros.

    Args:
      frame: the frame (for the counts).
      nodal: (n_nodes, 6) array, or {node: length-6 (or length-3 forces) sequence}.
      member_uniform: (n_members, 3) array, or {member: (qx, qy, qz)} in global axes, N/mm.

    Raises:
      ValueError: on a wrong shape or an index out of range.
    """
    def fill(spec, shape, what):
        out = np.zeros(shape)
        if spec is None:
            return out
        if isinstance(spec, dict):
            for i, v in spec.items():
                if not 0 <= int(i) < shape[0]:
                    raise ValueError(f"{what} load at index {i}: no such {what}")
                v = np.asarray(v, float)
                if v.shape[0] > shape[1]:
                    raise ValueError(f"{what} load at {i} has {v.shape[0]} entries, "
                                     f"at most {shape[1]}")
                out[int(i), :v.shape[0]] += v
            return out
        arr = np.asarray(spec, float)
        if arr.shape != shape:
            raise ValueError(f"{what} loads must have shape {shape}, got {arr.shape}")
        return arr

    return Loads(nodal=fill(nodal, (frame.n_nodes, 6), "node"),
                 member_uniform=fill(member_uniform, (frame.n_members, 3), "member"))


def _components(n_nodes: int, members: np.ndarray) -> list[np.ndarray]:
    parent = list(range(n_nodes))

    def find(i):
        while parent[i] != i:
            parent[i] = parent[parent[i]]
            i = parent[i]
        return i

    for a, b in members:
        ra, rb = find(int(a)), find(int(b))
        if ra != rb:
            parent[ra] = rb
    roots = np.array([find(i) for i in range(n_nodes)])
    return [np.flatnonzero(roots == r) for r in np.unique(roots)]


def rigid_body_modes(nodes: ArrayLike) -> np.ndarray:
    """The six rigid-body modes of a set of rigidly connected nodes (numpy).

    Translational rows are divided by the size of the node set, so all entries are O(1).

    Args:
      nodes: (n, 3) coordinates, mm.

    Returns:
      (n, 6, 6): mode k (last axis) at node i, dof j: translations e_k, then rotations about e_k
      through the centroid.
    """
    p = np.asarray(nodes, float)
    c = p.mean(axis=0)
    size = max(float(np.ptp(p, axis=0).max()), 1.0)
    modes = np.zeros((p.shape[0], 6, 6))
    eye = np.eye(3)
    for k in range(3):
        modes[:, :3, k] = eye[k]
        modes[:, :3, 3 + k] = np.cross(eye[k], p - c) / size
        modes[:, 3:, 3 + k] = eye[k]
    return modes


def check_frame(frame: Frame) -> None:
    """Check a frame for the forward solve, in numpy, before any solve.

    Every member carries all six stiffnesses and the joints are rigid, so the null space of the
    free stiffness of a connected group of members is exactly the set of its rigid-body motions
    that the supports allow. The frame is a mechanism iff for some connected component the
    supported dof do not restrain all six rigid-body modes (rank of a 6-column matrix).

    Raises:
      ValueError: on a node that no member touches, a zero-length member, an orientation vector
        parallel to its member, a non-positive or non-finite section or material property, or a
        mechanism (a connected part of the frame with too few supports).
    """
    nodes = np.asarray(frame.nodes, float)
    members = np.asarray(frame.members, np.int64)
    n_nodes = nodes.shape[0]
    check_topology(nodes, members, frame.orientation)
    for obj, names in ((frame.section, ("A", "Iy", "Iz", "J", "k2y", "k2z", "R", "t")),
                       (frame.material, ("E", "G"))):
        for name in names:
            v = np.broadcast_to(np.asarray(getattr(obj, name), float), (members.shape[0],))
            badp = np.flatnonzero(~(np.isfinite(v) & (v > 0)))
            if badp.size:
                raise ValueError(f"{name} must be positive and finite; member(s) {badp.tolist()} "
                                 f"have {v[badp].tolist()}")
    fixed = np.asarray(frame.fixed, bool)
    for comp in _components(n_nodes, members):
        modes = rigid_body_modes(nodes[comp])  # (n_comp, 6, 6)
        held = modes[fixed[comp]]  # (n_held, 6)
        rank = 0
        if held.size:
            sv = np.linalg.svd(held, compute_uv=False)
            rank = int(np.sum(sv > 1e-9 * sv.max()))
        if rank < 6:
            shown = comp[:8].tolist() + (["..."] if comp.size > 8 else [])
            raise ValueError(f"the frame is a mechanism: the part with nodes {shown} has "
                             f"{6 - rank} rigid-body mode(s) that the supports do not restrain "
                             "(too few supports)")


def scatter_stiffness(frame: Frame, k_global: ArrayLike) -> Array:
    """Global stiffness (n_dof, n_dof) by scatter-add of member stiffnesses (n_members, 12, 12),
    global axes, no supports applied (jnp, works on traced members)."""
    k_global = jnp.asarray(k_global)
    dofs = member_dofs(frame, jnp)  # (n_members, 12)
    n_dof = 6 * jnp.shape(frame.nodes)[0]
    K = jnp.zeros((n_dof, n_dof), k_global.dtype)
    return K.at[dofs[:, :, None], dofs[:, None, :]].add(k_global)


@jax.jit
def assemble_stiffness(frame: Frame) -> Array:
    """Global stiffness by scatter-add of the member stiffnesses (no supports applied).

    Args:
      frame: the frame.

    Returns:
      (n_dof, n_dof) symmetric, singular (rigid-body modes) until supports are applied.
    """
    _, k_global, _ = member_stiffness(frame)  # (n_members, 12, 12)
    return scatter_stiffness(frame, k_global)


def member_equivalent_loads(frame: Frame, member_uniform: ArrayLike) -> tuple[Array, Array]:
    """Equivalent nodal loads of the uniform member loads, local and global.

    Args:
      frame: the frame.
      member_uniform: (n_members, 3) loads per length in global axes, N/mm.

    Returns:
      (q_local (n_members, 3) N/mm, f_eq_local (n_members, 12), f_eq_global (n_members, 12)).
    """
    length, rot = member_axes(frame)
    q_local = jnp.einsum("mij,mj->mi", rot, jnp.asarray(member_uniform))  # (n_members, 3)
    f_loc = local_equivalent_loads(length, q_local)  # (n_members, 12)
    # global = rot^T local, per 3-vector block
    f_glob = jnp.einsum("mij,mni->mnj", rot, f_loc.reshape(-1, 4, 3)).reshape(-1, 12)
    return q_local, f_loc, f_glob


@jax.jit
def assemble_loads(frame: Frame, loads: Loads) -> Array:
    """Global load vector: nodal loads plus the equivalent loads of the member loads.

    Args:
      frame: the frame.
      loads: :class:`Loads` (unbatched).

    Returns:
      (n_dof,) N and N*mm.
    """
    _, _, f_glob = member_equivalent_loads(frame, loads.member_uniform)
    f = jnp.asarray(loads.nodal).reshape(-1)
    return f.at[member_dofs(frame, jnp)].add(f_glob)
