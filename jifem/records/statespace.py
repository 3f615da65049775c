"""The state-space model of a strain record: section-strain parameters as the state.

The per-sample fit of :mod:`jifem.section_fits` solves A p = eps for each member's parameters p
(``"end"``: 6, ``"distributed"``: 8 per member), and the operator G of
:func:`jifem.inverse.build_operator` is linear in p: G = M P with P A = I, so M = G A maps the
parameters to every nodal dof and output point (the fit blocks of
:func:`jifem.inverse.patterns.pattern_basis`: M is its ``G_par``). A record is then the linear
Gaussian model

    x_1 ~ N(m0, P0),   x_{t+1} = F x_t + w_t,  w_t ~ N(0, Q),
    z_t = P_t eps_t = H x_t + P_t n_t,   n_t ~ N(0, diag(R_t)),   u_t = M_x x_t,

with the state x = p (random walk, ``"rw"``: F = I, Q = q^2 S, H = I) or x = (p, dp/dt)
(integrated random walk, ``"irw"``: F = [[I, I], [0, I]], Q = q^2 [[1/3, 1/2], [1/2, 1]] (x) S,
H = [I, 0], one sample the time unit). S = P diag(mean_t R_t) P^T is the per-sample noise
covariance of the fitted parameters, so q is unit-free: the process noise per sample as a
fraction of the per-sample noise (the smoother averages over about 1/q samples for the random
walk).

**The observation is iFEM's own fit.** Each sample is observed through the per-sample parameters
z_t = P_t eps_t with their noise covariance P_t diag(R_t) P_t^T, where P_t is the unweighted
least-squares fit of the readings present in that sample (:class:`Patterns`: one fit per pattern
of missing readings, :func:`jifem.inverse.patterns.pattern_operator`'s, the same operators as
``sense --missing reconstruct``). On a square layout (as many gratings as parameters per block)
this is exactly the readings' likelihood; on an over-determined one it is iFEM's fit, so the
smoother averages per-sample iFEM and passes its systematic error on unchanged, as
:mod:`jifem.records.split` assumes. (Observing the readings themselves with weights 1/R_i, R_i
proportional to eps_i^2, was the generalised least-squares fit instead: a grating near a neutral
axis weighed 10^5 times the others, and on the wing's 24 gratings that fit's error under
misplacement was 20x iFEM's, docs/records.md.) A block whose readings present no longer
determine its parameters leaves them unobserved in that sample (zero rows of H, unit variance).

The readings' noise is ``sense``'s noise model (:mod:`jifem.uncertainty.measured`, the
"noise" std): multiplicative, sigma_n = ``noise_3sigma`` / 3 of each reading,
R_t,i = (g sigma_n eps_t,i)^2 + floor_i^2, with g = exp(``log_noise``) (1 when the noise level
is the model's; fitted when unknown, :mod:`jifem.records.hyper`) and a small absolute floor
that keeps R positive at zero strain.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from jifem import names
from jifem._typing import Array, ArrayLike
from jifem.inverse.patterns import PatternBasis, PatternCache, group_patterns, pattern_operator
from jifem.small_linalg import cholesky, solve_lower

__all__ = ["PRIORS", "FLOOR", "check_prior", "Hyper", "RecordModel", "record_model", "Patterns",
           "record_patterns", "full_patterns", "StateSpace", "noise_variances", "state_space",
           "parameter_units"]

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
      P: (n_par, n_sites) the per-sample fit of every reading, P A = I.
      M: (n_out, n_par) parameters -> outputs (mm, rad): G A.
      sigma_n: () relative noise of a reading (``noise_3sigma`` / 3).
    """

    A: Array
    P: Array
    M: Array
    sigma_n: Array


def record_model(basis: PatternBasis, noise_3sigma: ArrayLike) -> RecordModel:
    """:class:`RecordModel` of a layout's fit blocks (outside jit).

    Args:
      basis: :func:`jifem.inverse.patterns.pattern_basis` of the layout and its operator G
        (n_out, n_sites; nodes, then points).
      noise_3sigma: three standard deviations of the relative noise of a reading, as a fraction
        of the reading (dimensionless, mm/mm per mm/mm; 0.05 is 5 %).

    Raises:
      ValueError: on a member of the ``"stations"`` source (its parameters are per station, not
        a field along the member; records need a member form ``"end"`` or ``"distributed"``), or
        a layout whose full set of readings does not determine its parameters.
    """
    for b in basis.blocks:
        if b.station >= 0:
            raise ValueError(f"records: member {b.member} reads its section strains per station "
                             "(form 'stations'); a record needs the 'end' or 'distributed' form")
    full = pattern_operator(basis, np.zeros(basis.n_sites, bool))
    if not full.ok:
        raise ValueError(f"records: the layout with every grating read is {full.why}")
    A = np.zeros((basis.n_sites, basis.G_par.shape[1]))
    for b, c in zip(basis.blocks, basis.cols):
        A[np.ix_(b.sites, c)] = b.A
    f = jnp.result_type(float)
    return RecordModel(A=jnp.asarray(A, f), P=jnp.asarray(full.P, f),
                       M=jnp.asarray(basis.G_par, f),
                       sigma_n=jnp.asarray(noise_3sigma, f) / 3.0)


class Patterns(NamedTuple):
    """The fits of a record's patterns of missing readings (a pytree; :func:`record_patterns`).

    Attributes:
      missing: (n_pat, n_sites) bool, each pattern's readings not read.
      P: (n_pat, n_par, n_sites) its fit: zero columns for the missing readings, zero rows for
        the parameters of a block it leaves undetermined.
      observed: (n_pat, n_par) bool, the parameters the pattern determines.
    """

    missing: Array
    P: Array
    observed: Array


def full_patterns(model: RecordModel) -> Patterns:
    """The one pattern of a record with every reading present: the fit ``model.P``."""
    n_par, n_sites = model.P.shape
    return Patterns(missing=jnp.zeros((1, n_sites), bool), P=model.P[None],
                    observed=jnp.ones((1, n_par), bool))


def record_patterns(basis: PatternBasis, strains: ArrayLike,
                    cache: PatternCache | None = None) -> Patterns:
    """:class:`Patterns` of a record: one fit per distinct pattern of its NaN readings, each
    :func:`jifem.inverse.patterns.pattern_operator`'s (outside jit; numpy).

    Args:
      basis: the layout's :class:`~jifem.inverse.patterns.PatternBasis`.
      strains: (T, n_sites) readings, mm/mm, NaN where not read.
      cache: optional :class:`~jifem.inverse.patterns.PatternCache` of ``basis`` to reuse.
    """
    cache = PatternCache(basis) if cache is None else cache
    miss = ~np.isfinite(np.asarray(strains, float))
    pats = group_patterns(miss)[0] if miss.any() else np.zeros((1, basis.n_sites), bool)
    ops = [cache.get(m) for m in pats]
    P = np.stack([op.P for op in ops])
    observed = np.any(P != 0.0, axis=2)  # a block left undetermined keeps zero rows
    f = jnp.result_type(float)
    return Patterns(missing=jnp.asarray(pats), P=jnp.asarray(P, f), observed=jnp.asarray(observed))


class StateSpace(NamedTuple):
    """One linear Gaussian model (module docstring) in the scan's whitened coordinates; a pytree.

    The state is scaled by L = chol(S) (:func:`state_space`): its parameters are L times its
    first n_par entries (and the rates, ``"irw"``, L times the next n_par), so Q = q^2 I (x)
    the prior's pattern, P0 diagonal, and each sample's fit is observed as L^-1 P_t eps_t
    with unit covariance on average (:func:`jifem.records.kalman.run_record` returns the means
    in parameter units again).

    Attributes:
      F: (n_x, n_x) transition. Q: (n_x, n_x) process noise. H: (n_par, n_x) the (whitened)
      parameters of the state (what each sample's fit observes). Mx: (n_out, n_x) outputs of
      the state, mm and rad. m0: (n_x,) and P0: (n_x, n_x) the prior of x_1. patterns:
      :class:`Patterns`, the whitened fits L^-1 P_k of the record's samples. L: (n_par, n_par)
      the scale, lower triangular and block-diagonal by member (S = L L^T).
    """

    F: Array
    Q: Array
    H: Array
    Mx: Array
    m0: Array
    P0: Array
    patterns: Patterns
    L: Array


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


@jax.jit
def _whitening(S, P):
    """(L = chol(S), L^-1 P_k for each pattern's P_k): one compiled program per shape (called
    outside a trace, the factor's loops were traced and compiled again on every call)."""
    L = cholesky(0.5 * (S + S.T))
    return L, jax.vmap(lambda Pk: solve_lower(L, Pk))(P)


def state_space(model: RecordModel, R: ArrayLike, hyper: Hyper, prior: str = names.DEFAULT_PRIOR,
                patterns: Patterns | None = None) -> StateSpace:
    """The :class:`StateSpace` of a record whose readings have variances R (T, n_sites, NaN
    where missing; :func:`noise_variances`), in (mm/mm)^2.

    S = P diag(mean over the readings present of R) P^T; Q = q^2 S (``"rw"``) or the integrated
    random walk's q^2 [[1/3, 1/2], [1/2, 1]] (x) S (``"irw"``). The prior of x_1 is diffuse:
    mean 0, covariance 1e4 S (parameters: 100 per-sample noise stds) and S (rates, ``"irw"``:
    one per-sample noise std per sample). Wider priors cost digits in the parallel scan's
    combinations and change nothing after the first few samples. ``patterns``: the record's
    (:func:`record_patterns`; None: every reading present, :func:`full_patterns`).

    The model is returned whitened by L = chol(S): the state in units of the per-sample noise
    of the parameters (x = L x~), so Q~ = q^2 I or q^2 [[1/3, 1/2], [1/2, 1]] (x) I, P0~
    diagonal, F unchanged, each fit observed as L^-1 P_k eps. The parameters' units (strain,
    1/mm, 1/mm^2) and their correlation make S ill-conditioned (condition number 1.8e15 on the
    cantilever, 9.5e16 on the wing); in its own units the parallel scan's information terms
    (S^-1 times the readings, not the innovations) lost up to 2.3e-7 of the posterior std
    against the sequential scan; whitened at most 1.7e-12 over 200,000 samples
    (docs/records.md). S is block-diagonal by
    member (each member's fit reads its own gratings), and so is L: a pattern that leaves a
    member undetermined keeps that member's rows of L^-1 P_k zero.
    """
    check_prior(prior)
    R = jnp.asarray(R)
    patterns = full_patterns(model) if patterns is None else patterns
    n_par = model.A.shape[1]
    ok = jnp.isfinite(R)
    Rbar = jnp.sum(jnp.where(ok, R, 0.0), axis=0) / jnp.maximum(jnp.sum(ok, axis=0), 1)
    L, P_white = _whitening((model.P * Rbar) @ model.P.T, jnp.asarray(patterns.P, R.dtype))
    white = patterns._replace(P=P_white)
    q2 = jnp.exp(2.0 * jnp.asarray(hyper.log_q, R.dtype))
    eye = jnp.eye(n_par, dtype=R.dtype)
    M = model.M @ L
    if prior == "rw":
        return StateSpace(F=eye, Q=q2 * eye, H=eye, Mx=M, m0=jnp.zeros(n_par, R.dtype),
                          P0=1e4 * eye, patterns=white, L=L)
    zero = jnp.zeros_like(eye)
    F = jnp.block([[eye, eye], [zero, eye]])
    Q = q2 * jnp.kron(jnp.asarray([[1.0 / 3.0, 0.5], [0.5, 1.0]], R.dtype), eye)
    return StateSpace(F=F, Q=Q, H=jnp.concatenate([eye, zero], axis=1),
                      Mx=jnp.concatenate([M, jnp.zeros_like(M)], axis=1),
                      m0=jnp.zeros(2 * n_par, R.dtype),
                      P0=jnp.diag(jnp.repeat(jnp.asarray([1e4, 1.0], R.dtype), n_par)),
                      patterns=white, L=L)


def parameter_units(ss: StateSpace, x: ArrayLike) -> Array:
    """(..., n_x) states of ``ss`` (whitened, dimensionless: per-sample noise stds) in
    parameter units (strain, 1/mm, 1/mm^2; rates per sample): L times each n_par part."""
    x = jnp.asarray(x)
    n_par = ss.L.shape[0]
    parts = x.reshape(x.shape[:-1] + (-1, n_par))
    return (parts @ ss.L.T).reshape(x.shape)
