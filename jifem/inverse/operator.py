"""The fixed strain-to-shape operator G: grating strains -> nodal dof and point displacements.

k^e does not depend on the data, so the whole chain gratings -> section-strain fit (per member)
-> station strains -> element least squares -> assembly -> solve is one matrix, built once per
frame and layout; real-time monitoring is ``G @ eps``. Build-time work (which gratings sit on which
member, dof numbering, the sequential order) is a numpy :class:`InversePlan`; :func:`inverse_operator` is
then a pure jnp function of the frame numerics and the site coordinates (x, theta, beta), so it can
be jitted, vmapped and differentiated (the placement search's robust criterion does so).
"""

from __future__ import annotations

import functools
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from jifem._typing import Array, ArrayLike
from jifem.frame import Frame, member_axes
from jifem.inverse.assembly import (element_system, frame_numbering, member_loads,
                                    point_operator, solve_global)
from jifem.inverse.elements import (BUILD_COMPILER_OPTIONS, DEFAULT_STATIONS, check_element,
                                    check_stations, default_stations)
from jifem.inverse.sequential import sequential_blocks, sequential_order, solve_sequential
from jifem.materials import Material
from jifem.section_fits import (basis, check_form, cond_limit, fit_operator, sensor_matrix,
                                shear_ratios)
from jifem.sections import CrossSection
from jifem.sensors import Sites, strain_row

#: How the nodal dof are solved.
SOLVES = ("global", "sequential")
#: Section-strain sources per member: the two grating fits, or six (or more) gratings per station.
SOURCES = ("end", "distributed", "stations")
#: Element used by default for each source.
DEFAULT_ELEMENT = {"end": "end", "distributed": "distributed"}


class InversePlan(NamedTuple):
    """Build-time (numpy) description of an inverse model; see :func:`make_plan`.

    Attributes:
      forms: per member section-strain source, ``"end"``, ``"distributed"`` or ``"stations"``.
      elements: per member inverse element, ``"end"`` or ``"distributed"``.
      site_groups: per member, int array of the indices of its gratings.
      station_groups: per member, for ``"stations"`` a tuple of grating-index arrays (one per
        station); otherwise ().
      stations: (n_members, n_stations) default station positions, fractions of L.
      station_mask: (n_members, n_stations) bool, False on padding.
      n_sites: number of gratings.
      dofs, free, n_dof: dof numbering (:func:`jifem.inverse.assembly.frame_numbering`).
      solve: ``"global"`` or ``"sequential"``; blocks: sequential steps or None.
      point_member: (n_points,) int; point_x: (n_points,) mm from the member's start node.
    """

    forms: tuple
    elements: tuple
    site_groups: tuple
    station_groups: tuple
    stations: np.ndarray
    station_mask: np.ndarray
    n_sites: int
    dofs: np.ndarray
    free: np.ndarray
    n_dof: int
    solve: str
    blocks: tuple | None
    point_member: np.ndarray
    point_x: np.ndarray

    # A plan is a static (hashable) argument of the jitted operator: equal contents, equal plan,
    # so identical models share one compilation.
    def _key(self):
        return _freeze(tuple(self))

    def __hash__(self):
        return hash(self._key())

    def __eq__(self, other):
        return isinstance(other, InversePlan) and self._key() == other._key()

    def __ne__(self, other):
        return not self == other


def _freeze(obj):
    if isinstance(obj, np.ndarray):
        return ("nd", obj.shape, obj.dtype.str, obj.tobytes())
    if isinstance(obj, (tuple, list)):
        return tuple(_freeze(o) for o in obj)
    return obj


def _per_member(value, n_members, name):
    if isinstance(value, str):
        return (value,) * n_members
    if isinstance(value, dict):
        missing = [m for m in range(n_members) if m not in value]
        if missing:
            raise ValueError(f"{name}: no entry for member(s) {missing}")
        return tuple(value[m] for m in range(n_members))
    value = tuple(value)
    if len(value) != n_members:
        raise ValueError(f"{name}: need one per member ({n_members}), got {len(value)}")
    return value


def make_plan(frame: Frame, sites: Sites, forms, *, elements=None,
              n_stations: int = DEFAULT_STATIONS, points=None, solve: str = "global",
              station_tol: float = 1e-6) -> InversePlan:
    """Check the inverse model once and fix its topology (build time, numpy).

    Args:
      frame: inverse frame, one inverse element per member; ``frame.fixed`` gives the supports.
      sites: gratings (concrete ``member``; for ``"stations"`` members also concrete ``x``).
      forms: section-strain source, one name for all members, a sequence per member or a dict
        {member: name}: ``"end"`` (6-parameter fit), ``"distributed"`` (8-parameter fit) or
        ``"stations"`` (gratings grouped by x, at least six per station).
      elements: inverse element per member (default: the form's; ``"stations"`` members get
        ``"distributed"`` with >= 3 stations, else ``"end"``).
      n_stations: stations per element for fitted members (midpoints of n equal cells).
      points: optional output points, a sequence of (member, x_mm).
      solve: ``"global"`` (all members at once) or ``"sequential"`` (the paper's, member by member).
      station_tol: gratings closer than this (mm) share a station.

    Raises:
      ValueError: unknown names, a member without (enough) gratings, too few stations, points
        outside their member, or (sequential) members not connected to a support.
    """
    if solve not in SOLVES:
        raise ValueError(f"unknown solve {solve!r}; choose from {SOLVES}")
    n_members = frame.n_members
    forms = _per_member(forms, n_members, "forms")
    for f in forms:
        if f not in SOURCES:
            raise ValueError(f"unknown section-strain source {f!r}; choose from {SOURCES}")
    member = np.asarray(sites.member, int)
    length = np.asarray(member_axes(frame)[0])
    if member.size and (member.min() < 0 or member.max() >= n_members):
        raise ValueError(f"grating member indices must lie in [0, {n_members - 1}]")
    groups = tuple(np.flatnonzero(member == m) for m in range(n_members))
    station_groups, n_real = [], []
    for m, (f, g) in enumerate(zip(forms, groups)):
        if f == "stations":
            x = np.asarray(sites.x)[g]
            keys = np.round(x / station_tol).astype(np.int64)
            st = tuple(g[keys == k] for k in np.unique(keys))
            small = [float(np.mean(np.asarray(sites.x)[s])) for s in st if s.size < 6]
            if small:
                raise ValueError(f"member {m}: stations at x = {small} mm have fewer than 6 gratings; "
                                 "six per station are needed to get all six section strains")
            station_groups.append(st)
            n_real.append(len(st))
        else:
            n_par = check_form(f)
            if g.size < n_par:
                raise ValueError(f"member {m}: the {f!r} form needs at least {n_par} gratings on the "
                                 f"member, it has {g.size}")
            station_groups.append(())
            n_real.append(n_stations)
    if elements is None:
        elements = tuple(DEFAULT_ELEMENT.get(f, "distributed" if n >= 3 else "end")
                         for f, n in zip(forms, n_real))
    elements = tuple(check_element(e) for e in _per_member(elements, n_members, "elements"))
    n_st = max(n_real)
    stations = np.full((n_members, n_st), 0.5)
    mask = np.zeros((n_members, n_st), bool)
    for m in range(n_members):
        if forms[m] == "stations":
            xs = [float(np.mean(np.asarray(sites.x)[s])) / length[m] for s in station_groups[m]]
            check_stations(elements[m], xs)
            stations[m, :len(xs)] = xs
        else:
            stations[m, :n_stations] = check_stations(elements[m], default_stations(n_stations))
        mask[m, :n_real[m]] = True
    dofs, free, n_dof = frame_numbering(frame)
    blocks = None
    if solve == "sequential":
        blocks = tuple(sequential_blocks(frame, dofs, sequential_order(frame)))
    pm, px = _points(points, length)
    return InversePlan(forms=forms, elements=elements, site_groups=groups,
                       station_groups=tuple(station_groups), stations=stations, station_mask=mask,
                       n_sites=int(member.size), dofs=dofs, free=free, n_dof=n_dof, solve=solve,
                       blocks=blocks, point_member=pm, point_x=px)


def _points(points, length):
    if points is None or len(points) == 0:
        return np.zeros(0, int), np.zeros(0)
    arr = np.asarray(points, float)
    if arr.ndim != 2 or arr.shape[1] != 2:
        raise ValueError(f"points must be a sequence of (member, x_mm), got shape {arr.shape}")
    pm, px = arr[:, 0].astype(int), arr[:, 1]
    if pm.min() < 0 or pm.max() >= length.size:
        raise ValueError(f"point members must lie in [0, {length.size - 1}]")
    L = length[pm]
    bad = np.flatnonzero((px < -1e-9 * L) | (px > L * (1 + 1e-9)))
    if bad.size:
        raise ValueError(f"output point(s) {bad.tolist()} lie outside their member (x must be in "
                         "[0, L])")
    return pm, np.clip(px, 0.0, L)


def _member_props(frame: Frame, m: int) -> tuple[CrossSection, Material]:
    take = lambda a: jnp.asarray(a)[m]  # noqa: E731
    return (jax.tree_util.tree_map(take, frame.section),
            jax.tree_util.tree_map(take, frame.material))


def strain_map(plan: InversePlan, frame: Frame, x: ArrayLike, theta: ArrayLike,
               beta: ArrayLike) -> tuple[Array, Array, Array, Array, Array]:
    """Map from grating strains to station section strains, per member (pure jnp).

    Returns:
      (E, stations, station_weights, fit_cond): E (n_members, n_stations, 6, n_sites);
      stations (n_members, n_stations) fractions of L; station_weights (n_members, n_stations) mm;
      fit_cond (n_members,) scaled condition number of each member's fit (worst station);
      fit_ok () bool, every fit regular.
    """
    x, theta, beta = (jnp.asarray(a, dtype=jnp.result_type(float)) for a in (x, theta, beta))
    length, _ = member_axes(frame)
    n_members, n_st = plan.stations.shape
    E = jnp.zeros((n_members, n_st, 6, plan.n_sites), x.dtype)
    stations = jnp.asarray(plan.stations, x.dtype)
    conds, oks = [], []
    for m in range(n_members):
        sec, mat = _member_props(frame, m)
        g = plan.site_groups[m]
        if plan.forms[m] == "stations":
            cm, om = [], []
            for j, sg in enumerate(plan.station_groups[m]):
                fo = fit_operator(strain_row(theta[sg], beta[sg], sec.R, mat.nu))  # P (6, n_g)
                E = E.at[m, j].set(E[m, j].at[:, sg].set(fo.P))
                stations = stations.at[m, j].set(jnp.mean(x[sg]) / length[m])
                cm.append(fo.cond)
                om.append(fo.ok)
            conds.append(jnp.max(jnp.stack(cm)))
            oks.append(jnp.all(jnp.stack(om)))
        else:
            m_y, m_z = shear_ratios(sec, mat)
            A = sensor_matrix(x[g], theta[g], beta[g], plan.forms[m], radius=sec.R, nu=mat.nu,
                              m_y=m_y, m_z=m_z)
            fo = fit_operator(A)
            H = basis(stations[m] * length[m], plan.forms[m], m_y, m_z)  # (n_st, 6, n_par)
            E = E.at[m].set(E[m].at[:, :, g].set(jnp.einsum("xkp,ps->xks", H, fo.P)))
            conds.append(fo.cond)
            oks.append(fo.ok)
    mask = jnp.asarray(plan.station_mask, x.dtype)
    weights = mask * (length / jnp.sum(mask, axis=1))[:, None]
    return E, stations, weights, jnp.stack(conds), jnp.all(jnp.stack(oks))


def solve_maps(plan: InversePlan, frame: Frame, E: ArrayLike, stations: ArrayLike,
               station_weights: ArrayLike) -> tuple[Array, Array, Array, Array]:
    """Nodal and point maps from a station-strain map E (n_members, n_stations, 6, n_in).

    Returns:
      (G (n_dof, n_in), G_points (n_points, 6, n_in), cond ()).
    """
    system = element_system(frame, plan.elements, stations, station_weights)
    F = member_loads(system, E)  # (n_members, 12, n_in)
    if plan.solve == "global":
        G, cond = solve_global(system, plan.dofs, plan.free, plan.n_dof, F)
    else:
        G, cond = solve_sequential(system, plan.dofs, plan.blocks, plan.n_dof, F)
    length, _ = member_axes(frame)
    xi = jnp.asarray(plan.point_x, G.dtype) / length[plan.point_member] if plan.point_x.size \
        else jnp.zeros(0, G.dtype)
    Gp = point_operator(frame, system, plan.elements, plan.dofs, G, E, plan.point_member, xi)
    return G, Gp, cond


class InverseOperator(NamedTuple):
    """The fixed linear map from grating strains to the shape.

    Attributes:
      G: (n_dof, n_sites) nodal dof = G @ eps (global axes; dof 6 i + (u, v, w, tx, ty, tz)).
      G_points: (n_points, 6, n_sites) displacements and rotations at the requested points.
      cond: () scaled condition number of the reduced system (global) or of the worst member
        block (sequential); inf when the frame keeps rigid-body modes.
      fit_cond: (n_members,) scaled condition number of each member's grating fit.
      ok: () bool, every fit and solve regular (check it inside jit; :func:`build_operator`
        raises outside).
    """

    G: Array
    G_points: Array
    cond: Array
    fit_cond: Array
    ok: Array


def inverse_operator(plan: InversePlan, frame: Frame, x: ArrayLike, theta: ArrayLike,
                     beta: ArrayLike) -> InverseOperator:
    """G for the gratings at (x, theta, beta) (pure jnp: jit, vmap and grad through the sites).

    Args:
      plan: from :func:`make_plan` (the member of each grating is fixed there).
      frame: the inverse frame.
      x: (n_sites,) grating positions from each member's start node, mm.
      theta: (n_sites,) circumferential angles, rad. beta: (n_sites,) grating angles, rad.

    Returns:
      :class:`InverseOperator` (never raises; see ``ok``). Called eagerly it runs op by op; wrap
      it in ``jax.jit`` (plan static or closed over), or use :func:`build_operator` for one build.
    """
    E, stations, weights, fit_cond, fit_ok = strain_map(plan, frame, x, theta, beta)
    G, Gp, cond = solve_maps(plan, frame, E, stations, weights)
    lim = cond_limit(G.dtype)
    ok = fit_ok & (cond < lim) & jnp.all(jnp.isfinite(G))
    return InverseOperator(G=G, G_points=Gp, cond=cond, fit_cond=fit_cond, ok=ok)


def check_operator(op: InverseOperator, plan: InversePlan) -> InverseOperator:
    """Raise a ValueError naming the cause when ``op`` is not usable (outside jit only)."""
    lim = cond_limit(jnp.asarray(op.G).dtype)
    fc = np.asarray(op.fit_cond)
    bad = np.flatnonzero(~(fc < lim))
    if bad.size:
        m = int(bad[0])
        raise ValueError(
            f"the grating layout of member {m} cannot be solved (section-strain source "
            f"{plan.forms[m]!r}): condition number of the column-scaled sensor matrix is "
            f"{fc[m]:.3g} (limit {lim:.3g}); a layout needs gratings off the axis direction "
            "(some beta != 0) and spread in x")
    if not float(op.cond) < lim:
        raise ValueError(
            f"the inverse frame keeps rigid-body modes: the reduced k is singular (scaled condition "
            f"number {float(op.cond):.3g}, limit {lim:.3g}); support it (frame.fixed) so that no "
            f"member can move rigidly{' in the sequential solve' if plan.solve == 'sequential' else ''}")
    if not bool(op.ok):
        raise ValueError("the inverse operator is not finite (non-finite frame data or site "
                         "coordinates?)")
    return op


def build_operator(frame: Frame, sites: Sites, forms, **plan_kwargs) -> InverseOperator:
    """:func:`make_plan` + :func:`inverse_operator` + :func:`check_operator`, outside jit.

    Examples:
      >>> from jifem import paper
      >>> from jifem.inverse import cantilever_inverse_frame
      >>> op = build_operator(cantilever_inverse_frame(), paper.layout_sites("C4"), "distributed")
      >>> op.G.shape
      (12, 8)

    Raises:
      ValueError: see :func:`make_plan` and :func:`check_operator`.
    """
    plan = make_plan(frame, sites, forms, **plan_kwargs)
    op = _at_top_level(inverse_operator, plan, frame, sites.x, sites.theta, sites.beta)
    return check_operator(op, plan)


def _at_top_level(fn, plan, *args):
    """fn(plan, *args), compiled once per plan with cheap XLA options unless already traced
    (``compiler_options`` are only allowed on a top-level jit)."""
    if any(isinstance(a, jax.core.Tracer) for a in jax.tree_util.tree_leaves(args)):
        return fn(plan, *args)
    return _jitted(fn)(plan, *args)


@functools.lru_cache(maxsize=None)
def _jitted(fn):
    return jax.jit(fn, static_argnums=0, compiler_options=BUILD_COMPILER_OPTIONS)


class Reconstruction(NamedTuple):
    """Reconstructed shape.

    Attributes:
      nodes: (..., n_nodes, 6) nodal (u, v, w, theta_x, theta_y, theta_z), mm and rad, global.
      points: (..., n_points, 6) the same at the requested points.
    """

    nodes: Array
    points: Array


def reconstruct(op: InverseOperator, strains: ArrayLike) -> Reconstruction:
    """Apply G to a batch of grating strains (NaN where ``op.ok`` is False).

    Args:
      op: :class:`InverseOperator`.
      strains: (..., n_sites) grating strains, mm/mm (e.g. (n_samples, n_sites)).
    """
    eps = jnp.asarray(strains)
    u = jnp.einsum("dn,...n->...d", op.G, eps)
    p = jnp.einsum("pdn,...n->...pd", op.G_points, eps)
    u = jnp.where(op.ok, u, jnp.nan)
    p = jnp.where(op.ok, p, jnp.nan)
    return Reconstruction(nodes=u.reshape(u.shape[:-1] + (-1, 6)), points=p)


# Moved to their own modules; still importable from here.
from jifem.inverse.cantilever import TipOperator, cantilever_tip_operator  # noqa: E402,F401
from jifem.inverse.stations import solve_station_strains, station_operator  # noqa: E402,F401
