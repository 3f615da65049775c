"""Gratings not read: operators for each pattern of missing gratings, built once per pattern.

The operator G of a layout is linear in each section's grating fit. Every section (a member's
``"end"``/``"distributed"`` fit, or one station of a ``"stations"`` member) is a *fit block*
b: its gratings' rows A_b (n_g, n_p), A_b p_b = eps_b, and the fit P_b (the least-squares left
inverse of A_b, :func:`jifem.section_fits.fit_operator`). The chain after the fit (station strains,
element least squares, assembly, solve) does not depend on the gratings, so

    G = G_par P,    G_par = G A    (P A = I block by block),

with G_par (n_out, n_par) the map from every block's parameters to the outputs. A grating that is
not read removes its row from its block: the block's fit becomes P_b' = fit of A_b without it, and
the pattern's operator is G_par P' (zero columns for the missing gratings), exactly the operator
of a model without those gratings (to rounding). No solve is repeated; a pattern costs the small
fits of the blocks it touches. A block left with fewer independent rows than its parameters makes
the pattern unobservable: its operator is NaN and :attr:`PatternOperator.why` says which block.

:func:`reconstruct_missing` groups a batch of samples by pattern (NaN = not read) and applies one
matmul per pattern; :class:`PatternCache` keeps the operators of the patterns met so far.

:func:`leave_one_out` is the same refit of a block without some rows, one pattern per grating:
each grating's strain predicted from the other gratings of its block (the calibration of a record,
:mod:`jifem.uncertainty.calibration`).
"""

from __future__ import annotations

import functools
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from jifem._typing import Array, ArrayLike
from jifem.frame import Frame, member_properties
from jifem.inverse.plan import InversePlan
from jifem.section_fits import FORMS, basis, cond_limit, fit_operator, shear_ratios, sites_matrix
from jifem.sensors import Sites, strain_row

__all__ = ["FitBlock", "fit_blocks", "block_label", "PatternBasis", "pattern_basis",
           "PatternOperator", "pattern_operator", "jacobian_map", "PatternCache", "group_patterns",
           "reconstruct_missing", "LeaveOneOut", "leave_one_out"]


class FitBlock(NamedTuple):
    """One section's grating fit (a member's, or one station's of a ``"stations"`` member).

    Attributes:
      sites: (n_g,) int, numpy: the block's gratings (site indices).
      member: its member. station: the station index of a ``"stations"`` member, else -1.
      A: (n_g, n_p) rows t(theta, beta) H(x): A p = eps (mm-based units).
      D: (n_g, 3, n_p) d A_i / d(x, theta, beta) at each grating's site (1/mm, 1/rad, 1/rad).
    """

    sites: np.ndarray
    member: int
    station: int
    A: Array
    D: Array


def fit_blocks(plan: InversePlan, frame: Frame, x: ArrayLike, theta: ArrayLike,
               beta: ArrayLike) -> tuple:
    """The fit blocks of a plan, in member order (pure jnp in x, theta, beta; the grouping is
    the plan's, static).

    Args:
      plan: :func:`jifem.inverse.plan.make_plan`. frame: the inverse frame.
      x: (n_sites,) mm from each member's start node; theta, beta: (n_sites,) rad.

    Returns:
      tuple of :class:`FitBlock`.
    """
    f = jnp.result_type(float)
    x, theta, beta = (jnp.asarray(a, f) for a in (x, theta, beta))
    blocks = []
    for m in range(len(plan.forms)):
        sec, mat = member_properties(frame, m)
        form = plan.forms[m]
        if form == "stations":
            def row(s):  # (6,) rows of the station's six section strains; no x-dependence
                return strain_row(s[1], s[2], sec.R, mat.nu)

            for j, sg in enumerate(plan.station_groups[m]):
                blocks.append(_block(row, x, theta, beta, np.asarray(sg), m, j))
            continue
        m_y, m_z = shear_ratios(sec, mat)

        def row(s, form=form, m_y=m_y, m_z=m_z, sec=sec, mat=mat):  # (n_p,) at s = (x, th, b)
            return strain_row(s[1], s[2], sec.R, mat.nu) @ basis(s[0], form, m_y, m_z)

        blocks.append(_block(row, x, theta, beta, np.asarray(plan.site_groups[m]), m, -1))
    return tuple(blocks)


def _block(row, x, theta, beta, g, member, station):
    s = jnp.stack([x[g], theta[g], beta[g]], axis=-1)  # (n_g, 3)
    A = jax.vmap(row)(s)  # (n_g, n_p)
    D = jnp.swapaxes(jax.vmap(jax.jacfwd(row))(s), -1, -2)  # (n_g, 3, n_p)
    return FitBlock(sites=g, member=member, station=station, A=A, D=D)


def block_label(block: FitBlock, names=None) -> str:
    """``member 2`` or ``member 0 station 1`` (with ``names``, its gratings' names after it)."""
    where = f"member {block.member}" + (f" station {block.station}" if block.station >= 0 else "")
    return where


class PatternBasis(NamedTuple):
    """What every pattern's operator is made of (:func:`pattern_basis`; numpy).

    Attributes:
      blocks: tuple of :class:`FitBlock` (A, D as numpy). cols: per block, its parameter columns.
      G_par: (n_out, n_par) outputs per unit parameter of each block. G: (n_out, n_sites) the
        nominal operator. D: (n_sites, 3, n_par) every block's D on its parameter columns.
        n_sites: gratings. limit: the fits' condition-number limit.
      A_check: per block, the rows a residual test must be orthogonal to
        (:mod:`jifem.uncertainty.residuals`): an ``"end"`` member's with more than 8 gratings
        in the ``"distributed"`` form (which contains it: a uniform load on the member is then
        no fault), else A.
    """

    blocks: tuple
    cols: tuple
    G_par: np.ndarray
    G: np.ndarray
    D: np.ndarray
    n_sites: int
    limit: float
    A_check: tuple = ()


def pattern_basis(plan: InversePlan, frame: Frame, sites, G: ArrayLike) -> PatternBasis:
    """:class:`PatternBasis` of a layout with nominal operator ``G`` (n_out, n_sites): nodes and
    points stacked, e.g. ``concatenate([op.G, op.G_points.reshape(-1, n_sites)])``. Outside jit."""
    blocks = tuple(b._replace(A=np.asarray(b.A), D=np.asarray(b.D))
                   for b in fit_blocks(plan, frame, sites.x, sites.theta, sites.beta))
    G = np.asarray(G, float)
    n_par = sum(b.A.shape[1] for b in blocks)
    cols, start, A_bd = [], 0, np.zeros((plan.n_sites, n_par))
    D = np.zeros((plan.n_sites, 3, n_par))
    for b in blocks:
        c = np.arange(start, start + b.A.shape[1])
        A_bd[np.ix_(b.sites, c)] = b.A
        D[b.sites[:, None, None], np.arange(3)[None, :, None], c[None, None, :]] = b.D
        cols.append(c)
        start += c.size
    check = []
    for b in blocks:
        A = b.A
        if plan.forms[b.member] == "end" and b.sites.size > FORMS["distributed"]:
            sec, mat = member_properties(frame, b.member)
            g = b.sites
            A = np.asarray(sites_matrix(Sites(x=jnp.asarray(sites.x)[g],
                                              theta=jnp.asarray(sites.theta)[g],
                                              beta=jnp.asarray(sites.beta)[g],
                                              member=np.full(g.size, b.member)),
                                        sec, mat, "distributed"))
        check.append(A)
    return PatternBasis(blocks=blocks, cols=tuple(cols), G_par=G @ A_bd, G=G, D=D,
                        n_sites=plan.n_sites, limit=cond_limit(G.dtype), A_check=tuple(check))


class PatternOperator(NamedTuple):
    """The operator of one pattern of missing gratings (:func:`pattern_operator`).

    Attributes:
      missing: (n_sites,) bool. G: (n_out, n_sites), zero columns for missing gratings, all NaN
        when unobservable. P: (n_par, n_sites) every block's fit. ok: bool. why: "" or the reason
        (the first block left unobservable).
    """

    missing: np.ndarray
    G: np.ndarray
    P: np.ndarray
    ok: bool
    why: str


@functools.lru_cache(maxsize=None)
def _fit():
    return jax.jit(fit_operator)


def pattern_operator(pb: PatternBasis, missing: ArrayLike) -> PatternOperator:
    """The operator of the layout without the gratings where ``missing`` (n_sites,) is True."""
    missing = np.asarray(missing, bool)
    P = np.zeros((pb.G_par.shape[1], pb.n_sites))
    why = ""
    for b, c in zip(pb.blocks, pb.cols):
        keep = ~missing[b.sites]
        n_p = b.A.shape[1]
        if keep.sum() < n_p:
            why = why or (f"unobservable: {block_label(b)} has {int(keep.sum())} readings for "
                          f"{n_p} parameters")
            continue
        fo = _fit()(jnp.asarray(b.A[keep]))
        if not (bool(fo.ok) and float(fo.cond) < pb.limit):
            why = why or (f"unobservable: the {int(keep.sum())} readings of {block_label(b)} do "
                          f"not determine its {n_p} parameters (condition number "
                          f"{float(fo.cond):.3g})")
            continue
        P[np.ix_(c, b.sites[keep])] = np.asarray(fo.P)
    G = pb.G_par @ P if not why else np.full(pb.G.shape, np.nan)
    return PatternOperator(missing=missing, G=G, P=P, ok=not why, why=why)


def jacobian_map(pb: PatternBasis, P: ArrayLike) -> np.ndarray:
    """K (n_sites, 3, n_sites) of the fits ``P`` (:attr:`PatternOperator.P`): K[i, :, j] =
    d/d(x, theta, beta) of the strain the fit predicts at grating i, per unit strain of grating j
    (:func:`jifem.uncertainty.measured.strain_jacobian_map` for the pattern)."""
    return np.einsum("ikp,pj->ikj", pb.D, np.asarray(P))


class PatternCache:
    """The operators of the patterns met so far, each built once (:func:`pattern_operator`).

    Attributes:
      basis: the :class:`PatternBasis`. dropped: (n_sites,) bool, gratings missing in every
        sample (a model's ``[strains] drop``, ``--drop``).
    """

    def __init__(self, pb: PatternBasis, dropped: ArrayLike | None = None):
        self.basis = pb
        self.dropped = (np.zeros(pb.n_sites, bool) if dropped is None
                        else np.asarray(dropped, bool))
        self._ops = {}

    def __len__(self) -> int:
        return len(self._ops)

    def get(self, missing: ArrayLike) -> PatternOperator:
        """The operator of ``missing`` (n_sites,) bool, built on first use."""
        missing = np.asarray(missing, bool)
        key = np.packbits(missing).tobytes()
        op = self._ops.get(key)
        if op is None:
            op = self._ops[key] = pattern_operator(self.basis, missing)
        return op


def group_patterns(missing: ArrayLike) -> tuple[np.ndarray, np.ndarray]:
    """The distinct rows of ``missing`` (n_rows, n_sites) bool and each row's index into them:
    (patterns (n_patterns, n_sites), inverse (n_rows,))."""
    missing = np.asarray(missing, bool)
    packed = np.packbits(missing, axis=1)
    keys = np.ascontiguousarray(packed).view(np.dtype((np.void, packed.shape[1]))).ravel()
    _, first, inverse = np.unique(keys, return_index=True, return_inverse=True)
    return missing[first], inverse.ravel()


def reconstruct_missing(cache: PatternCache, strains: ArrayLike, apply=None):
    """Outputs of a batch of samples whose NaN cells are gratings not read.

    Samples are grouped by pattern; each group is one matmul with its pattern's operator (NaN
    rows where the pattern is unobservable).

    Args:
      cache: :class:`PatternCache` of the layout.
      strains: (n_rows, n_sites) mm/mm, NaN where a grating was not read.
      apply: optional ``apply(eps, op) -> (n_group, n_cols)`` replacing ``eps @ op.G.T`` (e.g.
        with std columns after the outputs); ``eps`` has 0 in the missing cells.

    Returns:
      (u (n_rows, n_cols), why (n_rows,) object array: "" where every needed reading was there
      and the pattern's reason otherwise, and missing (n_rows, n_sites) bool).
    """
    eps = np.asarray(strains, float)
    missing = ~np.isfinite(eps)
    eps = np.where(missing, 0.0, eps)
    apply = apply or (lambda e, op: e @ op.G.T)
    why = np.full(eps.shape[0], "", dtype=object)
    if not missing.any():
        return apply(eps, cache.get(missing[0])), why, missing
    patterns, inverse = group_patterns(missing)
    order = np.argsort(inverse, kind="stable")
    bounds = np.searchsorted(inverse[order], np.arange(len(patterns) + 1))
    u = None
    for k, pat in enumerate(patterns):
        rows = order[bounds[k]:bounds[k + 1]]
        op = cache.get(pat)
        uk = apply(eps[rows], op)
        if not op.ok:
            uk = np.full_like(uk, np.nan)
            why[rows] = op.why
        if u is None:
            u = np.empty((eps.shape[0], uk.shape[1]))
        u[rows] = uk
    return u, why, missing


class LeaveOneOut(NamedTuple):
    """Each grating's strain predicted from the others of its block (:func:`leave_one_out`).

    Attributes:
      L: (n_sites, n_sites) predicted = L eps: row j is grating j's row of its block's fit
        (the residual test's rows, :attr:`PatternBasis.A_check`) times the fit of the block
        without grating j and without the ``excluded`` ones; L[j, j] = 0, zero outside the block.
      ok: (n_sites,) bool, the block without grating j (and the excluded) still determines its
        parameters (a square block, or one left square by the excluded, cannot predict).
    """

    L: Array
    ok: Array


@functools.lru_cache(maxsize=None)
def _loo_block():
    def one(A, keep, limit):  # A (n_g, n_p), keep (n_g,) 0/1 -> (n_g, n_g), (n_g,)
        n_g, n_p = A.shape
        W = keep[None, :] * (1.0 - jnp.eye(n_g, dtype=A.dtype))  # row j: the block without j
        fo = jax.vmap(fit_operator, (None, 0))(A, W)  # P (n_g, n_p, n_g)
        L = jnp.einsum("jp,jpk->jk", A, fo.P)
        ok = fo.ok & (fo.cond < limit) & (jnp.sum(W, axis=1) >= n_p)
        return jnp.where(ok[:, None], L, jnp.nan), ok

    return jax.jit(one)


def leave_one_out(pb: PatternBasis, excluded: ArrayLike | None = None) -> LeaveOneOut:
    """Every grating's strain predicted from the other gratings of its block, none of the
    ``excluded`` (n_sites,) bool among them (pure jnp per block, each block's refits batched:
    the fits of :func:`pattern_operator` with one more grating missing, a zero weight).

    The rows are the residual test's (:attr:`PatternBasis.A_check`): an ``"end"`` member of more
    than 8 gratings predicts in the ``"distributed"`` form, so a uniform load along it is no
    misreading. Rows of gratings that cannot be predicted (``ok`` False) are NaN.
    """
    f = jnp.result_type(float)
    ex = (jnp.zeros(pb.n_sites, f) if excluded is None
          else jnp.asarray(np.asarray(excluded, bool), f))
    L = jnp.zeros((pb.n_sites, pb.n_sites), f)
    ok = jnp.zeros(pb.n_sites, bool)
    for b, blk in enumerate(pb.blocks):
        A = jnp.asarray(pb.A_check[b] if pb.A_check else blk.A, f)
        g = blk.sites
        if g.size <= A.shape[1]:  # no spare reading: nothing to predict from
            L = L.at[np.ix_(g, g)].set(jnp.nan)
            continue
        Lb, okb = _loo_block()(A, 1.0 - ex[g], pb.limit)
        L = L.at[np.ix_(g, g)].set(Lb)
        ok = ok.at[g].set(okb)
    return LeaveOneOut(L=L, ok=ok)
