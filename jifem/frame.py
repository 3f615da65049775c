"""Frame: straight circular members between nodes in 3D, with supports.

The one frame type shared by the forward solver (``jifem.forward``) and the inverse assembly
(``jifem.inverse``). Topology is checked once, in numpy, when the frame is built; afterwards the
frame is a pytree of arrays, so solvers can jit and differentiate through geometry and properties.

Degrees of freedom: 6 per node, ordered (u, v, w, theta_x, theta_y, theta_z) in global axes;
node i owns dof 6 i .. 6 i + 5.
"""

from __future__ import annotations

import dataclasses
from typing import Sequence

import jax
import jax.numpy as jnp
import numpy as np

from jifem._typing import Array, ArrayLike
from jifem.materials import Material
from jifem.sections import CrossSection
from jifem.names import DOF_NAMES

__all__ = ["DOF_NAMES", "Frame", "SUPPORTS", "default_orientation", "check_topology",
           "make_frame", "line_frame", "span_boundaries", "member_axes", "member_properties",
           "transformation", "member_dofs", "free_dofs"]



@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class Frame:
    """A 3D frame of straight members.

    Attributes:
      nodes: node coordinates, mm; shape (n_nodes, 3).
      members: start and end node of each member, int; shape (n_members, 2).
      orientation: a vector per member in the local x-y plane that fixes local y, global axes;
        shape (n_members, 3).
      section: :class:`CrossSection` whose fields have shape (n_members,).
      material: :class:`Material` whose fields have shape (n_members,).
      fixed: supported (prescribed zero) dof, bool; shape (n_nodes, 6).
    """

    nodes: Array
    members: Array
    orientation: Array
    section: CrossSection
    material: Material
    fixed: Array

    @property
    def n_nodes(self) -> int:
        return int(np.shape(self.nodes)[0])

    @property
    def n_members(self) -> int:
        return int(np.shape(self.members)[0])

    @property
    def n_dof(self) -> int:
        return 6 * self.n_nodes


#: Support presets: which of (u, v, w, theta_x, theta_y, theta_z) are held.
SUPPORTS = {
    "clamped": (True,) * 6,
    "pinned": (True, True, True, False, False, False),
    "free": (False,) * 6,
}


def _stack(items, cls):
    fields = [f.name for f in dataclasses.fields(cls)]
    return cls(**{f: np.asarray([float(getattr(it, f)) for it in items]) for f in fields})


def default_orientation(axis: ArrayLike) -> np.ndarray:
    """Default orientation vector for a member along unit ``axis``: global Y, or global Z for a
    member (nearly) parallel to Y. A member along global X then has local y = Y, local z = Z."""
    axis = np.asarray(axis, float)
    return np.array([0.0, 0.0, 1.0]) if abs(axis[1]) > 0.99 else np.array([0.0, 1.0, 0.0])


def check_topology(nodes: ArrayLike, members: ArrayLike, orientation: ArrayLike) -> None:
    """Build-time checks shared by :func:`make_frame` and the solvers (numpy): ``nodes``
    (n_nodes, 3) coordinates in mm, ``members`` (n_members, 2) node indices, ``orientation``
    (n_members, 3) vectors (unit-free).

    Raises:
      ValueError: on a node that no member touches, a zero-length member, or an orientation vector
        parallel to its member (or zero).
    """
    nodes = np.asarray(nodes, float)
    members = np.asarray(members, np.int64)
    unused = sorted(set(range(nodes.shape[0])) - set(members.ravel().tolist()))
    if unused:
        raise ValueError(f"node(s) {unused} belong to no member")
    d = nodes[members[:, 1]] - nodes[members[:, 0]]
    lengths = np.linalg.norm(d, axis=1)
    scale = max(float(np.ptp(nodes, axis=0).max()), 1.0)
    short = np.flatnonzero(lengths <= 1e-9 * scale)
    if short.size:
        raise ValueError(f"member(s) {short.tolist()} have zero length")
    o = np.broadcast_to(np.asarray(orientation, float), d.shape)
    cross = np.linalg.norm(np.cross(d / lengths[:, None], o), axis=1)
    bad = np.flatnonzero(cross <= 1e-6 * np.linalg.norm(o, axis=1))
    if bad.size:
        raise ValueError(f"orientation vector of member(s) {bad.tolist()} is parallel to the member "
                         "(or zero): it cannot fix local y")


def make_frame(nodes: ArrayLike, members: ArrayLike,
               section: CrossSection | Sequence[CrossSection],
               material: Material | Sequence[Material],
               orientation: ArrayLike | None = None,
               supports: dict | None = None) -> Frame:
    """Build and check a :class:`Frame`.

    Args:
      nodes: (n_nodes, 3) coordinates, mm.
      members: (n_members, 2) start and end node indices.
      section: one section for all members, or one per member.
      material: one material for all members, or one per member.
      orientation: (3,) or (n_members, 3) vectors fixing local y; default per member
        :func:`default_orientation`.
      supports: {node: preset name in SUPPORTS, or a length-6 sequence of bools}.

    Raises:
      ValueError: on a node that no member touches, a member index out of range, a zero-length
        member, an orientation vector parallel to its member, or mismatched per-member lists.
    """
    nodes = np.asarray(nodes, float)
    members = np.asarray(members, np.int64)
    if nodes.ndim != 2 or nodes.shape[1] != 3 or nodes.shape[0] < 2:
        raise ValueError(f"nodes must be (n_nodes >= 2, 3), got {nodes.shape}")
    if members.ndim != 2 or members.shape[1] != 2 or members.shape[0] < 1:
        raise ValueError(f"members must be (n_members >= 1, 2), got {members.shape}")
    n_nodes, n_members = nodes.shape[0], members.shape[0]
    if members.min() < 0 or members.max() >= n_nodes:
        raise ValueError(f"member node indices must lie in [0, {n_nodes - 1}]")
    if orientation is None:
        d = nodes[members[:, 1]] - nodes[members[:, 0]]
        ex = d / np.maximum(np.linalg.norm(d, axis=1), 1e-300)[:, None]
        orient = np.stack([default_orientation(e) for e in ex])
    else:
        orient = np.broadcast_to(np.asarray(orientation, float), (n_members, 3)).copy()
    check_topology(nodes, members, orient)
    sections = [section] * n_members if isinstance(section, CrossSection) else list(section)
    materials = [material] * n_members if isinstance(material, Material) else list(material)
    if len(sections) != n_members or len(materials) != n_members:
        raise ValueError(f"need one section and one material per member ({n_members}), got "
                         f"{len(sections)} and {len(materials)}")
    fixed = np.zeros((n_nodes, 6), bool)
    for node, spec in (supports or {}).items():
        if not 0 <= int(node) < n_nodes:
            raise ValueError(f"support at node {node}: no such node")
        if isinstance(spec, str):
            if spec not in SUPPORTS:
                raise ValueError(f"unknown support {spec!r}; choose from {sorted(SUPPORTS)}")
            spec = SUPPORTS[spec]
        spec = np.asarray(spec, bool)
        if spec.shape != (6,):
            raise ValueError(f"support at node {node} must name 6 dof, got shape {spec.shape}")
        fixed[int(node)] = spec
    return Frame(nodes=nodes, members=members, orientation=orient,
                 section=_stack(sections, CrossSection), material=_stack(materials, Material),
                 fixed=fixed)


def line_frame(x: ArrayLike, section: CrossSection | Sequence[CrossSection],
               material: Material | Sequence[Material], supports: dict | None = None) -> Frame:
    """A straight chain of members along global X through the nodes at ``x`` (mm), member i from
    node i to node i + 1 (local y = Y, local z = Z); ``supports`` as in :func:`make_frame`."""
    x = np.asarray(x, float)
    nodes = np.stack([x, np.zeros_like(x), np.zeros_like(x)], axis=1)
    members = np.stack([np.arange(x.size - 1), np.arange(1, x.size)], axis=1)
    return make_frame(nodes, members, section, material, supports=supports)


def span_boundaries(span: float, n_sections: int, section_length: float | None = None) -> np.ndarray:
    """Boundaries (n_sections + 1,) of ``n_sections`` sections along a span, mm: span k /
    n_sections, or multiples of ``section_length`` with the last section taking the rest.

    Raises:
      ValueError: on span <= 0, n_sections < 1, or sections that do not fit the span.
    """
    if n_sections < 1 or span <= 0:
        raise ValueError(f"need span > 0 and n_sections >= 1, got {span}, {n_sections}")
    if section_length is None:
        return np.linspace(0.0, span, n_sections + 1)
    b = np.arange(n_sections + 1) * float(section_length)
    if b[-2] >= span:
        raise ValueError(f"{n_sections} sections of {section_length} mm do not fit a "
                         f"{span} mm span")
    b[-1] = span
    return b


def member_axes(frame: Frame, xp=jnp) -> tuple[Array, Array]:
    """Length and local axes of every member.

    Args:
      frame: the frame.
      xp: array namespace: ``jax.numpy`` (default; traceable) or ``numpy`` for build-time checks
        without JAX dispatch.

    Returns:
      (length, rot): length (n_members,) mm; rot (n_members, 3, 3) whose rows are the local
      x, y, z unit vectors in global axes, so ``rot @ v_global = v_local``.
    """
    nodes = xp.asarray(frame.nodes)
    members = xp.asarray(frame.members)
    d = nodes[members[:, 1]] - nodes[members[:, 0]]  # (n_members, 3)
    length = xp.linalg.norm(d, axis=-1)
    ex = d / length[:, None]
    o = xp.broadcast_to(xp.asarray(frame.orientation), ex.shape)
    ey = o - xp.sum(o * ex, axis=-1, keepdims=True) * ex
    ey = ey / xp.linalg.norm(ey, axis=-1, keepdims=True)
    ez = xp.cross(ex, ey)
    return length, xp.stack([ex, ey, ez], axis=1)


def member_properties(frame: Frame, m: int) -> tuple[CrossSection, Material]:
    """(section, material) of member ``m``, scalar fields (jnp; works on a traced frame)."""
    take = lambda a: jnp.asarray(a)[m]  # noqa: E731
    return (jax.tree_util.tree_map(take, frame.section),
            jax.tree_util.tree_map(take, frame.material))


def transformation(rot: ArrayLike) -> Array:
    """Block-diagonal rotation T of a member's 12 dof, ``u_local = T @ u_global``.

    Args:
      rot: (..., 3, 3) rows = local x, y, z unit vectors in global axes (:func:`member_axes`).

    Returns:
      (..., 12, 12).
    """
    rot = jnp.asarray(rot)
    zero = jnp.zeros_like(rot)
    rows = [[rot if i == j else zero for j in range(4)] for i in range(4)]
    return jnp.concatenate([jnp.concatenate(r, axis=-1) for r in rows], axis=-2)


def member_dofs(frame: Frame, xp=np) -> np.ndarray:
    """Global dof indices of each member's 12 end dof (start node's 6, then end node's 6).

    Args:
      frame: the frame.
      xp: array namespace: ``numpy`` (default; build-time index arrays) or ``jax.numpy``
        (works on traced members, e.g. inside a jitted assembly).

    Returns:
      int array (n_members, 12).
    """
    m = xp.asarray(frame.members)
    return (6 * m[:, :, None] + xp.arange(6)).reshape(-1, 12)


def free_dofs(frame: Frame) -> np.ndarray:
    """Indices of the unsupported global dof (build time, numpy)."""
    return np.flatnonzero(~np.asarray(frame.fixed).ravel())
