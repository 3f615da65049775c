"""Robustness of the cantilever's layouts to misplaced gratings and noisy strains (paper Tables
5-7, docs/reference.md section 7).

Each draw misplaces every grating (dx ~ U[-0.05 L, 0.05 L], dtheta, dbeta ~ U[-9, 9] deg), reads
the forward model's exact strains at the actual sites (thin-wall shear flow), adds Gaussian noise
(3 sigma = 5 % of the value) and maps them through the fixed tip operator of the NOMINAL layout
(the solver assumes the nominal sites). The error of a draw is its tip value minus the forward
reference (the paper's ANSYS column).

"Worst case" (Tables 5-7): per dof, the draw with the largest |error| of that dof; the paper
reports the iFEM value of that draw, its absolute error and percentage error. We report the same,
plus the mean and the 95th percentile of the absolute and percentage errors over the draws.
Percentage errors are ``None`` (JSON null) where the reference is ~0 (u and theta_x here).
"""

from __future__ import annotations

import functools
import time
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from jifem import paper
from jifem._typing import Array
from jifem.forward.recovery import site_strains_on_chain
from jifem.frame import DOF_NAMES
from jifem.inverse import (InverseOperator, Reconstruction, build_operator,
                           cantilever_tip_operator, reconstruct)
from jifem.io.layout_file import resolve_layout
from jifem.paper.reference import CantileverReference, cantilever_reference
from jifem.paper.structures import cantilever_inverse_frame
from jifem.sensors import Sites
from jifem.uncertainty import perturbation as pert
from jifem.uncertainty.measured import check_uncertainty, setup_std
from jifem.uncertainty.readout import make_pieces, readout
from jifem.uncertainty.sampling import (MonteCarloSetup, draw_keys, draw_outputs, gather_draws,
                                        keyed_outputs, nominal_outputs)
from jifem.uncertainty.statistics import summarize_draws

__all__ = ["ZERO_REL", "cantilever_setup", "RobustnessResult", "run_robustness",
           "timed_robustness", "RobustnessSummary", "pct_scale", "summarize", "robustness_json",
           "run_layouts", "paper_layouts", "tip_error_norm", "robustness_case", "layout_strains",
           "forward_case", "TipResult", "tip_result", "reconstruct_layout", "reconstruct_tip"]

#: A reference value below this fraction of the largest of its kind (displacement or rotation)
#: counts as zero: its percentage error is undefined (None).
ZERO_REL = 1e-9


def cantilever_setup(reference: CantileverReference, case: str, sites: Sites,
                     form: str, G=None, sensors=None) -> MonteCarloSetup:
    """:class:`~jifem.uncertainty.sampling.MonteCarloSetup` of a layout under a load case: the
    tube is one member of one piece, from 0 to :data:`jifem.paper.LENGTH`
    (:func:`jifem.uncertainty.readout.readout`).

    Args:
      reference: from :func:`jifem.paper.reference.cantilever_reference`.
      case: load case name.
      sites: the nominal layout on the tube (member 0, x mm, rad).
      form: "end" or "distributed" section-strain form of the inverse fit.
      G: optional (6, n_sites) tip operator already built (e.g. the tip rows of
        :func:`jifem.inverse.build_operator`'s G); default
        :func:`jifem.inverse.cantilever_tip_operator`.
      sensors: optional :class:`~jifem.sensors.PointSensors` on the tube (then give ``G``, with
        their columns after the gratings').

    Raises:
      ValueError: unknown case or form, or a layout the tip operator cannot solve.
    """
    if case not in reference.solutions:
        raise ValueError(f"load case {case!r} not in the reference ({sorted(reference.solutions)})")
    if G is None:
        op = _tip_operator(sites.x, sites.theta, sites.beta, paper.section(), paper.material(),
                           form)
        if not bool(op.ok):
            raise ValueError(f"the layout cannot be solved with the {form!r} form (scaled "
                             f"condition number {float(op.cond):.3g})")
        G = op.G
    return readout(reference.model, reference.solutions[case], reference.chain, sites,
                   make_pieces([(0.0, paper.LENGTH)]), G, reference.tip[case], sensors)


@functools.partial(jax.jit, static_argnames=("form",))
def _tip_operator(x, theta, beta, section, material, form):
    """The inverse developer's cheap tip path, under one jit (eager op-by-op is slow to start)."""
    return cantilever_tip_operator(x, theta, beta, length=paper.LENGTH, section=section,
                                   material=material, form=form)


class RobustnessResult(NamedTuple):
    """Draws of one robustness run.

    Attributes:
      values: (n_draws, 6) reconstructed tip of each draw, mm and rad.
      errors: (n_draws, 6) values - reference.
      reference: (6,) forward tip values.
      nominal: (6,) noise-free reconstruction (nominal sites, exact strains).
    """

    values: Array
    errors: Array
    reference: Array
    nominal: Array


def run_robustness(key: Array, setup: MonteCarloSetup, perturbation=None,
               n_draws: int = 1000) -> RobustnessResult:
    """Monte Carlo of one layout under one load case (vmapped draws, one jit per shape).

    Args:
      key: PRNG key (``jax.random.key(seed)``), split into one key per draw.
      setup: from :func:`cantilever_setup`.
      perturbation: perturbation parameters; default the paper's eq. 29 model.
      n_draws: number of draws (paper: 1000).

    Returns:
      :class:`RobustnessResult`.

    Examples:
      >>> import jax
      >>> from jifem.paper.reference import cantilever_reference
      >>> ref = cantilever_reference(20, cases=("A",))
      >>> setup = cantilever_setup(ref, "A", paper.layout_sites("C3"), "end")
      >>> run_robustness(jax.random.key(0), setup, n_draws=8).values.shape
      (8, 6)

    References:
      Zhao et al. 2018, eq. 29 and Tables 5-7.
    """
    perturbation = pert.Perturbation() if perturbation is None else perturbation
    return _robustness_result(setup, draw_outputs(key, setup, perturbation, int(n_draws)))


def _robustness_result(setup: MonteCarloSetup, values: Array) -> RobustnessResult:
    return RobustnessResult(values=values, errors=values - setup.reference,
                            reference=setup.reference, nominal=nominal_outputs(setup))


def timed_robustness(key: Array, setup: MonteCarloSetup, perturbation=None,
                     n_draws: int = 1000) -> tuple[RobustnessResult, dict]:
    """:func:`run_robustness` with its timing, from one run of the draws.

    The draws are compiled ahead of time (``lower(...).compile()``), then run once: the first
    call of :func:`run_robustness` costs compilation plus one run, every later call one run.
    With several processes, each times its own block of the draws (the gather is not timed).

    Returns:
      (result, seconds): seconds = {"first_call": compilation + run, "steady_state": run}, s.
    """
    perturbation = pert.Perturbation() if perturbation is None else perturbation
    keys = draw_keys(key, n_draws)
    t0 = time.perf_counter()
    compiled = keyed_outputs.lower(keys, setup, perturbation).compile()
    t1 = time.perf_counter()
    values = jax.block_until_ready(compiled(keys, setup, perturbation))
    t2 = time.perf_counter()
    return (_robustness_result(setup, gather_draws(values, n_draws)),
            {"first_call": t2 - t0, "steady_state": t2 - t1})


class RobustnessSummary(NamedTuple):
    """Per-dof statistics of a :class:`RobustnessResult` (numpy, each (6,) in DOF_NAMES order).

    Attributes:
      worst_index: draw with the largest |error| of each dof.
      worst_value: reconstructed value of that draw, mm and rad.
      worst_abs, worst_pct: its absolute error and percentage error (NaN where reference ~ 0).
      mean_abs, mean_pct: mean over draws of |error| and of 100 |error| / |reference|.
      p95_abs, p95_pct: 95th percentiles of the same.
      reference, nominal: (6,) forward and noise-free reconstructed values.
      n_draws: number of draws.
    """

    worst_index: np.ndarray
    worst_value: np.ndarray
    worst_abs: np.ndarray
    worst_pct: np.ndarray
    mean_abs: np.ndarray
    mean_pct: np.ndarray
    p95_abs: np.ndarray
    p95_pct: np.ndarray
    reference: np.ndarray
    nominal: np.ndarray
    n_draws: int


def pct_scale(reference: np.ndarray) -> np.ndarray:
    """100 / |ref| per dof, NaN where |ref| is ~0 relative to the other dof of its kind."""
    ref = np.abs(np.asarray(reference, float))
    scale = np.full(ref.shape, np.nan)
    for kind in (slice(0, 3), slice(3, 6)):
        big = ref[kind].max() if ref[kind].size else 0.0
        r = ref[kind]
        scale[kind] = np.where(r > ZERO_REL * max(big, np.finfo(float).tiny),
                               100.0 / np.where(r > 0, r, 1.0), np.nan)
    return scale


def summarize(result: RobustnessResult) -> RobustnessSummary:
    """Worst case per dof, mean and p95 of the absolute and percentage errors (numpy;
    :func:`jifem.uncertainty.statistics.summarize_draws`)."""
    err = np.abs(np.asarray(result.errors, float))  # (n_draws, 6)
    vals = np.asarray(result.values, float)
    s = summarize_draws(err, axis=0)
    idx = s.worst_index
    scale = pct_scale(result.reference)
    return RobustnessSummary(
        worst_index=idx, worst_value=vals[idx, np.arange(err.shape[1])], worst_abs=s.worst,
        worst_pct=s.worst * scale, mean_abs=s.mean, mean_pct=s.mean * scale,
        p95_abs=s.quantile, p95_pct=summarize_draws(err * scale, axis=0).quantile,
        reference=np.asarray(result.reference, float), nominal=np.asarray(result.nominal, float),
        n_draws=int(err.shape[0]))


def _num(v) -> float | None:
    v = float(v)
    return v if np.isfinite(v) else None


def robustness_json(summary: RobustnessSummary, **extra) -> dict:
    """The ``jifem robustness --json`` object: "worst", "mean", "p95" per dof (plus ``extra``).

    ``worst[dof]`` = {"value", "abs", "pct", "draw"}; ``mean[dof]`` and ``p95[dof]`` =
    {"abs", "pct"}; pct is None where the reference is ~0. Extra top-level fields (case, layout,
    draws, seed, reference, nominal, ...) are added as given.
    """
    out = {
        "worst": {d: {"value": _num(summary.worst_value[i]), "abs": _num(summary.worst_abs[i]),
                      "pct": _num(summary.worst_pct[i]), "draw": int(summary.worst_index[i])}
                  for i, d in enumerate(DOF_NAMES)},
        "mean": {d: {"abs": _num(summary.mean_abs[i]), "pct": _num(summary.mean_pct[i])}
                 for i, d in enumerate(DOF_NAMES)},
        "p95": {d: {"abs": _num(summary.p95_abs[i]), "pct": _num(summary.p95_pct[i])}
                for i, d in enumerate(DOF_NAMES)},
        "reference": {d: float(summary.reference[i]) for i, d in enumerate(DOF_NAMES)},
        "nominal": {d: float(summary.nominal[i]) for i, d in enumerate(DOF_NAMES)},
    }
    out.update(extra)
    return out


def run_layouts(key: Array, reference: CantileverReference, layouts: dict,
                cases=tuple(paper.LOAD_CASES),
                n_draws: int = 1000, perturbation=None, operators: dict | None = None) -> dict:
    """Tables 5-7: every (case, layout) with common random numbers (the same key for all).

    Args:
      key: PRNG key, reused for every (case, layout) so that layouts meet the same draws.
      reference: from :func:`jifem.paper.reference.cantilever_reference`.
      layouts: name -> (sites, form).
      cases: load case names.
      operators: optional name -> (6, n_sites) tip operator (see :func:`cantilever_setup`).

    Returns:
      {case: {layout: (RobustnessResult, RobustnessSummary)}}.
    """
    out = {}
    for c in cases:
        out[c] = {}
        for name, (sites, form) in layouts.items():
            G = None if operators is None else operators.get(name)
            res = run_robustness(key, cantilever_setup(reference, c, sites, form, G),
                                 perturbation, n_draws)
            out[c][name] = (res, summarize(res))
    return out


def paper_layouts() -> dict:
    """name -> (sites, form) for Table 1's C1-C4."""
    return {n: (paper.layout_sites(n), paper.LAYOUT_FORM[n]) for n in paper.LAYOUT_ORDER}


def tip_error_norm(result: RobustnessResult) -> Array:
    """(n_draws,) Euclidean norm of the (v, w) tip error of each draw, mm (for histograms)."""
    return jnp.linalg.norm(result.errors[:, 1:3], axis=-1)



def robustness_case(case: str, layout: str, *, draws: int = 1000, seed: int = 0,
                    form: str | None = None, n_elements: int = paper.N_ELEMENTS,
                    gauge_sigma: float = 0.0, drift: float = 0.0,
                    reference: CantileverReference | None = None) -> dict:
    """One robustness run as the ``jifem robustness --json`` object (less the program's
    "x64", "version" and "units"): :func:`robustness_json` plus the run's inputs and its timing.

    Args:
      case: load case name; layout: "C1".."C4" or a layout file
        (:func:`jifem.io.layout_file.resolve_layout`); form: override of the layout's form.
      draws, seed: Monte-Carlo draws and PRNG seed (``jax.random.key(seed)``).
      n_elements: forward mesh (paper: 200); gauge_sigma: fraction; drift: mm/mm.
      reference: a prebuilt :class:`~jifem.paper.reference.CantileverReference` (reused).

    Raises:
      ValueError: draws < 1, an unknown case or an unusable layout.
    """
    if draws < 1:
        raise ValueError(f"--draws must be >= 1, got {draws}")
    name, sites, form, rows = resolve_layout(layout, form)
    reference = reference or cantilever_reference(n_elements, cases=(case,))
    setup = cantilever_setup(reference, case, sites, form)
    perturbation = pert.paper_perturbation(gauge_sigma=gauge_sigma, temperature_sigma=drift)
    res, seconds = timed_robustness(jax.random.key(seed), setup, perturbation, draws)
    return robustness_json(
        summarize(res), case=case, layout=name, form=form, rows=rows.tolist(), draws=int(draws),
        seed=int(seed), perturbation={k: float(v) for k, v in perturbation._asdict().items()},
        n_elements=int(np.asarray(reference.model.frame.members).shape[0]),
        paper_worst=paper.PAPER_WORST.get(case, {}).get(name), seconds=seconds)


# ------------------------------------------------------------------- noise-free (Tables 2-4)

def layout_strains(reference: CantileverReference, case: str, sites: Sites,
                   shear_model: str = "flow") -> Array:
    """Exact grating strains of the forward reference under ``case`` at sites on the tube
    (member 0, x mm, rad); (n_sites,), mm/mm. ``shear_model``: "flow" or "kinematic"."""
    return site_strains_on_chain(reference.model, reference.solutions[case], reference.chain,
                                 sites.x, sites.theta, sites.beta, shear_model)


def forward_case(case: str, elements: int = paper.N_ELEMENTS, layout: str | None = None,
                 shear_model: str = "flow") -> dict:
    """The ``jifem forward --json`` object (less its "units"): {"tip": {dof: value}} of the
    ``elements`` mesh under ``case`` (mm, rad), plus "strains" (mm/mm, one per site in layout
    order) at the sites of a Table 1 ``layout``."""
    reference = cantilever_reference(elements, cases=(case,))
    out = {"tip": dict(zip(DOF_NAMES, (float(v) for v in reference.tip[case])))}
    if layout is not None:
        eps = layout_strains(reference, case, paper.layout_sites(layout), shear_model)
        out["strains"] = [float(v) for v in eps]
    return out


class TipResult(NamedTuple):
    """Noise-free tip of the cantilever: iFEM, reference and errors, dicts by dof name (mm, rad).

    pct_error is 100 |ifem - ref| / |ref| (paper eq. 28), None where the reference is ~0
    (:func:`pct_scale`). std: the standard deviation of each reconstructed dof under the
    perturbation model (:func:`jifem.uncertainty.measured.setup_std`; mm, rad), or None when
    not asked for.
    """

    ifem: dict
    reference: dict
    abs_error: dict
    pct_error: dict
    std: dict | None = None


def tip_result(ifem: Array, reference: Array) -> TipResult:
    """:class:`TipResult` of a (6,) reconstructed tip against the (6,) forward tip."""
    ifem, ref = np.asarray(ifem, float), np.asarray(reference, float)
    err = np.abs(ifem - ref)
    pct = err * pct_scale(ref)

    def by_dof(a):
        return {d: (float(v) if np.isfinite(v) else None) for d, v in zip(DOF_NAMES, a)}

    return TipResult(ifem=by_dof(ifem), reference=by_dof(ref), abs_error=by_dof(err),
                     pct_error=by_dof(pct))


def reconstruct_layout(reference: CantileverReference, case: str, sites: Sites,
                       operator: InverseOperator, shear_model: str = "flow") -> Reconstruction:
    """Noise-free reconstruction (Tables 2-4): the reference's exact strains under ``case`` at
    the nominal ``sites`` through ``operator`` (built on
    :func:`jifem.paper.cantilever_inverse_frame` for those sites)."""
    return reconstruct(operator, layout_strains(reference, case, sites, shear_model))


def reconstruct_tip(case: str, layout: str, solve: str = "global",
                    n_elements: int = paper.N_ELEMENTS, shear_model: str = "flow",
                    reference: CantileverReference | None = None,
                    uncertainty: str | None = "full", perturbation=None) -> TipResult:
    """Tables 2-4: the ``jifem reconstruct --json`` object of a Table 1 ``layout`` under ``case``.

    One inverse element of 660 mm in the layout's form (:data:`jifem.paper.LAYOUT_FORM`),
    clamped at x = 0; strains from the forward reference of ``n_elements`` elements.

    Args:
      uncertainty: "full" (misplacement and noise), "noise" (noise alone) or None: the
        ``std`` of each tip dof (:func:`jifem.uncertainty.measured.setup_std`, through the
        same tip operator; mm, rad).
      perturbation: the perturbation model of ``std`` (default the paper's,
        :func:`jifem.uncertainty.perturbation.paper_perturbation`).

    Raises:
      ValueError: on an unknown layout, solve, shear model or uncertainty.
    """
    if uncertainty is not None:
        check_uncertainty(uncertainty)
    sites = paper.layout_sites(layout)
    reference = reference or cantilever_reference(n_elements, cases=(case,))
    op = build_operator(cantilever_inverse_frame(), sites, paper.LAYOUT_FORM[layout], solve=solve)
    rec = reconstruct_layout(reference, case, sites, op, shear_model)
    res = tip_result(rec.nodes[-1], reference.tip[case])
    if uncertainty is None:
        return res
    setup = cantilever_setup(reference, case, sites, paper.LAYOUT_FORM[layout], G=op.G[-6:])
    std = setup_std(setup, perturbation, uncertainty, shear_model)
    return res._replace(std={d: float(v) for d, v in zip(DOF_NAMES, np.asarray(std))})
