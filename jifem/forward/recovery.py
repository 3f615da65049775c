"""Exact fields along members and grating strains from a forward solution.

Along a member the section forces follow from its start-end forces and its uniform load by
equilibrium of the part [0, x] (local axes, forces on the +x face):

    N = -F1x - qx x,  Qy = -F1y - qy x,  Qz = -F1z - qz x,  Mx = -M1x,
    My = -M1y - F1z x - qz x^2/2,  Mz = M1z - F1y x - qy x^2/2,

where (F1, M1) act on the member at its start node and My, Mz are the docs/reference.md section 1 resultants
(My = int sigma z dA = EIy e2, Mz = int sigma y dA = EIz e3), so that My' = Qz and Mz' = Qy.
The section strains are e = (N/EA, My/EIy, Mz/EIz, Qz/(k2z GA), Qy/(k2y GA), Mx/GJ), and the
displacements integrate e1 = u', e2 = theta_y', e3 = -theta_z', e4 = w' + theta_y,
e5 = v' - theta_z, e6 = theta_x' from the start node: exact (polynomials up to x^4) for nodal and
uniform member loads.

Two grating models (docs/reference.md sections 2 and 7): "kinematic", the strain row of the section strains,
and "flow", thin-wall shear flow from the section forces. Their axial parts agree; the shear
parts differ by the factor 2 k2 (k2 G A against G pi R_mean t with A = 2 pi R_mean t).

A site exactly at a node shared by two collinear members sees two values where a concentrated
load acts there; ``side`` picks "left" (the member ending there), "right" (the one starting
there) or their "mean" (default: a grating has a length).
"""

from __future__ import annotations

import functools
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from jifem._typing import Array, ArrayLike
from jifem.forward.solve import ForwardModel, ForwardSolution
from jifem.frame import Frame, member_axes
from jifem.sensors import Sites, make_sites, strain_row

__all__ = ["SHEAR_MODELS", "SIDES", "MemberState", "member_state", "site_strains", "Chain",
           "make_chain", "chain_locate", "chain_sites", "site_strains_on_chain", "chain_state",
           "locate_sites"]

SHEAR_MODELS = ("flow", "kinematic")
SIDES = ("mean", "left", "right")
_NODE_TOL = 1e-9  # relative to the member length: a site this close to a node is at the node


class MemberState(NamedTuple):
    """Exact Timoshenko fields at points of members.

    Attributes:
      displacement: (..., 3) (u, v, w) in the member's local axes, mm.
      rotation: (..., 3) (theta_x, theta_y, theta_z) local, rad.
      forces: (..., 6) (N, Qy, Qz, Mx, My, Mz), N and N*mm (docs/reference.md section 1 signs).
      strains: (..., 6) section strains e1..e6 (e2, e3, e6 in 1/mm).
      displacement_global: (..., 3) displacement in global axes, mm.
      rotation_global: (..., 3) rotation in global axes, rad.
    """

    displacement: Array
    rotation: Array
    forces: Array
    strains: Array
    displacement_global: Array
    rotation_global: Array


def _prop(value, m, n_members):
    return jnp.broadcast_to(jnp.asarray(value), (n_members,))[m]


def _state_one(model: ForwardModel, sol: ForwardSolution, m, x) -> MemberState:
    """Fields of member m (traced int) at local x (traced, mm): one (24, 5) @ (5,) product."""
    del model
    powers = jnp.stack([jnp.ones_like(x), x, x * x, x * x * x, (x * x) * (x * x)])
    f = sol.field_coeffs[m] @ powers  # (24,)
    return MemberState(f[0:3], f[3:6], f[6:12], f[12:18], f[18:21], f[21:24])


def _vectorize(fn, *args):
    """Broadcast array arguments, vmap ``fn`` over the flattened points, restore the shape."""
    args = jnp.broadcast_arrays(*[jnp.asarray(a) for a in args])
    shape = args[0].shape
    out = jax.vmap(fn)(*[a.reshape(-1) for a in args])
    return jax.tree_util.tree_map(lambda o: o.reshape(shape + o.shape[1:]), out)


@jax.jit
def member_state(model: ForwardModel, solution: ForwardSolution, member: ArrayLike,
                 x: ArrayLike) -> MemberState:
    """Displacements, rotations, section forces and strains at points of members (jit/vmap-able).

    Args:
      model: :class:`~jifem.forward.solve.ForwardModel`.
      solution: :class:`~jifem.forward.solve.ForwardSolution` of one load case.
      member: member indices, int; shape (...,), broadcast with x.
      x: local positions from the member's start node, mm, in [0, L]; shape (...,).

    Returns:
      :class:`MemberState` with leading shape (...,). At x = 0 or L this is the member's own side
      of the node (no averaging).
    """
    member = jnp.asarray(member, jnp.int32)
    x = jnp.asarray(x, jnp.result_type(float))
    return _vectorize(lambda m, s: _state_one(model, solution, m, s), member, x)


def _surface(model, state: MemberState, m, theta, beta, shear_model):
    frame = model.frame
    n = jnp.shape(frame.members)[0]
    sec, mat = frame.section, frame.material
    R, nu = _prop(sec.R, m, n), _prop(mat.nu, m, n)
    if shear_model == "kinematic":
        return strain_row(theta, beta, R, nu) @ state.strains
    e, F = state.strains, state.forces
    c, s = jnp.cos(beta), jnp.sin(beta)
    ct, st = jnp.cos(theta), jnp.sin(theta)
    G, t, J = _prop(mat.G, m, n), _prop(sec.t, m, n), _prop(sec.J, m, n)
    r_mean = R - 0.5 * t
    axial = (c * c - nu * s * s) * (e[0] + R * st * e[1] + R * ct * e[2])
    gamma = (F[2] * ct - F[1] * st) / (G * jnp.pi * r_mean * t) + F[3] * R / (G * J)
    return axial + c * s * gamma


def _check_options(shear_model, side):
    if shear_model not in SHEAR_MODELS:
        raise ValueError(f"unknown shear model {shear_model!r}; choose from {SHEAR_MODELS}")
    if side not in SIDES:
        raise ValueError(f"unknown side {side!r}; choose from {SIDES}")


def _site_one(model, sol, m, x, theta, beta, shear_model, side):
    L = model.length[m]
    prev, nxt = model.prev_member[m], model.next_member[m]
    at_start = (x <= _NODE_TOL * L) & (prev >= 0)
    at_end = (x >= L * (1.0 - _NODE_TOL)) & (nxt >= 0)
    m_l = jnp.where(at_start, prev, m)
    x_l = jnp.where(at_start, model.length[prev], x)
    m_r = jnp.where(at_end, nxt, m)
    x_r = jnp.where(at_end, 0.0, x)
    left = _surface(model, _state_one(model, sol, m_l, x_l), m_l, theta, beta, shear_model)
    if side == "left":
        return left
    right = _surface(model, _state_one(model, sol, m_r, x_r), m_r, theta, beta, shear_model)
    return right if side == "right" else 0.5 * (left + right)


@functools.partial(jax.jit, static_argnames=("shear_model", "side"))
def site_strains(model: ForwardModel, solution: ForwardSolution, sites: Sites,
                 shear_model: str = "flow", side: str = "mean") -> Array:
    """Grating strains at sites (jit-able with static ``shear_model``/``side``; vmap over sites,
    draws or load cases).

    Args:
      model: :class:`~jifem.forward.solve.ForwardModel`.
      solution: one load case's :class:`~jifem.forward.solve.ForwardSolution`.
      sites: :class:`~jifem.sensors.Sites` on the members of ``model.frame`` (x local, mm; theta,
        beta rad); fields of any common shape (...,), traced allowed.
      shear_model: "flow" (thin-wall shear flow from the section forces, docs/reference.md section 7) or
        "kinematic" (``strain_row @ e``, docs/reference.md section 2).
      side: at a node between two collinear members: "mean" of both sides, "left" (the member
        ending there) or "right" (the member starting there).

    Returns:
      Strains, mm/mm; shape (...,).

    Raises:
      ValueError: on an unknown ``shear_model`` or ``side`` (at trace time).
    """
    _check_options(shear_model, side)

    def fn(m, x, th, be):
        return _site_one(model, solution, m, x, th, be, shear_model, side)

    return _vectorize(fn, jnp.asarray(sites.member, jnp.int32),
                      jnp.asarray(sites.x, jnp.result_type(float)), sites.theta, sites.beta)


class Chain(NamedTuple):
    """A straight chain of consecutive, collinear members (e.g. a finely meshed beam).

    Attributes:
      members: (n,) int member indices, in order along the chain.
      offsets: (n + 1,) beam-level position of each member's start (and the chain's end), mm.
    """

    members: Array
    offsets: Array


def make_chain(frame: Frame, members: ArrayLike | None = None, tol: float = 1e-9) -> Chain:
    """Build and check a :class:`Chain` (numpy, build time).

    Args:
      frame: the frame.
      members: member indices in order; default all members in index order.
      tol: relative tolerance of the collinearity checks.

    Raises:
      ValueError: if consecutive members do not share a node (end -> start), or turn, or change
        their local y.
    """
    members = np.arange(frame.n_members) if members is None else np.asarray(members, np.int64)
    conn = np.asarray(frame.members)
    length, rot = member_axes(frame, np)
    for a, b in zip(members[:-1], members[1:]):
        if conn[a, 1] != conn[b, 0]:
            raise ValueError(f"chain: member {b} does not start at the end node of member {a}")
        if rot[a, 0] @ rot[b, 0] < 1 - tol or rot[a, 1] @ rot[b, 1] < 1 - tol:
            raise ValueError(f"chain: members {a} and {b} are not collinear with the same local y")
    offsets = np.concatenate([[0.0], np.cumsum(length[members])])
    return Chain(members=jnp.asarray(members, jnp.int32), offsets=jnp.asarray(offsets))


def chain_locate(chain: Chain, s: ArrayLike) -> tuple[Array, Array]:
    """Member and local x of beam-level positions along a chain (jit/vmap-able).

    At a node between two members the later member is chosen (x = 0); the chain's end maps to
    the last member at x = L. Positions outside [0, total length] are extrapolated on the end
    members.

    Args:
      chain: :class:`Chain`.
      s: beam-level positions, mm; shape (...,).

    Returns:
      (member, x): int (...,) and mm (...,).
    """
    s = jnp.asarray(s, jnp.result_type(float))
    n = chain.members.shape[0]
    k = jnp.clip(jnp.searchsorted(chain.offsets, s, side="right") - 1, 0, n - 1)
    return chain.members[k], s - chain.offsets[k]


def chain_sites(chain: Chain, s: ArrayLike, theta: ArrayLike, beta: ArrayLike) -> Sites:
    """Sites at beam-level positions ``s`` (mm) along a chain, with ``theta``, ``beta`` (rad)
    (jit/vmap-able); shapes (...,)."""
    member, x = chain_locate(chain, s)
    theta, beta = jnp.broadcast_arrays(jnp.asarray(theta, x.dtype), jnp.asarray(beta, x.dtype))
    return Sites(x=x, theta=theta, beta=beta, member=member)


def site_strains_on_chain(model: ForwardModel, solution: ForwardSolution, chain: Chain,
                          s: ArrayLike, theta: ArrayLike, beta: ArrayLike,
                          shear_model: str = "flow", side: str = "mean") -> Array:
    """Grating strains at beam-level positions along a chain (jit/vmap-able; the Monte-Carlo path).

    Args:
      model, solution: the forward model and one load case's solution.
      chain: :class:`Chain` of the beam (e.g. ``make_chain(paper_cantilever())``).
      s: beam-level positions, mm; theta, beta: rad; common shape (...,).
      shear_model, side: as in :func:`site_strains`.

    Returns:
      Strains, mm/mm; shape (...,).
    """
    return site_strains(model, solution, chain_sites(chain, s, theta, beta), shear_model, side)


def chain_state(model: ForwardModel, solution: ForwardSolution, chain: Chain,
                s: ArrayLike) -> MemberState:
    """:class:`MemberState` at beam-level positions along a chain (shape (...,))."""
    member, x = chain_locate(chain, s)
    return member_state(model, solution, member, x)


def locate_sites(fine_frame: Frame, coarse_frame: Frame, sites: Sites, tol: float = 1e-7) -> Sites:
    """Map sites on members of a coarse frame to (member, local x) of a fine frame (numpy).

    The point of the coarse member's axis at the site's x is found on the fine frame's member
    axes. theta and beta are kept, so the fine member must run the same way with the same local y
    and radius. At a node shared by two fine members the later one (x = 0) is chosen; use
    ``side="mean"`` in :func:`site_strains` for the jump there.

    Args:
      fine_frame: the forward mesh.
      coarse_frame: the frame the sites refer to (e.g. the inverse model).
      sites: :class:`~jifem.sensors.Sites` on ``coarse_frame`` (concrete arrays), shape (n_sites,).
      tol: relative tolerance (to the fine frame's size) of the point and direction checks.

    Returns:
      :class:`~jifem.sensors.Sites` on ``fine_frame``.

    Raises:
      ValueError: if a site's point lies on no fine member, or the fine member is not collinear,
        runs the other way, has another local y or another radius.
    """
    Lc, rc = member_axes(coarse_frame, np)
    Lf, rf = member_axes(fine_frame, np)
    nodes_c, nodes_f = np.asarray(coarse_frame.nodes), np.asarray(fine_frame.nodes)
    start_f = nodes_f[np.asarray(fine_frame.members)[:, 0]]
    Rc = np.broadcast_to(np.asarray(coarse_frame.section.R, float), Lc.shape)
    Rf = np.broadcast_to(np.asarray(fine_frame.section.R, float), Lf.shape)
    scale = max(float(np.ptp(nodes_f, axis=0).max()), 1.0)
    mc = np.atleast_1d(np.asarray(sites.member, np.int64))
    xc = np.atleast_1d(np.asarray(sites.x, float))
    out_m, out_x = np.zeros(mc.shape, np.int64), np.zeros(xc.shape)
    for i, (m, x) in enumerate(zip(mc, xc)):
        p = nodes_c[np.asarray(coarse_frame.members)[m, 0]] + x * rc[m, 0]
        rel = p - start_f  # (n_fine, 3)
        proj = np.einsum("mi,mi->m", rel, rf[:, 0])
        dist = np.linalg.norm(rel - proj[:, None] * rf[:, 0], axis=1)
        parallel = np.abs(rf[:, 0] @ rc[m, 0]) > 1 - tol
        on = (dist <= tol * scale) & (proj >= -tol * scale) & (proj <= Lf + tol * scale)
        cand = np.flatnonzero(on & parallel)
        if cand.size == 0:
            if np.any(on):
                raise ValueError(f"site {i}: the fine member(s) {np.flatnonzero(on).tolist()} at "
                                 "its point are not collinear with its coarse member")
            raise ValueError(f"site {i} (member {m}, x = {x} mm) lies on no member of the "
                             "fine frame")
        k = cand[np.argmin(proj[cand])]
        if rf[k, 0] @ rc[m, 0] < 0:
            raise ValueError(f"site {i}: fine member {k} runs opposite to coarse member {m}")
        if rf[k, 1] @ rc[m, 1] < 1 - tol:
            raise ValueError(f"site {i}: fine member {k} has another local y than coarse member {m}"
                             " (theta would change)")
        if abs(Rf[k] - Rc[m]) > tol * Rc[m]:
            raise ValueError(f"site {i}: fine member {k} has radius {Rf[k]} mm, coarse {Rc[m]} mm")
        out_m[i], out_x[i] = k, float(np.clip(proj[k], 0.0, Lf[k]))
    return make_sites(out_x, np.atleast_1d(np.asarray(sites.theta)),
                      np.atleast_1d(np.asarray(sites.beta)), out_m)
