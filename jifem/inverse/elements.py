"""The two inverse Timoshenko frame elements (docs/reference.md section 6; paper eqs. 4-12).

Both are reconstructions that reproduce the exact Timoshenko solutions they are meant for; after
exact static condensation of their interior dof each has 2 nodes x 6 dof in local axes,
ordered (u, v, w, theta_x, theta_y, theta_z) at the start node, then at the end node.

``"end"`` (end-load element, n >= 2 stations), 14 generalised dof (12 nodal + 2 interior):
  u, theta_x linear; theta_y, theta_z quadratic through the nodal values and a mid-length interior
  value; v, w cubic with constant shear: v = v1 + gamma_y x + int_0^x theta_z, with gamma_y fixed by
  v(L) = v2 (and w = w1 + gamma_z x - int_0^x theta_y). Section strains: e1, e4, e5, e6 constant,
  e2, e3 linear: the exact span of a Timoshenko member loaded at its ends.

``"distributed"`` (distributed-load element, n >= 3 stations), 20 generalised dof (12 + 8):
  theta_y, theta_z cubic (interior values at L/3, 2L/3); v, w quartic with linear shear
  gamma(x) = gamma_0 + gamma_1 (2 x/L - 1), gamma_1 interior and gamma_0 fixed by v(L) = v2;
  u, theta_x **quadratic** (interior mid-length value). Quadratic rather than linear because it
  makes the element exact for every uniform load, a uniform axial load and a uniform torque
  included, when six gratings per station give e1, e6 directly; with the grating fits of
  :mod:`jifem.section_fits` (e1, e6 constant) the least squares returns the linear field, so
  nothing is lost, and the two extra interior dof are condensed away at no cost.

Stations: x_i = (i + 1/2) L / n, i = 0..n-1, with the paper's equal weights L / n (eq. 8). They are
evenly spaced, like the paper's, and never on an end node; eq. 8 then is the midpoint rule for
int_0^L [e_k - e_k^eps]^2 dx. When the section strains lie in the element's span (a grating fit of
the matching form, or exact strains of the matching load) the stations do not change the result.
"""

from __future__ import annotations

import functools
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from numpy.polynomial import polynomial as npoly

from jifem._typing import Array, ArrayLike
from jifem.sections import CrossSection

__all__ = ["MIN_STATIONS", "N_GENERALISED", "DEFAULT_STATIONS", "BUILD_COMPILER_OPTIONS",
           "check_element", "default_stations", "check_stations", "shape_rows", "strain_weights",
           "ElementMatrices", "element_matrices", "spd_solve"]

#: Minimum number of stations of each element (paper: n_min = 2 end loads, 3 distributed loads).
MIN_STATIONS = {"end": 2, "distributed": 3}
#: Generalised dof of each element before condensation (12 nodal + interior).
N_GENERALISED = {"end": 14, "distributed": 20}
#: Default number of stations.
DEFAULT_STATIONS = 6
#: XLA options for the build-once functions (the operator is built once and then applied as a
#: matrix product, so a cheaper compile matters more than the speed of that single run).
BUILD_COMPILER_OPTIONS = {"xla_backend_optimization_level": 0,
                          "xla_llvm_disable_expensive_passes": True}


def check_element(kind: str) -> str:
    """Return ``kind``; raise ValueError on an unknown element name."""
    if kind not in MIN_STATIONS:
        raise ValueError(f"unknown inverse element {kind!r}; choose from {sorted(MIN_STATIONS)}")
    return kind


def default_stations(n: int = DEFAULT_STATIONS) -> np.ndarray:
    """Evenly spaced stations xi_i = (i + 1/2) / n as fractions of the length; shape (n,)."""
    return (np.arange(n) + 0.5) / n


def check_stations(kind: str, stations: ArrayLike) -> np.ndarray:
    """Check a station array (fractions of L) at build time; return it as numpy.

    Raises:
      ValueError: on fewer distinct stations than the element needs, or stations outside [0, 1].
    """
    check_element(kind)
    s = np.asarray(stations, float)
    if s.ndim != 1:
        raise ValueError(f"stations must be a 1-D array of fractions of the length, got {s.shape}")
    n_min = MIN_STATIONS[kind]
    if np.unique(s).size < n_min:
        raise ValueError(f"the {kind!r} inverse element needs at least {n_min} distinct stations, "
                         f"got {np.unique(s).size}")
    if s.min() < 0 or s.max() > 1:
        raise ValueError("stations are fractions of the member length and must lie in [0, 1]")
    return s


def _lagrange(nodes) -> tuple[np.ndarray, np.ndarray]:
    """Power-basis coefficients of the Lagrange polynomials at ``nodes`` and of their integrals
    from 0 (build time): (coef (n, n), icoef (n, n + 1)), ascending powers of xi."""
    nodes = np.asarray(nodes, float)
    n = nodes.size
    coef = np.zeros((n, n))
    for j in range(n):
        others = np.delete(nodes, j)
        c = npoly.polyfromroots(others) / np.prod(nodes[j] - others)
        coef[j, :c.size] = c
    icoef = np.stack([npoly.polyint(c) for c in coef])
    return coef, icoef


def _field_spec(kind):
    """(nodes, generalised dof) of the fields u, theta_x, theta_y, theta_z."""
    if kind == "end":
        return {"u": ((0, 1), (0, 6)), "tx": ((0, 1), (3, 9)),
                "ty": ((0, 0.5, 1), (4, 12, 10)), "tz": ((0, 0.5, 1), (5, 13, 11))}
    third = 1.0 / 3.0
    return {"u": ((0, 0.5, 1), (0, 12, 6)), "tx": ((0, 0.5, 1), (3, 13, 9)),
            "ty": ((0, third, 2 * third, 1), (4, 14, 15, 10)),
            "tz": ((0, third, 2 * third, 1), (5, 16, 17, 11))}


#: Interior dof of the distributed element carrying the shear slope gamma_1 of e5 and of e4.
_SHEAR_SLOPE = {"y": 18, "z": 19}


@functools.lru_cache(maxsize=None)
def _shape_tensors(kind):
    """Power-basis tensors of N and B (build time, numpy), so that with p = xi^(0..5):
    N = (N0 + L N1) . p and B = (B0 + B1 / L) . p; each of shape (6, n_generalised, 6)."""
    nq, n_pow = N_GENERALISED[kind], 6
    N0, N1, B0, B1 = (np.zeros((6, nq, n_pow)) for _ in range(4))

    def put(T, r, c, poly):
        poly = np.atleast_1d(poly)
        T[r, c, :poly.size] += poly

    one, xi = np.array([1.0]), np.array([0.0, 1.0])
    fields = {}
    for name, (nodes, dofs) in _field_spec(kind).items():
        coef, icoef = _lagrange(nodes)
        fields[name] = (dofs, coef, [npoly.polyder(c) for c in coef], icoef, icoef.sum(axis=1))
    for name, row_n, row_b, sign in (("u", 0, 0, 1), ("tx", 3, 5, 1), ("ty", 4, 1, 1),
                                     ("tz", 5, 2, -1)):
        dofs, coef, dcoef, _, _ = fields[name]
        for j, d in enumerate(dofs):
            put(N0, row_n, d, coef[j])
            put(B1, row_b, d, sign * dcoef[j])  # e1 = u', e6 = theta_x', e2 = theta_y', e3 = -theta_z'
    # v = v1 + xi (v2 - v1) + L [Iz(xi) - xi Iz(1)] (+ L g1 (xi^2 - xi)); e5 = v' - theta_z.
    # w = w1 + xi (w2 - w1) - L [Iy(xi) - xi Iy(1)] (+ L g1 (xi^2 - xi)); e4 = w' + theta_y.
    for row, d1, d2, rot, sign, row_e in ((1, 1, 7, "tz", 1, 4), (2, 2, 8, "ty", -1, 3)):
        put(N0, row, d1, npoly.polysub(one, xi)), put(N0, row, d2, xi)
        put(B1, row_e, d1, -one), put(B1, row_e, d2, one)
        dofs, _, _, icoef, i1 = fields[rot]
        for j, d in enumerate(dofs):
            put(N1, row, d, sign * npoly.polysub(icoef[j], i1[j] * xi))
            put(B0, row_e, d, -sign * i1[j] * one)
    if kind == "distributed":
        for row, row_e, d in ((1, 4, _SHEAR_SLOPE["y"]), (2, 3, _SHEAR_SLOPE["z"])):
            put(N1, row, d, np.array([0.0, -1.0, 1.0]))
            put(B0, row_e, d, np.array([-1.0, 2.0]))
    return N0, N1, B0, B1


def shape_rows(kind: str, xi: ArrayLike, length: ArrayLike) -> tuple[Array, Array]:
    """Shape functions N and strain rows B of an element at one point, generalised dof.

    Args:
      kind: ``"end"`` or ``"distributed"``.
      xi: position as a fraction of the length, x / L; shape (...,).
      length: member length L, mm; scalar or broadcastable to xi.

    Returns:
      (N, B), each (..., 6, n_generalised): u(x) = N q (u, v, w mm; theta rad) and e(x) = B q, the
      six section strains of docs/reference.md section 1 (e1 = u', e2 = theta_y', e3 = -theta_z',
      e4 = w' + theta_y, e5 = v' - theta_z, e6 = theta_x').
    """
    N0, N1, B0, B1 = _shape_tensors(check_element(kind))
    xi = jnp.asarray(xi, dtype=jnp.result_type(float))
    L = jnp.asarray(length, xi.dtype)[..., None, None]
    p = xi[..., None] ** jnp.arange(N0.shape[-1], dtype=xi.dtype)  # (..., 6)
    N = jnp.einsum("rqj,...j->...rq", N0, p) + L * jnp.einsum("rqj,...j->...rq", N1, p)
    B = jnp.einsum("rqj,...j->...rq", B0, p) + jnp.einsum("rqj,...j->...rq", B1, p) / L
    return N, B


def strain_weights(section: CrossSection) -> Array:
    """Weights w = (1, Iy/A, Iz/A, 1, 1, J/A) of the six section strains (paper eq. 7), mm^2 where
    dimensioned; shape (..., 6) for section fields of shape (...)."""
    A = jnp.asarray(section.A)
    one = jnp.ones_like(A)
    return jnp.stack([one, section.Iy / A, section.Iz / A, one, one, section.J / A], axis=-1)


class ElementMatrices(NamedTuple):
    """One condensed inverse element in local axes (paper eqs. 10-12).

    For station section strains e (n_stations, 6): the nodal dof a (12,) minimise the element's
    phi where ``k @ a = einsum("pik,ik->p", s, e)``; the interior dof are
    ``b = einsum("bik,ik->b", r_e, e) - r_a @ a``.

    Attributes:
      k: (12, 12) condensed k^e.
      s: (12, n_stations, 6) condensed map from station strains to f^e.
      r_a: (n_interior, 12) and r_e: (n_interior, n_stations, 6): interior recovery.

    The interior block is regular whenever the stations pass :func:`check_stations` (at least
    n_min distinct stations with non-zero weight): the interior shape functions are bubbles whose
    strains cannot vanish at that many points.
    """

    k: Array
    s: Array
    r_a: Array
    r_e: Array


def element_matrices(kind: str, length: ArrayLike, stations: ArrayLike,
                     weights: ArrayLike, station_weights: ArrayLike | None = None) -> ElementMatrices:
    """k^e and f^e of one inverse element, condensed to its 2 nodes (pure jnp; vmap over members).

    phi = sum_k w_k sum_i c_i [e_k(x_i) - e_k^eps(x_i)]^2 with c_i = L / n (paper eq. 8) unless
    ``station_weights`` are given; k^e = sum w_k c_i B_k^T B_k, f^e = sum w_k c_i B_k^T e_k^eps
    (eq. 11); the interior dof are removed by exact static condensation.

    Args:
      kind: ``"end"`` or ``"distributed"``.
      length: member length L, mm; scalar.
      stations: (n_stations,) positions as fractions of L (check them with
        :func:`check_stations` at build time).
      weights: (6,) strain weights, e.g. :func:`strain_weights`.
      station_weights: optional (n_stations,) c_i in mm (0 masks a padded station).

    Returns:
      :class:`ElementMatrices` in local axes.

    References:
      Zhao et al. 2018, eqs. 7-12; Gherlone et al. 2012.
    """
    stations = jnp.asarray(stations, dtype=jnp.result_type(float))
    L = jnp.asarray(length, stations.dtype)
    n = stations.shape[0]
    c = (jnp.full((n,), 1.0, stations.dtype) * L / n if station_weights is None
         else jnp.asarray(station_weights, stations.dtype))
    _, B = shape_rows(kind, stations, L)  # (n, 6, nq)
    w = jnp.asarray(weights, stations.dtype)
    cw = c[:, None] * w[None, :]  # (n, 6)
    K = jnp.einsum("ik,ikp,ikq->pq", cw, B, B)  # (nq, nq)
    S = jnp.einsum("ik,ikp->pik", cw, B)  # (nq, n, 6)
    Kaa, Kab, Kbb = K[:12, :12], K[:12, 12:], K[12:, 12:]
    nb = Kbb.shape[0]
    r, _ = spd_solve(Kbb, jnp.concatenate([Kab.T, S[12:].reshape(nb, -1)], axis=1))
    r_a = r[:, :12]  # (nb, 12)
    r_e = r[:, 12:].reshape(S[12:].shape)  # (nb, n, 6)
    k = Kaa - Kab @ r_a
    s = S[:12] - jnp.einsum("ab,bik->aik", Kab, r_e)
    return ElementMatrices(k=0.5 * (k + k.T), s=s, r_a=r_a, r_e=r_e)


def spd_solve(K: ArrayLike, B: ArrayLike) -> tuple[Array, Array]:
    """Solve K X = B for symmetric positive (semi)definite K by Jacobi-scaled Cholesky.

    Cholesky compiles several times faster than LU (``jnp.linalg.solve``) and is differentiable.

    Args:
      K: (..., n, n); B: (..., n, m).

    Returns:
      (X, cond): X (..., n, m); cond (...,) an estimate (max/min squared Cholesky pivot) of the
      condition number of the Jacobi-scaled K, inf when K is singular or indefinite (X then holds
      non-finite values).
    """
    K, B = jnp.asarray(K), jnp.asarray(B)
    dg = jnp.diagonal(K, axis1=-2, axis2=-1)
    d = jnp.where(dg > 0, 1.0 / jnp.sqrt(jnp.where(dg > 0, dg, 1.0)), 1.0)  # (..., n)
    Ks = K * d[..., :, None] * d[..., None, :]
    c = jnp.linalg.cholesky(Ks)
    y = jax.lax.linalg.triangular_solve(c, d[..., :, None] * B, left_side=True, lower=True)
    x = jax.lax.linalg.triangular_solve(c, y, left_side=True, lower=True, transpose_a=True)
    piv = jnp.diagonal(c, axis1=-2, axis2=-1) ** 2
    pmin, pmax = jnp.min(piv, axis=-1), jnp.max(piv, axis=-1)
    good = jnp.isfinite(pmin) & (pmin > 0) & (dg > 0).all(axis=-1)
    cond = jnp.where(good, pmax / jnp.where(good, pmin, 1.0), jnp.inf)
    return d[..., :, None] * x, cond
