"""The ``--model`` branches of ``jifem place`` and ``jifem robustness``: placement over a model
file's whole frame (:mod:`jifem.placement.frame_search`) and the Monte Carlo of a frame layout
(:mod:`jifem.studies.frame`)."""

from __future__ import annotations

import time

import jax
import numpy as np

from jifem.cli._common import beta_bounds_arg, format_table, print_json
from jifem.io.model_file import load_model
from jifem.placement import frame_criterion as fc
from jifem.placement import frame_layout as fl
from jifem.placement import frame_setup as fs
from jifem.placement.frame_search import N_CANDIDATES, place_frame
from jifem.studies.frame import DOFS, frame_robustness, summarize

#: Frame search defaults, per member assignment (refine: Adam steps per round of the corrected
#: polish, --rounds rounds).
FRAME_DEFAULTS = dict(swarms=2, particles=24, iterations=40, refine=40)
#: Fresh draws of the report (--report-draws).
REPORT_DRAWS = 1000


def add_model_arguments(p, place: bool) -> None:
    """The ``--model`` flags of a subcommand."""
    p.add_argument("--model", default=None,
                   help="a model file with [[loads]] and [[points]] (docs/model-file.md): work "
                        "on its whole frame")
    p.add_argument("--forms", default=None, choices=("end", "distributed"),
                   help="--model: one section-strain form for every member (default: the "
                        "model's; robustness: the pattern's)")
    if place:
        p.add_argument("--gratings", type=int, default=None,
                       help="--model: total number of gratings over the frame")
        p.add_argument("--x-bounds", default="0.2,0.8",
                       help="--model: axial bounds of every member, fractions of its L, or of "
                            "each piece of a member cut at joints (default 0.2,0.8, the "
                            "paper's)")
        p.add_argument("--against", choices=fc.AGAINST, default="entry",
                       help="--model: divide each load case's p95 RMSD of u, v, w by the "
                            "baseline's same entry (entry, default) or by the baseline's worst "
                            "load case of that dof (dof: the worst load step's error against "
                            "the baseline's worst)")
        p.add_argument("--baseline-model", default=None,
                       help="--model: evaluate --baseline on this model file instead (the same "
                            "load cases and points; e.g. C3 repeated on a model of one inverse "
                            "member per section, against layouts on a model whose one inverse "
                            "member spans the sections)")
        p.add_argument("--splits", type=int, default=None,
                       help="--model: search only the N best member assignments (vectors of "
                            "counts per member) by a short analytic screen of each (default: "
                            "search every one)")


def _rows_table(rows):
    return format_table(["member", "x/L", "theta (deg)", "beta (deg)"],
                        [[r[0], f"{r[1]:.4f}", f"{r[2]:.2f}", f"{r[3]:.2f}"] for r in rows])


def run_place(args) -> int:
    """``jifem place --model M.toml --gratings N --criterion robust``."""
    t0 = time.perf_counter()
    if args.criterion not in ("robust", "robust_ratio"):
        raise ValueError(f"--model searches the robust criterion (the worst RMSD ratio to "
                         f"--baseline), got --criterion {args.criterion}")
    if args.gratings is None:
        raise ValueError("--model needs --gratings N (the total number over the frame)")
    model = load_model(args.model)
    forms = fs.layout_forms(model, None, args.forms) if args.forms else model.forms
    b = args.baseline
    if b == "none":
        raise ValueError("--model needs a --baseline layout to beat (C1..C4, a file or 'paper')")
    if b == "paper":
        b = "C4" if all(f == "distributed" for f in forms) else "C3"
    bmodel = model if args.baseline_model is None else load_model(args.baseline_model)
    _, base, base_form = fs.resolve_frame_layout(b, bmodel)
    problem = fs.model_problem(model, forms)
    # The baseline in its own forms (C4: distributed), whatever --forms the layouts get.
    fb = fs.layout_forms(bmodel, base, base_form)
    pb = (problem if bmodel is model and tuple(fb) == tuple(problem.forms)
          else fs.model_problem(bmodel, fb))
    fs.check_same_cases(problem, pb, args.model, args.baseline_model)
    try:
        xb = tuple(float(v) for v in args.x_bounds.split(","))
    except ValueError:
        xb = ()
    if len(xb) != 2:
        raise ValueError(f"--x-bounds must be two fractions lo,hi, got {args.x_bounds!r}")
    if args.splits is not None and args.splits < 1:
        raise ValueError(f"--splits must be >= 1, got {args.splits}")
    free = args.beta == "free"
    spaces = fl.frame_spaces(model.frame, forms, args.gratings, n_tilted=args.tilted,
                             x_bounds_over_L=xb, free_beta=free,
                             beta_bounds_deg=beta_bounds_arg(args.beta_bounds),
                             pieces=problem.pieces)
    g = FRAME_DEFAULTS
    key = jax.random.key(args.seed)
    k_search, k_report = jax.random.split(key)
    refine = g["refine"] if args.refine_steps is None else args.refine_steps
    res = place_frame(k_search, problem, spaces, base,
                      decide_draws=args.draws,
                      n_swarms=args.swarms or g["swarms"], n_particles=args.particles or
                      g["particles"], n_iterations=args.iterations or g["iterations"],
                      polish_steps=refine, polish_rounds=args.rounds,
                      n_candidates=args.candidates or N_CANDIDATES, against=args.against,
                      n_spaces=args.splits, baseline_problem=pb)
    n_rep = max(int(REPORT_DRAWS if args.report_draws is None else args.report_draws), 1)

    def report(sites):
        fm = fc.frame_model(problem, np.asarray(sites.member), k_report, estimator="montecarlo",
                            n_draws=n_rep)
        return np.asarray(jax.jit(fc.rmsd_draws)(sites, fm)[0])

    found, ref = summarize(report(res.sites), problem.load_names), None
    # The baseline on the same fresh draws, in its own forms.
    fmb = fc.frame_model(pb, np.asarray(base.member), k_report, estimator="montecarlo",
                         n_draws=n_rep)
    ref = summarize(np.asarray(jax.jit(fc.rmsd_draws)(base, fmb)[0]), problem.load_names)
    ratio = {d: found["rmsd"][d]["p95"] / ref["rmsd"][d]["p95"] for d in DOFS}
    out = {"best": res.value,
           "layout": fl.layout_rows(res.sites, model.frame),
           "criteria": {"worst_ratio_decided": res.value, "worst_ratio_analytic": res.screened,
                        "worst_ratio_polished": res.polished, "against": args.against,
                        "beta": args.beta,
                        "p95_ratio_to_baseline": ratio, "baseline": b,
                        "baseline_model": args.baseline_model or args.model,
                        "rmsd_p95": {d: found["rmsd"][d]["p95"] for d in DOFS},
                        "baseline_rmsd_p95": {d: ref["rmsd"][d]["p95"] for d in DOFS},
                        "forms": list(forms), "baseline_forms": list(fb),
                        "counts": list(res.space.counts),
                        "splits": len(spaces), "splits_searched": res.n_spaces,
                        "x_bounds_over_L": list(xb),
                        "report_draws": n_rep, "search_seconds": res.seconds},
           "evaluations": res.evaluations,
           "seconds": time.perf_counter() - t0}
    if args.json:
        print_json(out)
        return 0
    print(f"jifem place --model {args.model}: {args.gratings} gratings over "
          f"{model.frame.n_members} members (counts {list(res.space.counts)}, forms "
          f"{list(forms)}), against {b} repeated"
          + ("" if args.baseline_model is None else f" on {args.baseline_model}")
          + f"; seed {args.seed}")
    print(f"best worst ratio {res.value:.4g} ({args.draws} deciding draws; analytic "
          f"{res.screened:.4g}; against the baseline's {args.against}; beta {args.beta})")
    print(_rows_table(out["layout"]))
    print(format_table(["dof", "p95 RMSD found (mm)", f"p95 RMSD {b} (mm)", "ratio"],
                       [[d, f"{found['rmsd'][d]['p95']:.4g}", f"{ref['rmsd'][d]['p95']:.4g}",
                         f"{ratio[d]:.3f}"] for d in DOFS]))
    print(f"(worst load case of each; {n_rep} fresh draws) {res.evaluations} evaluations, "
          f"{out['seconds']:.1f} s")
    return 0


def run_robustness(args) -> int:
    """``jifem robustness --model M.toml --layout FILE|C3|C4``."""
    model = load_model(args.model)
    out = frame_robustness(model, args.layout, draws=args.draws, seed=args.seed,
                           forms=args.forms)
    if args.json:
        print_json({k: out[k] for k in ("rmsd", "per_load")})
        return 0
    print(f"robustness --model {args.model}: layout {out['layout']} (forms {out['forms']}), "
          f"{out['draws']} draws, seed {out['seed']}; RMSD over the points (mm)")
    rows = [[p["load"]] + [f"{p[d][s]:.4g}" for d in DOFS for s in ("p95", "mean", "worst")]
            for p in out["per_load"]]
    rows.append(["worst"] + [f"{out['rmsd'][d][s]:.4g}" for d in DOFS
                             for s in ("p95", "mean", "worst")])
    print(format_table(["load"] + [f"{d} {s}" for d in DOFS for s in ("p95", "mean", "worst")],
                       rows))
    print(f"{out['seconds']:.1f} s")
    return 0
