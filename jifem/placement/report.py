"""Placement runs as library functions: what ``jifem place`` computes, for a notebook to call.

:func:`place_model` searches a model file's frame (its members' forms a choice of the search,
the baseline a Table 1 pattern repeated or a layout file) and reports the layout on fresh draws
against the baseline on the same draws; :func:`tube_entries` reports a tube layout per load case
and tip dof. Both return plain dicts (the ``--json`` objects); the command line only parses and
prints.
"""

from __future__ import annotations

from typing import Callable

import jax
import jax.numpy as jnp
import numpy as np

from jifem.placement import baselines as bl
from jifem.placement import configs as cf
from jifem.placement import criteria as rc
from jifem.placement import presets
from jifem.placement import space as sp
from jifem.placement.problem import PlacementProblem, check_same_cases, model_problem
from jifem.placement.search import place_robust
from jifem.sensors import SENSOR_KINDS, join_sensors
from jifem.uncertainty.statistics import QUANTILE, over_draws, summarize_draws

__all__ = ["form_candidates", "place_model", "searched_sensors", "summarize_rmsd",
           "tube_entries"]


def summarize_rmsd(rmsd: np.ndarray, load_names, quantile: float = QUANTILE) -> dict:
    """{"rmsd": {dof: {"p95", "mean", "worst"}}, "per_load": [{"load", dof: {...}}]} of
    (n_loads, n_draws, 3) RMSD draws of u, v, w, mm
    (:func:`jifem.uncertainty.statistics.summarize_draws`); "rmsd" holds the worst load case of
    each statistic."""
    s = summarize_draws(rmsd, axis=1, quantile=quantile)
    p95, mean, worst = s.quantile, s.mean, s.worst
    per_load = [{"load": name, **{d: {"p95": float(p95[i, k]), "mean": float(mean[i, k]),
                                      "worst": float(worst[i, k])}
                                  for k, d in enumerate(rc.DOFS)}}
                for i, name in enumerate(load_names)]
    top = {d: {"p95": float(p95[:, k].max()), "mean": float(mean[:, k].max()),
               "worst": float(worst[:, k].max())} for k, d in enumerate(rc.DOFS)}
    return {"rmsd": top, "per_load": per_load}


def form_candidates(model, forms: str | None = None) -> list[tuple]:
    """The forms per member a search over ``model`` tries: ``None`` the model's and the end
    form on every member (the search chooses), ``"model"`` the model's, or one form for all."""
    n = model.frame.n_members
    if forms is None:
        return list(dict.fromkeys([tuple(model.forms), ("end",) * n]))
    if forms == "model":
        return [tuple(model.forms)]
    return [(forms,) * n]


def searched_sensors(model, request) -> tuple:
    """(model, templates, names): ``model`` without the ``[[sensors]]`` a search moves, and
    those (:class:`~jifem.sensors.PointSensors` or None, their names). For ``{kind: count}``
    the first ``count`` entries of each kind are moved (their direction, sigma and name kept);
    the others stay fixed, part of the problem (build time)."""
    request = dict(request or {})
    if not model.sensor_names or not request:
        return model, None, ()
    kinds = np.asarray(model.sensors.kind)
    moved = []
    for kind, count in request.items():
        rows = [i for i in range(kinds.size) if SENSOR_KINDS[int(kinds[i])] == kind]
        moved += rows[:int(count)]
    moved = sorted(moved)
    keep = [i for i in range(kinds.size) if i not in moved]

    def take(rows):
        if not rows:
            return None
        r = np.asarray(rows)
        return jax.tree_util.tree_map(lambda a: a if np.ndim(a) == 0 else a[r], model.sensors)

    names = tuple(model.sensor_names)
    rest = model._replace(sensors=take(keep), sensor_names=tuple(names[i] for i in keep))
    return rest, take(moved), tuple(names[i] for i in moved)


def place_model(model, n_gratings: int, key, *, forms: str | None = None,
                baseline: str = "paper", baseline_model=None, against: str = "entry",
                x_bounds_over_L=presets.FRAME_X_BOUNDS, n_tilted: int = 1,
                free_beta: bool = False, beta_bounds_deg=(0.0, 90.0), min_spacing: float = 0.0,
                splits: int | None = presets.FRAME_SPLITS, sizes: dict | None = None,
                report_draws: int = presets.REPORT_DRAWS, fail_safe: int = 0,
                progress: Callable[[int, float], None] | None = None,
                log: Callable[[str], None] | None = None, sensors: dict | None = None,
                sensor_x_bounds_over_L=(0.0, 1.0),
                deadline: float | None = None, init: str = "random",
                restarts: int = 0) -> dict:
    """Search a model file's frame for the layout of ``n_gratings`` that beats ``baseline``.

    The model's ``[[sensors]]`` are read by every layout (the baseline's too); ``sensors``
    (``{kind: count}``, e.g. ``{"displacement": 1}``) adds point sensors whose places are
    searched with the gratings: each copies the model's first entries of its kind (those are
    then moved, not fixed), else the defaults (:func:`jifem.placement.space.point_specs`,
    docs/sensor-kinds.md). The baseline does not read the searched ones.

    Args:
      model: :class:`~jifem.io.model_file.MonitorModel` with ``[[loads]]`` and
        ``[[points]]``. n_gratings: gratings over the whole frame. key: PRNG key.
      forms: the members' forms (:func:`form_candidates`).
      baseline: "paper" (C4 repeated when every member of the model is distributed, else C3),
        "C1".."C4" or a layout file; baseline_model: the model it is judged on (default
        ``model``; the same load cases and points).
      against: "entry" or "dof" (:func:`jifem.placement.criteria.robust_model`).
      x_bounds_over_L, n_tilted, free_beta, beta_bounds_deg, min_spacing: the layout space
        (:func:`jifem.placement.space.layout_spaces`).
      splits: member assignments (over every candidate form) searched in full, the best by a
        short analytic screen (None or 0: every one).
      sizes: the search's sizes, :data:`jifem.placement.presets.FRAME` by default (swarms,
        particles, iterations, refine, rounds, candidates, draws).
      report_draws: fresh Monte-Carlo draws of the report (of the intact layouts).
      fail_safe: K: the search scores each layout by its worst case over the loss of any K
        gratings (:class:`jifem.placement.criteria.RobustModel`'s ``fail_safe``).
      progress: ``progress(iterations_done, best_screened_value)``; log: ``log(line)`` at each
        stage (:func:`jifem.placement.search.place_robust`).
      sensors: searched point sensors per kind; sensor_x_bounds_over_L: their x bounds,
        fractions of their member's length (default the whole member).
      deadline, init, restarts: the search's (:func:`jifem.placement.search.place_robust`).

    Returns:
      The ``jifem place --model --json`` object without "seconds": {"best", "layout",
      "sensors" (with point sensors: the ``[[sensors]]`` entries, fixed then searched),
      "criteria", "evaluations"}, and under "_report" what the text output prints
      (the found and baseline RMSD summaries).

    Raises:
      ValueError: a model without loads or points, no baseline, a baseline model with other
        load cases, bounds or counts the space refuses.
    """
    size = dict(presets.FRAME, **(sizes or {}))
    model, templates, template_names = searched_sensors(model, sensors)
    structure = bl.structure_of(model)
    candidates = form_candidates(model, forms)
    if baseline == "none":
        raise ValueError("--model needs a --baseline layout to beat (C1..C4, a file or 'paper')")
    b = baseline
    if b == "paper":
        lead = tuple(model.forms) if forms in (None, "model") else candidates[0]
        b = "C4" if all(f == "distributed" for f in lead) else "C3"
    bmodel = model if baseline_model is None else baseline_model
    bstructure = structure if bmodel is model else bl.structure_of(bmodel)
    _, base, base_form = bl.resolve_layout(b, bstructure)
    problems = {f: model_problem(model, f) for f in candidates}
    problem = problems[candidates[0]]
    # The baseline in its own forms (C4: distributed), whatever forms the layouts get.
    fb = bl.layout_forms(bstructure, base, base_form)
    pb = (problems[tuple(fb)] if bmodel is model and tuple(fb) in problems
          else model_problem(bmodel, fb))
    check_same_cases(problem, pb, model.source or "model", bmodel.source or "baseline model")
    lo_s, hi_s = sensor_x_bounds_over_L
    specs = [s._replace(x_bounds_over_L=(float(lo_s), float(hi_s)))
             for s in sp.point_specs(sensors or {}, problem, templates, template_names)]
    spaces, space_problems, errors = [], [], []
    for f in candidates:
        try:
            found = sp.layout_spaces(model.frame, f, n_gratings, n_tilted=n_tilted,
                                     x_bounds_over_L=tuple(x_bounds_over_L),
                                     free_beta=free_beta, beta_bounds_deg=beta_bounds_deg,
                                     pieces=problem.pieces, min_spacing=min_spacing,
                                     point_sensors=specs)
        except ValueError as e:  # e.g. too few gratings for the distributed form
            errors.append(e)
            continue
        spaces += found
        space_problems += [problems[f]] * len(found)
    if not spaces:
        raise errors[0]
    k_search, k_report = jax.random.split(key)
    res = place_robust(k_search, problem, spaces, base, problems=space_problems,
                       against=against, n_spaces=splits or None, baseline_problem=pb,
                       progress=progress, log=log, deadline=deadline, init=init,
                       restarts=restarts, **cf.from_sizes(size),
                       model={"fail_safe": int(fail_safe)} if fail_safe else None)
    n_rep = max(int(report_draws), 1)
    problem = res.problem
    found = summarize_rmsd(_report_draws(res.sites, problem, k_report, n_rep, res.sensors),
                           problem.load_names)
    # The baseline on the same fresh draws, in its own forms.
    ref = summarize_rmsd(_report_draws(base, pb, k_report, n_rep), problem.load_names)
    dofs = rc.DOFS
    ratio = {d: found["rmsd"][d]["p95"] / ref["rmsd"][d]["p95"] for d in dofs}
    every = join_sensors(problem.sensors, res.sensors)
    rows = sp.sensor_rows(every, model.frame,
                          tuple(problem.sensor_names) + tuple(s.name for s in specs))
    return {"best": res.value,
            "layout": sp.layout_rows(res.sites, model.frame),
            **({"sensors": rows} if rows else {}),
            "criteria": {"worst_ratio_decided": res.value,
                         "worst_ratio_analytic": res.screened,
                         "worst_ratio_polished": res.polished, "against": against,
                         "beta": "free" if free_beta else "rule",
                         "p95_ratio_to_baseline": ratio, "baseline": b,
                         "baseline_model": (bmodel.source or "") if bmodel is not model
                         else (model.source or ""),
                         "rmsd_p95": {d: found["rmsd"][d]["p95"] for d in dofs},
                         "baseline_rmsd_p95": {d: ref["rmsd"][d]["p95"] for d in dofs},
                         "forms": list(problem.forms), "baseline_forms": list(fb),
                         "counts": list(res.space.counts),
                         "splits": len(spaces), "splits_searched": res.n_spaces,
                         "x_bounds_over_L": [float(v) for v in x_bounds_over_L],
                         "report_draws": n_rep, "search_seconds": res.seconds,
                         "passes": res.passes,
                         **({"fail_safe": int(fail_safe)} if fail_safe else {})},
            "evaluations": res.evaluations,
            **({"skipped": list(res.skipped)} if deadline is not None else {}),
            "_report": {"found": found, "baseline": ref, "baseline_name": b}}


def _report_draws(sites, problem: PlacementProblem, key, n_draws: int,
                  sensors=None) -> np.ndarray:
    fm = rc.robust_model(problem, np.asarray(sites.member), key, estimator="montecarlo",
                         n_draws=n_draws, sensors=sensors)
    return np.asarray(jax.jit(rc.rmsd_draws)(sites, fm)[0])


@jax.jit
def _tube_stats(sites, fm, pick, vw):
    """(statistic (n_loads, len(pick)) of |error| per entry, the worst load's statistic of the
    tip error norm |(dv, dw)|, usable) of one layout on model ``fm``'s draws; ``pick`` and ``vw``
    index its dofs (the entries', and v, w). Module level: one compilation per shape."""
    err, ok = rc.point_errors(sites, fm)  # (n_loads, n_draws, 1, n_dofs)
    mag = jnp.abs(err[:, :, 0, :])
    stat = over_draws(mag[..., pick], fm.statistic, fm.quantile)
    e = err[:, :, 0, vw]
    norm = jnp.sqrt(jnp.sum(e * e, axis=-1) + jnp.finfo(e.dtype).tiny)
    return stat, jnp.max(over_draws(norm, fm.statistic, fm.quantile)), ok


def tube_entries(sites, tube: PlacementProblem, key, n_draws: int, baseline, model_kw: dict,
                 dof_names=rc.DOF_NAMES) -> tuple[list[dict], dict]:
    """Per-entry rows {case, dof, value, reference, baseline} of a tube layout and its robust
    criteria {robust, robust_relative, robust_ratio (with a baseline)}, from one pass over
    ``n_draws`` fresh draws (the baseline on the same draws).

    Args:
      sites: the layout. tube: its one-member problem (the tip the point). key, n_draws: the
        fresh draws. baseline: the baseline layout or None. model_kw: ``robust_model``
        keywords (dofs, statistic, quantile).
    """
    dofs = tuple(rc.dof_indices(model_kw.get("dofs", (1, 2))))
    every = tuple(sorted(set(dofs) | {1, 2}))
    kw = dict(model_kw, dofs=every)
    fm = rc.robust_model(tube, np.asarray(sites.member), key, estimator="montecarlo",
                         n_draws=n_draws, **kw)
    pick = jnp.asarray([every.index(d) for d in dofs])
    vw = jnp.asarray([every.index(1), every.index(2)])
    stat, robust, ok = _tube_stats(sites, fm, pick, vw)
    stat = np.where(bool(ok), np.asarray(stat), np.nan)
    ref_all = (np.asarray(fm.reference)[np.asarray(tube.load_shape), 0, :]
               * np.asarray(tube.load_scale)[:, None])
    tip = ref_all[:, np.asarray(pick)]
    values = {"robust": float(robust) if bool(ok) else float("nan"),
              "robust_relative": float(np.max(stat / np.maximum(np.abs(tip),
                                                                np.finfo(float).tiny)))}
    base = None
    if baseline is not None:
        b_stat, _, b_ok = _tube_stats(baseline, fm, pick, vw)
        base = np.where(bool(b_ok), np.asarray(b_stat), np.nan)
        values["robust_ratio"] = float(np.max(stat / base))
    rows = [{"case": c, "dof": dof_names[d], "value": float(stat[i, j]),
             "reference": float(tip[i, j]),
             "baseline": None if base is None else float(base[i, j])}
            for i, c in enumerate(tube.load_names) for j, d in enumerate(dofs)]
    return rows, values
