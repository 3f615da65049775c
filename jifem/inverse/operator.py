"""The fixed strain-to-shape operator G: grating strains -> nodal dof and point displacements.

k^e does not depend on the data, so the whole chain gratings -> section-strain fit (per member)
-> station strains -> element least squares -> assembly -> solve is one matrix, built once per
frame and layout; real-time monitoring is ``G @ eps``. Build-time work (which gratings sit on which
member, dof numbering, the sequential order) is a numpy :class:`~jifem.inverse.plan.InversePlan`
from :func:`~jifem.inverse.plan.make_plan`; :func:`inverse_operator` is then a pure jnp function
of the frame numerics and the site coordinates (x, theta, beta), so it can be jitted, vmapped and
differentiated (the placement search's robust criterion does so).
"""

from __future__ import annotations

from typing import NamedTuple

import jax.numpy as jnp
import numpy as np

from jifem._typing import Array, ArrayLike
from jifem.config import warn_if_x32
from jifem.frame import Frame, member_axes, member_properties
from jifem.inverse.assembly import (add_readings, assemble, data_terms, element_system,
                                   member_loads, point_operator, reading_residuals, solve_global)
from jifem.inverse.elements import spd_solve, strain_weights
from jifem.inverse.plan import (InverseOperator, InversePlan, at_top_level, check_operator,
                                make_plan)
from jifem.inverse.sequential import solve_sequential
from jifem.section_fits import (basis, cond_limit, fit_operator, null_fit, section_strain_map,
                                shear_ratios, sites_matrix)
from jifem.sensors import PointSensors, Sites, reading_rows, sensor_weights, strain_row

__all__ = ["OBSERVED_TOL", "strain_map", "solve_maps", "unread_system", "inverse_operator", "build_operator", "Reconstruction",
           "reconstruct"]


def strain_map(plan: InversePlan, frame: Frame, x: ArrayLike, theta: ArrayLike,
               beta: ArrayLike) -> tuple[Array, Array, Array, Array, Array]:
    """Map from grating strains to station section strains, per member (pure jnp).

    A member whose gratings leave ``plan.null_dims[m]`` directions unread
    (:func:`jifem.section_fits.null_fit`) maps its gratings to the read part, and the station
    strains of the unread directions are E's last ``plan.n_null`` columns (their amplitudes z
    are unknowns of :func:`solve_maps`).

    Returns:
      (E, stations, station_weights, fit_cond): E (n_members, n_stations, 6, n_sites
      [+ n_null]);
      stations (n_members, n_stations) fractions of L; station_weights (n_members, n_stations) mm;
      fit_cond (n_members,) scaled condition number of each member's fit (worst station);
      fit_ok () bool, every fit regular.
    """
    x, theta, beta = (jnp.asarray(a, dtype=jnp.result_type(float)) for a in (x, theta, beta))
    length, _ = member_axes(frame)
    n_members, n_st = plan.stations.shape
    E = jnp.zeros((n_members, n_st, 6, plan.n_sites), x.dtype)
    Z = jnp.zeros((n_members, n_st, 6, plan.n_null), x.dtype)
    stations = jnp.asarray(plan.stations, x.dtype)
    conds, oks = [], []
    for m in range(n_members):
        sec, mat = member_properties(frame, m)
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
        elif plan.null_dims and plan.null_dims[m]:
            on_m = Sites(x=x[g], theta=theta[g], beta=beta[g], member=jnp.full(g.shape, m))
            P, N, fo = null_fit(sites_matrix(on_m, sec, mat, plan.forms[m]), plan.null_dims[m])
            m_y, m_z = shear_ratios(sec, mat)
            H = basis(stations[m] * length[m], plan.forms[m], m_y, m_z)  # (n_st, 6, n_par)
            E = E.at[m].set(E[m].at[:, :, g].set(jnp.einsum("xkp,ps->xks", H, P)))
            k0 = int(sum(plan.null_dims[:m]))
            Z = Z.at[m, :, :, k0:k0 + plan.null_dims[m]].set(jnp.einsum("xkp,pz->xkz", H, N))
            conds.append(fo.cond)
            oks.append(fo.ok)
        else:
            on_m = Sites(x=x[g], theta=theta[g], beta=beta[g], member=jnp.full(g.shape, m))
            Em, fo = section_strain_map(on_m, sec, mat, plan.forms[m], stations[m] * length[m])
            E = E.at[m].set(E[m].at[:, :, g].set(Em))
            conds.append(fo.cond)
            oks.append(fo.ok)
    mask = jnp.asarray(plan.station_mask, x.dtype)
    weights = mask * (length / jnp.sum(mask, axis=1))[:, None]
    if plan.n_null:
        E = jnp.concatenate([E, Z], axis=-1)
    return E, stations, weights, jnp.stack(conds), jnp.all(jnp.stack(oks))


def solve_maps(plan: InversePlan, frame: Frame, E: ArrayLike, stations: ArrayLike,
               station_weights: ArrayLike,
               sensors: PointSensors | None = None) -> tuple[Array, Array, Array]:
    """Nodal and point maps from a station-strain map E (n_members, n_stations, 6, n_in).

    With point sensors (the plan's ``sensor_member``), their readings are appended to the input:
    n_in grows by n_sensors, and each reading adds its weighted squared residual to the
    functional (:func:`jifem.inverse.assembly.add_readings`, weights
    :func:`jifem.sensors.sensor_weights`). With unread directions (``plan.null_dims``, E's last
    ``plan.n_null`` columns) their amplitudes z are unknowns of the same functional: its minimum
    over the nodal dof is a quadratic form in (readings, z), minimised over z
    (:func:`unread_system`), so the readings of every kind fix what the gratings leave free.

    Returns:
      (G (n_dof, n_in), G_points (n_points, 6, n_in), cond ()), cond inf also when the
      readings leave some unread direction free.
    """
    G, Gp, cond, Qz, Czz = _maps(plan, frame, E, stations, station_weights, sensors)
    if plan.n_null:
        n = plan.n_sites + plan.n_sensors
        Qzz = 0.5 * (Qz[:, n:] + Qz[:, n:].T)
        Zmap, cz = spd_solve(Qzz, -Qz[:, :n])  # (n_z, n)
        G = G[:, :n] + G[:, n:] @ Zmap
        Gp = Gp[..., :n] + jnp.einsum("pdz,zn->pdn", Gp[..., n:], Zmap)
        seen = jnp.min(jnp.linalg.eigvalsh(_relative(Qzz, Czz))) > OBSERVED_TOL
        cond = jnp.where(seen, jnp.maximum(cond, cz), jnp.inf)
    return G, Gp, cond


#: An unread direction is fixed by the readings when the functional's curvature in it, once the
#: nodal dof follow, is at least this share of its strains' own data term (the curvature it
#: would have if the gratings read it): round-off leaves about 1e-13 of it, a laser of
#: 3 sigma = 0.05 mm on the wing's twist or deflection gives 1e-6 to 1e-2.
OBSERVED_TOL = 1e-9


def _relative(Q, C):
    """Q scaled by the diagonal of C on both sides (the share of each direction's data term)."""
    d = 1.0 / jnp.sqrt(jnp.maximum(jnp.diagonal(C), jnp.finfo(C.dtype).tiny))
    return Q * d[:, None] * d[None, :]


def unread_system(plan: InversePlan, frame: Frame, x: ArrayLike, theta: ArrayLike,
                  beta: ArrayLike, sensors: PointSensors | None = None) -> tuple[Array, Array]:
    """(Q_zz (n_z, n_z), G_z (n_dof, n_z)) of a plan with unread directions (pure jnp): the
    functional's curvature in their amplitudes z once the nodal dof are eliminated, as a share
    of their strains' own data term (:data:`OBSERVED_TOL`), and the nodal dof each moves with
    every reading held at zero. A direction with Q_zz z = 0 is fixed by no reading
    (:mod:`jifem.inverse.observability` names the dofs G_z z moves). The sites as in
    :func:`strain_map`: x (mm along each member), theta and beta (rad)."""
    E, stations, weights, _, _ = strain_map(plan, frame, x, theta, beta)
    G, _, _, Qz, Czz = _maps(plan, frame, E, stations, weights, sensors)
    n = plan.n_sites + plan.n_sensors
    return _relative(0.5 * (Qz[:, n:] + Qz[:, n:].T), Czz), G[:, n:]


def _maps(plan, frame, E, stations, station_weights, sensors):
    """(G, G_points, cond, Q_z, C_zz) with the input (strains, readings, z); Q_z (n_z, n_in)
    the z rows of the functional's minimum over the nodal dof, v^T (C - R^T K^-1 R) v (C the
    data terms of the strains and the readings), C_zz the strains' data term of z (sum of
    w_k c_i e_k^2 over the stations: what the gratings would charge if they read it); None
    without unread directions."""
    E = jnp.asarray(E)
    system = element_system(frame, plan.elements, stations, station_weights)
    length, _ = member_axes(frame)
    n_in, n_z, n_s = plan.n_sites, plan.n_null, plan.n_sensors
    if n_s or n_z:  # the input: strains, readings, then the unread directions' amplitudes z
        E = jnp.concatenate([E[..., :n_in], jnp.zeros(E.shape[:-1] + (n_s,), E.dtype),
                             E[..., n_in:]], axis=-1)
    F = member_loads(system, E)  # (n_members, 12, n_in + n_s + n_z)
    if n_s:
        sm = plan.sensor_member
        c = (jnp.sum(jnp.asarray(station_weights), axis=1)
             / np.maximum(np.sum(plan.station_mask, axis=1), 1))[sm]
        xi = jnp.asarray(sensors.x, E.dtype) / length[sm]
        lam = sensor_weights(sensors, c)
        columns = n_in + np.arange(n_s)
        system, F = add_readings(system, F, frame, plan.elements, E, sm, xi,
                                 reading_rows(sensors), lam, columns)
    if plan.solve == "global":
        G, cond = solve_global(system, plan.dofs, plan.free, plan.n_dof, F)
    else:
        G, cond = solve_sequential(system, plan.dofs, plan.blocks, plan.n_dof, F)
    pxi = jnp.asarray(plan.point_x, G.dtype) / length[plan.point_member] if plan.point_x.size \
        else jnp.zeros(0, G.dtype)
    Gp = point_operator(frame, system, plan.elements, plan.dofs, G, E, plan.point_member, pxi)
    Qz = Czz = None
    if n_z:
        D = data_terms(frame, system, plan.elements, stations, station_weights)
        Ez = E[..., n_in + n_s:]
        Cz = jnp.einsum("mxkz,mxkyl,myln->zn", Ez, D, E)
        cw = jnp.asarray(station_weights)[:, :, None] * strain_weights(frame.section)[:, None, :]
        Czz = jnp.einsum("mxkz,mxk,mxkw->zw", Ez, cw, Ez)
        if n_s:
            _, q = reading_residuals(system, frame, plan.elements, E, sm, xi,
                                     reading_rows(sensors), columns)
            Cz = Cz + jnp.einsum("p,pz,pn->zn", lam, q[:, n_in + n_s:], q)
        _, R = assemble(system, plan.dofs, plan.n_dof, F)
        free = plan.free
        Qz = Cz - R[free][:, n_in + n_s:].T @ G[free]
    return G, Gp, cond, Qz, Czz


def inverse_operator(plan: InversePlan, frame: Frame, x: ArrayLike, theta: ArrayLike,
                     beta: ArrayLike, sensors: PointSensors | None = None) -> InverseOperator:
    """G for the gratings at (x, theta, beta) and the plan's point sensors (pure jnp: jit, vmap
    and grad through the sites and the sensors' x, direction and sigma).

    Args:
      plan: from :func:`make_plan` (the member of each grating is fixed there).
      frame: the inverse frame.
      x: (n_sites,) grating positions from each member's start node, mm.
      theta: (n_sites,) circumferential angles, rad. beta: (n_sites,) grating angles, rad.
      sensors: the point sensors of the plan (required when it has some); their readings are the
        last n_sensors columns of G.

    Returns:
      :class:`InverseOperator` (never raises; see ``ok``). Called eagerly it runs op by op; wrap
      it in ``jax.jit`` (plan static or closed over), or use :func:`build_operator` for one build.
    """
    E, stations, weights, fit_cond, fit_ok = strain_map(plan, frame, x, theta, beta)
    G, Gp, cond = solve_maps(plan, frame, E, stations, weights, sensors)
    lim = cond_limit(G.dtype)
    ok = fit_ok & (cond < lim) & jnp.all(jnp.isfinite(G))
    return InverseOperator(G=G, G_points=Gp, cond=cond, fit_cond=fit_cond, ok=ok)


def build_operator(frame: Frame, sites: Sites, forms, sensors: PointSensors | None = None,
                   **plan_kwargs) -> InverseOperator:
    """:func:`make_plan` + :func:`inverse_operator` + :func:`check_operator`, outside jit.

    Examples:
      >>> from jifem import paper
      >>> from jifem.paper import cantilever_inverse_frame
      >>> op = build_operator(cantilever_inverse_frame(), paper.layout_sites("C4"), "distributed")
      >>> op.G.shape
      (12, 8)

    Raises:
      ValueError: see :func:`make_plan` and :func:`check_operator`.
    """
    warn_if_x32("jifem.inverse.build_operator")
    plan = make_plan(frame, sites, forms, sensors=sensors, **plan_kwargs)
    op = at_top_level(inverse_operator, plan, frame, sites.x, sites.theta, sites.beta, sensors)
    return check_operator(op, plan)


class Reconstruction(NamedTuple):
    """Reconstructed shape.

    Attributes:
      nodes: (..., n_nodes, 6) nodal (u, v, w, theta_x, theta_y, theta_z), mm and rad, global.
      points: (..., n_points, 6) the same at the requested points.
    """

    nodes: Array
    points: Array


def reconstruct(op: InverseOperator, strains: ArrayLike) -> Reconstruction:
    """Apply G to a batch of readings (NaN where ``op.ok`` is False).

    Args:
      op: :class:`InverseOperator`.
      strains: (..., n_sites + n_sensors) grating strains, mm/mm, then the point sensors'
        readings, mm or rad (e.g. (n_samples, n_sites)).

    Raises:
      ValueError: when the last axis of ``strains`` is not the operator's number of gratings
        (a shape check, so also under jit).
    """
    eps = jnp.asarray(strains)
    n = op.G.shape[-1]
    if eps.ndim == 0 or eps.shape[-1] != n:
        got = "a scalar" if eps.ndim == 0 else (
            f"{eps.shape[-1]} strains" + (f" (shape {eps.shape})" if eps.ndim > 1 else ""))
        raise ValueError(f"reconstruct: the operator has {n} gratings, got {got}; strains are "
                         "(..., n_gratings), one per grating in the layout's order (with point "
                         "sensors: their readings after the strains, counted in n)")
    u = jnp.einsum("dn,...n->...d", op.G, eps)
    p = jnp.einsum("pdn,...n->...pd", op.G_points, eps)
    u = jnp.where(op.ok, u, jnp.nan)
    p = jnp.where(op.ok, p, jnp.nan)
    return Reconstruction(nodes=u.reshape(u.shape[:-1] + (-1, 6)), points=p)

