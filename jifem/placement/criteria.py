"""Robust criteria of a layout: the error of the reconstructed outputs under the perturbation
model, per load case and dof, over any structure (the paper's tube is a frame of one member).

For a nominal layout, every load case c and dof d read at the problem's evaluation points (by
default u, v, w in global axes; any of the six, rotations in rad) gets the statistic q_cd of

    RMSD_cd = sqrt(mean over the points of (reconstructed_d - forward_d)^2)   (mm or rad)

over the perturbations (misplacement and strain noise, :mod:`jifem.uncertainty.perturbation`):
its 95th percentile by default, or its mean, or the worst of N draws
(:func:`jifem.uncertainty.statistics.over_draws`). With one point (a tube's tip) the
RMSD is |error|, so q_cd is the paper's per-entry error statistic. The outputs are the inverse
operator's point values (global or sequential solve,
:func:`jifem.inverse.operator.inverse_operator`, differentiable in the sites); the chain of one
draw is :func:`jifem.uncertainty.sampling.outputs` of the setup
:func:`jifem.uncertainty.readout.readout` builds, the forward fields read along the
:func:`jifem.forward.member_chain.member_chain` of the inverse frame.

Two estimators: ``"montecarlo"`` (fixed draws, common random numbers; draw columns follow the
gratings' positions along the chain, ties by theta and beta, so the estimate does not depend on
the row order) and ``"analytic"`` (:func:`jifem.uncertainty.moments.setup_moments`, no
draws). The analytic quantile of the RMSD: for one point it is the folded quantile of |error|
(:func:`jifem.uncertainty.statistics.abs_quantile`; the mean:
:func:`jifem.uncertainty.statistics.folded_mean`); for several, RMSD^2 = mean(e^2) with e ~ N(b,
C) is matched by a scaled chi-square whose quantile is the Wilson-Hilferty one
(:func:`jifem.uncertainty.statistics.rmsd_over_moments`; the "mean" statistic then takes
sqrt(E RMSD^2), an upper bound).

Criteria (minimised, unit-free): :func:`worst_ratio` max_cd q_cd / q_cd(baseline), the worst
ratio to a baseline layout (the paper's pattern), and its soft maximum for gradients
(:func:`jifem.uncertainty.statistics.soft_max`). The
denominator per entry (``against``): ``"entry"`` the baseline's same entry; ``"dof"`` the
baseline's worst load case of the same dof (the wing study's measure: a load case whose errors are
small for both layouts does not bind); ``"reference"`` the RMS over the points of the forward
value itself (no baseline: the worst relative error). :func:`error_norm` is the criterion in mm:
the worst load case of the statistic of the RMS over the points of |error| over the dofs (for a
tube's tip and dofs v, w: |(dv, dw)|, the paper's tip error).

Fail-safe (``fail_safe = K``, :func:`loss_weights`): every statistic above is taken, entry by
entry, at its worst over the loss of any K gratings: the layout's operator without them is its
fits' parameters map times each section's fit without those rows
(:func:`lost_operators`, :mod:`jifem.inverse.patterns`; no solve repeated), and a loss that
leaves a section unobservable makes the statistic infinite. So the ratio criteria and
:func:`error_norm` score a layout by what it still does after any K gratings failed; the
baseline's denominators stay those of the intact baseline.

Point sensors (displacement, rotation; docs/sensor-kinds.md): the problem's fixed ones
(``PlacementProblem.sensors``) and a search's (``robust_model(..., sensors=)``,
:func:`with_sensors` at each z) are read by every layout: their columns of G, their exact
readings plus Gaussian noise of their own sigma (fixed standard draws ``sensor_z`` for the Monte
Carlo; analytic: their variance in the moments). Their noise does not scale with the load, so a
model with sensors evaluates every load case (not only each distinct load shape) with each
sensor's sigma divided by the case's multiple. Fail-safe does not take point sensors.
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np

from jifem._typing import Array
from jifem.forward.recovery import Chain
from jifem.forward.solve import ForwardModel, ForwardSolution
from jifem.frame import Frame
from jifem.inverse.operator import inverse_operator
from jifem.inverse.patterns import fit_blocks
from jifem.section_fits import fit_operator
from jifem.inverse.plan import InversePlan, make_plan
from jifem.optim.stored import stored_value
from jifem.placement.problem import PlacementProblem, piece_table
from jifem.sensors import PointSensors, Sites, join_sensors
from jifem.uncertainty import moments
from jifem.uncertainty import perturbation as pert
from jifem.uncertainty import sampling as mc
from jifem.uncertainty import statistics as st
from jifem.uncertainty.readout import Pieces, chain_positions, readout
from jifem.uncertainty.statistics import QUANTILE, SOFT_MAX_TAU, STATISTICS  # noqa: F401

__all__ = ["ESTIMATORS", "DOF_NAMES", "DOFS", "AGAINST", "RobustModel", "robust_model",
           "loss_weights", "check_fail_safe", "lost_operators", "dof_indices", "rmsd_statistics", "point_errors", "rmsd_draws", "entry_ratios",
           "worst_ratio", "soft_worst_ratio", "error_norm", "error_norm_draws", "with_sensors"]

ESTIMATORS = ("analytic", "montecarlo")
#: Names of the six dofs read at a point (global axes).
DOF_NAMES = ("u", "v", "w", "theta_x", "theta_y", "theta_z")
#: Dofs of a frame's RMSD by default (global u, v, w).
DOFS = ("u", "v", "w")
#: What each entry's statistic is divided by: the baseline's same entry, the baseline's worst
#: load case of the same dof, or the RMS of the forward value over the points.
AGAINST = ("entry", "dof", "reference")


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class RobustModel:
    """A robust criterion's model for one member assignment (a pytree).

    Attributes:
      estimator: "analytic" or "montecarlo" (static). plan: the inverse plan (static: which
        rows sit on which member).
      statistic: "quantile", "mean" or "max" over the perturbations (static).
      dofs: indices (0..5 = u, v, w, theta_x, theta_y, theta_z) of the dofs read at the points
        (static).
      worst_of: N of the "max" statistic (static): the Monte Carlo takes the largest of its
        draws; the analytic model its quantile N / (N + 1).
      against: what ``baseline`` holds (static): "entry", "dof" or "reference".
      quantile: the quantile of the "quantile" statistic (e.g. 0.95).
      inverse, model, solutions, chain: as in :class:`~jifem.placement.problem.PlacementProblem`.
      pieces: the inverse members' offsets along the chain and their pieces between joints
        (:class:`~jifem.uncertainty.readout.Pieces`,
        :func:`~jifem.placement.problem.piece_table`; the axial misplacement is a fraction of
        the length of the piece a grating lies on).
      reference: (n_shapes, n_points, n_dofs) forward values of the dofs, mm and rad.
      load_shape: (n_loads,) int; load_scale: (n_loads,), as in the problem.
      draws: fixed :class:`~jifem.uncertainty.perturbation.Draws` (n_draws, n_sites).
      perturbation: :class:`~jifem.uncertainty.perturbation.Perturbation`.
      baseline: (n_loads, n_dofs) the denominators of :func:`entry_ratios` (the baseline
        layout's statistic per entry, or per dof its worst over the load cases, broadcast; or
        the RMS of the forward values over the points), or None.
      fail_safe: K (static): every statistic at its worst over the loss of any K gratings
        (0: the intact layout).
      sensors: the point sensors every layout reads (the problem's fixed ones, then the
        searched ones: :func:`with_sensors`), or None.
      sensor_z: (n_draws, n_sensors) N(0, 1) noise of their readings (fixed draws), or None.
      n_fixed: how many of ``sensors`` are the problem's fixed ones (static).
    """

    estimator: str = dataclasses.field(metadata=dict(static=True))
    plan: InversePlan = dataclasses.field(metadata=dict(static=True))
    statistic: str = dataclasses.field(metadata=dict(static=True))
    dofs: tuple = dataclasses.field(metadata=dict(static=True))
    worst_of: int = dataclasses.field(metadata=dict(static=True))
    against: str = dataclasses.field(metadata=dict(static=True))
    quantile: Array
    inverse: Frame
    model: ForwardModel
    solutions: ForwardSolution
    chain: Chain
    pieces: Pieces
    reference: Array
    load_shape: Array
    load_scale: Array
    draws: pert.Draws
    perturbation: pert.Perturbation
    baseline: Array | None = None
    fail_safe: int = dataclasses.field(default=0, metadata=dict(static=True))
    sensors: PointSensors | None = None
    sensor_z: Array | None = None
    n_fixed: int = dataclasses.field(default=0, metadata=dict(static=True))


def with_sensors(fm: RobustModel, searched: PointSensors | None) -> RobustModel:
    """``fm`` with its searched point sensors replaced by ``searched`` (e.g. decoded from a
    search vector; traced x are fine): the same count, kinds and members as the model's plan."""
    if searched is None:
        return fm
    fixed = None
    if fm.n_fixed:
        fixed = jax.tree_util.tree_map(lambda a: a if jnp.ndim(a) == 0 else a[:fm.n_fixed],
                                       fm.sensors)
    return dataclasses.replace(fm, sensors=join_sensors(fixed, searched))


def check_fail_safe(fail_safe: int, n_sites: int | None = None) -> int:
    """``fail_safe`` as an int: K >= 0 (and below ``n_sites``); ValueError otherwise."""
    k = int(fail_safe)
    if k != fail_safe or k < 0:
        raise ValueError(f"fail_safe (--fail-safe) must be an integer >= 0, got {fail_safe!r}")
    if n_sites is not None and k >= n_sites:
        raise ValueError(f"fail_safe = {k}: a layout of {n_sites} gratings cannot lose {k}")
    return k


def loss_weights(n_sites: int, fail_safe: int) -> np.ndarray:
    """(n_cases, n_sites) 0/1 weights: one row per set of ``fail_safe`` gratings lost (0 there),
    every such set; one row of ones for ``fail_safe = 0``."""
    import itertools  # noqa: PLC0415

    k = check_fail_safe(fail_safe, n_sites if fail_safe else None)
    rows = [np.ones(n_sites)]
    if k:
        rows = []
        for lost in itertools.combinations(range(n_sites), k):
            w = np.ones(n_sites)
            w[list(lost)] = 0.0
            rows.append(w)
    return np.asarray(rows)


def lost_operators(plan: InversePlan, frame: Frame, sites: Sites, G: Array,
                   weights: Array) -> tuple[Array, Array]:
    """The operator rows ``G`` (n_out, n_sites) of the layout after each loss (pure jnp in the
    sites).

    G = G_par P with P the sections' fits (:mod:`jifem.inverse.patterns`); a lost grating is a
    zero weight of its row in its section's fit, so each loss's operator is G_par P_w.

    Args:
      plan, frame: the layout's inverse plan and frame. sites: the layout. G: its operator rows.
      weights: (n_cases, n_sites) 0/1 (:func:`loss_weights`).

    Returns:
      ((n_cases, n_out, n_sites) operators, (n_cases,) bool: every section still observable).
    """
    blocks = fit_blocks(plan, frame, sites.x, sites.theta, sites.beta)
    n = plan.n_sites
    n_par = sum(b.A.shape[1] for b in blocks)
    A_bd = jnp.zeros((n, n_par), G.dtype)
    start = 0
    for b in blocks:
        c = np.arange(start, start + b.A.shape[1])
        A_bd = A_bd.at[np.ix_(b.sites, c)].set(b.A)
        start += c.size
    G_par = G @ A_bd

    def one(w):
        P = jnp.zeros((n_par, n), G.dtype)
        ok = jnp.asarray(True)
        start = 0
        for b in blocks:
            c = np.arange(start, start + b.A.shape[1])
            fo = fit_operator(b.A, w[b.sites])
            keep = jnp.sum(w[b.sites]) >= b.A.shape[1]
            P = P.at[np.ix_(c, b.sites)].set(fo.P)
            ok = ok & fo.ok & keep
            start += c.size
        return G_par @ P, ok

    return jax.vmap(one)(jnp.asarray(weights, G.dtype))


def _worst_over_losses(stat_of_G, sites: Sites, fm: "RobustModel", G: Array, ok: Array):
    """``stat_of_G(G)`` (an array of statistics, larger is worse) at its entrywise worst over
    the losses of ``fm.fail_safe`` gratings (inf where a loss leaves a section unobservable);
    ``stat_of_G(G)`` itself for ``fail_safe = 0``."""
    if not fm.fail_safe:
        return stat_of_G(G), ok
    w = loss_weights(fm.plan.n_sites, fm.fail_safe)
    Gs, oks = lost_operators(fm.plan, fm.inverse, sites, G, w)
    stats = jax.vmap(stat_of_G)(Gs)
    bad = ~oks.reshape((-1,) + (1,) * (stats.ndim - 1))
    return jnp.max(jnp.where(bad, jnp.inf, stats), axis=0), ok


def dof_indices(dofs) -> tuple[int, ...]:
    """Dof indices of names ("u", "v", ..., "theta_z") or indices (build time).

    Raises:
      ValueError: an unknown name, a repeated dof, or none.
    """
    out = []
    for d in dofs:
        if isinstance(d, str):
            if d not in DOF_NAMES:
                raise ValueError(f"unknown dof {d!r}; choose from {list(DOF_NAMES)}")
            d = DOF_NAMES.index(d)
        if not 0 <= int(d) < 6:
            raise ValueError(f"dof index {d} outside 0..5")
        out.append(int(d))
    if not out or len(set(out)) != len(out):
        raise ValueError(f"dofs: need distinct dofs, got {list(dofs)}")
    return tuple(out)


@stored_value  # its draws and baseline statistics are data: a second command loads them
def robust_model(problem: PlacementProblem, site_member, key=None, *,
                 estimator: str = "analytic", n_draws: int = 1000,
                 quantile: float = QUANTILE, statistic: str = "quantile",
                 worst_of: int = 1000, dofs=DOFS,
                 perturbation: pert.Perturbation | None = None, baseline=None,
                 against: str = "entry", baseline_problem: PlacementProblem | None = None,
                 draws: pert.Draws | None = None, fail_safe: int = 0,
                 sensors: PointSensors | None = None) -> RobustModel:
    """A :class:`RobustModel` for layouts whose rows sit on ``site_member`` (build time).

    Args:
      problem: :class:`~jifem.placement.problem.PlacementProblem`.
      site_member: (n_sites,) inverse member of every row, grouped by member.
      key: PRNG key of the Monte-Carlo draws (needed for "montecarlo"; also the baseline's).
      estimator: "analytic" or "montecarlo". n_draws: Monte-Carlo draws.
      quantile: of the RMSD over the perturbations, in (0, 1). statistic: "quantile", "mean"
        or "max" (the worst of ``worst_of`` draws).
      dofs: the dofs read at the points (names or indices; default u, v, w).
      perturbation: default the paper's eq. 29.
      baseline: a baseline layout (:class:`~jifem.sensors.Sites`, grouped by member): its
        statistic per entry, same estimator and draws, is the denominator of
        :func:`worst_ratio` (``against`` "entry" or "dof").
      against: "entry" (each entry against the baseline's same entry), "dof" (against the
        baseline's worst load case of the same dof) or "reference" (against the RMS over the
        points of the forward value; no baseline needed).
      baseline_problem: the problem the baseline is evaluated on, when its forms differ from
        ``problem``'s (e.g. C4 in the distributed form against layouts fitted in the end form);
        the same structure, load cases and points. Default ``problem``.
      draws: fixed draws to reuse (their count of sites must match), instead of drawing
        ``n_draws`` from ``key``.
      fail_safe: K: every statistic at its worst over the loss of any K gratings (the baseline
        is judged intact).
      sensors: the searched point sensors (nominal; their members, kinds, directions and
        sigmas fix the plan, their x is replaced at each layout by :func:`with_sensors`),
        read after the problem's fixed ones (``problem.sensors``). The baseline reads the fixed
        ones only.

    Raises:
      ValueError: an unknown estimator, statistic or ``against``, a quantile outside (0, 1),
        no key for the Monte Carlo, a member without enough gratings for its form, an
        unsolvable baseline, fail-safe with point sensors.
    """
    if estimator not in ESTIMATORS:
        raise ValueError(f"estimator must be one of {ESTIMATORS}, got {estimator!r}")
    if statistic not in STATISTICS:
        raise ValueError(f"statistic must be one of {STATISTICS}, got {statistic!r}")
    if against not in AGAINST:
        raise ValueError(f"against must be one of {AGAINST}, got {against!r}")
    if not 0.0 < quantile < 1.0:
        raise ValueError(f"quantile must lie in (0, 1), got {quantile}")
    if estimator == "montecarlo" and key is None and draws is None:
        raise ValueError("the Monte-Carlo estimator needs a PRNG key")
    key = jax.random.key(0) if key is None else key
    dofs = dof_indices(dofs)
    fail_safe = check_fail_safe(fail_safe, len(site_member) if fail_safe else None)
    if fail_safe and (sensors is not None or problem.sensors is not None):
        raise ValueError("fail-safe placement does not take point sensors yet (the losses' "
                         "operators are the gratings' fits); search without --fail-safe or "
                         "without [[sensors]] / --sensors")

    def build(member, base, problem=problem, fail_safe=0, searched=None):
        member = np.asarray(member, np.int32)
        if np.any(np.diff(member) < 0):
            raise ValueError("layouts must list their rows grouped by member, in order")
        dummy = Sites(x=np.zeros(member.size), theta=np.zeros(member.size),
                      beta=np.zeros(member.size), member=member)
        every = join_sensors(problem.sensors, searched)
        plan = make_plan(problem.inverse, dummy, problem.forms, elements=problem.elements,
                         points=list(problem.points), solve=problem.solve, sensors=every)
        f = jnp.result_type(float)
        d = draws
        if d is None or d.z.shape[1] != member.size:
            d = pert.draw(key, 1 if estimator == "analytic" else int(n_draws), member.size)
        sensor_z = None
        if every is not None:
            sensor_z = jax.random.normal(jax.random.fold_in(key, 1),
                                         (d.z.shape[0], every.n_sensors), f)
        n_fixed = 0 if problem.sensors is None else problem.sensors.n_sensors
        return RobustModel(
            estimator=estimator, plan=plan, statistic=statistic, dofs=dofs,
            worst_of=int(worst_of), against=against, quantile=jnp.asarray(quantile, f),
            inverse=problem.inverse, model=problem.model, solutions=problem.solutions,
            chain=problem.chain, pieces=piece_table(problem),
            reference=jnp.asarray(np.asarray(problem.reference)[..., list(dofs)], f),
            load_shape=jnp.asarray(problem.load_shape, jnp.int32),
            load_scale=jnp.asarray(problem.load_scale, f),
            draws=d,
            perturbation=pert.Perturbation() if perturbation is None else perturbation,
            baseline=base, fail_safe=fail_safe, sensors=every, sensor_z=sensor_z,
            n_fixed=n_fixed)

    base = None
    if against == "reference":
        ref = np.asarray(problem.reference)[..., list(dofs)]  # (n_shapes, n_points, n_dofs)
        rms = np.sqrt(np.mean(ref * ref, axis=1))[problem.load_shape]
        rms = rms * np.abs(problem.load_scale)[:, None]
        base = jnp.asarray(np.maximum(rms, np.finfo(float).tiny), jnp.result_type(float))
    elif baseline is not None:
        bm = build(np.asarray(baseline.member), None,
                   problem if baseline_problem is None else baseline_problem)
        stat, ok = jax.jit(rmsd_statistics)(baseline, bm)
        if not bool(ok):
            raise ValueError("the baseline layout cannot be solved with the members' forms")
        base = (stat if against == "entry"
                else jnp.broadcast_to(jnp.max(stat, axis=0), stat.shape))
    return build(site_member, base, fail_safe=fail_safe, searched=sensors)


def _analytic_rmsd(mom: moments.Moments, n_points: int, n_dofs: int, fm: RobustModel,
                   combined: bool = False) -> Array:
    """(n_dofs,) statistic of the RMSD of each dof from the output moments (outputs
    point-major); ``combined``: () of the RMS over the points of the error's norm over the
    dofs (sqrt(n_dofs) times the RMSD over every (point, dof) entry)."""
    p = (fm.quantile if fm.statistic == "quantile"
         else fm.worst_of / (fm.worst_of + 1.0))
    b = mom.bias.reshape(n_points, n_dofs)
    cov = mom.cov.reshape(n_points, n_dofs, n_points, n_dofs)
    if n_points == 1 and not combined:
        var = jnp.diagonal(cov[0, :, 0, :])
        if fm.statistic == "mean":
            return st.folded_mean(b[0], var)
        return st.abs_quantile(b[0], var, p, mom.kappa3.reshape(1, n_dofs)[0],
                               mom.kappa4.reshape(1, n_dofs)[0])
    if combined:
        n = n_points * n_dofs
        C = mom.cov.reshape(1, n, n)
        bd = mom.bias.reshape(1, n)
    else:
        C = jnp.moveaxis(jnp.diagonal(cov, axis1=1, axis2=3), -1, 0)  # (n_dofs, n_pts, n_pts)
        bd = b.T  # (n_dofs, n_points)
    out = st.rmsd_over_moments(bd, C, fm.statistic, p)
    return out[0] * jnp.sqrt(float(n_dofs)) if combined else out


def _point_G(op, fm: RobustModel) -> tuple[Array, int]:
    n_pts = op.G_points.shape[0]
    G = op.G_points[:, jnp.asarray(fm.dofs), :].reshape(n_pts * len(fm.dofs), -1)
    return G, n_pts


def _load_cases(fm: RobustModel, one) -> Array:
    """``one(solution, reference, sensors)`` of every load case, times the case's multiple of
    its load shape: (n_loads, ...). Without point sensors each distinct shape is evaluated
    once (the errors are linear in the load); with them every case, each sensor's sigma divided
    by the case's multiple (their noise does not grow with the load)."""
    if fm.sensors is None:
        out = jax.vmap(lambda sol, ref: one(sol, ref, None))(fm.solutions, fm.reference)
        out = out[fm.load_shape]
    else:
        idx = fm.load_shape
        sols = jax.tree_util.tree_map(lambda a: a[idx], fm.solutions)
        sig = fm.sensors.sigma[None, :] / fm.load_scale[:, None]
        out = jax.vmap(lambda sol, ref, sg: one(sol, ref, dataclasses.replace(
            fm.sensors, sigma=sg)))(sols, fm.reference[idx], sig)
    return out * fm.load_scale.reshape((-1,) + (1,) * (out.ndim - 1))


def _operator(sites: Sites, fm: RobustModel):
    return inverse_operator(fm.plan, fm.inverse, sites.x, sites.theta, sites.beta, fm.sensors)


def _analytic(sites: Sites, fm: RobustModel, combined: bool) -> tuple[Array, Array]:
    op = _operator(sites, fm)
    G0, n_pts = _point_G(op, fm)

    def stat_of(G):
        def one(sol, ref, sensors):
            setup = readout(fm.model, sol, fm.chain, sites, fm.pieces, G, ref, sensors)
            mom = moments.setup_moments(setup, fm.perturbation)
            return _analytic_rmsd(mom, n_pts, len(fm.dofs), fm, combined)

        return _load_cases(fm, one)

    return _worst_over_losses(stat_of, sites, fm, G0, op.ok)


def rmsd_statistics(sites: Sites, fm: RobustModel) -> tuple[Array, Array]:
    """The statistic of the RMSD of every dof per load case, and the layout's status.

    Args:
      sites: nominal layout, rows grouped by member as ``fm.plan`` (mm, rad).
      fm: :class:`RobustModel`.

    Returns:
      ((n_loads, n_dofs) statistic of the RMSD, mm or rad; () bool: the inverse operator is
      usable).
    """
    if fm.estimator == "analytic":
        return _analytic(sites, fm, combined=False)
    if fm.fail_safe:
        return _montecarlo_worst(sites, fm, lambda err: st.rmsd(err, axis=2))
    rmsd, ok = rmsd_draws(sites, fm)
    return st.over_draws(rmsd, fm.statistic, fm.quantile), ok


def _montecarlo_worst(sites: Sites, fm: RobustModel, reduce) -> tuple[Array, Array]:
    """The Monte-Carlo statistic of ``reduce(point errors)`` at its worst over the losses."""
    op = _operator(sites, fm)
    G0, n_pts = _point_G(op, fm)

    def stat_of(G):
        return st.over_draws(reduce(_errors_of(G, n_pts, sites, fm)), fm.statistic,
                             fm.quantile)

    return _worst_over_losses(stat_of, sites, fm, G0, op.ok)


def point_errors(sites: Sites, fm: RobustModel) -> tuple[Array, Array]:
    """Reconstructed minus forward values of the dofs at every point, draw and load case:
    ((n_loads, n_draws, n_points, n_dofs) mm or rad, () ok). Draw columns follow the gratings'
    positions along the chain, ties by theta then beta, so the rows' order does not matter."""
    op = _operator(sites, fm)
    G, n_pts = _point_G(op, fm)
    return _errors_of(G, n_pts, sites, fm), op.ok


def _errors_of(G: Array, n_pts: int, sites: Sites, fm: RobustModel) -> Array:
    """:func:`point_errors` through the operator rows ``G`` (n_pts n_dofs, n_sites)."""
    s = chain_positions(sites, fm.pieces)
    sg = jax.lax.stop_gradient
    rank = jnp.argsort(jnp.lexsort((sg(sites.beta), sg(sites.theta), sg(s))))
    d = fm.draws
    draws = pert.Draws(u=d.u[:, rank], z=d.z[:, rank], g=d.g[:, rank], tau=d.tau)

    def one(sol, ref, sensors):
        setup = readout(fm.model, sol, fm.chain, sites, fm.pieces, G, ref, sensors)
        out = mc.outputs(draws, setup, fm.perturbation, fm.sensor_z) - setup.reference
        return out.reshape(-1, n_pts, len(fm.dofs))

    return _load_cases(fm, one)


def rmsd_draws(sites: Sites, fm: RobustModel) -> tuple[Array, Array]:
    """RMSD (eq. 31) of every dof of every Monte-Carlo draw and load case: ((n_loads, n_draws,
    n_dofs) mm or rad, () ok), from :func:`point_errors`."""
    err, ok = point_errors(sites, fm)
    return st.rmsd(err, axis=2), ok


def error_norm_draws(sites: Sites, fm: RobustModel) -> tuple[Array, Array]:
    """RMS over the points of the error's norm over the dofs, per load case and draw:
    ((n_loads, n_draws) mm, () ok); for one point and dofs v, w: |(dv, dw)|."""
    err, ok = point_errors(sites, fm)
    return _norm_over_points(err), ok


def _norm_over_points(err: Array) -> Array:
    sq = jnp.mean(jnp.sum(err * err, axis=-1), axis=-1)
    return jnp.sqrt(sq + jnp.finfo(err.dtype).tiny)


def error_norm(sites: Sites, fm: RobustModel) -> Array:
    """The robust criterion in mm (minimise): the worst load case of the statistic of
    :func:`error_norm_draws` (analytic: its Wilson-Hilferty quantile); NaN where the layout
    cannot be solved."""
    if fm.estimator == "analytic":
        stat, ok = _analytic(sites, fm, combined=True)
    elif fm.fail_safe:
        stat, ok = _montecarlo_worst(sites, fm, _norm_over_points)
    else:
        norm, ok = error_norm_draws(sites, fm)
        stat = st.over_draws(norm, fm.statistic, fm.quantile)
    return jnp.where(ok, jnp.max(stat), jnp.nan)


def entry_ratios(sites: Sites, fm: RobustModel) -> tuple[Array, Array]:
    """q_cd / the model's denominator (``fm.baseline``): ((n_loads, n_dofs), () ok).

    Raises:
      ValueError: a model without a denominator (no baseline and not against the reference).
    """
    if fm.baseline is None:
        raise ValueError("the ratio criteria need a baseline layout or against='reference': "
                         "robust_model(..., baseline=sites)")
    stat, ok = rmsd_statistics(sites, fm)
    return stat / fm.baseline, ok


def worst_ratio(sites: Sites, fm: RobustModel) -> Array:
    """max over load cases and dofs of :func:`entry_ratios` (NaN where unsolvable)."""
    r, ok = entry_ratios(sites, fm)
    return jnp.where(ok, jnp.max(r), jnp.nan)


def soft_worst_ratio(sites: Sites, fm: RobustModel) -> Array:
    """Soft maximum (:func:`jifem.uncertainty.statistics.soft_max`, tau
    :data:`~jifem.uncertainty.statistics.SOFT_MAX_TAU`) of :func:`entry_ratios`: an upper bound
    of :func:`worst_ratio` within tau log(n_entries)."""
    r, ok = entry_ratios(sites, fm)
    return jnp.where(ok, st.soft_max(r), jnp.nan)
