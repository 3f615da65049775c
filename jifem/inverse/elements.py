"""The two inverse Timoshenko frame elements (SPEC section 6; paper eqs. 4-12).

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

from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from numpy.polynomial import polynomial as npoly

from jifem._typing import Array, ArrayLike
from jifem.sections import CrossSection

#: Minimum number of stations of each element (paper: n_min = 2 end loads, 3 distributed loads).
MIN_STATIONS = {"end": 2, "distributed": 3}
#: Generalised dof of each element before condensation (12 nodal + interior).
N_GENERALISED = {"end": 14, "distributed": 20}
#: Default number of stations.
DEFAULT_STATIONS = 6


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


def _powers(xi, n):
    return xi ** jnp.arange(n, dtype=xi.dtype)


def shape_rows(kind: str, xi: ArrayLike, length: ArrayLike) -> tuple[Array, Array]:
    """Shape functions N and strain rows B of an element at one point, generalised dof.

    Args:
      kind: ``"end"`` or ``"distributed"``.
      xi: position as a fraction of the length, x / L; scalar.
      length: member length L, mm; scalar.

    Returns:
      (N, B), each (6, n_generalised): u(x) = N q (u, v, w mm; theta rad) and e(x) = B q, the six
      section strains of SPEC section 1 (e1 = u', e2 = theta_y', e3 = -theta_z', e4 = w' + theta_y,
      e5 = v' - theta_z, e6 = theta_x').
    """
    check_element(kind)
    xi = jnp.asarray(xi, dtype=jnp.result_type(float))
    L = jnp.asarray(length, xi.dtype)
    nq = N_GENERALISED[kind]
    N = jnp.zeros((6, nq), xi.dtype)
    B = jnp.zeros((6, nq), xi.dtype)
    vals = {}
    for name, (nodes, dofs) in _field_spec(kind).items():
        coef, icoef = _lagrange(nodes)
        dcoef = np.stack([np.pad(npoly.polyder(c), (0, 1)) for c in coef])
        p = _powers(xi, coef.shape[1] + 1)
        val = jnp.asarray(coef) @ p[:-1]
        der = jnp.asarray(dcoef) @ p[:-1] / L
        integ = jnp.asarray(icoef) @ p
        integ1 = jnp.asarray(icoef.sum(axis=1), xi.dtype)
        vals[name] = (np.asarray(dofs), val, der, integ, integ1)
    d, val, der, _, _ = vals["u"]
    N, B = N.at[0, d].add(val), B.at[0, d].add(der)  # e1 = u'
    d, val, der, _, _ = vals["tx"]
    N, B = N.at[3, d].add(val), B.at[5, d].add(der)  # e6 = theta_x'
    d, val, der, integ_y, integ1_y = vals["ty"]
    N, B = N.at[4, d].add(val), B.at[1, d].add(der)  # e2 = theta_y'
    dy = d
    d, val, der, integ_z, integ1_z = vals["tz"]
    N, B = N.at[5, d].add(val), B.at[2, d].add(-der)  # e3 = -theta_z'
    dz = d
    # v = v1 + xi (v2 - v1) + L [Iz(xi) - xi Iz(1)] (+ L g1 (xi^2 - xi)); e5 = v' - theta_z.
    N = N.at[1, 1].add(1 - xi).at[1, 7].add(xi).at[1, dz].add(L * (integ_z - xi * integ1_z))
    B = B.at[4, 1].add(-1 / L).at[4, 7].add(1 / L).at[4, dz].add(-integ1_z)
    # w = w1 + xi (w2 - w1) - L [Iy(xi) - xi Iy(1)] (+ L g1 (xi^2 - xi)); e4 = w' + theta_y.
    N = N.at[2, 2].add(1 - xi).at[2, 8].add(xi).at[2, dy].add(-L * (integ_y - xi * integ1_y))
    B = B.at[3, 2].add(-1 / L).at[3, 8].add(1 / L).at[3, dy].add(integ1_y)
    if kind == "distributed":
        gy, gz = _SHEAR_SLOPE["y"], _SHEAR_SLOPE["z"]
        N = N.at[1, gy].add(L * (xi * xi - xi)).at[2, gz].add(L * (xi * xi - xi))
        B = B.at[4, gy].add(2 * xi - 1).at[3, gz].add(2 * xi - 1)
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
      cond: () condition number of the Jacobi-scaled interior block (finite when n is enough).
    """

    k: Array
    s: Array
    r_a: Array
    r_e: Array
    cond: Array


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
    _, B = jax.vmap(lambda xi: shape_rows(kind, xi, L))(stations)  # (n, 6, nq)
    w = jnp.asarray(weights, stations.dtype)
    cw = c[:, None] * w[None, :]  # (n, 6)
    K = jnp.einsum("ik,ikp,ikq->pq", cw, B, B)  # (nq, nq)
    S = jnp.einsum("ik,ikp->pik", cw, B)  # (nq, n, 6)
    Kaa, Kab, Kbb = K[:12, :12], K[:12, 12:], K[12:, 12:]
    d = 1.0 / jnp.sqrt(jnp.diagonal(Kbb))
    Kbb_s = Kbb * d[:, None] * d[None, :]
    ev = jnp.linalg.eigvalsh(Kbb_s)
    cond = jnp.where(ev[0] > 0, ev[-1] / jnp.where(ev[0] > 0, ev[0], 1.0), jnp.inf)
    r_a = jnp.linalg.solve(Kbb, Kab.T)  # (nb, 12)
    r_e = jnp.linalg.solve(Kbb, S[12:].reshape(Kbb.shape[0], -1)).reshape(S[12:].shape)
    k = Kaa - Kab @ r_a
    s = S[:12] - jnp.einsum("ab,bik->aik", Kab, r_e)
    return ElementMatrices(k=0.5 * (k + k.T), s=s, r_a=r_a, r_e=r_e, cond=cond)


def transformation(rot: ArrayLike) -> Array:
    """12 x 12 block-diagonal rotation, local = T @ global, from a member's (3, 3) axes
    (:func:`jifem.frame.member_axes`); shape (..., 12, 12) for rot (..., 3, 3)."""
    rot = jnp.asarray(rot)
    z = jnp.zeros_like(rot)
    rows = [[rot if i == j else z for j in range(4)] for i in range(4)]
    return jnp.concatenate([jnp.concatenate(r, axis=-1) for r in rows], axis=-2)


def interior_rows(kind: str, xi: ArrayLike, length: ArrayLike, em: ElementMatrices) \
        -> tuple[Array, Array]:
    """Local displacements at xi in terms of the nodal dof and the station strains.

    Returns:
      (Na, Ne): (6, 12) and (6, n_stations, 6), u_local(xi) = Na @ a + einsum(Ne, e).
    """
    N, _ = shape_rows(kind, xi, length)
    Na = N[:, :12] - N[:, 12:] @ em.r_a
    Ne = jnp.einsum("db,bik->dik", N[:, 12:], em.r_e)
    return Na, Ne
