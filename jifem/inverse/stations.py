"""Reconstruction from section strains given at the element stations (no gratings)."""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np

from jifem._typing import ArrayLike
from jifem.frame import Frame, member_axes
from jifem.inverse.elements import default_stations
from jifem.inverse.operator import Reconstruction, reconstruct, solve_maps
from jifem.inverse.plan import (InverseOperator, InversePlan, at_top_level, check_operator,
                                is_traced, station_plan)
from jifem.section_fits import cond_limit

__all__ = ["solve_station_strains", "station_operator"]


def solve_station_strains(frame: Frame, strains: ArrayLike, elements, *,
                          stations: ArrayLike | None = None, solve: str = "global",
                          points=None) -> Reconstruction:
    """Reconstruct from section strains given at the stations of every member (no gratings).

    Args:
      frame: the inverse frame.
      strains: (..., n_members, n_stations, 6) section strains e1..e6 at the stations.
      elements: element name for all members or one per member.
      stations: (n_stations,) or (n_members, n_stations) fractions of L; default
        :func:`~jifem.inverse.elements.default_stations` for the strain array's n_stations.
      solve: ``"global"`` or ``"sequential"``; points: optional (member, x_mm) sequence.

    Raises:
      ValueError: on too few stations or a singular frame (outside jit).
    """
    e = jnp.asarray(strains)
    n_members, n_st = e.shape[-3], e.shape[-2]
    st = np.broadcast_to(default_stations(n_st) if stations is None else np.asarray(stations, float),
                         (n_members, n_st))
    plan = station_plan(frame, elements, st, solve=solve, points=points)
    op = at_top_level(station_operator, plan, frame)
    if not is_traced(op):
        check_operator(op, plan)
    return reconstruct(op, e.reshape(e.shape[:-3] + (-1,)))


def station_operator(plan: InversePlan, frame: Frame) -> InverseOperator:
    """G from the station section strains (n_members * n_stations * 6 inputs, member-major)."""
    n_members, n_st = plan.stations.shape
    length = member_axes(frame)[0]
    n_in = n_members * n_st * 6
    E = jnp.eye(n_in, dtype=length.dtype).reshape(n_members, n_st, 6, n_in)
    weights = length[:, None] * jnp.ones(plan.stations.shape, length.dtype) / n_st
    G, Gp, cond = solve_maps(plan, frame, E, jnp.asarray(plan.stations), weights)
    lim = cond_limit(G.dtype)
    return InverseOperator(G=G, G_points=Gp, cond=cond, fit_cond=jnp.ones(n_members, G.dtype),
                           ok=(cond < lim) & jnp.all(jnp.isfinite(G)))
