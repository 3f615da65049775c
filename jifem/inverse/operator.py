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
from jifem.inverse.assembly import (add_readings, element_system, member_loads, point_operator,
                                   solve_global)
from jifem.inverse.plan import (InverseOperator, InversePlan, at_top_level, check_operator,
                                make_plan)
from jifem.inverse.sequential import solve_sequential
from jifem.section_fits import cond_limit, fit_operator, section_strain_map
from jifem.sensors import PointSensors, Sites, reading_rows, sensor_weights, strain_row

__all__ = ["strain_map", "solve_maps", "inverse_operator", "build_operator", "Reconstruction",
           "reconstruct"]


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
        else:
            on_m = Sites(x=x[g], theta=theta[g], beta=beta[g], member=jnp.full(g.shape, m))
            Em, fo = section_strain_map(on_m, sec, mat, plan.forms[m], stations[m] * length[m])
            E = E.at[m].set(E[m].at[:, :, g].set(Em))
            conds.append(fo.cond)
            oks.append(fo.ok)
    mask = jnp.asarray(plan.station_mask, x.dtype)
    weights = mask * (length / jnp.sum(mask, axis=1))[:, None]
    return E, stations, weights, jnp.stack(conds), jnp.all(jnp.stack(oks))


def solve_maps(plan: InversePlan, frame: Frame, E: ArrayLike, stations: ArrayLike,
               station_weights: ArrayLike,
               sensors: PointSensors | None = None) -> tuple[Array, Array, Array]:
    """Nodal and point maps from a station-strain map E (n_members, n_stations, 6, n_in).

    With point sensors (the plan's ``sensor_member``), their readings are appended to the input:
    n_in grows by n_sensors, and each reading adds its weighted squared residual to the
    functional (:func:`jifem.inverse.assembly.add_readings`, weights
    :func:`jifem.sensors.sensor_weights`).

    Returns:
      (G (n_dof, n_in), G_points (n_points, 6, n_in), cond ()).
    """
    E = jnp.asarray(E)
    system = element_system(frame, plan.elements, stations, station_weights)
    length, _ = member_axes(frame)
    if plan.n_sensors:
        n_in = E.shape[-1]
        E = jnp.concatenate([E, jnp.zeros(E.shape[:-1] + (plan.n_sensors,), E.dtype)], axis=-1)
    F = member_loads(system, E)  # (n_members, 12, n_in)
    if plan.n_sensors:
        sm = plan.sensor_member
        c = (jnp.sum(jnp.asarray(station_weights), axis=1)
             / np.maximum(np.sum(plan.station_mask, axis=1), 1))[sm]
        system, F = add_readings(system, F, frame, plan.elements, E, sm,
                                 jnp.asarray(sensors.x, E.dtype) / length[sm],
                                 reading_rows(sensors), sensor_weights(sensors, c),
                                 n_in + np.arange(plan.n_sensors))
    if plan.solve == "global":
        G, cond = solve_global(system, plan.dofs, plan.free, plan.n_dof, F)
    else:
        G, cond = solve_sequential(system, plan.dofs, plan.blocks, plan.n_dof, F)
    xi = jnp.asarray(plan.point_x, G.dtype) / length[plan.point_member] if plan.point_x.size \
        else jnp.zeros(0, G.dtype)
    Gp = point_operator(frame, system, plan.elements, plan.dofs, G, E, plan.point_member, xi)
    return G, Gp, cond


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

