"""Every study of the paper in one run (``jifem paper``): configuration, typed results and
:func:`run_studies`.

Studies: Table 1 (eigenvalue gaps), Tables 2-4 (noise-free reconstruction of C1-C4 under loads A,
B, C through the inverse operator), Tables 5-7 (robustness Monte Carlo), the placement search (the
paper's gap with 6 and 8 gratings, then the found layouts under the Tables 5-7 draws) and the wing
frame (Tables 8-9 on our own frame). Each study returns a NamedTuple: its JSON-able ``results``
(what ``results.json`` holds) and the arrays the figures need; :func:`paper_results` assembles the
JSON. :mod:`jifem.report` turns them into ``report.md`` and figures.
"""

from __future__ import annotations

import concurrent.futures
import datetime
import os
import sys
import time
from typing import Callable, NamedTuple

import jax
import numpy as np

from jifem import __version__, paper
from jifem.uncertainty import perturbation as pert
from jifem.config import x64_enabled
from jifem.paper.structures import wing_loads
from jifem.forward.recovery import chain_state
from jifem.paper.reference import CantileverReference, cantilever_reference
from jifem.forward.solve import solve
from jifem.frame import DOF_NAMES
from jifem.inverse import build_operator
from jifem.paper.structures import cantilever_inverse_frame
from jifem.placement import RefineConfig, SwarmConfig, make_problem, place
from jifem.placement.search import tube_rows
from jifem.placement.space import tube_space
from jifem.studies import cantilever as cstudy
from jifem.studies import wing as wstudy
from jifem.studies.table1 import table1

__all__ = ["PaperConfig", "paper_config", "NoiseFreeStudy", "RobustnessStudy", "PlacementStudy",
           "WingFrameStudy", "PaperStudies", "study_noise_free", "study_robustness",
           "study_placement", "study_wing", "run_studies", "paper_results"]


class PaperConfig(NamedTuple):
    """Sizes of every study.

    Attributes:
      quick: the smoke-test sizes (``jifem paper --quick``).
      seed: PRNG seed (every study derives its key from it).
      draws: Monte-Carlo draws of Tables 5-7 (paper: 1000).
      wing_draws: noisy draws per wing load step, layout and solve.
      wing_layouts: patterns on the wing's main spar.
      wing_elements: forward spar elements per wing section.
      n_elements: forward cantilever mesh (paper: 200).
      n_points: points along the cantilever for the deflection curves.
      placement: sizes of the placement search (n_swarms, n_particles, n_iterations,
        refine_steps, n_refine: :class:`~jifem.placement.configs.SwarmConfig` and
        :class:`~jifem.placement.configs.RefineConfig`).
    """

    quick: bool
    seed: int
    draws: int
    wing_draws: int
    wing_layouts: tuple
    wing_elements: int
    n_elements: int
    n_points: int
    placement: dict


def paper_config(quick: bool = False, seed: int = 0) -> PaperConfig:
    """Full sizes (paper's 1000 draws, PSO 4 swarms x 50 particles x 1000 iterations + refinement),
    or quick ones (200 draws, one tiny swarm) that finish in well under a minute."""
    if quick:
        return PaperConfig(quick=True, seed=seed, draws=200, wing_draws=16,
                           wing_layouts=("C3", "C4"), wing_elements=10, n_elements=paper.N_ELEMENTS,
                           n_points=23, placement=dict(n_swarms=1, n_particles=12, n_iterations=25,
                                                       refine_steps=0, n_refine=0))
    return PaperConfig(quick=False, seed=seed, draws=1000, wing_draws=200,
                       wing_layouts=("C3", "C4"), wing_elements=20, n_elements=paper.N_ELEMENTS,
                       n_points=45, placement=dict(n_swarms=4, n_particles=50, n_iterations=1000,
                                                   refine_steps=200, n_refine=8))


class NoiseFreeStudy(NamedTuple):
    """Tables 2-4.

    Attributes:
      results: {case: {"reference": {dof: value}, layout: {"ifem", "abs", "pct"} by dof}}, mm and
        rad (pct: percent, None where the reference is ~0).
      curves: {case: {"x": (n_points,) mm, "reference": (n_points, 3), layout: (n_points, 3)}}:
        u, v, w along the tube, mm.
      tip_operators: {layout: (6, n_sites)} tip rows of the operators (reused by the Monte Carlo).
    """

    results: dict
    curves: dict
    tip_operators: dict


class RobustnessStudy(NamedTuple):
    """Tables 5-7 (or the found layouts under the same draws).

    Attributes:
      results: {case: {layout: the ``jifem robustness --json`` statistics}}.
      errors: {case: {layout: (n_draws,) |(dv, dw)| tip errors, mm}}.
    """

    results: dict
    errors: dict


class PlacementStudy(NamedTuple):
    """The paper's placement search.

    Attributes:
      results: {"6": {...}, "8": {...}}: label, form, gap, layout rows, evaluations, sizes.
      histories: {label: (n_swarms, n_iterations) best gap per iteration}.
      sites: {"P6" | "P8": (sites, form)} of the found layouts.
    """

    results: dict
    histories: dict
    sites: dict


class WingFrameStudy(NamedTuple):
    """The wing frame (Tables 8-9 on our frame).

    Attributes:
      results: :func:`jifem.studies.wing.wing_json` plus "layouts", "elements_per_section",
        "n_gratings".
      s: (n_s,) positions along the main spar for the forward curves, mm.
      eval_x: (16,) RMSD node positions, mm.
      steps: {title: {"index", "line": (n_s, 3) forward u, v, w, "nodes": {layout: (16, 3)} iFEM,
        "reference_nodes": (16, 3)}} for the two load steps of the figure, mm.
    """

    results: dict
    s: np.ndarray
    eval_x: np.ndarray
    steps: dict


class PaperStudies(NamedTuple):
    """Everything :func:`run_studies` computed (see :func:`paper_results` for the JSON).

    Attributes:
      table1: :func:`jifem.studies.table1.table1`.
      noise_free, robustness, placement, wing: the studies.
      placement_robustness: the found layouts under the Tables 5-7 draws.
      meta: version, seed, sizes, JAX back end, date and study times (s).
    """

    table1: dict
    noise_free: NoiseFreeStudy
    robustness: RobustnessStudy
    placement: PlacementStudy
    placement_robustness: RobustnessStudy
    wing: WingFrameStudy
    meta: dict


def _dof_dict(v) -> dict:
    return {d: float(x) for d, x in zip(DOF_NAMES, np.asarray(v, float))}


# --------------------------------------------------------------------------- studies

def study_noise_free(reference: CantileverReference, n_points: int) -> NoiseFreeStudy:
    """Tables 2-4: exact strains at the nominal sites through the inverse operator, the path of
    ``jifem reconstruct`` (:func:`jifem.studies.cantilever.reconstruct_layout`), with
    ``n_points`` output points along the tube for the deflection curves."""
    frame = cantilever_inverse_frame()
    xs = np.linspace(0.0, paper.LENGTH, n_points)
    points = [(0, float(x)) for x in xs]
    layouts = cstudy.paper_layouts()
    ops = {n: build_operator(frame, s, f, points=points) for n, (s, f) in layouts.items()}
    results, curves = {}, {}
    for case in paper.LOAD_CASES:
        sol = reference.solutions[case]
        ref_curve = np.asarray(chain_state(reference.model, sol, reference.chain,
                                           xs).displacement_global)
        results[case] = {"reference": _dof_dict(reference.tip[case])}
        curves[case] = {"x": xs, "reference": ref_curve}
        for name in paper.LAYOUT_ORDER:
            rec = cstudy.reconstruct_layout(reference, case, layouts[name][0], ops[name])
            tip = cstudy.tip_result(rec.nodes[-1], reference.tip[case])
            results[case][name] = {"ifem": tip.ifem, "abs": tip.abs_error, "pct": tip.pct_error}
            curves[case][name] = np.asarray(rec.points[:, :3])
    tip_ops = {n: op.G[-6:] for n, op in ops.items()}  # the tip node's rows
    return NoiseFreeStudy(results=results, curves=curves, tip_operators=tip_ops)


def study_robustness(key, reference: CantileverReference, draws: int,
                     layouts: dict | None = None, operators: dict | None = None) -> RobustnessStudy:
    """Tables 5-7 (common random numbers: the same key for every case and layout).

    Args:
      key: PRNG key; reference: the forward reference of every load case; draws: per run.
      layouts: name -> (sites, form); default Table 1's C1-C4.
      operators: name -> (6, n_sites) tip operator (e.g. :class:`NoiseFreeStudy`'s).
    """
    layouts = cstudy.paper_layouts() if layouts is None else layouts
    runs = cstudy.run_layouts(key, reference, layouts, tuple(paper.LOAD_CASES), draws,
                              pert.Perturbation(), operators)
    results, errors = {}, {}
    for case, per in runs.items():
        results[case], errors[case] = {}, {}
        for name, (res, summ) in per.items():
            results[case][name] = cstudy.robustness_json(summ, case=case, layout=name,
                                                         draws=int(draws))
            errors[case][name] = np.asarray(cstudy.tip_error_norm(res))
    return RobustnessStudy(results=results, errors=errors)


def _stage_configs(sizes: dict) -> dict:
    """:func:`~jifem.placement.place`'s stage configs of :attr:`PaperConfig.placement` (its keys
    are the report's record of the sizes: results.json keeps them)."""
    return dict(swarm=SwarmConfig(sizes["n_swarms"], sizes["n_particles"], sizes["n_iterations"]),
                refine=RefineConfig(steps=sizes["refine_steps"], n_starts=sizes["n_refine"]))


def study_placement(key, sizes: dict) -> PlacementStudy:
    """The paper's search: maximise the eigenvalue gap with 6 (end) and 8 (distributed) gratings.

    Args:
      key: PRNG key (split into one per search); sizes: :attr:`PaperConfig.placement`.
    """
    out, hist, sites = {}, {}, {}
    for k, (n, form) in zip(jax.random.split(key, 2), ((6, "end"), (8, "distributed"))):
        r = place(k, "gap", make_problem(form), tube_space(n, form), **_stage_configs(sizes))
        label = f"P{n}"
        out[str(n)] = {"label": label, "form": form, "gap": float(r.value),
                       "pso_gap": float(r.pso_value), "layout": tube_rows(r.sites, paper.LENGTH),
                       "evaluations": int(r.evaluations), "seconds": float(r.seconds),
                       "paper_gap": paper.PAPER_GAP["C3" if n == 6 else "C4"], "sizes": sizes}
        hist[f"gap, {n} gratings ({form})"] = np.asarray(r.history)
        sites[label] = (r.sites, form)
    return PlacementStudy(results=out, histories=hist, sites=sites)


def study_wing(key, layouts, elements_per_section: int, draws: int) -> WingFrameStudy:
    """The wing frame: RMSD over 16 nodes, global vs sequential, with and without noise."""
    study = wstudy.make_wing_study(layouts=layouts, elements_per_section=elements_per_section)
    res = wstudy.run_wing(study, key, n_draws=draws)
    out = wstudy.wing_json(res)
    out["layouts"] = list(layouts)
    out["elements_per_section"] = int(elements_per_section)
    out["n_gratings"] = {n: int(study.sites[n][0].n_sites) for n in layouts}
    # Figure data: forward v along the main spar for two steps (as the paper's Figure 9).
    span = float(study.inverse.eval_x[-1])
    s = np.linspace(0.0, span, 81)
    steps = {}
    for i, (kind, label, kg) in enumerate(res.steps):
        if (kind, label) in (("tip", "v"), ("distributed", "iv")):
            sol = solve(study.model, wing_loads(study.wing, kind, kg))
            line = np.asarray(chain_state(study.model, sol, study.chain, s).displacement_global)
            steps[f"{kind} load {label} ({kg} kg)"] = {
                "index": i, "line": line,
                "nodes": {n: res.reconstructed[n, "global"][i] for n in layouts},
                "reference_nodes": res.reference[i]}
    return WingFrameStudy(results=out, s=s, eval_x=res.eval_x, steps=steps)


# --------------------------------------------------------------------------- the whole run

def _stderr(msg: str) -> None:
    print(msg, file=sys.stderr, flush=True)


def run_studies(config: PaperConfig, log: Callable[[str], None] = _stderr,
                workers: int | None = None) -> PaperStudies:
    """Run every study; log progress (one line per study with the elapsed time).

    Independent studies (Table 1; the cantilever chain forward -> Tables 2-4 -> Tables 5-7; the
    placement search; the wing) run on ``workers`` threads (default: the CPU count, at most 4):
    most of a quick run is XLA compilation, which runs outside the GIL. Every study has its own
    key, so the numbers do not depend on the scheduling.
    """
    t0 = time.perf_counter()
    key = jax.random.key(config.seed)
    k_rob, k_place, k_wing = jax.random.split(key, 3)
    seconds = {}
    workers = max(1, min(4, os.cpu_count() or 1)) if workers is None else int(workers)

    def timed(name, fn, *args):
        t = time.perf_counter()
        log(f"[{t - t0:7.1f} s] {name}: start")
        out = fn(*args)
        seconds[name] = time.perf_counter() - t
        log(f"[{time.perf_counter() - t0:7.1f} s] {name}: done in {seconds[name]:.1f} s")
        return out

    def cantilever():
        ref = timed("forward", cantilever_reference, config.n_elements, tuple(paper.LOAD_CASES))
        nf = timed("tables 2-4", study_noise_free, ref, config.n_points)
        rb = timed("tables 5-7", study_robustness, k_rob, ref, config.draws, None,
                   nf.tip_operators)
        return ref, nf, rb

    with concurrent.futures.ThreadPoolExecutor(workers) as pool:
        f_cant = pool.submit(cantilever)
        f_wing = pool.submit(timed, "wing", study_wing, k_wing, config.wing_layouts,
                             config.wing_elements, config.wing_draws)
        f_place = pool.submit(timed, "placement", study_placement, k_place, config.placement)
        f_t1 = pool.submit(timed, "table1", table1)
        t1 = f_t1.result()
        reference, noise_free, robustness = f_cant.result()
        placement = f_place.result()
        wing = f_wing.result()
    # The found layouts under the same perturbations (same key: common random numbers),
    # through the same inverse path (the plans equal C3's and C4's, so no new compilation).
    frame = cantilever_inverse_frame()
    points = [(0, float(x)) for x in np.linspace(0.0, paper.LENGTH, config.n_points)]
    ops = {n: build_operator(frame, s, f, points=points).G[-6:]
           for n, (s, f) in placement.sites.items()}
    placed = timed("placement robustness", study_robustness, k_rob, reference, config.draws,
                   placement.sites, ops)
    meta = {
        "version": __version__, "seed": int(config.seed), "x64": x64_enabled(),
        "quick": bool(config.quick), "draws": int(config.draws),
        "wing_draws": int(config.wing_draws), "n_elements": int(config.n_elements),
        "jax": jax.__version__, "backend": jax.default_backend(), "workers": workers,
        "date": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
        "seconds": seconds, "perturbation": {k: float(v) for k, v in
                                             pert.Perturbation()._asdict().items()},
    }
    return PaperStudies(table1=t1, noise_free=noise_free, robustness=robustness,
                        placement=placement, placement_robustness=placed, wing=wing, meta=meta)


def paper_results(studies: PaperStudies) -> dict:
    """The JSON-able results of every study (``results.json``): "table1", "noise_free",
    "robustness", "placement", "wing", "placement_robustness" and "meta"."""
    return {"table1": studies.table1, "noise_free": studies.noise_free.results,
            "robustness": studies.robustness.results, "placement": studies.placement.results,
            "wing": studies.wing.results,
            "placement_robustness": studies.placement_robustness.results, "meta": studies.meta}
