"""Robust criteria over a whole frame: RMSD (paper eq. 31) of the reconstructed u, v, w at the
evaluation points, under the perturbation model, worst over the load cases.

For a nominal frame layout, every load case c and displacement dof d (u, v, w in global axes)
gets the statistic q_cd of

    RMSD_cd = sqrt(mean over the points of (reconstructed_d - forward_d)^2)   (mm)

over the perturbations (misplacement and strain noise, :mod:`jifem.perturbation`): its 95th
percentile by default. The outputs are the inverse operator's point displacements (global or
sequential solve, :func:`jifem.inverse.operator.inverse_operator`, differentiable in the sites);
the chain of one draw is :func:`jifem.montecarlo.outputs` on :class:`~jifem.montecarlo.
MonteCarloSetup` s built as the wing study builds them, the forward fields read along the
:func:`jifem.forward.member_chain.member_chain` of the inverse frame.

Two estimators: ``"montecarlo"`` (fixed draws, common random numbers; draw columns follow the
gratings' positions along the chain, ties by theta and beta, so the estimate does not depend on
the row order) and
``"analytic"`` (:func:`jifem.montecarlo.setup_moments`, no draws). The analytic quantile of the
RMSD: for one point it is the folded quantile of |error| (:func:`jifem.error_model.abs_quantile`,
so a one-member, one-point frame gives exactly the per-entry criterion's value); for several,
RMSD^2 = mean(e^2) with e ~ N(b, C) is matched by a scaled chi-square (mean (b.b + tr C) / n,
variance (2 tr C^2 + 4 b.Cb) / n^2) whose quantile is the Wilson-Hilferty one.

Criteria (minimised, unit-free): :func:`worst_ratio` max_cd q_cd / q_cd(baseline), the worst
ratio to a baseline layout (the paper's pattern repeated per section), and its soft maximum for
gradients. With ``against="dof"`` every entry is divided by the baseline's worst load case of its
dof instead, max_cd q_cd / max_c' q_c'd(baseline): for each of u, v, w the worst load case's
statistic against the baseline's worst (the wing study's measure); then a load case whose errors
are small for both layouts does not bind.
"""

from __future__ import annotations

import dataclasses
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from jifem import uncertainty as mc
from jifem.uncertainty import moments as error_model
from jifem.uncertainty import perturbation as pert
from jifem._typing import Array
from jifem.forward.member_chain import member_chain
from jifem.forward.recovery import Chain, chain_state
from jifem.forward.solve import ForwardModel, ForwardSolution, build_model, solve_batch
from jifem.forward.assembly import Loads
from jifem.frame import Frame, member_axes
from jifem.inverse.operator import inverse_operator
from jifem.inverse.plan import InversePlan, make_plan
from jifem.sensors import Sites

ESTIMATORS = ("analytic", "montecarlo")
#: Displacement dofs of the RMSD (global u, v, w).
DOFS = ("u", "v", "w")
#: What each entry's statistic is divided by: the baseline's same entry, or the baseline's worst
#: load case of the same dof.
AGAINST = ("entry", "dof")
#: Temperature of the soft maximum over entries (ratios, unit-free).
SOFT_MAX_TAU = 0.01


class FrameProblem(NamedTuple):
    """Everything about the structure a frame criterion needs (build once).

    Attributes:
      inverse: the inverse frame (the sites' members). forms, elements: per inverse member.
      points: (member, x_mm) evaluation points on the inverse frame. solve: "global" or
        "sequential".
      model: the forward model. solutions: its solutions, stacked over the distinct load
        shapes (load cases that are multiples of an earlier one share its shape: the chain is
        linear in the load, so their errors are that multiple of the shape's, draw by draw).
      load_names: names of the load cases. load_shape: (n_loads,) shape of each load case;
        load_scale: (n_loads,) its multiple of that shape.
      chain: the forward chain under the inverse frame; offsets: (n_inverse,) each inverse
        member's start along it, mm.
      reference: (n_shapes, n_points, 3) forward u, v, w at the points (global) under each
        shape, mm.
      pieces: per inverse member, its pieces' boundaries (0, joints..., L), mm
        (:func:`jifem.inverse.model_forward.member_pieces`): the axial misplacement is a
        fraction of the piece a grating lies on.
    """

    inverse: Frame
    forms: tuple
    elements: tuple
    points: tuple
    solve: str
    model: ForwardModel
    solutions: ForwardSolution
    load_names: tuple
    load_shape: np.ndarray
    load_scale: np.ndarray
    chain: Chain
    offsets: np.ndarray
    reference: np.ndarray
    pieces: tuple = ()


def load_shapes(loads) -> tuple[np.ndarray, np.ndarray, list]:
    """(shape index (n,), scale (n,), shape indices into ``loads``): load case i is
    scale[i] times the loads[shapes[shape[i]]] (to 1e-12), the first of its kind."""
    vecs = [np.concatenate([np.ravel(ld.nodal), np.ravel(ld.member_uniform)]) for ld in loads]
    shape, scale, firsts = [], [], []
    for v in vecs:
        for k, j in enumerate(firsts):
            u = vecs[j]
            c = float(v @ u) / max(float(u @ u), 1e-300)
            if np.linalg.norm(v - c * u) <= 1e-12 * max(np.linalg.norm(v), 1e-300) and c > 0:
                shape.append(k)
                scale.append(c)
                break
        else:
            shape.append(len(firsts))
            scale.append(1.0)
            firsts.append(len(shape) - 1)
    return np.asarray(shape), np.asarray(scale), firsts


def frame_problem(inverse: Frame, forms, points, forward: Frame, loads, load_names=None, *,
                  solve: str = "global", elements=None, pieces=None) -> FrameProblem:
    """Build a :class:`FrameProblem` (build time: forward factorisation and solutions).

    Args:
      inverse: inverse frame. forms: one name or one per member. points: (member, x_mm) list.
      forward: the forward mesh (every inverse member must lie along a chain of its members).
      loads: list of :class:`~jifem.forward.assembly.Loads` on ``forward``.
      load_names: their names (default "load0", ...).
      solve: "global" or "sequential". elements: inverse elements (None: the forms' default).
      pieces: per inverse member, its pieces' boundaries (0, ..., L) in mm (default: each
        member one piece; a model's are :func:`jifem.inverse.model_forward.model_pieces`).

    Raises:
      ValueError: no loads, no points, an inverse member with no forward chain along it, or
        pieces that do not run from 0 to the member's length.
    """
    if not loads:
        raise ValueError("a frame criterion needs at least one load case")
    if not points:
        raise ValueError("a frame criterion needs evaluation points")
    forms = (forms,) * inverse.n_members if isinstance(forms, str) else tuple(forms)
    elements = (None,) * inverse.n_members if elements is None else tuple(elements)
    model = build_model(forward)
    shape, scale, firsts = load_shapes(loads)
    distinct = [loads[j] for j in firsts]
    stacked = Loads(nodal=jnp.stack([jnp.asarray(ld.nodal) for ld in distinct]),
                    member_uniform=jnp.stack([jnp.asarray(ld.member_uniform) for ld in distinct]))
    sols = solve_batch(model, stacked)
    chain, offsets = member_chain(forward, inverse)
    pts = tuple((int(m), float(x)) for m, x in points)
    s = jnp.asarray([offsets[m] + x for m, x in pts])
    ref = jax.vmap(lambda sol: chain_state(model, sol, chain, s).displacement_global)(sols)
    names = tuple(load_names) if load_names is not None else tuple(
        f"load{i}" for i in range(len(loads)))
    L = np.asarray(member_axes(inverse, np)[0])
    pieces = (tuple((0.0, float(v)) for v in L) if pieces is None
              else tuple(tuple(float(b) for b in p) for p in pieces))
    if len(pieces) != inverse.n_members or any(
            len(p) < 2 or abs(p[0]) > 1e-9 * L[m] or abs(p[-1] - L[m]) > 1e-6 * L[m]
            or np.any(np.diff(p) <= 0) for m, p in enumerate(pieces)):
        raise ValueError("pieces: one increasing (0, ..., L) per inverse member, got "
                         f"{pieces}")
    return FrameProblem(inverse=inverse, forms=forms, elements=elements, points=pts, solve=solve,
                        model=model, solutions=sols, load_names=names, load_shape=shape,
                        load_scale=scale, chain=chain,
                        offsets=offsets, reference=np.asarray(ref), pieces=pieces)


def piece_table(problem: FrameProblem) -> tuple[np.ndarray, np.ndarray]:
    """(start along the chain (n_pieces,), length (n_pieces,)) of every piece, mm, in chain
    order (numpy)."""
    start, length = [], []
    for m, p in enumerate(problem.pieces):
        p = np.asarray(p)
        start += list(problem.offsets[m] + p[:-1])
        length += list(np.diff(p))
    return np.asarray(start), np.asarray(length)


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class FrameModel:
    """A frame criterion's model for one member assignment (a pytree).

    Attributes:
      estimator: "analytic" or "montecarlo" (static). plan: the inverse plan (static: which
        rows sit on which member).
      quantile: the quantile of the RMSD (e.g. 0.95).
      inverse, model, solutions, chain: as in :class:`FrameProblem`.
      offsets: (n_inverse,) mm. piece_start, piece_length: (n_pieces,) every piece's start
        along the chain and length, mm (:func:`piece_table`; the axial misplacement is a
        fraction of the length of the piece a grating lies on).
      reference: (n_shapes, n_points, 3) mm. load_shape: (n_loads,) int; load_scale:
        (n_loads,), as in :class:`FrameProblem`.
      draws: fixed :class:`~jifem.perturbation.Draws` (n_draws, n_sites).
      perturbation: :class:`~jifem.perturbation.Perturbation`.
      baseline: (n_loads, 3) the denominators of :func:`entry_ratios` (the baseline layout's
        statistic per entry, or per dof its worst over the load cases, broadcast), or None.
    """

    estimator: str = dataclasses.field(metadata=dict(static=True))
    plan: InversePlan = dataclasses.field(metadata=dict(static=True))
    quantile: Array
    inverse: Frame
    model: ForwardModel
    solutions: ForwardSolution
    chain: Chain
    offsets: Array
    piece_start: Array
    piece_length: Array
    reference: Array
    load_shape: Array
    load_scale: Array
    draws: pert.Draws
    perturbation: pert.Perturbation
    baseline: Array | None = None


def frame_model(problem: FrameProblem, site_member, key=None, *, estimator: str = "analytic",
                n_draws: int = 1000, quantile: float = mc.QUANTILE,
                perturbation: pert.Perturbation | None = None, baseline=None,
                against: str = "entry",
                baseline_problem: FrameProblem | None = None) -> FrameModel:
    """A :class:`FrameModel` for layouts whose rows sit on ``site_member`` (build time).

    Args:
      problem: :class:`FrameProblem`.
      site_member: (n_sites,) inverse member of every row, grouped by member.
      key: PRNG key of the Monte-Carlo draws (needed for "montecarlo"; also the baseline's).
      estimator: "analytic" or "montecarlo". n_draws: Monte-Carlo draws.
      quantile: of the RMSD over the perturbations, in (0, 1).
      perturbation: default the paper's eq. 29.
      baseline: a baseline layout (:class:`~jifem.sensors.Sites`, grouped by member): its
        statistic per entry, same estimator and draws, is the denominator of :func:`worst_ratio`.
      against: "entry" (each entry against the baseline's same entry) or "dof" (against the
        baseline's worst load case of the same dof).
      baseline_problem: the problem the baseline is evaluated on, when its forms differ from
        ``problem``'s (e.g. C4 in the distributed form against layouts fitted in the end form);
        the same structure, load cases and points. Default ``problem``.

    Raises:
      ValueError: an unknown estimator or ``against``, a quantile outside (0, 1), no key for the Monte Carlo,
        a member without enough gratings for its form, an unsolvable baseline.
    """
    if estimator not in ESTIMATORS:
        raise ValueError(f"estimator must be one of {ESTIMATORS}, got {estimator!r}")
    if against not in AGAINST:
        raise ValueError(f"against must be one of {AGAINST}, got {against!r}")
    if not 0.0 < quantile < 1.0:
        raise ValueError(f"quantile must lie in (0, 1), got {quantile}")
    if estimator == "montecarlo" and key is None:
        raise ValueError("the Monte-Carlo estimator needs a PRNG key")
    key = jax.random.key(0) if key is None else key

    def build(member, base, problem=problem):
        member = np.asarray(member, np.int32)
        if np.any(np.diff(member) < 0):
            raise ValueError("frame layouts must list their rows grouped by member, in order")
        dummy = Sites(x=np.zeros(member.size), theta=np.zeros(member.size),
                      beta=np.zeros(member.size), member=member)
        plan = make_plan(problem.inverse, dummy, problem.forms, elements=problem.elements,
                         points=list(problem.points), solve=problem.solve)
        f = jnp.result_type(float)
        start, length = piece_table(problem)
        return FrameModel(
            estimator=estimator, plan=plan, quantile=jnp.asarray(quantile, f),
            inverse=problem.inverse, model=problem.model, solutions=problem.solutions,
            chain=problem.chain, offsets=jnp.asarray(problem.offsets, f),
            piece_start=jnp.asarray(start, f), piece_length=jnp.asarray(length, f),
            reference=jnp.asarray(problem.reference, f),
            load_shape=jnp.asarray(problem.load_shape, jnp.int32),
            load_scale=jnp.asarray(problem.load_scale, f),
            draws=pert.draw(key, 1 if estimator == "analytic" else int(n_draws), member.size),
            perturbation=pert.Perturbation() if perturbation is None else perturbation,
            baseline=base)

    base = None
    if baseline is not None:
        bm = build(np.asarray(baseline.member), None,
                   problem if baseline_problem is None else baseline_problem)
        stat, ok = jax.jit(rmsd_statistics)(baseline, bm)
        if not bool(ok):
            raise ValueError("the baseline layout cannot be solved with the members' forms")
        base = (stat if against == "entry"
                else jnp.broadcast_to(jnp.max(stat, axis=0), stat.shape))
    return build(site_member, base)


def site_piece_lengths(s: Array, fm: FrameModel) -> Array:
    """(n_sites,) length of the piece at each chain position ``s`` (mm; no gradient)."""
    k = jnp.searchsorted(fm.piece_start, jax.lax.stop_gradient(s), side="right") - 1
    return fm.piece_length[jnp.clip(k, 0, fm.piece_length.shape[0] - 1)]


def _setup(sites: Sites, fm: FrameModel, G: Array, sol, ref) -> mc.MonteCarloSetup:
    member = jnp.asarray(sites.member)
    s = fm.offsets[member] + sites.x
    return mc.MonteCarloSetup(model=fm.model, solution=sol, chain=fm.chain, s=s,
                              theta=sites.theta, beta=sites.beta,
                              length=site_piece_lengths(s, fm), G=G, reference=ref.reshape(-1))


def _analytic_rmsd(mom: error_model.Moments, n_points: int, p: Array) -> Array:
    """(3,) quantile p of the RMSD of u, v, w from the output moments (outputs point-major)."""
    b = mom.bias.reshape(n_points, 3)
    cov = mom.cov.reshape(n_points, 3, n_points, 3)
    if n_points == 1:
        return error_model.abs_quantile(b[0], jnp.diagonal(cov[0, :, 0, :]), p,
                                        mom.kappa3.reshape(1, 3)[0], mom.kappa4.reshape(1, 3)[0])
    C = jnp.moveaxis(jnp.diagonal(cov, axis1=1, axis2=3), -1, 0)  # (3, n, n)
    bd = b.T  # (3, n)
    mean = (jnp.sum(bd * bd, -1) + jnp.trace(C, axis1=-2, axis2=-1)) / n_points
    var = (2.0 * jnp.sum(C * C, axis=(-2, -1))
           + 4.0 * jnp.einsum("di,dij,dj->d", bd, C, bd)) / n_points ** 2
    tiny = jnp.finfo(mean.dtype).tiny
    g = var / jnp.maximum(2.0 * mean, tiny)
    h = 2.0 * mean * mean / jnp.maximum(var, tiny)
    z = jax.scipy.special.ndtri(p)
    c = 2.0 / (9.0 * h)
    q = g * h * jnp.maximum(1.0 - c + z * jnp.sqrt(c), 0.0) ** 3
    return jnp.sqrt(jnp.maximum(q, tiny))


def rmsd_statistics(sites: Sites, fm: FrameModel) -> tuple[Array, Array]:
    """The statistic of the RMSD of u, v, w per load case, and the layout's status.

    Args:
      sites: nominal frame layout, rows grouped by member as ``fm.plan`` (mm, rad).
      fm: :class:`FrameModel`.

    Returns:
      ((n_loads, 3) quantile of the RMSD, mm; () bool: the inverse operator is usable).
    """
    if fm.estimator == "analytic":
        op = inverse_operator(fm.plan, fm.inverse, sites.x, sites.theta, sites.beta)
        n_pts = op.G_points.shape[0]
        G = op.G_points[:, :3, :].reshape(n_pts * 3, -1)

        def one(sol, ref):
            mom = mc.setup_moments(_setup(sites, fm, G, sol, ref), fm.perturbation)
            return _analytic_rmsd(mom, n_pts, fm.quantile)
        stat = jax.vmap(one)(fm.solutions, fm.reference)
        return stat[fm.load_shape] * fm.load_scale[:, None], op.ok
    rmsd, ok = rmsd_draws(sites, fm)
    return jnp.quantile(rmsd, fm.quantile, axis=1), ok


def point_errors(sites: Sites, fm: FrameModel) -> tuple[Array, Array]:
    """Reconstructed minus forward u, v, w at every point, draw and load case: ((n_loads,
    n_draws, n_points, 3) mm, () ok). Draw columns follow the gratings' positions along the
    chain, ties by theta then beta, so the rows' order does not matter."""
    op = inverse_operator(fm.plan, fm.inverse, sites.x, sites.theta, sites.beta)
    n_pts = op.G_points.shape[0]
    G = op.G_points[:, :3, :].reshape(n_pts * 3, -1)
    s = fm.offsets[jnp.asarray(sites.member)] + sites.x
    sg = jax.lax.stop_gradient
    rank = jnp.argsort(jnp.lexsort((sg(sites.beta), sg(sites.theta), sg(s))))
    d = fm.draws
    draws = pert.Draws(u=d.u[:, rank], z=d.z[:, rank], g=d.g[:, rank], tau=d.tau)

    def one(sol, ref):
        setup = _setup(sites, fm, G, sol, ref)
        return (mc.outputs(draws, setup, fm.perturbation) - setup.reference).reshape(-1, n_pts, 3)

    err = jax.vmap(one)(fm.solutions, fm.reference)
    return err[fm.load_shape] * fm.load_scale[:, None, None, None], op.ok


def rmsd_draws(sites: Sites, fm: FrameModel) -> tuple[Array, Array]:
    """RMSD (eq. 31) of u, v, w of every Monte-Carlo draw and load case: ((n_loads, n_draws, 3)
    mm, () ok), from :func:`point_errors`."""
    err, ok = point_errors(sites, fm)
    return jnp.sqrt(jnp.mean(err * err, axis=2)), ok


def entry_ratios(sites: Sites, fm: FrameModel) -> tuple[Array, Array]:
    """q_cd / q_cd(baseline): ((n_loads, 3), () ok)."""
    stat, ok = rmsd_statistics(sites, fm)
    return stat / fm.baseline, ok


def worst_ratio(sites: Sites, fm: FrameModel) -> Array:
    """max over load cases and u, v, w of :func:`entry_ratios` (NaN where unsolvable)."""
    r, ok = entry_ratios(sites, fm)
    return jnp.where(ok, jnp.max(r), jnp.nan)


def soft_worst_ratio(sites: Sites, fm: FrameModel) -> Array:
    """Soft maximum (log-sum-exp, tau = 0.01) of :func:`entry_ratios`: an upper bound of
    :func:`worst_ratio` within tau log(n_entries)."""
    r, ok = entry_ratios(sites, fm)
    return jnp.where(ok, SOFT_MAX_TAU * jax.nn.logsumexp(r / SOFT_MAX_TAU), jnp.nan)
