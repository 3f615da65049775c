"""Cheap path for the single-member cantilever: tip dof = G_tip @ eps, without a frame."""

from __future__ import annotations

from typing import NamedTuple

import jax.numpy as jnp

from jifem._typing import Array, ArrayLike
from jifem.inverse.elements import (DEFAULT_STATIONS, check_element, check_stations,
                                    default_stations, element_matrices, spd_solve,
                                    strain_weights)
from jifem.inverse.plan import default_element
from jifem.materials import Material
from jifem.section_fits import check_form, cond_limit, section_strain_map
from jifem.sections import CrossSection
from jifem.sensors import Sites

__all__ = ["TipOperator", "cantilever_tip_operator"]


class TipOperator(NamedTuple):
    """Tip map of a single-member cantilever.

    Attributes:
      G: (6, n_sites) tip (u, v, w, theta_x, theta_y, theta_z) = G @ eps, member axes.
      cond: () scaled condition number of the grating fit; ok: () bool.
    """

    G: Array
    cond: Array
    ok: Array


def cantilever_tip_operator(x: ArrayLike, theta: ArrayLike, beta: ArrayLike, *, length: float,
                            section: CrossSection, material: Material, form: str,
                            element: str | None = None,
                            n_stations: int = DEFAULT_STATIONS) -> TipOperator:
    """Cheap path: one inverse element clamped at x = 0; tip dof = G @ eps (pure jnp).

    Equal to :func:`build_operator` on a one-member clamped frame along the member axis, without
    the frame (a 6 x 6 solve); vmap it over layouts, differentiate it through x, theta, beta.

    Args:
      x, theta, beta: (n_sites,) grating sites (mm, rad, rad).
      length: member length L, mm. section, material: scalar-field properties.
      form: ``"end"`` or ``"distributed"`` grating fit; element: default the form's.
      n_stations: element stations (evenly spaced midpoints).

    Raises:
      ValueError: on an unknown form/element or too few stations (static checks only).
    """
    check_form(form)
    element = check_element(element or default_element(form))
    st = jnp.asarray(check_stations(element, default_stations(n_stations)))
    x = jnp.asarray(x, dtype=jnp.result_type(float))
    sites = Sites(x=x, theta=theta, beta=beta, member=jnp.zeros(x.shape, jnp.int32))
    E, fo = section_strain_map(sites, section, material, form, st * length)  # (n_st, 6, n_sites)
    em = element_matrices(element, length, st, strain_weights(section))
    F = jnp.einsum("ixk,xks->is", em.s, E)  # (12, n_sites)
    G, kcond = spd_solve(em.k[6:, 6:], F[6:])
    lim = cond_limit(G.dtype)
    return TipOperator(G=G, cond=fo.cond, ok=fo.ok & (kcond < lim) & jnp.all(jnp.isfinite(G)))
