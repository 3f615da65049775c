"""Standard deviation of a reconstruction u = G eps from one strain sample: measured strains
(``jifem sense --uncertainty``, :func:`measured_std`) or the forward model's at the nominal sites
(``jifem reconstruct``, :func:`setup_std`). Both make the variance v_i of every reading and end in
the one :func:`output_std`, sqrt(sum_i G_ki^2 v_i + T^2 (sum_i G_ki)^2).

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
S_d = diag(a^2)/3 with a = (dx_over_L L_piece mm, dtheta, dbeta)
(:func:`jifem.uncertainty.moments.half_widths`, :func:`jifem.uncertainty.readout.site_lengths`).

With the forward model (:func:`setup_std`) the strain at any site is known: the "full" variance of
each reading is its quadrature over the misplacement box
(:func:`jifem.uncertainty.moments.quadrature_readings`), not first order.
"""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
import numpy as np

from jifem._typing import Array, ArrayLike
from jifem.forward.recovery import site_strains_on_chain
from jifem.frame import Frame
from jifem.inverse.patterns import fit_blocks
from jifem.inverse.plan import InversePlan
from jifem.section_fits import fit_operator
from jifem.uncertainty import moments as error_model
from jifem.uncertainty.perturbation import Perturbation, paper_perturbation
from jifem.uncertainty.sampling import MonteCarloSetup
from jifem.names import UNCERTAINTIES

__all__ = ["UNCERTAINTIES", "check_uncertainty", "strain_jacobian_map", "output_std",
           "measured_std", "setup_std"]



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
    K = jnp.zeros((plan.n_sites, 3, plan.n_sites), f)
    for b in fit_blocks(plan, frame, x, theta, beta):  # d A_i / ds times the block's fit P
        g = b.sites
        P = fit_operator(b.A).P  # (n_p, n_g)
        K = K.at[np.ix_(g, np.arange(3), g)].set(jnp.einsum("ikp,pj->ikj", b.D, P))
    return K


def output_std(G: ArrayLike, v: ArrayLike, perturbation: Perturbation,
               sensor_sigma: ArrayLike | None = None) -> Array:
    """Standard deviation of each output of u = G eps, the readings independent with variances
    ``v`` (plus the common drift of ``perturbation``).

    Args:
      G: (n_out, n_sites) operator. v: (..., n_sites) variance of each reading, (mm/mm)^2
        (:func:`jifem.uncertainty.moments.reading_moments` or
        :func:`~jifem.uncertainty.moments.quadrature_readings`).
      perturbation: its ``temperature_sigma`` (common apparent strain, mm/mm).
      sensor_sigma: optional (n_sensors,) noise of the point sensors, mm or rad, whose readings
        are G's last columns (:func:`jifem.uncertainty.moments.output_variances`).

    Returns:
      (..., n_out) standard deviations, mm or rad: 0 where the variance is 0 (held dof), with a
      gradient of 0 there, not 0 * inf. Pure jnp (jit, vmap, grad).
    """
    var = error_model.output_variances(G, v, perturbation, sensor_sigma)
    pos = var > 0
    return jnp.where(pos, jnp.sqrt(jnp.where(pos, var, 1.0)), 0.0)


def measured_std(G: ArrayLike, K: ArrayLike, strains: ArrayLike, widths: ArrayLike,
                 perturbation: Perturbation, uncertainty: str = "full",
                 sensor_sigma: ArrayLike | None = None) -> Array:
    """Standard deviation of each output of u = G eps for measured strains (module docstring).

    Args:
      G: (n_out, n_sites) operator. K: (n_sites, 3, n_sites) (:func:`strain_jacobian_map`).
      strains: (..., n_sites) measured strains, mm/mm (one row per sample).
      widths: (n_sites, 3) half-widths of the misplacement
        (:func:`jifem.uncertainty.moments.half_widths` with
        :func:`jifem.uncertainty.readout.site_lengths`).
      perturbation: noise (and gauge, drift) parameters.
      uncertainty: "full" (misplacement and noise, first order) or "noise" (noise alone: the
        closed form sqrt(sum_i G_ki^2 eps_i^2 sigma_n^2)). A Python string (static).
      sensor_sigma: optional (n_sensors,) noise of the point sensors, mm or rad: G and
        ``strains`` then carry their readings after the strains (ignored in the strains' model).

    Returns:
      (..., n_out) standard deviations, mm or rad (0 for held dof). Pure jnp (jit, vmap, grad).

    Raises:
      ValueError: on an unknown uncertainty (static).
    """
    check_uncertainty(uncertainty)
    eps = jnp.asarray(strains)[..., :jnp.shape(K)[0]]
    J = jnp.einsum("ikj,...j->...ik", jnp.asarray(K, eps.dtype), eps)
    sens = error_model.SiteSensitivity(eps=eps, jac=J, hess=jnp.zeros(J.shape + (3,), eps.dtype))
    order = 1 if uncertainty == "full" else 0
    v, _, _ = error_model.reading_moments(sens, widths, perturbation, order)
    return output_std(G, v, perturbation, sensor_sigma)


def setup_std(setup: MonteCarloSetup, perturbation: Perturbation | None = None,
              uncertainty: str = "full", shear_model: str = "flow") -> Array:
    """Standard deviation of each output of a reconstruction of the forward model's strains
    under the perturbation model.

    The outputs are u = G eps of the readings eps of perturbed gratings
    (:mod:`jifem.uncertainty.perturbation`, through the FIXED nominal operator ``setup.G``), with
    the forward model's strain at any site as the strain function, then :func:`output_std`:

    - "full": misplacement and noise, each reading's variance by
      :func:`jifem.uncertainty.moments.quadrature_readings` (Gauss-Legendre expectations of the
      exact forward strain over the misplacement box). Not the first-order (Taylor) model: under
      the nodal loads B and C the shear force is a staircase, whose slope within an element is
      zero but over +-33 mm is not, and the Taylor standard deviation of the tip v and w is
      20-25 % low there (docs/placement.md).
    - "noise": noise alone, the closed form sqrt(sum_i G_ki^2 eps_i^2 (sigma_n^2 +
      sigma_g^2)) (+ the common drift), eps the nominal strains
      (:func:`jifem.uncertainty.moments.reading_moments` with ``order=0``, as
      :func:`measured_std`'s).

    Pure and jitted (one compilation per layout size; jit/vmap/grad through ``setup``).

    Args:
      setup: :class:`~jifem.uncertainty.sampling.MonteCarloSetup`
        (:func:`jifem.uncertainty.readout.readout`).
      perturbation: :class:`~jifem.uncertainty.perturbation.Perturbation` (default the paper's).
      uncertainty: "full" or "noise" (:data:`UNCERTAINTIES`).
      shear_model: grating model of the forward strains, "flow" or "kinematic".

    Returns:
      (n_out,) standard deviation of each output, mm or rad.

    Raises:
      ValueError: on an unknown uncertainty (static).
    """
    check_uncertainty(uncertainty)
    perturbation = paper_perturbation() if perturbation is None else perturbation
    return _setup_std(setup, perturbation, uncertainty, shear_model)


@functools.partial(jax.jit, static_argnames=("uncertainty", "shear_model"))
def _setup_std(setup, perturbation, uncertainty, shear_model):
    def strain(x, t, b):
        return site_strains_on_chain(setup.model, setup.solution, setup.chain, x, t, b,
                                     shear_model)

    widths = error_model.half_widths(perturbation, setup.length, setup.s.shape[0])
    if uncertainty == "noise":
        eps = strain(setup.s, setup.theta, setup.beta)
        sens = error_model.SiteSensitivity(eps=eps, jac=jnp.zeros(eps.shape + (3,), eps.dtype),
                                           hess=jnp.zeros(eps.shape + (3, 3), eps.dtype))
        v, _, _ = error_model.reading_moments(sens, widths, perturbation, order=0)
    else:
        v = error_model.quadrature_readings(strain, setup.s, setup.theta, setup.beta, widths,
                                            perturbation).k2
    return output_std(setup.G, v, perturbation,
                      None if setup.sensor_sigma.size == 0 else setup.sensor_sigma)
