"""Per-grating gains and offsets from a record of samples: which grating reads what fraction of
what it should, and what it adds.

Over a record of T samples (loads that vary), each grating j's reading m_t is compared with its
*leave-one-out prediction* q_t, the strain the other gratings of its section give at its site
(:func:`jifem.inverse.patterns.leave_one_out`: the section's fit without j, the residual test's
rows). A grating that reads g times the strain plus an offset c follows

    m_t = g q_t + c + e_t,

and a per-grating linear regression over the record gives g (1 for a sound grating; a debonded
one reads a fraction) and c (mm/mm; 0 for a sound one), with standard errors from the
residuals' covariance (heteroscedasticity-consistent, White's sandwich: the errors of a reading
grow with its strain) and, for a record of one installation (:class:`Installation`), the
systematic part its misplaced gratings and gauge errors put into g and c, the same in every
sample (the perturbation model's, first order: :func:`systematic_sd`), so that a sound
installation's misfit is not called a fault. The status of each is at a stated significance
``alpha`` for the whole report (Bonferroni over the 2 n_calibrated tests): ``suspect gain``
where |g - 1| / se_g, and ``suspect offset`` where |c| / se_c, exceeds the normal quantile of
alpha / (2 n) on each side (and, optionally, the deviation exceeds ``gain_tolerance`` or
``offset_tolerance``; none by default).

A faulty grating also bends its neighbours' predictions. The calibration is therefore iterated
(:func:`calibrate`): while a suspect is left, one grating is taken out of every other grating's
prediction (it is still calibrated itself, from the others) and the regressions repeated, as
long as every section keeps a spare reading. Which one (:func:`next_excluded`): the grating
whose persistent offset or gain error explains the record's residuals best, the residual test's
w over the record (:func:`jifem.uncertainty.residuals.record_w`), not the largest z-score: where two
gratings predict each other, a sound neighbour's prediction carries the faulty grating's offset
and can have the larger z (its prediction the more precise), and taking it out first leaves the
faulty grating's own misfit unexplained or a sound grating suspect. Only gratings in sections
with more gratings than the prediction's parameters can be calibrated (``ok``).

Everything in :func:`regress` and :func:`grating_status` is pure jnp, batched over the gratings
(jit, no raising); :func:`calibrate` loops over the few rounds in Python.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
import jax.scipy.special as jsp
import numpy as np

from jifem._typing import Array, ArrayLike
from jifem.inverse.patterns import PatternBasis, block_label, leave_one_out
from jifem.uncertainty.residuals import record_w, residual_check

__all__ = ["ALPHA", "STATUSES", "Installation", "Regression", "Calibration", "regress",
           "grating_status",
           "calibrate", "reading_variance", "next_excluded", "chosen_offset",
           "unobservable_blocks", "correct", "report"]

#: Default significance of :func:`calibrate`: at most this chance that a sound grating is flagged,
#: over the whole report.
ALPHA = 0.05
#: The status codes of :attr:`Calibration.status`, in order.
STATUSES = ("ok", "suspect gain", "suspect offset", "suspect gain and offset", "not calibrated")


class Installation(NamedTuple):
    """The systematic part of the perturbation model over a record of one installation: each
    grating sits misplaced, and reads with a gauge-factor error, the same in every sample.

    Attributes:
      jac: (T, n_sites, 3) d eps_i / d(x, theta, beta) of each grating in each sample
        (:func:`jifem.uncertainty.residuals.site_jacobians`; mm/mm per mm, per rad, per rad).
      eps: (T, n_sites) the strains, mm/mm (what a gauge-factor error multiplies).
      var_d: (n_sites, 3) variance of each grating's misplacement, mm^2, rad^2, rad^2
        (:func:`jifem.uncertainty.moments.misplacement_variances`).
      gauge_var: variance of each grating's gauge-factor error (a fraction squared; 0: none).
      L: (n_sites, n_sites) the leave-one-out predictions the regressions use
        (:attr:`jifem.inverse.patterns.LeaveOneOut.L`, NaN rows allowed).
    """

    jac: Array
    eps: Array
    var_d: Array
    gauge_var: ArrayLike
    L: Array


class Regression(NamedTuple):
    """Per grating (n_sites,): gain g, offset c (mm/mm), their standard errors, samples used,
    and the offset of the line of gain 1 (the mean of measured - predicted) with its standard
    error: the offset of a grating whose gain is sound, free of the gain's scatter. The
    standard errors are the record's scatter and, with an :class:`Installation`, the
    installation's systematic part (``*_sys``: its standard deviation alone)."""

    gain: Array
    offset: Array
    gain_se: Array
    offset_se: Array
    n: Array
    offset1: Array
    offset1_se: Array
    gain_sys: Array | None = None
    offset_sys: Array | None = None
    offset1_sys: Array | None = None


class Calibration(NamedTuple):
    """A record's calibration (:func:`calibrate`).

    Attributes:
      gain, offset, gain_se, offset_se: (n_sites,) as :class:`Regression` (offset in mm/mm:
        the line of gain 1's where the gain is not suspect, :func:`chosen_offset`; NaN where
        not calibrated). status: (n_sites,) int index into :data:`STATUSES`.
      ok: (n_sites,) bool, the grating could be predicted from the others of its section.
      excluded: (n_sites,) bool, taken out of the other gratings' predictions (the suspects of
        the iteration). samples: complete samples of the record used. alpha: the significance.
    """

    gain: np.ndarray
    offset: np.ndarray
    gain_se: np.ndarray
    offset_se: np.ndarray
    status: np.ndarray
    ok: np.ndarray
    excluded: np.ndarray
    samples: int
    alpha: float


def systematic_sd(weights: Array, inst: Installation) -> Array:
    """(n,) standard deviation, over installations, of the coefficients sum_t W_tj (m_tj -
    q_tj) of the misfits m - q (``weights`` W (T, n)): what one installation's misplacement
    and gauge-factor errors put into a gain or an offset of a sound grating (first order).

    Misfit of grating j in sample t: r_tj = sum_i C_ji (J_ti . d_i + g_i eps_ti), C = I - L
    (its own error less its prediction's), d_i and g_i fixed over the record, independent
    across gratings (variances ``var_d``, ``gauge_var``), so the coefficient's variance is
    sum_i C_ji^2 [sum_k (sum_t W_tj J_tik)^2 var_d_ik + gauge_var (sum_t W_tj eps_ti)^2].
    First order: a gain's weights are those of the measured prediction, so where the
    prediction's own installation error rivals its spread over the record (a grating reading a
    few microstrain, whose gain cannot be told: standard error near 1) the true spread is
    larger.
    """
    C = jnp.eye(inst.L.shape[0], dtype=inst.L.dtype) - jnp.nan_to_num(inst.L)
    M = jnp.einsum("tj,tik->jik", weights, inst.jac)  # (n_j, n_i, 3)
    E = weights.T @ inst.eps  # (n_j, n_i)
    var = jnp.sum(C * C * (jnp.sum(M * M * inst.var_d[None], axis=-1)
                           + inst.gauge_var * E * E), axis=1)
    return jnp.sqrt(var)


@jax.jit
def regress(measured: ArrayLike, predicted: ArrayLike, predicted_var: ArrayLike | None = None,
            use: ArrayLike | None = None, installation: Installation | None = None) -> Regression:
    """Per grating, the line measured = gain predicted + offset over the samples.

    Args:
      measured: (T, n) readings, mm/mm. predicted: (T, n) their leave-one-out predictions.
      predicted_var: optional (T, n) the variance of each prediction's own error, (mm/mm)^2
        (errors in the variable: it is taken off the prediction's spread, so the gain of a
        grating whose prediction is uncertain is not biased towards 0; where it leaves less than
        a tenth of the spread, the record's load varies too little: NaN).
      use: optional (T,) 0/1 weights of the samples (default all).
      installation: optional :class:`Installation`, a record of one installation: the
        systematic part its misplacement and gauge errors put into each coefficient
        (:func:`systematic_sd`) is added to the standard errors in quadrature.

    Returns:
      :class:`Regression`; standard errors from the residuals (White's sandwich,
      heteroscedasticity-consistent, scaled by T / (T - 2)) and the installation's part. NaN
      where the prediction does not vary over the record (or is NaN).
    """
    y, q = jnp.asarray(measured), jnp.asarray(predicted)
    u = jnp.ones(y.shape[:1], y.dtype) if use is None else jnp.asarray(use, y.dtype)
    u = u[:, None] * jnp.isfinite(q) * jnp.isfinite(y)
    y, q = jnp.where(u > 0, y, 0.0), jnp.where(u > 0, q, 0.0)
    n = jnp.sum(u, axis=0)
    # centred sums: the 2 x 2 normal equations in closed form (no LAPACK)
    qm = jnp.sum(u * q, axis=0) / jnp.maximum(n, 1.0)
    ym = jnp.sum(u * y, axis=0) / jnp.maximum(n, 1.0)
    dq, dy = (q - qm) * u, (y - ym) * u
    sqq = jnp.sum(dq * dq, axis=0)
    if predicted_var is not None:
        pv = jnp.where(u > 0, jnp.nan_to_num(jnp.asarray(predicted_var, y.dtype)), 0.0)
        sqq_true = sqq - jnp.sum(pv, axis=0) * (n - 1.0) / jnp.maximum(n, 1.0)
        good = (n > 2) & (sqq_true > 0.1 * sqq)
        sqq = sqq_true
    else:
        good = (n > 2) & (sqq > 0)
    sqq = jnp.where(good, sqq, 1.0)
    gain = jnp.sum(dq * dy, axis=0) / sqq
    offset = ym - gain * qm
    r = (dy - gain * dq) * u  # residuals
    scale = n / jnp.maximum(n - 2.0, 1.0)
    # sandwich of the centred problem: var(g) = sum dq^2 r^2 / sqq^2; offset = ym - g qm
    vg = scale * jnp.sum(dq * dq * r * r, axis=0) / sqq ** 2
    vm = scale * jnp.sum(r * r, axis=0) / jnp.maximum(n, 1.0) ** 2
    cgm = scale * jnp.sum(dq * r * r, axis=0) / (sqq * jnp.maximum(n, 1.0))
    vc = vm + qm * qm * vg - 2.0 * qm * cgm
    c1 = ym - qm  # the line of gain 1
    r1 = (dy - dq) * u
    v1 = scale * jnp.sum(r1 * r1, axis=0) / jnp.maximum(n, 1.0) ** 2
    nan = jnp.nan
    ok1 = n > 2
    sys = jnp.zeros((3,) + n.shape, y.dtype)
    if installation is not None:  # the coefficients' weights on the misfits y - q
        w1 = u / jnp.maximum(n, 1.0)  # offset1 = sum_t w1 (y - q)
        wg = dq / sqq  # gain - 1 = sum_t wg (y - q), on the corrected spread
        sys = jnp.stack([systematic_sd(wg, installation),
                         systematic_sd(w1 - qm * wg, installation),  # offset = ym - gain qm
                         systematic_sd(w1, installation)])
    vg, vc, v1 = vg + sys[0] ** 2, jnp.maximum(vc, 0.0) + sys[1] ** 2, v1 + sys[2] ** 2
    return Regression(gain=jnp.where(good, gain, nan), offset=jnp.where(good, offset, nan),
                      gain_se=jnp.where(good, jnp.sqrt(vg), nan),
                      offset_se=jnp.where(good, jnp.sqrt(vc), nan), n=n,
                      offset1=jnp.where(ok1, c1, nan), offset1_se=jnp.where(ok1, jnp.sqrt(v1), nan),
                      gain_sys=jnp.where(good, sys[0], nan),
                      offset_sys=jnp.where(good, sys[1], nan),
                      offset1_sys=jnp.where(ok1, sys[2], nan))


def grating_status(reg: Regression, ok: ArrayLike, alpha: float = ALPHA,
                   gain_tolerance: float = 0.0, offset_tolerance: float = 0.0):
    """Per grating, the status index (:data:`STATUSES`) and the larger of its two z-scores.

    A deviation is suspect where its z-score exceeds the two-sided normal quantile of
    alpha / (2 n_ok) (Bonferroni over the report) and it exceeds its tolerance (gain: |g - 1|,
    offset: |c| in mm/mm). A grating whose gain cannot be told (NaN: the record's load does not
    vary enough against its prediction's error) is still tested for an offset, the line of gain
    1's. Pure jnp.
    """
    ok = jnp.asarray(ok, bool) & jnp.isfinite(reg.offset1)
    ok_g = ok & jnp.isfinite(reg.gain)  # the load varies enough to tell a gain
    n_ok = jnp.maximum(jnp.sum(ok), 1)
    crit = -jsp.ndtri(alpha / (4.0 * n_ok))  # P(|N(0, 1)| > crit) = alpha / (2 n_ok)
    zg = jnp.where(ok_g, jnp.abs(reg.gain - 1.0) / reg.gain_se, 0.0)
    sg = ok_g & (zg > crit) & (jnp.abs(reg.gain - 1.0) > gain_tolerance)
    c, c_se = chosen_offset(reg, sg)
    zc = jnp.abs(c) / c_se
    sc = ok & (zc > crit) & (jnp.abs(c) > offset_tolerance)
    status = jnp.where(~ok, 4, jnp.where(sg & sc, 3, jnp.where(sc, 2, jnp.where(sg, 1, 0))))
    z = jnp.where(ok, jnp.maximum(jnp.where(sg, zg, 0.0), jnp.where(sc, zc, 0.0)), 0.0)
    return status, z


def chosen_offset(reg: Regression, gain_suspect: ArrayLike):
    """The offset and its standard error a report gives: the line of gain 1's where the gain
    is not suspect (nested models: the sound gain is 1, and that offset does not carry the
    gain's scatter), the free line's where it is."""
    gs = jnp.asarray(gain_suspect, bool)
    return (jnp.where(gs, reg.offset, reg.offset1), jnp.where(gs, reg.offset_se, reg.offset1_se))


def unobservable_blocks(pb: PatternBasis, missing: ArrayLike | None = None) -> list:
    """The labels of the sections whose gratings cannot be calibrated: without the gratings
    ``missing`` (n_sites,) bool, no spare reading to predict one grating from the others."""
    missing = np.zeros(pb.n_sites, bool) if missing is None else np.asarray(missing, bool)
    out = []
    for b, blk in enumerate(pb.blocks):
        A = pb.A_check[b] if pb.A_check else blk.A
        n_read = int(np.sum(~missing[blk.sites]))
        if n_read <= A.shape[1]:
            out.append(f"{block_label(blk)} ({n_read} gratings read for {A.shape[1]} "
                       "parameters)")
    return out


def calibrate(pb: PatternBasis, record: ArrayLike, variances: ArrayLike | None = None,
              alpha: float = ALPHA, gain_tolerance: float = 0.0,
              offset_tolerance: float = 0.0, max_excluded: int | None = None,
              missing: ArrayLike | None = None,
              installation: Installation | None = None) -> Calibration:
    """The gains and offsets of every grating from a record (module docstring).

    Args:
      pb: the layout's :class:`~jifem.inverse.patterns.PatternBasis`.
      record: (T, n_sites) strains, mm/mm; rows with a NaN cell are left out.
      variances: optional (T, n_sites) each reading's error variance, (mm/mm)^2 (the residual
        test's :func:`jifem.uncertainty.residuals.reading_variances`): a prediction's error
        variance, sum_k L_jk^2 v_k, is taken off its spread (:func:`regress`). Without it the
        gains of gratings whose prediction is uncertain are biased towards 0.
      alpha: significance of the report, in (0, 1).
      gain_tolerance: |g - 1| a sound grating may show besides what the standard errors
        allow (default 0: significance alone).
      offset_tolerance: |c|, mm/mm, likewise (default 0).
      max_excluded: most gratings taken out of the predictions (default: as many as keep a
        spare reading in every section); each the record's best explanation
        (:func:`next_excluded`, with ``variances``; the largest z-score without).
      missing: optional (n_sites,) bool, gratings not read (``[strains] drop``): left out of
        every prediction and not calibrated; their cells may be NaN.
      installation: optional :class:`Installation` (its ``L`` is replaced by each round's
        predictions; its rows those of ``record``): a record of one installation, whose
        misplaced gratings bend every sound grating's misfit the same way in every sample; the
        systematic part this puts into each gain and offset (the perturbation model's, as in
        the residual test) joins their standard errors, so a sound installation's misfit is
        not called a fault (:func:`regress`). Without it the record's scatter alone.

    Returns:
      :class:`Calibration`.

    Raises:
      ValueError: alpha outside (0, 1), fewer than 3 complete samples, or no section with a
        spare reading (naming the sections).
    """
    if not 0.0 < alpha < 1.0:
        raise ValueError(f"the calibration's significance alpha must lie in (0, 1), got {alpha}")
    missing = np.zeros(pb.n_sites, bool) if missing is None else np.asarray(missing, bool)
    eps = np.where(missing, 0.0, np.asarray(record, float))
    full = np.all(np.isfinite(eps), axis=1)
    eps = eps[full]
    v = None if variances is None else jnp.asarray(np.asarray(variances, float)[full])
    if installation is not None:
        installation = installation._replace(jac=jnp.asarray(installation.jac)[full],
                                             eps=jnp.asarray(eps))
    if eps.shape[0] < 3:
        raise ValueError(f"a calibration needs at least 3 complete samples (rows without an "
                         f"empty cell), got {eps.shape[0]}")
    excluded = missing.copy()
    loo = leave_one_out(pb, excluded)
    loo = loo._replace(ok=loo.ok & ~missing)
    if not np.any(np.asarray(loo.ok)):
        raise ValueError("no grating can be calibrated: every section has no spare reading ("
                         + "; ".join(unobservable_blocks(pb, missing)) + "); a calibration predicts each "
                         "grating from the others of its section")
    e = jnp.asarray(eps)
    limit = pb.n_sites if max_excluded is None else int(max_excluded) + int(missing.sum())
    v_all = None if v is None else reading_variance(v, installation)
    while True:
        L = jnp.nan_to_num(loo.L)
        pred = jnp.where(loo.ok, e @ L.T, jnp.nan)
        inst = None if installation is None else installation._replace(L=L)
        reg = regress(e, pred, None if v is None else v @ (L * L).T, None, inst)
        status, z = (np.asarray(a) for a in grating_status(reg, loo.ok, alpha, gain_tolerance,
                                                           offset_tolerance))
        z = np.where(excluded, 0.0, z)
        if int(excluded.sum()) >= limit or not np.any(z > 0):
            break
        trial = excluded.copy()
        trial[next_excluded(pb, eps, v_all, excluded, z)] = True
        nxt = leave_one_out(pb, trial)
        nxt = nxt._replace(ok=nxt.ok & ~missing)
        if not np.array_equal(np.asarray(nxt.ok), np.asarray(loo.ok)):
            break  # a section would lose its last spare reading
        excluded, loo = trial, nxt
    c, c_se = chosen_offset(reg, np.isin(status, (1, 3)))
    return Calibration(gain=np.asarray(reg.gain), offset=np.asarray(c),
                       gain_se=np.asarray(reg.gain_se), offset_se=np.asarray(c_se),
                       status=status, ok=np.asarray(loo.ok), excluded=excluded & ~missing,
                       samples=int(eps.shape[0]), alpha=float(alpha))


def reading_variance(variances: ArrayLike, installation: Installation | None = None) -> Array:
    """(T, n_sites) each reading's whole error variance, (mm/mm)^2: ``variances`` (the scatter)
    and, with an :class:`Installation`, its systematic part per sample, sum_k J_tik^2 var_d_ik
    + gauge_var eps_ti^2 (what the residual test of one sample sees, first order)."""
    v = jnp.asarray(variances)
    if installation is None:
        return v
    inst = installation
    return v + jnp.einsum("tik,ik->ti", jnp.asarray(inst.jac) ** 2, jnp.asarray(inst.var_d)) \
        + inst.gauge_var * jnp.asarray(inst.eps) ** 2


def next_excluded(pb: PatternBasis, record: ArrayLike, variances: ArrayLike | None,
                  excluded: ArrayLike, z: ArrayLike) -> int:
    """The grating :func:`calibrate` takes out of the predictions next: in the sections that hold
    a suspect (``z`` > 0, the z-scores of :func:`grating_status`), the one not yet ``excluded``
    whose persistent offset or gain error explains the record's residuals best (the largest |W|
    of :func:`jifem.uncertainty.residuals.record_w` over both kinds of fault, the residual test
    of each sample against ``variances`` (T, n_sites), (mm/mm)^2, :func:`reading_variance`). A faulty grating bends its
    neighbours' predictions, and where two gratings predict each other the neighbour's z-score
    can be the larger (its prediction the more precise); the record's w-test compares every
    grating under the same model. Without ``variances`` the largest z. numpy."""
    z = np.asarray(z)
    if variances is None:
        return int(np.argmax(z))
    excluded = np.asarray(excluded, bool)
    block = np.full(pb.n_sites, -1)
    for b, blk in enumerate(pb.blocks):
        block[blk.sites] = b
    chk = residual_check(pb, record, variances, missing=excluded)
    W = np.fmax(np.abs(record_w(chk)), np.abs(record_w(chk, record)))  # an offset or a gain
    cand = np.isin(block, block[z > 0]) & ~excluded & np.isfinite(W)
    return int(np.argmax(np.where(cand, W, -1.0))) if cand.any() else int(np.argmax(z))


def correct(eps: ArrayLike, cal: Calibration, which: ArrayLike | None = None,
            gains: bool = True) -> np.ndarray:
    """Readings corrected by a calibration: (eps - c) / g for the gratings ``which`` (n_sites,)
    bool (default the suspects: status 1-3; the others unchanged), the gain only where it is
    suspect (and ``gains``), the offset only where it is. (n, n_sites) mm/mm."""
    eps = np.asarray(eps, float)
    which = (np.isin(cal.status, (1, 2, 3)) if which is None else np.asarray(which, bool))
    g = np.where(which & gains & np.isin(cal.status, (1, 3)), cal.gain, 1.0)
    c = np.where(which & np.isin(cal.status, (2, 3)), cal.offset, 0.0)
    return (eps - c) / g


def report(cal: Calibration, names, pb: PatternBasis | None = None,
           missing: ArrayLike | None = None) -> dict:
    """The calibration as a JSON-able dict: per grating its name, status, ``reads_percent``
    (100 g: what fraction of what it should it reads), gain and its standard error, offset and
    its standard error in microstrain, and whether it was taken out of the others' predictions;
    with ``pb`` the sections that cannot be calibrated."""
    def num(a, k, scale=1.0):
        return None if not np.isfinite(a[k]) else float(a[k]) * scale

    rows = [dict(name=str(nm), status=STATUSES[int(cal.status[k])],
                 reads_percent=num(cal.gain, k, 100.0), gain=num(cal.gain, k),
                 gain_se=num(cal.gain_se, k), offset_microstrain=num(cal.offset, k, 1e6),
                 offset_se_microstrain=num(cal.offset_se, k, 1e6),
                 excluded_from_predictions=bool(cal.excluded[k]))
            for k, nm in enumerate(names)]
    out = dict(samples=cal.samples, alpha=cal.alpha,
               suspects=[r["name"] for r in rows if r["status"].startswith("suspect")],
               gratings=rows)
    if pb is not None:
        out["not_calibrated_sections"] = unobservable_blocks(pb, missing)
    return out
