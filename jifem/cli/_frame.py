"""The ``--model`` branches of ``jifem place`` and ``jifem robustness``: placement over a model
file's whole frame (:func:`jifem.placement.search.place_robust`) and the Monte Carlo of a frame layout
(:mod:`jifem.studies.frame`)."""

from __future__ import annotations

import sys
import time

from jifem.cli._checks import check_gratings, check_spacing, refuse_flags
from jifem.cli._common import (beta_bounds_arg, finish_reserve, format_table, print_json,
                               process_start, progress_printer)
from jifem.placement import presets

FRAME_SPLITS = presets.FRAME_SPLITS


def add_model_arguments(p, place: bool) -> None:
    """The ``--model`` flags of a subcommand."""
    p.add_argument("--model", default=None,
                   help="a model file with [[loads]] and [[points]] (docs/model-file.md): work "
                        "on its whole frame")
    if place:
        p.add_argument("--forms", default=None, choices=("end", "distributed", "model"),
                       help="--model: one section-strain form for every member, or 'model' "
                            "(the model file's); default: the search chooses between the "
                            "model's forms and the end form on every member")
    else:
        p.add_argument("--forms", default=None, choices=("end", "distributed"),
                       help="--model: one section-strain form for every member (default: the "
                            "pattern's, else the model's)")
    if place:
        p.add_argument("--gratings", type=int, default=None,
                       help="--model: total number of gratings over the frame")
        p.add_argument("--x-bounds", default=",".join(f"{v:g}" for v in presets.FRAME_X_BOUNDS),
                       help="--model: axial bounds of every member, fractions of its L, or of "
                            "each piece of a member cut at joints (default "
                            f"{presets.FRAME_X_BOUNDS[0]:g},{presets.FRAME_X_BOUNDS[1]:g}; the "
                            "paper's tube: 0.2,0.8)")
        p.add_argument("--against", choices=("entry", "dof"), default="entry",
                       help="--model: divide each load case's p95 RMSD of u, v, w by the "
                            "baseline's same entry (entry, default) or by the baseline's worst "
                            "load case of that dof (dof: the worst load step's error against "
                            "the baseline's worst)")
        p.add_argument("--baseline-model", default=None,
                       help="--model: evaluate --baseline on this model file instead (the same "
                            "load cases and points; e.g. C3 repeated on a model of one inverse "
                            "member per section, against layouts on a model whose one inverse "
                            "member spans the sections)")
        p.add_argument("--splits", type=int, default=FRAME_SPLITS,
                       help=f"--model: search only the N best member assignments (vectors of "
                            f"counts per member, in each candidate form) by a short analytic "
                            f"screen of each (default {FRAME_SPLITS}; 0: search every one)")


def _rows_table(rows):
    return format_table(["member", "x/L", "theta (deg)", "beta (deg)"],
                        [[r[0], f"{r[1]:.4f}", f"{r[2]:.2f}", f"{r[3]:.2f}"] for r in rows])


def tilted_fail_safe(args) -> None:
    """With the tilt rule, --fail-safe K needs more than K tilted gratings (the only ones that
    read torsion: losing them all leaves every layout unobservable)."""
    if args.fail_safe and args.beta == "rule" and args.tilted <= args.fail_safe:
        raise ValueError(f"--fail-safe {args.fail_safe} with --tilted {args.tilted}: the tilted "
                         "gratings are the only ones that read torsion, so losing them leaves "
                         f"every layout unobservable; give --tilted {args.fail_safe + 1} or more "
                         "(or --beta free)")


def run_place(args) -> int:
    """``jifem place --model M.toml --gratings N --criterion robust``
    (:func:`jifem.placement.report.place_model`)."""
    import jax  # noqa: PLC0415
    import numpy as np  # noqa: PLC0415

    from jifem.io.model_file import load_model  # noqa: PLC0415
    from jifem.frame import member_axes  # noqa: PLC0415
    from jifem.placement.report import place_model  # noqa: PLC0415
    from jifem.studies.frame import DOFS  # noqa: PLC0415

    t0 = time.perf_counter()
    if args.criterion not in ("robust", "robust_ratio"):
        raise ValueError(f"--model searches the robust criterion (the worst RMSD ratio to "
                         f"--baseline), got --criterion {args.criterion}")
    if args.gratings is None:
        raise ValueError("--model needs --gratings N (the total number over the frame)")
    tilted_fail_safe(args)
    if not 0 <= args.fail_safe < args.gratings:
        raise ValueError(f"--fail-safe must lie in [0, {args.gratings - 1}] for "
                         f"{args.gratings} gratings, got {args.fail_safe}")
    try:
        xb = tuple(float(v) for v in args.x_bounds.split(","))
    except ValueError:
        xb = ()
    if len(xb) != 2:
        raise ValueError(f"--x-bounds must be two fractions lo,hi, got {args.x_bounds!r}")
    if args.splits < 0:
        raise ValueError(f"--splits must be >= 0 (0: every one), got {args.splits}")
    sizes = presets.sizes("frame", swarms=args.swarms, particles=args.particles,
                          iterations=args.iterations, refine=args.refine_steps,
                          rounds=args.rounds, candidates=args.candidates, draws=args.draws)
    model = load_model(args.model)
    check_gratings(args.gratings, model.frame.n_members)
    lengths = np.asarray(member_axes(model.frame, np)[0])
    check_spacing(args.min_spacing, args.gratings, (xb[1] - xb[0]) * lengths,
                  np.asarray(model.frame.section.R))
    bmodel = None if args.baseline_model is None else load_model(args.baseline_model)
    out = place_model(model, args.gratings, jax.random.key(args.seed), forms=args.forms,
                      baseline=args.baseline, baseline_model=bmodel, against=args.against,
                      x_bounds_over_L=xb, n_tilted=args.tilted, free_beta=args.beta == "free",
                      beta_bounds_deg=beta_bounds_arg(args.beta_bounds),
                      min_spacing=args.min_spacing, splits=args.splits, sizes=sizes,
                      fail_safe=args.fail_safe,
                      report_draws=(presets.REPORT_DRAWS if args.report_draws is None
                                    else args.report_draws),
                      progress=progress_printer(sizes["iterations"], t0,
                                                what="best screened ratio"),
                      log=lambda line: print(f"  {line} ({time.perf_counter() - t0:.1f} s)",
                                             file=sys.stderr, flush=True),
                      sensors=args.sensors,
                      deadline=None if args.budget is None else (
                          process_start() + args.budget - finish_reserve(args.budget)),
                      init=args.init, restarts=args.restarts)
    rep = out.pop("_report")
    out["seconds"] = time.perf_counter() - t0
    if args.json:
        print_json(out)
        return 0
    c, b = out["criteria"], rep["baseline_name"]
    found, ref = rep["found"], rep["baseline"]
    print(f"jifem place --model {args.model}: {args.gratings} gratings over "
          f"{model.frame.n_members} members (counts {c['counts']}, forms {c['forms']}), "
          f"against {b} repeated"
          + ("" if args.baseline_model is None else f" on {args.baseline_model}")
          + f"; seed {args.seed}")
    print(f"best worst ratio {out['best']:.4g} ({sizes['draws']} deciding draws; analytic "
          f"{c['worst_ratio_analytic']:.4g}; against the baseline's {args.against}; beta "
          f"{args.beta}; {c['splits_searched']} of {c['splits']} member assignments searched)")
    print(_rows_table(out["layout"]))
    if out.get("sensors"):
        print(format_table(["point sensor", "kind", "member", "x (mm)", "direction", "sigma"],
                           [[e["name"], e["kind"], e["member"], f"{e['x']:.1f}",
                             "[" + ", ".join(f"{v:g}" for v in e["direction"]) + "]",
                             f"{e['sigma']:.4g}"] for e in out["sensors"]]))
    print(format_table(["dof", "p95 RMSD found (mm)", f"p95 RMSD {b} (mm)", "ratio"],
                       [[d, f"{found['rmsd'][d]['p95']:.4g}", f"{ref['rmsd'][d]['p95']:.4g}",
                         f"{c['p95_ratio_to_baseline'][d]:.3f}"] for d in DOFS]))
    print(f"(worst load case of each; {c['report_draws']} fresh draws) {out['evaluations']} "
          f"evaluations, {out['seconds']:.1f} s")
    return 0


def run_robustness(args) -> int:
    """``jifem robustness --model M.toml --layout FILE|C3|C4``."""
    from jifem.io.model_file import load_model  # noqa: PLC0415
    from jifem.studies.frame import DOFS, frame_robustness  # noqa: PLC0415

    refuse_flags(args, "with --model (give --forms for the model's members)",
                 {"--form": None, "--gauge-sigma": 0.0, "--drift-ue": 0.0})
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
