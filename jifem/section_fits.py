"""Section-strain forms H(x) and the sensor-to-parameter map A (paper eqs. 16-21, docs/reference.md section 3).

Equilibrium ties shear strain to the slope of curvature, e4 = m_y e2', e5 = m_z e3', with
m_y = E Iy / (k2z G A) and m_z = E Iz / (k2y G A) (mm^2). Two forms of the section strains:

- ``"end"`` (end loads, 6 parameters a1..a6): e1 = a1, e2 = a2 x + a4, e3 = a3 x + a5,
  e4 = m_y a2, e5 = m_z a3, e6 = a6.
- ``"distributed"`` (uniform loads, 8 parameters b1..b8): e1 = b1, e2 = b2 x^2 + b3 x + b4,
  e3 = b5 x^2 + b6 x + b7, e4 = m_y (2 b2 x + b3), e5 = m_z (2 b5 x + b6), e6 = b8.

Each grating gives one row t(theta, beta) H(x) of A, so that A p = eps.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
import jax.scipy.linalg  # noqa: F401

from jifem._typing import Array, ArrayLike
from jifem.materials import Material
from jifem.sections import CrossSection
from jifem.sensors import Sites, strain_row
from jifem.names import FORMS

__all__ = ["FORMS", "check_form", "shear_ratios", "basis", "sensor_matrix", "sites_matrix",
           "column_scales", "FitOperator", "cond_limit", "fit_operator", "section_strain_map",
           "FitResult", "fit_parameters", "solve_parameters", "section_strains", "null_fit",
           "fit_rank"]



def check_form(form: str) -> int:
    """Number of parameters of ``form``; raises ValueError on an unknown name."""
    if form not in FORMS:
        raise ValueError(f"unknown section-strain form {form!r}; choose from {sorted(FORMS)}")
    return FORMS[form]


def shear_ratios(section: CrossSection, material: Material) -> tuple[Array, Array]:
    """(m_y, m_z) = (E Iy / (k2z G A), E Iz / (k2y G A)), mm^2.

    The paper labels them the other way round; they are equal for a tube.
    """
    m_y = material.E * section.Iy / (section.k2z * material.G * section.A)
    m_z = material.E * section.Iz / (section.k2y * material.G * section.A)
    return jnp.asarray(m_y), jnp.asarray(m_z)


def basis(x: ArrayLike, form: str, m_y: ArrayLike, m_z: ArrayLike) -> Array:
    """Basis H(x) of a section-strain form: e(x) = H(x) p.

    Args:
      x: axial positions, mm; shape (...,).
      form: ``"end"`` or ``"distributed"``.
      m_y, m_z: shear ratios, mm^2 (see :func:`shear_ratios`); scalars or broadcastable to x.

    Returns:
      Array of shape (..., 6, n_params) with n_params = 6 or 8.
    """
    n = check_form(form)
    x = jnp.asarray(x)
    m_y = jnp.broadcast_to(jnp.asarray(m_y, x.dtype), x.shape)
    m_z = jnp.broadcast_to(jnp.asarray(m_z, x.dtype), x.shape)
    one, zero = jnp.ones_like(x), jnp.zeros_like(x)
    if n == 6:
        rows = [
            [one, zero, zero, zero, zero, zero],
            [zero, x, zero, one, zero, zero],
            [zero, zero, x, zero, one, zero],
            [zero, m_y, zero, zero, zero, zero],
            [zero, zero, m_z, zero, zero, zero],
            [zero, zero, zero, zero, zero, one],
        ]
    else:
        rows = [
            [one, zero, zero, zero, zero, zero, zero, zero],
            [zero, x * x, x, one, zero, zero, zero, zero],
            [zero, zero, zero, zero, x * x, x, one, zero],
            [zero, 2 * m_y * x, m_y, zero, zero, zero, zero, zero],
            [zero, zero, zero, zero, 2 * m_z * x, m_z, zero, zero],
            [zero, zero, zero, zero, zero, zero, zero, one],
        ]
    return jnp.stack([jnp.stack(r, axis=-1) for r in rows], axis=-2)


def sensor_matrix(x: ArrayLike, theta: ArrayLike, beta: ArrayLike, form: str, *,
                  radius: ArrayLike, nu: ArrayLike, m_y: ArrayLike, m_z: ArrayLike) -> Array:
    """Sensor-to-parameter map A (paper eq. 20): row i is t(theta_i, beta_i) H(x_i).

    Args:
      x: grating positions along the member, mm; shape (..., n_sites).
      theta: circumferential angles, rad; shape (..., n_sites).
      beta: grating angles, rad; shape (..., n_sites).
      form: ``"end"`` or ``"distributed"``.
      radius: outer radius R, mm; nu: Poisson's ratio; m_y, m_z: shear ratios, mm^2.

    Returns:
      Array (..., n_sites, n_params), in mm-based units (paper convention): A p = eps.
    """
    t = strain_row(theta, beta, radius, nu)  # (..., n_sites, 6)
    h = basis(x, form, m_y, m_z)  # (..., n_sites, 6, n_params)
    return jnp.einsum("...k,...kp->...p", t, h)


def sites_matrix(sites: Sites, section: CrossSection, material: Material, form: str) -> Array:
    """:func:`sensor_matrix` for :class:`~jifem.sensors.Sites` on one member of ``section``."""
    m_y, m_z = shear_ratios(section, material)
    return sensor_matrix(sites.x, sites.theta, sites.beta, form, radius=section.R,
                         nu=material.nu, m_y=m_y, m_z=m_z)


def column_scales(A: ArrayLike) -> Array:
    """Column scaling D (as a vector) that makes every column of A D of unit 2-norm.

    Args:
      A: (..., n_sites, n_params).

    Returns:
      (..., n_params); zero columns get scale 1.
    """
    A = jnp.asarray(A)
    norms = jnp.linalg.norm(A, axis=-2)
    return jnp.where(norms > 0, 1.0 / jnp.where(norms > 0, norms, 1.0), 1.0)


class FitOperator(NamedTuple):
    """Linear map from grating strains to section-strain parameters, p = P eps.

    Attributes:
      P: (..., n_params, n_sites) the (weighted) least-squares pseudo-inverse of A.
      cond: (...,) 2-norm condition number of the column-scaled, weighted A (inf if rank
        deficient).
      ok: (...,) bool: finite and cond below :func:`cond_limit` of the dtype.
    """

    P: Array
    cond: Array
    ok: Array


def cond_limit(dtype) -> float:
    """Largest scaled condition number accepted: 1e-3 / eps (about 4.5e12 in float64)."""
    return 1e-3 / float(jnp.finfo(dtype).eps)


#: Singular values of one fit matrix; under vmap a loop of single-matrix SVDs. jaxlib's batched
#: LAPACK SVD splits its batch over XLA's CPU worker pool and waits on it from a worker of that
#: pool: with two such SVDs running side by side on a 2-thread pool both workers waited and the
#: process hung (a 4 x 32-particle swarm over an 18-grating, one-member distributed-form fit, three
#: times in three). One matrix at a time never waits on the pool; the values are the same.
#: They only feed the fit's status: their derivative is zero (custom_jvp, so that linearize and
#: grad never differentiate the loop).
_sequential_svd = jax.custom_batching.sequential_vmap(
    lambda B: jnp.linalg.svd(B, compute_uv=False))


@jax.custom_jvp
def _singular_values(B):
    return _sequential_svd(B)


@_singular_values.defjvp
def _singular_values_jvp(primals, tangents):
    s = _sequential_svd(primals[0])
    return s, jnp.zeros_like(s)


def fit_operator(A: ArrayLike, weights: ArrayLike | None = None) -> FitOperator:
    """Least-squares fit operator for A p = eps, weighted by ``weights`` (jit-able, no raising).

    With as many gratings as parameters this is A^-1; with more it minimises
    sum_i w_i (A_i p - eps_i)^2. Columns are scaled to unit norm before the SVD, so the solve is
    as accurate as the layout allows and ``cond`` does not depend on the unit of length.

    Args:
      A: (..., n_sites, n_params) sensor-to-parameter map, n_sites >= n_params.
      weights: optional (..., n_sites) positive weights (e.g. 1 / noise variance).

    Returns:
      :class:`FitOperator`. Inside jit, check ``ok``; outside, :func:`solve_parameters` raises.
    """
    A = jnp.asarray(A)
    if A.shape[-2] < A.shape[-1]:
        raise ValueError(f"need at least as many gratings as parameters: A has shape {A.shape}")
    sw = jnp.ones(A.shape[:-1], A.dtype) if weights is None else jnp.sqrt(jnp.asarray(weights, A.dtype))
    d = column_scales(A * sw[..., :, None])
    B = A * sw[..., :, None] * d[..., None, :]  # (..., n_sites, n_params), unit columns
    # QR keeps the accuracy of the scaled problem and is differentiable wherever B has full rank
    # (the robust criterion differentiates through this map); the SVD only feeds the status.
    q, r = jnp.linalg.qr(B)
    s = _singular_values(B)
    good = s[..., -1] > s[..., 0] * jnp.finfo(A.dtype).eps * max(A.shape[-2:])
    r_safe = jnp.where(good[..., None, None], r, jnp.eye(r.shape[-1], dtype=r.dtype))
    rinv_qt = jax.scipy.linalg.solve_triangular(r_safe, jnp.swapaxes(q, -1, -2), lower=False)
    P = d[..., :, None] * rinv_qt * sw[..., None, :]  # (..., n_params, n_sites)
    cond = jnp.where(good, s[..., 0] / jnp.where(good, s[..., -1], 1.0), jnp.inf)
    ok = good & (cond < cond_limit(A.dtype)) & jnp.all(jnp.isfinite(A), axis=(-2, -1))
    return FitOperator(P=P, cond=cond, ok=ok)


def fit_rank(A: np.ndarray) -> int:
    """Numerical rank of the column-scaled fit matrix A (n_sites, n_params) (build time, numpy):
    the singular values above :func:`cond_limit`'s share of the largest."""
    A = np.asarray(A, float)
    if A.shape[0] == 0:
        return 0
    d = np.asarray(column_scales(A))
    s = np.linalg.svd(A * d[None, :], compute_uv=False)
    return int(np.sum(s > s[0] / cond_limit(A.dtype)))


def null_fit(A: ArrayLike, n_null: int) -> tuple[Array, Array, FitOperator]:
    """The fit of an under-determined section: the parameters the gratings read, and the
    directions they leave free (pure jnp; ``n_null`` static).

    With the column-scaled A D = U S V^T and its ``n_null`` smallest singular directions
    dropped: P = D V_r S_r^-1 U_r^T (n_params, n_sites) the minimum-norm fit of the read
    part, N = D V_0 (n_params, n_null) the unread directions (p = P eps + N z for every z
    fits the strains as well). The readings of other sensors fix z (docs/sensor-kinds.md,
    :mod:`jifem.inverse.observability`).

    Returns:
      (P, N, :class:`FitOperator` with ``cond`` of the kept part).
    """
    A = jnp.asarray(A)
    n_par = A.shape[-1]
    r = n_par - int(n_null)
    d = column_scales(A)
    if r <= 0:
        return (jnp.zeros((n_par, A.shape[0]), A.dtype), jnp.diag(d),
                FitOperator(P=jnp.zeros((n_par, A.shape[0]), A.dtype),
                            cond=jnp.ones((), A.dtype), ok=jnp.asarray(True)))
    u, sv, vh = jnp.linalg.svd(A * d[None, :], full_matrices=True)
    v = vh.T
    P = d[:, None] * (v[:, :r] / sv[None, :r]) @ u[:, :r].T
    N = d[:, None] * v[:, r:]
    cond = sv[0] / sv[r - 1]
    ok = (cond < cond_limit(A.dtype)) & jnp.all(jnp.isfinite(A))
    return P, N, FitOperator(P=P, cond=cond, ok=ok)


def section_strain_map(sites: Sites, section: CrossSection, material: Material, form: str,
                       x: ArrayLike) -> tuple[Array, FitOperator]:
    """Linear map from the gratings' strains to the fitted section strains at ``x``.

    The grating fit of ``form`` (:func:`sites_matrix`, :func:`fit_operator`) followed by its
    basis (:func:`basis`): e(x) = einsum("xks,s->xk", E, eps). Pure jnp (jit, vmap, grad).

    Args:
      sites: the gratings of one member (mm, rad). section, material: that member's.
      form: ``"end"`` or ``"distributed"``. x: (n_x,) positions along the member, mm.

    Returns:
      (E (n_x, 6, n_sites), :class:`FitOperator` of the fit).
    """
    fo = fit_operator(sites_matrix(sites, section, material, form))
    m_y, m_z = shear_ratios(section, material)
    H = basis(x, form, m_y, m_z)  # (n_x, 6, n_par)
    return jnp.einsum("xkp,ps->xks", H, fo.P), fo


class FitResult(NamedTuple):
    """Parameters fitted to measured strains.

    Attributes:
      p: (..., n_params) section-strain parameters (NaN where not ``ok``).
      residual: (..., n_sites) A p - eps.
      cond: condition number of the scaled A; ok: bool status.
    """

    p: Array
    residual: Array
    cond: Array
    ok: Array


def fit_parameters(A: ArrayLike, strains: ArrayLike, weights: ArrayLike | None = None) -> FitResult:
    """Solve A p = eps (square) or the weighted least-squares problem; jit-able, never raises.

    Args:
      A: (n_sites, n_params) sensor map.
      strains: (..., n_sites) measured grating strains, mm/mm (a batch of samples is fine).
      weights: optional (n_sites,) weights.

    Returns:
      :class:`FitResult`; ``p`` is NaN where the layout is singular (``ok`` False), never a
      silently wrong number.
    """
    op = fit_operator(A, weights)
    eps = jnp.asarray(strains)
    p = jnp.einsum("pi,...i->...p", op.P, eps)
    p = jnp.where(op.ok, p, jnp.nan)
    return FitResult(p=p, residual=jnp.einsum("ip,...p->...i", jnp.asarray(A), p) - eps,
                     cond=op.cond, ok=op.ok)


def solve_parameters(A: ArrayLike, strains: ArrayLike, weights: ArrayLike | None = None) -> Array:
    """:func:`fit_parameters` outside jit, raising on a singular or hopeless layout: ``A``
    the sensor map, ``strains`` (..., n_sites) mm/mm; returns the form's parameters p
    (docs/reference.md section 3), so that e(x) = H(x) p gives the section strains (mm/mm for
    the stretch and shear, mm^-1 for the curvatures and twist).

    Raises:
      ValueError: naming the condition number when the layout cannot be solved.

    Examples:
      >>> import jax.numpy as jnp
      >>> float(solve_parameters(jnp.eye(6), jnp.arange(6.0))[2])
      2.0
    """
    res = fit_parameters(A, strains, weights)
    if not bool(res.ok):
        raise ValueError(
            f"the grating layout cannot be solved: condition number of the column-scaled sensor "
            f"matrix is {float(res.cond):.3g} (limit {cond_limit(jnp.asarray(A).dtype):.3g}); "
            "a layout needs gratings off the axis direction (some beta != 0) and spread in x")
    return res.p


def section_strains(p: ArrayLike, x: ArrayLike, form: str, m_y: ArrayLike, m_z: ArrayLike) -> Array:
    """Section strains e(x) = H(x) p.

    Args:
      p: (..., n_params) parameters.
      x: (n_x,) positions, mm.

    Returns:
      (..., n_x, 6).
    """
    h = basis(x, form, m_y, m_z)  # (n_x, 6, n_params)
    return jnp.einsum("xkp,...p->...xk", h, jnp.asarray(p))
