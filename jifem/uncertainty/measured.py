"""Uncertainty of a reconstruction from measured strains (``jifem sense --uncertainty``).

With measured strains there is no forward model to tell how the strain changes when a grating
sits elsewhere than assumed. The error model of :mod:`jifem.uncertainty.moments` (first order, the
readings independent) is evaluated with what the data give:

- eps_i: the measured strain of grating i (the noise term eps_i^2 sigma_n^2, mm/mm);
- J_i = d eps / d(x, theta, beta) at grating i's nominal site: the site Jacobian of the strain
  that the member's FITTED section strains predict there, t(theta, beta) H(x) p with p = P eps
  the parameters of the member's own grating fit (``"end"``/``"distributed"``) of that sample;
  for a ``"stations"`` member the station's six section strains, so the x-derivative is 0.
  J is linear in the sample's strains: J = K eps, K (:func:`strain_jacobian_map`) built once by
  ``jax.jacfwd``.

The approximation: the fitted field stands for the true one. Where the fit's form is the load's
(e.g. end loads and the ``"end"`` form) it is the true gradient; under other loads it is the
gradient of the least-squares field (e.g. the staircase of nodal forces is smoothed), and no
second-order (Hessian) terms are kept, so the standard deviation is first order in the
misplacement (docs/inverse.md).

The standard deviation of output k is then sqrt(sum_i G_ki^2 v_i), v_i = J_i S_d J_i^T (1 +
sigma_n^2) + eps_i^2 sigma_n^2 (:func:`jifem.uncertainty.moments.reading_moments`),
S_d = diag(a^2)/3 with a = (dx_over_L L_member mm, dtheta, dbeta)
(:func:`jifem.uncertainty.moments.half_widths`).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from jifem._typing import Array, ArrayLike
from jifem.frame import Frame, member_axes, member_properties
from jifem.inverse.plan import InversePlan
from jifem.section_fits import basis, fit_operator, shear_ratios, sites_matrix
from jifem.sensors import Sites, strain_row
from jifem.uncertainty import moments as error_model
from jifem.uncertainty.perturbation import Perturbation

#: What the standard deviation covers: misplacement and noise, or the strain noise alone.
UNCERTAINTIES = ("full", "noise")


def check_uncertainty(uncertainty: str) -> str:
    """Return ``uncertainty``; ValueError unless it is one of :data:`UNCERTAINTIES`."""
    if uncertainty not in UNCERTAINTIES:
        raise ValueError(f"unknown uncertainty {uncertainty!r}; choose from {UNCERTAINTIES}")
    return uncertainty


def strain_jacobian_map(plan: InversePlan, frame: Frame, x: ArrayLike, theta: ArrayLike,
                        beta: ArrayLike) -> Array:
    """K with J = K eps: the site Jacobian of the fitted strain at each grating (pure jnp).

    Args:
      plan: from :func:`jifem.inverse.make_plan` (the member and section-strain source of each
        grating). frame: the inverse frame.
      x: (n_sites,) grating positions from each member's start node, mm; theta, beta: rad.

    Returns:
      (n_sites, 3, n_sites): K[i, :, j] = d/d(x, theta, beta) of the strain that the fit of
      grating i's member predicts at grating i's site, per unit strain of grating j (1/mm,
      1/rad, 1/rad); zero where j is not in i's fit.
    """
    f = jnp.result_type(float)
    x, theta, beta = (jnp.asarray(a, f) for a in (x, theta, beta))
    K = jnp.zeros((plan.n_sites, 3, plan.n_sites), f)
    for m in range(len(plan.forms)):
        sec, mat = member_properties(frame, m)
        if plan.forms[m] == "stations":
            for sg in plan.station_groups[m]:
                P = fit_operator(strain_row(theta[sg], beta[sg], sec.R, mat.nu)).P  # (6, n_g)

                def row(s):  # (6,): section strains -> strain at s; no x-dependence
                    return strain_row(s[1], s[2], sec.R, mat.nu)

                K = K.at[np.ix_(sg, np.arange(3), sg)].set(_jac(row, x, theta, beta, sg, P))
            continue
        g = plan.site_groups[m]
        on_m = Sites(x=x[g], theta=theta[g], beta=beta[g], member=jnp.full(g.shape, m))
        P = fit_operator(sites_matrix(on_m, sec, mat, plan.forms[m])).P  # (n_par, n_g)
        m_y, m_z = shear_ratios(sec, mat)
        form = plan.forms[m]

        def row(s):  # (n_par,): parameters -> strain at s = (x, theta, beta)
            return strain_row(s[1], s[2], sec.R, mat.nu) @ basis(s[0], form, m_y, m_z)

        K = K.at[np.ix_(g, np.arange(3), g)].set(_jac(row, x, theta, beta, g, P))
    return K


def _jac(row, x, theta, beta, g, P):
    """(n_g, 3, n_g): jacfwd of ``row`` at each site of ``g``, times the fit operator P."""
    s = jnp.stack([x[g], theta[g], beta[g]], axis=-1)  # (n_g, 3)
    d = jax.vmap(jax.jacfwd(row))(s)  # (n_g, n_par, 3)
    return jnp.einsum("ipk,pj->ikj", d, P)


def site_lengths(frame: Frame, sites: Sites, pieces=None) -> np.ndarray:
    """(n_sites,) length of the member that carries each grating, or of its piece where the
    member is cut at joints (``pieces``: per member (0, joints..., L), mm,
    :func:`jifem.io.model_forward.model_pieces`), mm: what dx is a fraction of."""
    m = np.asarray(sites.member, int)
    if pieces is None:
        return np.asarray(member_axes(frame, np)[0])[m]
    out = np.empty(m.size)
    for i, (mi, xi) in enumerate(zip(m, np.asarray(sites.x, float))):
        p = np.asarray(pieces[mi], float)
        k = int(np.clip(np.searchsorted(p, xi, side="right") - 1, 0, p.size - 2))
        out[i] = p[k + 1] - p[k]
    return out


def measured_std(G: ArrayLike, K: ArrayLike, strains: ArrayLike, widths: ArrayLike,
                 perturbation: Perturbation, uncertainty: str = "full") -> Array:
    """Standard deviation of each output of u = G eps for measured strains (module docstring).

    Args:
      G: (n_out, n_sites) operator. K: (n_sites, 3, n_sites) (:func:`strain_jacobian_map`).
      strains: (..., n_sites) measured strains, mm/mm (one row per sample).
      widths: (n_sites, 3) half-widths of the misplacement
        (:func:`jifem.uncertainty.moments.half_widths` with :func:`site_lengths`).
      perturbation: noise (and gauge, drift) parameters.
      uncertainty: "full" (misplacement and noise, first order) or "noise" (noise alone: the
        closed form sqrt(sum_i G_ki^2 eps_i^2 sigma_n^2)). A Python string (static).

    Returns:
      (..., n_out) standard deviations, mm or rad (0 for held dof). Pure jnp (jit, vmap, grad).

    Raises:
      ValueError: on an unknown uncertainty (static).
    """
    check_uncertainty(uncertainty)
    eps = jnp.asarray(strains)
    J = jnp.einsum("ikj,...j->...ik", jnp.asarray(K, eps.dtype), eps)
    sens = error_model.SiteSensitivity(eps=eps, jac=J, hess=jnp.zeros(J.shape + (3,), eps.dtype))
    order = 1 if uncertainty == "full" else 0
    v, _, _ = error_model.reading_moments(sens, widths, perturbation, order)
    var = error_model.output_variances(G, v, perturbation)
    pos = var > 0  # held dof have variance 0: a gradient of 0 there, not 0 * inf
    return jnp.where(pos, jnp.sqrt(jnp.where(pos, var, 1.0)), 0.0)
