"""Analytic error model: the perturbation model propagated through a fixed inverse operator.

A grating at nominal site s_i = (x_i, theta_i, beta_i) reads eps_i(s_i + d_i) (1 + n_i) where
d_i = (dx, dtheta, dbeta) is uniform on [-a, a] per component (variance a^2 / 3: a_x =
``dx_over_L`` L mm, a_theta = ``dtheta``, a_beta = ``dbeta`` rad) and n_i is the Gaussian strain
noise (sigma_n = ``noise_3sigma`` / 3), as in :mod:`jifem.uncertainty.perturbation`. The solver
maps the readings through the operator G of the NOMINAL layout, u = G eps. With J_i = d eps_i / d s
and H_i = d^2 eps_i / d s^2 (the site Jacobian and Hessian of the forward strain, ``jax.jacfwd``),

    error = (G eps(s) - u_ref) + G (J d + diag(eps) n) + G (1/2 d^T H d) + ...

Moments (per output, the sites independent):

- mean b = G (eps + 1/2 diag(H S_d)) - u_ref, S_d = diag(a^2) / 3; the first term is the model
  bias (zero where the inverse element is exact), the second the second-order mean shift;
- covariance C = G diag(v) G^T + T^2 (G 1)(G 1)^T, v_i = J_i S_d J_i^T (1 + sigma_n^2) +
  eps_i^2 (sigma_n^2 + sigma_g^2) + Var(1/2 d^T H_i d) (T: common apparent strain, sigma_g:
  gauge-factor error; both 0 in the paper's model);
- fourth cumulant k4 = -2/15 sum_ij (G_ki J_ij a_j)^4: the uniform misplacement has lighter tails
  than a Gaussian, which the quantile below corrects for (Edgeworth).

A quantile of |error_k| then follows from the distribution N(b_k, C_kk) with that fourth cumulant
(:func:`jifem.uncertainty.statistics.abs_quantile`: bisection, then one Newton step that carries
the implicit gradient).
Every function is pure jnp: deterministic, jit/vmap/grad. No draws, nothing to overfit.

Use: :func:`site_sensitivities` (eps, J, H of any per-site strain function), then
:func:`output_moments` (operator, sensitivities, half-widths -> :class:`Moments`), then
:func:`~jifem.uncertainty.statistics.abs_quantile` or
:func:`~jifem.uncertainty.statistics.folded_mean` (:mod:`jifem.uncertainty.statistics`). For a reconstruction with measured strains pass the
measured eps; with ``order=0`` (noise alone) J and H are not used. For the standard deviations
alone of many outputs (no covariance matrix): :func:`reading_moments` then
:func:`output_variances` (``jifem sense --uncertainty``, :mod:`jifem.uncertainty.measured`).
docs/placement.md has the validation against the Monte Carlo.
"""

from __future__ import annotations

import math
from typing import Callable, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from jifem._typing import Array, ArrayLike
from jifem.forward.recovery import site_strains_on_chain
from jifem.uncertainty.perturbation import Perturbation
from jifem.uncertainty.sampling import MonteCarloSetup, sensor_readings
from jifem.uncertainty.statistics import QUANTILE, abs_quantile

__all__ = ["KAPPA4_UNIFORM", "QUADRATURE_NODES", "METHODS", "StrainFn", "SiteSensitivity",
           "Moments", "site_sensitivities", "half_widths", "misplacement_variances",
           "reading_moments", "output_variances",
           "output_moments", "ReadingCumulants", "quadrature_readings", "quadrature_moments",
           "moments", "setup_moments", "entry_quantiles"]

#: Fourth cumulant of U[-1, 1] (variance 1/3): m4 - 3 m2^2 = 1/5 - 1/3.
KAPPA4_UNIFORM = -2.0 / 15.0
#: Gauss-Legendre nodes per misplacement component (x, theta, beta) of :func:`quadrature_moments`
#: (within 0.1 % of (12, 4, 4) for C3 and C4 under loads A-C).
QUADRATURE_NODES = (4, 3, 3)
#: Error-model methods of :func:`moments` (and :func:`setup_moments`).
METHODS = ("quadrature", "taylor")

StrainFn = Callable[[Array, Array, Array], Array]  # (x mm, theta rad, beta rad) -> strain


class SiteSensitivity(NamedTuple):
    """Strains of gratings and their derivatives with respect to the site.

    Attributes:
      eps: (n_sites,) strains at the nominal sites, mm/mm.
      jac: (n_sites, 3) d eps / d (x, theta, beta), 1/mm, 1/rad, 1/rad.
      hess: (n_sites, 3, 3) second derivatives.
    """

    eps: Array
    jac: Array
    hess: Array


class Moments(NamedTuple):
    """Mean, covariance and fourth cumulant of the output errors.

    Attributes:
      bias: (n_out,) mean error (model bias plus second-order shift), mm or rad.
      cov: (n_out, n_out) covariance.
      kappa3: (n_out,) third cumulant of each output's error (0 in the Taylor model).
      kappa4: (n_out,) fourth cumulant (Taylor model: of its uniform, linear parts only).
    """

    bias: Array
    cov: Array
    kappa3: Array
    kappa4: Array

    @property
    def std(self) -> Array:
        """(n_out,) standard deviation of each output."""
        return jnp.sqrt(jnp.maximum(jnp.diagonal(self.cov), 0.0))


def site_sensitivities(strain_fn: StrainFn, x: ArrayLike, theta: ArrayLike,
                       beta: ArrayLike) -> SiteSensitivity:
    """eps, J and H of every site, by forward-mode differentiation of ``strain_fn``.

    Args:
      strain_fn: strain of ONE grating at a site, (x, theta, beta) scalars -> () mm/mm (e.g.
        ``lambda x, t, b: site_strains_on_chain(model, solution, chain, x, t, b)``).
      x, theta, beta: (n_sites,) nominal sites, mm, rad, rad.

    Returns:
      :class:`SiteSensitivity`. At a loaded node the strain is only piecewise smooth in x: the
      derivative there is that of the side the strain function differentiates through.
    """
    def f(p):
        return strain_fn(p[0], p[1], p[2])

    def one(p):
        return f(p), jax.jacfwd(f)(p), jax.jacfwd(jax.jacfwd(f))(p)

    p = jnp.stack(jnp.broadcast_arrays(*(jnp.asarray(v, jnp.result_type(float))
                                         for v in (x, theta, beta))), axis=-1)
    eps, jac, hess = jax.vmap(one)(p)
    return SiteSensitivity(eps=eps, jac=jac, hess=hess)


def half_widths(perturbation: Perturbation, length: ArrayLike, n_sites: int) -> Array:
    """(n_sites, 3) half-widths a of the uniform misplacement: (dx_over_L L mm, dtheta, dbeta)."""
    f = jnp.result_type(float)
    ax = perturbation.dx_over_L * jnp.broadcast_to(jnp.asarray(length, f), (n_sites,))
    return jnp.stack([ax, jnp.full((n_sites,), perturbation.dtheta, f),
                      jnp.full((n_sites,), perturbation.dbeta, f)], axis=-1)


def misplacement_variances(widths: ArrayLike) -> Array:
    """(n, 3) variance of each grating's uniform misplacement U[-a, a]: a^2 / 3 (mm^2, rad^2,
    rad^2) from its half-widths a (:func:`half_widths`)."""
    return jnp.asarray(widths) ** 2 / 3.0


def reading_moments(sens: SiteSensitivity, widths: ArrayLike, perturbation: Perturbation,
                    order: int = 2) -> tuple[Array, Array, Array]:
    """Per-reading terms of the Taylor model (the sites independent; any leading batch axes).

    Args:
      sens: :class:`SiteSensitivity` (eps (..., n), jac (..., n, 3), hess (..., n, 3, 3)).
      widths: (n, 3) half-widths (:func:`half_widths`).
      perturbation: noise and gauge parameters. order: 0, 1 or 2 (see :func:`output_moments`).

    Returns:
      (v, shift, k4): v (..., n) variance of each reading, (mm/mm)^2; shift (..., n) its
      second-order mean shift, mm/mm; k4 (..., n, 3) fourth cumulant of its uniform linear
      parts per unit operator entry.
    """
    a2 = jnp.asarray(widths) ** 2
    var_d = misplacement_variances(widths)  # (n, 3)
    eps, J, H = sens.eps, sens.jac, sens.hess
    sn2 = (perturbation.noise_3sigma / 3.0) ** 2
    v = eps * eps * (sn2 + perturbation.gauge_sigma ** 2)
    shift = jnp.zeros_like(eps)
    k4_site = jnp.zeros_like(J)
    if order >= 1:
        v = v + jnp.sum(J * J * var_d, axis=-1) * (1.0 + sn2)
        k4_site = KAPPA4_UNIFORM * (J * J * a2) ** 2  # (n, 3) per unit G
    if order >= 2:
        hd = jnp.diagonal(H, axis1=-2, axis2=-1)  # (n, 3)
        shift = 0.5 * jnp.sum(hd * var_d, axis=-1)
        # Var(1/2 d^T H d), independent zero-mean d: 1/4 [sum H_kk^2 Var(d_k^2) + 2 sum_{k!=l}
        # H_kl^2 var_k var_l], Var(d^2) = 4 a^4 / 45 for U[-a, a].
        off = (H * H) * var_d[..., :, :, None] * var_d[..., :, None, :]
        off = jnp.sum(off, axis=(-2, -1)) - jnp.sum(hd * hd * var_d * var_d, axis=-1)
        v = v + 0.25 * (jnp.sum(hd * hd * 4.0 * a2 * a2 / 45.0, axis=-1) + 2.0 * off)
    return v, shift, k4_site


def output_variances(G: ArrayLike, v: ArrayLike, perturbation: Perturbation,
                     sensor_sigma: ArrayLike | None = None) -> Array:
    """Diagonal of the output covariance, G diag(v) G^T + T^2 (G 1)^2, without forming it.

    Args:
      G: (n_out, n) operator, or (n_out, n + n_sensors) when ``sensor_sigma`` is given: its
        last columns are the point sensors' readings (:class:`jifem.sensors.PointSensors`).
      v: (..., n) variances of the strain readings (:func:`reading_moments`).
      perturbation: its ``temperature_sigma`` (common apparent strain T, mm/mm; strains only).
      sensor_sigma: optional (n_sensors,) standard deviation of each sensor's reading, mm or
        rad: its noise, independent of the strains' (sum_j G_kj^2 sigma_j^2 added).

    Returns:
      (..., n_out) variance of each output, mm^2 or rad^2.
    """
    G = jnp.asarray(G)
    v = jnp.asarray(v)
    n = v.shape[-1]
    Gs = G[:, :n]
    g1 = jnp.sum(Gs, axis=1)
    var = v @ (Gs * Gs).T + perturbation.temperature_sigma ** 2 * g1 * g1
    if sensor_sigma is not None:
        Gp = G[:, n:]
        var = var + (jnp.asarray(sensor_sigma, G.dtype) ** 2) @ (Gp * Gp).T
    return var


def output_moments(G: ArrayLike, sens: SiteSensitivity, widths: ArrayLike,
                   perturbation: Perturbation, reference: ArrayLike | None = None,
                   order: int = 2) -> Moments:
    """Mean, covariance and fourth cumulant of the error of u = G eps (see the module docstring).

    Args:
      G: (n_out, n_sites) operator of the nominal layout.
      sens: :class:`SiteSensitivity` at the nominal sites (measured strains in ``eps`` for a
        reconstruction).
      widths: (n_sites, 3) half-widths of (x mm, theta rad, beta rad) (:func:`half_widths`).
      perturbation: :class:`~jifem.uncertainty.perturbation.Perturbation` (noise, gauge, drift).
      reference: (n_out,) true outputs (None: the error is taken about G eps, bias = the
        second-order shift only).
      order: 0: noise terms only (no misplacement); 1: first order; 2: with the second-order mean
        shift and variance of each reading.

    Returns:
      :class:`Moments`.
    """
    G = jnp.asarray(G)
    v, shift, k4_site = reading_moments(sens, widths, perturbation, order)
    bias = G @ shift if reference is None else G @ (sens.eps + shift) - jnp.asarray(reference)
    cov = (G * v) @ G.T
    g1 = jnp.sum(G, axis=1)
    cov = cov + perturbation.temperature_sigma ** 2 * jnp.outer(g1, g1)
    kappa4 = jnp.einsum("os,sj->o", G ** 4, k4_site)
    return Moments(bias=bias, cov=cov, kappa3=jnp.zeros_like(bias), kappa4=kappa4)


def _gauss_grid(nodes) -> tuple[Array, Array]:
    """Tensor Gauss-Legendre grid on [-1, 1]^3: points (N, 3) and weights (N,) summing to 1."""
    rules = [np.polynomial.legendre.leggauss(int(n)) for n in nodes]
    pts = np.stack(np.meshgrid(*[r[0] for r in rules], indexing="ij"), -1).reshape(-1, 3)
    w = np.einsum("i,j,k->ijk", *[r[1] / 2.0 for r in rules]).reshape(-1)
    f = jnp.result_type(float)
    return jnp.asarray(pts, f), jnp.asarray(w, f)


def _noise_moments(perturbation: Perturbation) -> list:
    """E[N^k], k = 0..4, of the multiplicative factor N = (1 + sigma_n z)(1 + sigma_g g)."""
    def gauss(s):  # E[(1 + s z)^k], z ~ N(0, 1)
        s2 = s * s
        return [1.0, 1.0, 1.0 + s2, 1.0 + 3.0 * s2, 1.0 + 6.0 * s2 + 3.0 * s2 * s2]

    a, b = gauss(perturbation.noise_3sigma / 3.0), gauss(perturbation.gauge_sigma)
    return [x * y for x, y in zip(a, b)]


class ReadingCumulants(NamedTuple):
    """Mean and cumulants of each reading r_i = eps_i(s_i + d_i) N_i (:func:`quadrature_readings`).

    Attributes:
      mean: (n_sites,) E[r_i], mm/mm. k2, k3, k4: (n_sites,) its variance, third and fourth
        cumulants, (mm/mm)^2, ^3, ^4.
    """

    mean: Array
    k2: Array
    k3: Array
    k4: Array


def quadrature_readings(strain_fn: StrainFn, x: ArrayLike, theta: ArrayLike, beta: ArrayLike,
                        widths: ArrayLike, perturbation: Perturbation,
                        nodes: tuple[int, int, int] = QUADRATURE_NODES) -> ReadingCumulants:
    """Per-reading mean and cumulants under the misplacement and the noise, without linearising
    (E over the misplacement box by a tensor Gauss-Legendre rule, over the noise exactly; the
    per-site part of :func:`quadrature_moments`).

    Args:
      strain_fn: strain of one grating, (x mm, theta rad, beta rad) -> () mm/mm.
      x, theta, beta: (n_sites,) nominal sites.
      widths: (n_sites, 3) half-widths (:func:`half_widths`).
      perturbation: noise and gauge parameters (the half-widths are in ``widths``).
      nodes: Gauss-Legendre nodes per component (x, theta, beta).

    Returns:
      :class:`ReadingCumulants`.
    """
    pts, w = _gauss_grid(nodes)
    f = jnp.result_type(float)
    site = jnp.stack(jnp.broadcast_arrays(*(jnp.asarray(v, f) for v in (x, theta, beta))), -1)
    at = site[:, None, :] + jnp.asarray(widths, f)[:, None, :] * pts[None]  # (n, N, 3)
    e = jax.vmap(jax.vmap(lambda p: strain_fn(p[0], p[1], p[2])))(at)  # (n, N)
    mu = e @ w
    d = e - mu[:, None]
    md = [jnp.ones_like(mu), jnp.zeros_like(mu)] + [(d ** k) @ w for k in (2, 3, 4)]
    nk = _noise_moments(perturbation)

    def mixed(a, b):  # E[(N - 1)^a N^b]
        return sum(math.comb(a, t) * (-1.0) ** (a - t) * nk[t + b] for t in range(a + 1))

    # Central moments of r = mu (N - 1) + d N (d independent of N).
    c = [sum(math.comb(k, j) * mu ** (k - j) * md[j] * mixed(k - j, j) for j in range(k + 1))
         for k in (2, 3, 4)]
    return ReadingCumulants(mean=mu, k2=c[0], k3=c[1], k4=c[2] - 3.0 * c[0] ** 2)


def quadrature_moments(strain_fn: StrainFn, G: ArrayLike, x: ArrayLike, theta: ArrayLike,
                       beta: ArrayLike, widths: ArrayLike, perturbation: Perturbation,
                       reference: ArrayLike | None = None,
                       nodes: tuple[int, int, int] = QUADRATURE_NODES) -> Moments:
    """Moments of the error of u = G eps without linearising: per-site expectations by quadrature.

    The readings r_i = eps_i(s_i + d_i) N_i (N_i the multiplicative noise) are independent across
    sites, so the cumulants of error_k = sum_i G_ki r_i - u_ref,k are sums of theirs: mean
    G E[r] - u_ref, covariance G diag(k2) G^T (+ the common drift), third and fourth cumulants
    sum_i G_ki^3 k3_i and sum_i G_ki^4 k4_i. E over d_i (uniform on the box of half-widths a_i)
    by a tensor Gauss-Legendre rule (``nodes`` per component), over N_i exactly. Unlike the
    Taylor model (:func:`output_moments`) this sees the staircase of the shear force under
    nodal loads (its slope within an element is zero, its slope over +-33 mm is not).

    Args:
      strain_fn: strain of one grating, (x mm, theta rad, beta rad) -> () mm/mm.
      G: (n_out, n_sites) operator of the nominal layout.
      x, theta, beta: (n_sites,) nominal sites.
      widths: (n_sites, 3) half-widths (:func:`half_widths`).
      perturbation: noise, gauge and drift parameters (the half-widths are in ``widths``).
      reference: (n_out,) true outputs (None: the bias is G E[r] - G eps(s)).
      nodes: Gauss-Legendre nodes per component (x, theta, beta).

    Returns:
      :class:`Moments`.
    """
    G = jnp.asarray(G)
    r = quadrature_readings(strain_fn, x, theta, beta, widths, perturbation, nodes)
    k2, k3, k4 = r.k2, r.k3, r.k4
    mean = G @ r.mean
    if reference is None:
        f = jnp.result_type(float)
        site = jnp.stack(jnp.broadcast_arrays(*(jnp.asarray(v, f) for v in (x, theta, beta))), -1)
        nominal = jax.vmap(lambda p: strain_fn(p[0], p[1], p[2]))(site)
        bias = mean - G @ nominal
    else:
        bias = mean - jnp.asarray(reference)
    g1 = jnp.sum(G, axis=1)
    cov = (G * k2) @ G.T + perturbation.temperature_sigma ** 2 * jnp.outer(g1, g1)
    return Moments(bias=bias, cov=cov, kappa3=G ** 3 @ k3, kappa4=G ** 4 @ k4)


def moments(strain_fn: StrainFn, G: ArrayLike, x: ArrayLike, theta: ArrayLike, beta: ArrayLike,
            widths: ArrayLike, perturbation: Perturbation, reference: ArrayLike | None = None,
            method: str = "quadrature", order: int = 2) -> Moments:
    """Error moments of u = G eps by ``method``: "quadrature" (:func:`quadrature_moments`) or
    "taylor" (:func:`site_sensitivities` then :func:`output_moments` with ``order``): the
    nominal sites ``x`` (mm), ``theta``, ``beta`` (rad), ``widths`` (n_sites, 3) their
    half-widths (mm, rad, rad); the moments in the units of G's outputs (mm, rad).

    Raises:
      ValueError: on an unknown method (static).
    """
    if method not in METHODS:
        raise ValueError(f"unknown error-model method {method!r}; choose from {METHODS}")
    if method == "quadrature":
        return quadrature_moments(strain_fn, G, x, theta, beta, widths, perturbation, reference)
    sens = site_sensitivities(strain_fn, x, theta, beta)
    return output_moments(G, sens, widths, perturbation, reference, order)


def setup_moments(setup: MonteCarloSetup, perturbation: Perturbation,
                  method: str = "quadrature", order: int = 2) -> Moments:
    """Analytic twin of :func:`~jifem.uncertainty.sampling.draw_outputs`: mean, covariance and
    cumulants of the output errors (:func:`moments`; no draws).

    With point sensors (``setup.sensor_sigma``), G's last columns read their exact readings
    plus Gaussian noise: their nominal readings enter the mean, G_p diag(sigma^2) G_p^T the
    covariance, nothing the third and fourth cumulants.

    Args:
      setup: :class:`~jifem.uncertainty.sampling.MonteCarloSetup`.
      perturbation: :class:`~jifem.uncertainty.perturbation.Perturbation`.
      method: "quadrature" or "taylor"; order: of the Taylor model (1 or 2).
    """
    def strain(x, t, b):
        return site_strains_on_chain(setup.model, setup.solution, setup.chain, x, t, b)

    n = setup.s.shape[0]
    widths = half_widths(perturbation, setup.length, n)
    G = jnp.asarray(setup.G)
    if setup.sensor_sigma.shape[0] == 0:
        return moments(strain, G, setup.s, setup.theta, setup.beta, widths, perturbation,
                       setup.reference, method, order)
    Gp = G[:, n:]
    ref = jnp.asarray(setup.reference) - Gp @ sensor_readings(setup)
    m = moments(strain, G[:, :n], setup.s, setup.theta, setup.beta, widths, perturbation, ref,
                method, order)
    return m._replace(cov=m.cov + (Gp * jnp.asarray(setup.sensor_sigma) ** 2) @ Gp.T)


def entry_quantiles(moments: Moments, quantile: ArrayLike = QUANTILE) -> Array:
    """(n_out,) quantile of |error| of every output
    (:func:`~jifem.uncertainty.statistics.abs_quantile` of ``moments``)."""
    return abs_quantile(moments.bias, jnp.diagonal(moments.cov), quantile, moments.kappa3,
                        moments.kappa4)
