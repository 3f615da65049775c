"""``jifem paper``: run every study of the paper and write a report beside the paper's values.

Studies (in order): Table 1 (eigenvalue gaps), Tables 2-4 (noise-free reconstruction of C1-C4
under loads A, B, C through the inverse operator), Tables 5-7 (robustness Monte Carlo), the
placement search (the paper's gap with 6 and 8 gratings) and the wing frame (Tables 8-9 on our own
frame). :func:`run_studies` returns JSON-able results plus the arrays the figures need;
:func:`write_report` writes ``report.md``, ``results.json`` and the PNG figures.
"""

from __future__ import annotations

import concurrent.futures
import datetime
import json
import os
import pathlib
import sys
import time
from typing import Callable, NamedTuple

import jax
import numpy as np

from jifem import __version__, paper
from jifem import perturbation as pert
from jifem.config import x64_enabled
from jifem.forward.builders import wing_loads
from jifem.forward.recovery import chain_state
from jifem.forward.reference import CantileverReference, cantilever_reference
from jifem.forward.solve import solve
from jifem.jsonable import to_jsonable
from jifem.inverse import build_operator, cantilever_inverse_frame
from jifem.studies import cantilever as rstudy
from jifem.studies import wing as wstudy
from jifem.studies.table1 import table1

DOFS = rstudy.DOFS
LAYOUT_ORDER = ("C1", "C3", "C2", "C4")  # the paper's column order
CASES = ("A", "B", "C")
CASE_NAMES = {"A": "end-node loads (Tables 2, 5)", "B": "uniform loads (Tables 3, 6)",
              "C": "complex loads (Tables 4, 7)"}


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
      placement: keyword arguments of :func:`jifem.placement.place` (sizes).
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


def _stderr(msg: str) -> None:
    print(msg, file=sys.stderr, flush=True)


class _Clock:
    def __init__(self, log: Callable[[str], None]):
        self.t0 = time.perf_counter()
        self.log = log
        self.seconds = {}

    def __call__(self, study: str, msg: str) -> None:
        self.log(f"[{time.perf_counter() - self.t0:7.1f} s] {study}: {msg}")


def _dof_dict(v) -> dict:
    return {d: float(x) for d, x in zip(DOFS, np.asarray(v, float))}


# --------------------------------------------------------------------------- studies

def study_table1() -> dict:
    """Table 1 as ``jifem table1`` computes it."""
    return table1()


def study_noise_free(reference: CantileverReference, n_points: int) -> tuple[dict, dict, dict]:
    """Tables 2-4: exact strains at the nominal sites through the inverse operator, the path of
    ``jifem reconstruct`` (:func:`jifem.studies.cantilever.reconstruct_layout`), with
    ``n_points`` output points along the tube for the deflection curves.

    Returns:
      (results, curves, tip_operators): results[case][layout] = {"ifem", "abs", "pct"} per dof,
      plus results[case]["reference"]; curves[case] = {"x", "reference", layout: (n_points, 3)};
      tip_operators[layout] = (6, n_sites) tip rows of G (reused by the Monte Carlo).
    """
    frame = cantilever_inverse_frame()
    xs = np.linspace(0.0, paper.LENGTH, n_points)
    points = [(0, float(x)) for x in xs]
    layouts = rstudy.paper_layouts()
    ops = {n: build_operator(frame, s, f, points=points) for n, (s, f) in layouts.items()}
    results, curves = {}, {}
    for case in CASES:
        sol = reference.solutions[case]
        ref_curve = np.asarray(chain_state(reference.model, sol, reference.chain,
                                           xs).displacement_global)
        results[case] = {"reference": _dof_dict(reference.tip[case])}
        curves[case] = {"x": xs, "reference": ref_curve}
        for name in LAYOUT_ORDER:
            rec = rstudy.reconstruct_layout(reference, case, layouts[name][0], ops[name])
            tip = rstudy.tip_result(rec.nodes[-1], reference.tip[case])
            results[case][name] = {"ifem": tip.ifem, "abs": tip.abs_error, "pct": tip.pct_error}
            curves[case][name] = np.asarray(rec.points[:, :3])
    tip_ops = {n: op.G[-6:] for n, op in ops.items()}  # the tip node's rows
    return results, curves, tip_ops


def study_robustness(key, reference: CantileverReference, draws: int,
                     layouts: dict | None = None, operators: dict | None = None) -> tuple[dict, dict]:
    """Tables 5-7 (common random numbers: the same key for every case and layout).

    Returns:
      (results, errors): results[case][layout] = the ``jifem robustness --json`` object;
      errors[case][layout] = (n_draws,) |(dv, dw)| tip errors, mm.
    """
    layouts = rstudy.paper_layouts() if layouts is None else layouts
    runs = rstudy.run_layouts(key, reference, layouts, CASES, draws, pert.Perturbation(), operators)
    results, errors = {}, {}
    for case, per in runs.items():
        results[case], errors[case] = {}, {}
        for name, (res, summ) in per.items():
            results[case][name] = rstudy.robustness_json(summ, case=case, layout=name,
                                                         draws=int(draws))
            errors[case][name] = np.asarray(rstudy.tip_error_norm(res))
    return results, errors


def study_placement(key, sizes: dict) -> tuple[dict, dict]:
    """The paper's search: maximise the eigenvalue gap with 6 (end) and 8 (distributed) gratings.

    Returns:
      (results, extra): results = {"6": {...}, "8": {...}} or {"skipped": reason};
      extra = {"histories": {label: (n_swarms, n_iter)}, "sites": {label: (sites, form)}}.
    """
    try:
        from jifem.placement import layout_space, make_problem, place  # noqa: PLC0415
        from jifem.placement.layout import layout_rows  # noqa: PLC0415
    except ImportError as err:  # pragma: no cover - depends on the checkout
        return {"skipped": f"placement module not available ({err})"}, {}
    out, hist, sites = {}, {}, {}
    for k, (n, form) in zip(jax.random.split(key, 2), ((6, "end"), (8, "distributed"))):
        r = place(k, "gap", make_problem(form), layout_space(n), **sizes)
        label = f"P{n}"
        out[str(n)] = {"label": label, "form": form, "gap": float(r.value),
                       "pso_gap": float(r.pso_value), "layout": layout_rows(r.sites, paper.LENGTH),
                       "evaluations": int(r.evaluations), "seconds": float(r.seconds),
                       "paper_gap": paper.PAPER_GAP["C3" if n == 6 else "C4"], "sizes": sizes}
        hist[f"gap, {n} gratings ({form})"] = np.asarray(r.history)
        sites[label] = (r.sites, form)
    return out, {"histories": hist, "sites": sites}


def study_wing(key, layouts, elements_per_section: int, draws: int) -> tuple[dict, dict]:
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
    return out, {"s": s, "eval_x": res.eval_x, "steps": steps}


def run_studies(config: PaperConfig, log: Callable[[str], None] = _stderr,
                workers: int | None = None) -> tuple[dict, dict]:
    """Run every study; log progress (one line per study with the elapsed time).

    Independent studies (Table 1; the cantilever chain forward -> Tables 2-4 -> Tables 5-7; the
    placement search; the wing) run on ``workers`` threads (default: the CPU count, at most 4):
    most of a quick run is XLA compilation, which runs outside the GIL. Every study has its own
    key, so the numbers do not depend on the scheduling.

    Returns:
      (results, figdata): JSON-able results (with "meta") and the arrays for the figures.
    """
    clock = _Clock(log)
    key = jax.random.key(config.seed)
    k_rob, k_place, k_wing = jax.random.split(key, 3)
    results, figdata, seconds = {}, {}, {}
    workers = max(1, min(4, os.cpu_count() or 1)) if workers is None else int(workers)

    def timed(name, fn, *args):
        t = time.perf_counter()
        clock(name, "start")
        out = fn(*args)
        seconds[name] = time.perf_counter() - t
        clock(name, f"done in {seconds[name]:.1f} s")
        return out

    def cantilever():
        ref = timed("forward", cantilever_reference, config.n_elements, CASES)
        nf, curves, tip_ops = timed("tables 2-4", study_noise_free, ref, config.n_points)
        rb, errs = timed("tables 5-7", study_robustness, k_rob, ref, config.draws, None, tip_ops)
        return ref, nf, curves, rb, errs

    with concurrent.futures.ThreadPoolExecutor(workers) as pool:
        f_cant = pool.submit(cantilever)
        f_wing = pool.submit(timed, "wing", study_wing, k_wing, config.wing_layouts,
                             config.wing_elements, config.wing_draws)
        f_place = pool.submit(timed, "placement", study_placement, k_place, config.placement)
        f_t1 = pool.submit(timed, "table1", study_table1)
        results["table1"] = f_t1.result()
        reference, results["noise_free"], figdata["curves"], results["robustness"], \
            figdata["errors"] = f_cant.result()
        results["placement"], extra = f_place.result()
        results["wing"], figdata["wing"] = f_wing.result()
    figdata["placement"] = extra
    if extra.get("sites"):
        # The found layouts under the same perturbations (same key: common random numbers),
        # through the same inverse path (the plans equal C3's and C4's, so no new compilation).
        frame = cantilever_inverse_frame()
        points = [(0, float(x)) for x in np.linspace(0.0, paper.LENGTH, config.n_points)]
        ops = {n: build_operator(frame, s, f, points=points).G[-6:]
               for n, (s, f) in extra["sites"].items()}
        pr, pe = timed("placement robustness", study_robustness, k_rob, reference, config.draws,
                       extra["sites"], ops)
        results["placement_robustness"] = pr
        for case in CASES:
            figdata["errors"][case].update(pe[case])
    results["meta"] = {
        "version": __version__, "seed": int(config.seed), "x64": x64_enabled(),
        "quick": bool(config.quick), "draws": int(config.draws),
        "wing_draws": int(config.wing_draws), "n_elements": int(config.n_elements),
        "jax": jax.__version__, "backend": jax.default_backend(), "workers": workers,
        "date": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
        "seconds": seconds, "perturbation": {k: float(v) for k, v in
                                             pert.Perturbation()._asdict().items()},
    }
    return results, figdata


# --------------------------------------------------------------------------- writing

def _md(header, rows) -> str:
    lines = ["| " + " | ".join(map(str, header)) + " |",
             "|" + "|".join("---" for _ in header) + "|"]
    lines += ["| " + " | ".join(map(str, r)) + " |" for r in rows]
    return "\n".join(lines)


def _f(v, dof: str = "v") -> str:
    if v is None or (isinstance(v, float) and not np.isfinite(v)):
        return "-"
    return f"{v:.2f}" if dof in ("u", "v", "w") else f"{v:.4f}"


def _p(v) -> str:
    return "-" if v is None else f"{v:.1f}%"


def _paper_pct(value, ref) -> str:
    return "-" if abs(ref) < 1e-12 else f"{100 * abs(value - ref) / abs(ref):.1f}%"


def _section_table1(t1: dict) -> str:
    rows = [(n, t1[n]["form"], f"{t1[n]['gap']:.2f}", f"{t1[n]['paper_gap']:.2f}",
             f"{t1[n]['cond_scaled']:.3g}") for n in LAYOUT_ORDER]
    return ("## Table 1: eigenvalue gap of the layouts\n\n`jifem table1` (paper convention: mm, "
            "k2 = 0.531, rows in sensor order).\n\n"
            + _md(("layout", "form", "gap f(A)", "paper", "cond(AD)"), rows))


def _section_noise_free(nf: dict) -> str:
    parts = ["## Tables 2-4: noise-free reconstruction of the tip\n",
             "Exact forward strains (thin-wall shear flow) at the nominal gratings through the "
             "inverse operator, as `jifem reconstruct --case A --layout C3` computes them. Cells: "
             "ours / paper. Reference: our forward Timoshenko model (200 elements) / the paper's "
             "ANSYS. PE is '-' where the reference is 0."]
    for case in CASES:
        ref, pt = nf[case]["reference"], paper.PAPER_TIP[case]
        rows = [("reference", *[f"{_f(ref[d], d)} / {_f(pt[d], d)}" for d in DOFS])]
        for n in LAYOUT_ORDER:
            r, pi = nf[case][n], paper.PAPER_IFEM[case][n]
            rows.append((f"iFEM {n}", *[f"{_f(r['ifem'][d], d)} / {_f(pi[d], d)}" for d in DOFS]))
            rows.append((f"PE {n}", *[f"{_p(r['pct'][d])} / {_paper_pct(pi[d], pt[d])}"
                                      for d in DOFS]))
        parts.append(f"\n### Load {case}: {CASE_NAMES[case]}\n\n" + _md(("", *DOFS), rows))
    return "\n".join(parts)


def robustness_tables(rob_res: dict, layouts=LAYOUT_ORDER, paper_rows: bool = True) -> str:
    """Markdown of Tables 5-7 (worst case per dof, ours / paper) and of the mean and p95."""
    parts = []
    for case in CASES:
        pt = paper.PAPER_TIP[case]
        ref = rob_res[case][layouts[0]]["reference"]
        rows = [("reference", *[f"{_f(ref[d], d)} / {_f(pt[d], d)}" for d in DOFS])]
        for n in layouts:
            w = rob_res[case][n]["worst"]
            pw = paper.PAPER_WORST[case].get(n) if paper_rows else None
            cell = (lambda d: f"{_f(w[d]['value'], d)} / {_f(pw[d], d)}") if pw else \
                (lambda d: _f(w[d]["value"], d))
            rows.append((f"iFEM {n}", *[cell(d) for d in DOFS]))
            rows.append((f"AE {n}", *[(f"{_f(w[d]['abs'], d)} / {_f(abs(pw[d] - pt[d]), d)}"
                                       if pw else _f(w[d]["abs"], d)) for d in DOFS]))
            rows.append((f"PE {n}", *[(f"{_p(w[d]['pct'])} / {_paper_pct(pw[d], pt[d])}"
                                       if pw else _p(w[d]["pct"])) for d in DOFS]))
        stats = []
        for n in layouts:
            m, q = rob_res[case][n]["mean"], rob_res[case][n]["p95"]
            stats.append((n, *[f"{_f(m[d]['abs'], d)} / {_f(q[d]['abs'], d)} ({_p(q[d]['pct'])})"
                               for d in ("v", "w", "theta_y", "theta_z")]))
        draws = rob_res[case][layouts[0]]["draws"]
        parts.append(f"\n### Load {case}: {CASE_NAMES[case]}, worst of {draws} draws\n\n"
                     + _md(("", *DOFS), rows)
                     + "\n\nMean / 95th percentile of the absolute error (p95 percentage error):\n\n"
                     + _md(("layout", "v (mm)", "w (mm)", "theta_y (rad)", "theta_z (rad)"), stats))
    return "\n".join(parts)


def _section_robustness(res: dict) -> str:
    return ("## Tables 5-7: robustness to misplaced gratings and strain noise\n\n"
            "Each draw misplaces every grating (dx ~ U[-0.05 L, 0.05 L], dtheta, dbeta ~ "
            "U[-9, 9] deg), reads the forward model's exact strains at the actual sites, adds "
            "Gaussian noise (3 sigma = 5 % of the value) and reconstructs through the fixed tip "
            "operator of the nominal layout. Worst case per dof = the draw with the largest "
            "|error| of that dof (value, AE, PE); cells ours / paper. The paper's PE are "
            "recomputed from its printed (rounded) values. All layouts meet the same draws "
            "(common random numbers). Per case: `jifem robustness --case A --layout C3 --draws "
            f"{res['meta']['draws']} --seed {res['meta']['seed']}`.\n"
            + robustness_tables(res["robustness"]))


def _section_placement(res: dict) -> str:
    pl = res["placement"]
    head = "## Placement search: the paper's eigenvalue gap (eq. 24)\n\n"
    if "skipped" in pl:
        return head + f"skipped: {pl['skipped']}"
    rows = []
    for n in ("6", "8"):
        r = pl[n]
        rows.append((r["label"], r["form"], f"{r['gap']:.2f}", f"{r['pso_gap']:.2f}",
                     f"{r['paper_gap']:.2f} ({'C3' if n == '6' else 'C4'})", r["evaluations"],
                     f"{r['seconds']:.1f}"))
        lay = "; ".join(f"({a:.3f}L, {b:.1f}, {c:.0f})" for a, b, c in r["layout"])
        rows[-1] = rows[-1] + (lay,)
    sizes = pl["6"]["sizes"]
    text = (head + f"PSO ({sizes['n_swarms']} swarm(s) x {sizes['n_particles']} particles x "
            f"{sizes['n_iterations']} iterations, refinement {sizes['refine_steps']} Adam steps), "
            "x in [L/5, 4L/5], one grating at 45 deg. The gap depends on row order and units "
            "(SPEC section 4).\n\n"
            + _md(("layout", "form", "gap", "PSO only", "paper", "evaluations", "s",
                   "rows (x, theta deg, beta deg)"), rows))
    if "placement_robustness" in res:
        pr = res["placement_robustness"]
        srows = []
        for case in CASES:
            for label in pr[case]:
                q = pr[case][label]["p95"]
                base = res["robustness"][case]["C3" if label == "P6" else "C4"]["p95"]
                srows.append((case, label, f"{q['v']['abs']:.2f}", f"{q['w']['abs']:.2f}",
                              f"{base['v']['abs']:.2f}", f"{base['w']['abs']:.2f}"))
        text += ("\n\nThe found layouts under the same perturbations (p95 of the tip error, mm), "
                 "beside C3 / C4:\n\n"
                 + _md(("load", "layout", "p95 v", "p95 w", "p95 v (C3/C4)", "p95 w (C3/C4)"),
                       srows))
    return text


def wing_tables(w: dict) -> str:
    """Markdown of the wing-frame RMSD (global vs sequential, with and without noise) and maxima."""
    steps = [f"{s['kind']}-{s['label']}" for s in w["steps"]]
    short = [("T" if s["kind"] == "tip" else "D") + "-" + s["label"] for s in w["steps"]]
    kg = [f"{s['kg']}" for s in w["steps"]]
    rows = [("load (kg)", "", *kg)]
    for n in w["layouts"]:
        for h in ("global", "sequential"):
            key = f"{n}/{h}"
            if key in w["rmsd"]:
                rows.append((key, "v noise-free", *[f"{w['rmsd'][key][s]['v']:.4f}" for s in steps]))
        for h in ("global", "sequential"):
            key = f"{n}/{h}"
            if key in w["rmsd_noisy"]:
                for dof in ("v", "w"):
                    rows.append((key, f"{dof} noisy (mean)",
                                 *[f"{w['rmsd_noisy'][key][s][dof]:.3f}" for s in steps]))
    for n in w["layouts"]:
        rows.append((f"paper {n} (NDI)", "v", *[f"{x:.3f}" for x in wstudy.PAPER_RMSD[n]["v"]]))
    table = _md(("layout/solve", "RMSD (mm)", *short), rows)
    diffs = [abs(a[s][d] - b[s][d]) for src in ("rmsd", "rmsd_noisy") for n in w["layouts"]
             if f"{n}/global" in w[src] and f"{n}/sequential" in w[src]
             for a, b in [(w[src][f"{n}/global"], w[src][f"{n}/sequential"])]
             for s in steps for d in "uvw"]
    if diffs:
        table += (f"\n\nLargest |RMSD global - RMSD sequential| over every step, layout and dof: "
                  f"{max(diffs):.2e} mm. Noise-free RMSD of u and w: at most "
                  f"{max(w['rmsd'][k][s][d] for k in w['rmsd'] for s in steps for d in 'uw'):.1e}"
                  " mm.")
    mrows = [("forward (ours)", *[f"{w['max_reference'][s]['v']:.2f}" for s in steps])]
    for key in w["max_reconstructed"]:
        if key.endswith("/global"):
            mrows.append((f"iFEM {key}", *[f"{w['max_reconstructed'][key][s]['v']:.2f}"
                                          for s in steps]))
    mrows.append(("paper NDI", *[f"{x:.1f}" for x in wstudy.PAPER_MAX_V["NDI"]]))
    for n in ("C3", "C4"):
        mrows.append((f"paper iFEM {n}", *[f"{x:.1f}" for x in wstudy.PAPER_MAX_V[n]]))
    maxt = _md(("max v (mm)", *short), mrows)
    return table, maxt


def _section_wing(res: dict) -> str:
    w = res["wing"]
    table, maxt = wing_tables(w)
    return (
        "## Wing frame (Section 4.2, Tables 8-9): our simulated frame\n\n"
        "The paper's frame also had thin plates and is stiffer than our bare two-tube frame "
        "(main spar R = 13, rear spar R = 11.5, t = 1.5, 2 m, ribs at the section boundaries, "
        f"chord 200 mm, {w['elements_per_section']} forward elements per section); its test data "
        "are not available. So we simulate our own frame: our deflections are several times the "
        "paper's, and our RMSD compare iFEM with our forward model, not with NDI measurements. "
        "Gratings on the main spar only: the C3 pattern (6 per section, end-load fit) or C4 (8 per "
        "section, distributed-load fit), x as fractions of each section. Loads: Table 8's masses "
        "in -Y on the main spar (T = end-node, D = spread over its nodes); RMSD over 16 nodes "
        "(eq. 31). Noisy: mean over "
        f"{w['n_draws']} draws of the perturbation model (misplacement with dx as a fraction of "
        "the section, noise).\n\n"
        "Loads act in the frame's plane of symmetry, so u and w stay at round-off level in our "
        "frame (the paper's w came from its set-up); only v is tabulated. The global and the "
        "sequential (section-by-section) solves agree to round-off: the main spar is a "
        "statically determinate chain clamped at the root, so each section's least-squares "
        "problem only fixes its deformation, and the sequential solve reaches the same minimum "
        "as the global one (the global solve can only win on frames with closed loops of "
        "instrumented members).\n\n" + table + "\n\nMaximum v over the nodes (Table 8; "
        "our frame is softer):\n\n" + maxt)


def studies_markdown(results: dict) -> str:
    """docs/studies.md: Tables 5-7 and the wing-frame RMSD, with the commands that produce them."""
    meta = results["meta"]
    w = results["wing"]
    table, maxt = wing_tables(w)
    cmd = "jifem paper" + (" --quick" if meta["quick"] else "") + f" --seed {meta['seed']}"
    return (
        "# Studies: robustness (Tables 5-7) and the wing frame (Tables 8-9)\n\n"
        f"Produced by `{cmd}` (jifem {meta['version']}, x64 = {meta['x64']}, seed "
        f"{meta['seed']}, {meta['draws']} draws; the same tables are in its `report.md`, the "
        "numbers in `results.json`). One case and layout at a time: "
        f"`jifem robustness --case A --layout C3 --draws {meta['draws']} --seed {meta['seed']}` "
        "(add `--json` for the worst/mean/p95 object).\n\n"
        "## Tables 5-7: worst case over the draws, ours / paper\n\n"
        "Perturbation model (paper eq. 29, `jifem.perturbation`): every grating misplaced by "
        "dx ~ U[-0.05 L, 0.05 L], dtheta, dbeta ~ U[-9, 9] deg while the solver assumes the "
        "nominal sites; Gaussian strain noise, 3 sigma = 5 % of the value. Strains at the actual "
        "sites come from the forward model's exact fields (thin-wall shear flow); the "
        "reconstruction is the fixed inverse operator of the nominal layout. Worst case per dof: "
        "the draw with the largest |error| of that dof (its iFEM value, AE, PE). The paper's PE "
        "are recomputed from its printed values; our reference is our forward model, the "
        "paper's is ANSYS. All layouts meet the same draws (common random numbers).\n"
        + robustness_tables(results["robustness"])
        + "\n\n## Wing frame: RMSD over 16 nodes (eq. 31), global vs sequential\n\n"
        "Our own simulated frame (the paper's had plates and is stiffer; its test data are not "
        f"available): two tube spars, ribs at the three section boundaries, "
        f"{w['elements_per_section']} forward elements per section. Gratings on the main spar "
        "in the C3 (6 per section, 18) or C4 (8 per section, 24) pattern; loads of Table 8 "
        f"in -Y (T = end node, D = spread). Noisy: mean RMSD over {w['n_draws']} draws of the "
        "perturbation model (dx relative to the section length). The paper's RMSD are against "
        "NDI measurements of its frame, ours against our forward model.\n\n"
        + table + "\n\nWhy global = sequential here: the instrumented main spar is a chain "
        "clamped at the root, so the global least squares separates into one problem per "
        "section whose minimum does not depend on the rigid motion passed on from the previous "
        "section; the sequential solve therefore reaches the same minimum. Errors do accumulate "
        "along the spar (the RMSD is dominated by the tip), in both solves alike.\n\n"
        "Maximum v over the nodes (Table 8):\n\n" + maxt + "\n")


def render_markdown(results: dict, figures: list[str], figure_note: str = "") -> str:
    """The whole report.md."""
    meta = results["meta"]
    head = (f"# jifem paper report\n\njifem {meta['version']}, JAX {meta['jax']} "
            f"({meta['backend']}), x64 = {meta['x64']}, seed = {meta['seed']}, "
            f"{'quick' if meta['quick'] else 'full'} run, {meta['date']}.\n\n"
            "Study times (s): " + ", ".join(f"{k} {v:.1f}" for k, v in meta["seconds"].items())
            + ".\n\nCommand: `jifem paper" + (" --quick" if meta["quick"] else "")
            + f" --seed {meta['seed']}`. Every number is ours beside the paper's (Zhao et al., "
            "Sensors 2018) where it has one.")
    body = [head, _section_table1(results["table1"]), _section_noise_free(results["noise_free"]),
            _section_robustness(results), _section_placement(results), _section_wing(results)]
    figs = "## Figures\n\n" + (figure_note + "\n\n" if figure_note else "")
    figs += "\n".join(f"![{pathlib.Path(f).stem}]({pathlib.Path(f).name})" for f in figures)
    body.append(figs)
    return "\n\n".join(body) + "\n"


def make_figures(results: dict, figdata: dict, out: pathlib.Path) -> tuple[list[str], str]:
    """Write the PNG figures; returns (paths, note). Without matplotlib: ([], reason)."""
    try:
        import matplotlib  # noqa: F401, PLC0415

        from jifem import plotting  # noqa: PLC0415
    except ImportError:
        return [], ("matplotlib is not installed (`pip install jifem[plot]`): the report has no "
                    "figures.")
    files = []
    for case in CASES:
        c = figdata["curves"][case]
        curves = {"forward reference": c["reference"][:, 1:3]}
        curves.update({f"iFEM {n}": c[n][:, 1:3] for n in LAYOUT_ORDER})
        fig, axes = plotting.plot_deflection(c["x"], curves, dofs=("v", "w"),
                                             title=f"Load {case}: "
                                                   f"{CASE_NAMES[case].split(' (')[0]}, noise-free")
        for ax in axes:  # the reference on top, dashed, so exact layouts do not hide it
            ax.lines[0].set(color="k", ls="--", lw=2.0, zorder=5)
        axes[0].legend(fontsize=8)
        files.append(plotting.save(fig, out / f"deflection_{case}.png"))
    layouts = {n: np.asarray(paper.LAYOUTS[n], float) for n in LAYOUT_ORDER}
    pl = results["placement"]
    for n in ("6", "8"):
        if n in pl:
            layouts[f"{pl[n]['label']} (gap {pl[n]['gap']:.1f})"] = np.asarray(pl[n]["layout"])
    fig, _ = plotting.plot_layouts(layouts, length=paper.LENGTH, radius=paper.RADIUS)
    files.append(plotting.save(fig, out / "layouts.png"))
    hist = figdata.get("placement", {}).get("histories")
    if hist:
        fig, _ = plotting.plot_convergence(hist, ylabel="best gap f(A) (paper units)")
        files.append(plotting.save(fig, out / "convergence.png"))
    for case in CASES:
        fig, ax = plotting.plot_error_distributions(figdata["errors"][case],
                                                    xlabel="tip error |(dv, dw)| (mm)")
        ax.set_title(f"Load {case}: {results['meta']['draws']} draws")
        fig.tight_layout()
        files.append(plotting.save(fig, out / f"errors_{case}.png"))
    wd = figdata["wing"]
    names = list(wd["steps"])
    if names:
        curves = {"forward (ours)": np.stack([wd["steps"][k]["line"][:, 1] for k in names], 1)}
        markers = {}
        for n in results["wing"]["layouts"]:
            markers[f"iFEM {n} at the 16 nodes"] = (
                wd["eval_x"], np.stack([wd["steps"][k]["nodes"][n][:, 1] for k in names], 1))
        fig, axes = plotting.plot_deflection(wd["s"], curves, markers=markers,
                                             dofs=tuple(f"v, {k}" for k in names),
                                             title="Wing frame, main spar: forward and iFEM at "
                                                   "the 16 RMSD nodes (global, noise-free)")
        for ax in axes:
            for ln in ax.lines[1:]:
                if "C4" in ln.get_label():
                    ln.set(marker="x", ms=6)
        axes[0].legend(fontsize=8)
        files.append(plotting.save(fig, out / "wing.png"))
    return files, ""


def write_report(results: dict, figdata: dict, out_dir, figures: bool = True) -> pathlib.Path:
    """Write ``report.md``, ``studies.md`` (the docs/studies.md tables), ``results.json`` and the
    figures into ``out_dir``; returns the path of report.md."""
    out = pathlib.Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    files, note = make_figures(results, figdata, out) if figures else ([], "figures: off")
    results["meta"]["figures"] = [pathlib.Path(f).name for f in files]
    (out / "results.json").write_text(json.dumps(to_jsonable(results), indent=1) + "\n")
    path = out / "report.md"
    path.write_text(render_markdown(results, files, note))
    (out / "studies.md").write_text(studies_markdown(results))
    return path
