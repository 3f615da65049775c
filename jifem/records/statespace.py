"""The state-space model of a strain record: section-strain parameters as the state.

The per-sample fit of :mod:`jifem.section_fits` solves A p = eps for each member's parameters p
(``"end"``: 6, ``"distributed"``: 8 per member), and the operator G of
:func:`jifem.inverse.build_operator` is linear in p: G = M P with P A = I, so M = G A maps the
parameters to every nodal dof and output point. A record is then the linear Gaussian model

    x_1 ~ N(m0, P0),   x_{t+1} = F x_t + w_t,  w_t ~ N(0, Q),
    eps_t = H x_t + n_t,   n_t ~ N(0, diag(R_t)),   u_t = M_x x_t,

with the state x = p (random walk, ``"rw"``: F = I, Q = q^2 S) or x = (p, dp/dt) (integrated
random walk, ``"irw"``: F = [[I, I], [0, I]], Q = q^2 [[1/3, 1/2], [1/2, 1]] (x) S, one sample
the time unit). S = P diag(mean_t R_t) P^T is the per-sample noise covariance of the fitted
parameters, so q is unit-free: the process noise per sample as a fraction of the per-sample
noise (the smoother averages over about 1/q samples for the random walk).

The readings' noise is ``sense``'s noise model (:mod:`jifem.uncertainty.measured`, the
"noise" std): multiplicative, sigma_n = ``noise_3sigma`` / 3 of each reading,
R_t,i = (g sigma_n eps_t,i)^2 + floor_i^2, with g = exp(``log_noise``) (1 when the noise level
is the model's; fitted when unknown, :mod:`jifem.records.hyper`) and a small absolute floor
that keeps R positive at zero strain. A missing reading (NaN) is a zero row of H_t with unit
variance: the update then takes nothing from it (:mod:`jifem.records.kalman`).
"""

from __future__ import annotations

from typing import NamedTuple

import jax.numpy as jnp
import numpy as np

from jifem import names
from jifem._typing import Array, ArrayLike
from jifem.frame import Frame, member_properties
from jifem.inverse.plan import InversePlan
from jifem.section_fits import fit_operator, sites_matrix
from jifem.sensors import Sites

__all__ = ["PRIORS", "FLOOR", "check_prior", "Hyper", "RecordModel", "parameter_map",
           "record_model", "StateSpace", "noise_variances", "state_space"]

#: State priors: random walk of the parameters, or integrated random walk (parameters and rates).
PRIORS = names.PRIORS
#: Absolute noise floor of a reading, as a fraction of sigma_n times its RMS over the record.
FLOOR = 1e-3


def check_prior(prior: str) -> str:
    """Return ``prior``; ValueError unless it is one of :data:`PRIORS`."""
    if prior not in PRIORS:
        raise ValueError(f"unknown record prior {prior!r}; choose from {PRIORS}")
    return prior


class Hyper(NamedTuple):
    """Hyperparameters of a record (a pytree; :func:`jifem.records.hyper.fit_hyper` fits them).

    Attributes:
      log_q: () log of the process noise q (per sample, fraction of the per-sample noise).
      log_noise: () log of the factor g on the model's noise level sigma_n (0: the model's).
    """

    log_q: ArrayLike = float(np.log(0.05))
    log_noise: ArrayLike = 0.0


class RecordModel(NamedTuple):
    """The fixed maps of a layout (a pytree of arrays; build with :func:`record_model`).

    Attributes:
      A: (n_sites, n_par) parameters -> grating strains (block per member).
      P: (n_par, n_sites) the per-sample fit, P A = I.
      M: (n_out, n_par) parameters -> outputs (mm, rad): G A.
      sigma_n: () relative noise of a reading (``noise_3sigma`` / 3).
    """

    A: Array
    P: Array
    M: Array
    sigma_n: Array


def parameter_map(plan: InversePlan, frame: Frame, sites: Sites) -> Array:
    """(n_sites, n_par) A with eps = A p: each member's sensor matrix, members side by side.

    Raises:
      ValueError: on a member of the ``"stations"`` source (its parameters are per station, not
        a field along the member; records need a member form ``"end"`` or ``"distributed"``).
    """
    blocks = []
    for m, form in enumerate(plan.forms):
        if form == "stations":
            raise ValueError(f"records: member {m} reads its section strains per station "
                             "(form 'stations'); a record needs the 'end' or 'distributed' form")
        g = np.asarray(plan.site_groups[m])
        sec, mat = member_properties(frame, m)
        on_m = Sites(x=jnp.asarray(sites.x)[g], theta=jnp.asarray(sites.theta)[g],
                     beta=jnp.asarray(sites.beta)[g], member=jnp.full(g.shape, m))
        blocks.append((g, sites_matrix(on_m, sec, mat, form)))  # (n_g, n_par_m)
    n_par = sum(b.shape[1] for _, b in blocks)
    A = jnp.zeros((plan.n_sites, n_par), blocks[0][1].dtype)
    k = 0
    for g, b in blocks:
        A = A.at[np.ix_(g, np.arange(k, k + b.shape[1]))].set(b)
        k += b.shape[1]
    return A


def record_model(G: ArrayLike, A: ArrayLike, noise_3sigma: ArrayLike) -> RecordModel:
    """:class:`RecordModel` of an operator G (n_out, n_sites) and its parameter map A.

    Args:
      G: (n_out, n_sites) outputs per grating strain (nodes, then points; mm, rad).
      A: (n_sites, n_par) from :func:`parameter_map`.
      noise_3sigma: three standard deviations of the relative noise of a reading (0.05).
    """
    A = jnp.asarray(A)
    return RecordModel(A=A, P=fit_operator(A).P, M=jnp.asarray(G, A.dtype) @ A,
                       sigma_n=jnp.asarray(noise_3sigma, A.dtype) / 3.0)


class StateSpace(NamedTuple):
    """One linear Gaussian model (module docstring); a pytree.

    Attributes:
      F: (n_x, n_x) transition. Q: (n_x, n_x) process noise. H: (n_sites, n_x) observation.
      Mx: (n_out, n_x) outputs of the state. m0: (n_x,) and P0: (n_x, n_x) the prior of x_1.
    """

    F: Array
    Q: Array
    H: Array
    Mx: Array
    m0: Array
    P0: Array


def noise_variances(model: RecordModel, strains: ArrayLike, log_noise: ArrayLike) -> Array:
    """(T, n_sites) R_t,i: the noise variance of every reading, (mm/mm)^2: the random part only
    (the residual test's :func:`jifem.uncertainty.residuals.reading_variances` adds the
    misplacement).

    Args:
      model: :class:`RecordModel`. strains: (T, n_sites) readings, mm/mm, NaN where missing.
      log_noise: log of the factor on the model's noise level.

    Returns:
      (T, n_sites) variances, NaN where the reading is missing.
    """
    y = jnp.asarray(strains)
    ok = jnp.isfinite(y)
    y0 = jnp.where(ok, y, 0.0)
    n_ok = jnp.maximum(jnp.sum(ok, axis=0), 1)
    rms = jnp.sqrt(jnp.sum(y0 * y0, axis=0) / n_ok)  # (n_sites,)
    s = model.sigma_n * jnp.exp(log_noise)
    floor = FLOOR * model.sigma_n * rms + jnp.finfo(y.dtype).tiny ** 0.25
    return jnp.where(ok, (s * y0) ** 2 + floor ** 2, jnp.nan)


def state_space(model: RecordModel, R: ArrayLike, hyper: Hyper, prior: str = names.DEFAULT_PRIOR) -> StateSpace:
    """The :class:`StateSpace` of a record whose readings have variances R (T, n_sites, NaN
    where missing; :func:`noise_variances`), in (mm/mm)^2.

    S = P diag(mean over the readings present of R) P^T; Q = q^2 S (``"rw"``) or the integrated
    random walk's q^2 [[1/3, 1/2], [1/2, 1]] (x) S (``"irw"``). The prior of x_1 is diffuse:
    mean 0, covariance 1e4 S (parameters: 100 per-sample noise stds) and S (rates, ``"irw"``:
    one per-sample noise std per sample). Wider priors cost digits in the parallel scan's
    combinations and change nothing after the first few samples.
    """
    check_prior(prior)
    R = jnp.asarray(R)
    n_par = model.A.shape[1]
    ok = jnp.isfinite(R)
    Rbar = jnp.sum(jnp.where(ok, R, 0.0), axis=0) / jnp.maximum(jnp.sum(ok, axis=0), 1)
    S = (model.P * Rbar) @ model.P.T
    S = 0.5 * (S + S.T)
    q2 = jnp.exp(2.0 * jnp.asarray(hyper.log_q, R.dtype))
    if prior == "rw":
        F = jnp.eye(n_par, dtype=R.dtype)
        return StateSpace(F=F, Q=q2 * S, H=model.A, Mx=model.M, m0=jnp.zeros(n_par, R.dtype),
                          P0=1e4 * S)
    eye = jnp.eye(n_par, dtype=R.dtype)
    F = jnp.block([[eye, eye], [jnp.zeros_like(eye), eye]])
    Q = q2 * jnp.kron(jnp.asarray([[1.0 / 3.0, 0.5], [0.5, 1.0]], R.dtype), S)
    zero = jnp.zeros_like(model.A)
    zm = jnp.zeros_like(model.M)
    return StateSpace(F=F, Q=Q, H=jnp.concatenate([model.A, zero], axis=1),
                      Mx=jnp.concatenate([model.M, zm], axis=1),
                      m0=jnp.zeros(2 * n_par, R.dtype), P0=jnp.kron(jnp.diag(jnp.asarray([1e4, 1.0], R.dtype)), S))
