"""``jifem place``: search a strain-grating layout on the paper's cantilever (PSO + optax).

    jifem place --form end --sensors 6 --criterion gap

Runs S independent swarms of N particles for K iterations (vmapped; sharded when there are
several devices), refines the best particles with Adam on the smoothed criterion, and prints the
layout as the paper's Table 1 rows (x/L, theta deg, beta deg) with every registry criterion.
Progress goes to stderr, only when it is a terminal. ``--json`` prints exactly
{"best", "layout", "criteria", "evaluations", "seconds"}.
"""

from __future__ import annotations

import sys
import time

import jax
import numpy as np

from jifem import paper
from jifem.cli._common import format_table, print_json
from jifem.cli._frame import add_model_arguments
from jifem.cli._frame import run_place as run_frame_place
from jifem.layout_file import resolve_layout
from jifem.placement import layout as lay
from jifem.placement import registry
from jifem.placement import entry_criterion as ec
from jifem.placement import robust_criterion, robust_search
from jifem.placement.search import place, summary
from jifem.section_fits import FORMS

#: Defaults, measured on 2 shared CPU cores: about 25 s of search for the gap, plus the 1000-draw
#: robust report (docs/placement.md). More swarms beat more iterations on this multimodal gap.
DEFAULT_SWARMS = 8
DEFAULT_PARTICLES = 50
DEFAULT_ITERATIONS = 200
DEFAULT_REFINE = 100
#: The robust search screens with the analytic error model (jifem.placement.robust_search).
ROBUST_DEFAULTS = dict(swarms=4, particles=32, iterations=60, refine=40)
#: Monte-Carlo draws that decide among the robust search's candidates, and in the report.
DECIDE_DRAWS = 4000
REPORT_DRAWS = 1000
#: Criteria searched by screening and deciding; "robust" means robust_ratio against --baseline
#: (robust_relative with --baseline none).
ROBUST_CRITERIA = ("robust", "robust_ratio", "robust_relative")
DOF_INDEX = {"u": 0, "v": 1, "w": 2, "theta_x": 3, "theta_y": 4, "theta_z": 5}
CHUNK = 25


def register(subparsers) -> None:
    p = subparsers.add_parser("place", help="search a grating layout (PSO + gradient refinement)",
                              description=__doc__.split("\n\n")[0])
    p.add_argument("--form", choices=sorted(FORMS), default="end",
                   help="section-strain form: end (6 parameters) or distributed (8)")
    p.add_argument("--sensors", type=int, default=None,
                   help="number of gratings (default: the form's parameter count, 6 or 8)")
    p.add_argument("--criterion", default="gap",
                   help="gap, cond, sigma_min, logdet, robust (the worst ratio of the p95 per "
                        "entry to --baseline's), robust_ratio or robust_relative (default gap)")
    p.add_argument("--baseline", default="paper",
                   help="robust: layout to beat in every entry, C1..C4, a layout file, 'paper' "
                        "(C3 for the end form, C4 for distributed) or 'none' (error relative to "
                        "the reference displacement instead)")
    p.add_argument("--tilted", type=int, default=1,
                   help="number of gratings at 45 deg, the others at 0 (default 1, the paper's)")
    p.add_argument("--statistic", choices=("quantile", "mean", "max"), default="quantile",
                   help="robust: statistic of |error| per entry (default quantile)")
    p.add_argument("--quantile", type=float, default=0.95, help="robust: the quantile (0.95)")
    p.add_argument("--dofs", default="v,w",
                   help="robust: tip dofs of the entries, comma-separated (default v,w)")
    p.add_argument("--candidates", type=int, default=None,
                   help="robust: layouts the Monte Carlo judges at the end (default 24)")
    p.add_argument("--swarms", type=int, default=None, help=f"independent swarms (default {DEFAULT_SWARMS})")
    p.add_argument("--particles", type=int, default=None,
                   help=f"particles per swarm (default {DEFAULT_PARTICLES}; paper 50)")
    p.add_argument("--iterations", type=int, default=None,
                   help=f"PSO iterations (default {DEFAULT_ITERATIONS}; paper 1000)")
    p.add_argument("--refine-steps", type=int, default=None,
                   help=f"Adam steps per refined particle (default {DEFAULT_REFINE}; 0: none)")
    p.add_argument("--refine-particles", type=int, default=8, help="best particles refined (8)")
    p.add_argument("--threshold", type=float, default=None,
                   help="stop a swarm once its best reaches this value (paper: 1000 for the gap)")
    p.add_argument("--min-spacing", type=float, default=0.0,
                   help="minimum surface distance between gratings, mm (default 0: none)")
    p.add_argument("--draws", type=int, default=DECIDE_DRAWS,
                   help=f"robust: Monte-Carlo draws that decide among the candidates "
                        f"({DECIDE_DRAWS})")
    p.add_argument("--report-draws", type=int, default=REPORT_DRAWS,
                   help=f"draws of the robust criterion in the report ({REPORT_DRAWS}; 0: skip)")
    p.add_argument("--eig", choices=("lapack", "kernel"), default=None,
                   help="eigenvalue back end of the gap (default lapack)")
    p.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    add_model_arguments(p, place=True)
    p.set_defaults(func=run)


def _progress(total: int, t0: float):
    if not sys.stderr.isatty():
        return None

    def show(done: int, best: float) -> None:
        sys.stderr.write(f"\r  PSO iteration {done:5d}/{total}  best {best:.6g}  "
                         f"({time.perf_counter() - t0:.1f} s)")
        sys.stderr.flush()
        if done >= total:
            sys.stderr.write("\n")

    return show


def run(args) -> int:
    if args.model is not None:
        return run_frame_place(args)
    t0 = time.perf_counter()
    name = args.criterion
    m = registry.check_sensor_count(args.form, args.sensors, name)
    robust_name = name in ROBUST_CRITERIA
    swarms = args.swarms or (ROBUST_DEFAULTS["swarms"] if robust_name else DEFAULT_SWARMS)
    particles = args.particles or (ROBUST_DEFAULTS["particles"] if robust_name else DEFAULT_PARTICLES)
    iterations = args.iterations or (ROBUST_DEFAULTS["iterations"] if robust_name else DEFAULT_ITERATIONS)
    refine = args.refine_steps
    if refine is None:
        refine = ROBUST_DEFAULTS["refine"] if robust_name else DEFAULT_REFINE
    for what, v in (("swarms", swarms), ("particles", particles), ("iterations", iterations)):
        if v < 1:
            raise ValueError(f"--{what} must be >= 1, got {v}")
    if refine < 0:
        raise ValueError(f"--refine-steps must be >= 0, got {refine}")
    method = args.eig

    key = jax.random.key(args.seed)  # the only place a seed becomes a key
    k_search, k_draws, k_report = jax.random.split(key, 3)
    space = lay.layout_space(m, min_spacing=args.min_spacing, n_tilted=args.tilted)
    entries = None
    if robust_name:
        name, make_entry = _robust_setup(args, m)
        screen = registry.make_problem(args.form, eig_method=method,
                                       entry=make_entry(k_draws, "analytic", 1))
        decide = registry.make_problem(args.form, eig_method=method,
                                       entry=make_entry(k_draws, "montecarlo", args.draws))
        result = robust_search.place_robust(
            k_search, name, screen, decide, space, n_swarms=swarms, n_particles=particles,
            n_iterations=iterations, refine_steps=refine, n_refine=args.refine_particles,
            n_candidates=args.candidates or robust_search.N_CANDIDATES, chunk=CHUNK,
            progress=_progress(iterations, t0))
        report = registry.make_problem(args.form, eig_method=method)
        if args.report_draws > 0:
            ent = make_entry(k_report, "montecarlo", args.report_draws)
            report = registry.make_problem(args.form, eig_method=method, robust=robust_criterion.robust_model(
                k_report, args.form, m, n_draws=args.report_draws), entry=ent)
            entries = _entry_table(result.sites, ent)
    else:
        problem = registry.make_problem(args.form, eig_method=method)
        result = place(k_search, name, problem, space, n_swarms=swarms, n_particles=particles,
                       n_iterations=iterations, refine_steps=refine,
                       n_refine=args.refine_particles, threshold=args.threshold, chunk=CHUNK,
                       progress=_progress(iterations, t0))
        report = problem
        if args.report_draws > 0:
            report = registry.make_problem(args.form, eig_method=method, robust=robust_criterion.robust_model(
                k_report, args.form, m, n_draws=args.report_draws))
    out = summary(result, report, paper.LENGTH)
    out["seconds"] = seconds = time.perf_counter() - t0  # the whole command, report included
    if entries is not None:
        out["criterion"], out["entries"] = name, entries
    if args.json:
        print_json(out)
        return 0
    rows, values = out["layout"], out["criteria"]
    entry = registry.get(name)
    if robust_name:
        print(f"(searched by the analytic model, decided by {args.draws} Monte-Carlo draws; "
              f"best is that estimate, the criteria below use {args.report_draws} fresh draws)")
    print(f"jifem place: {name} ({'maximise' if entry.sense == 'max' else 'minimise'}), "
          f"{args.form} form, {m} gratings; {swarms} swarms x {particles} particles x "
          f"{iterations} iterations, {refine} refinement steps, seed {args.seed}")
    print(f"best {name} = {result.value:.6g} (PSO alone {result.pso_value:.6g}); "
          f"tilted grating in row {int(lay.tilt_choices(space)[result.choice][0]) + 1}; "
          f"iterations reached {int(np.max(result.iterations))}")
    print(format_table(["sensor", "x/L", "theta (deg)", "beta (deg)"],
                       [[f"eps_{i + 1}", f"{r[0]:.4f}", f"{r[1]:.2f}", f"{r[2]:.0f}"]
                        for i, r in enumerate(rows)]))
    if "robust" not in values:
        print("(robust criterion not reported: --report-draws 0)")
    print(format_table(["criterion", "value"], [[k, f"{v:.6g}"] for k, v in values.items()]))
    if entries is not None:
        print(format_table(["case", "dof", "p95 / mean / max", "reference", "baseline"],
                           [[e["case"], e["dof"], f"{e['value']:.4g}", f"{e['reference']:.4g}",
                             "-" if e["baseline"] is None else f"{e['baseline']:.4g}"]
                            for e in entries]))
    print(f"{result.evaluations} criterion evaluations, {seconds:.1f} s")
    return 0


def _robust_setup(args, m: int):
    """(criterion name, build(key, estimator, n_draws) -> EntryModel) of the robust flags."""
    try:
        dofs = tuple(DOF_INDEX[d.strip()] for d in args.dofs.split(",") if d.strip())
    except KeyError as e:
        raise ValueError(f"--dofs: unknown dof {e.args[0]!r}; choose from {list(DOF_INDEX)}") from None
    baseline = None
    if args.baseline != "none":
        b = {"end": "C3", "distributed": "C4"}[args.form] if args.baseline == "paper" else args.baseline
        _, b_sites, b_form, _ = resolve_layout(b, None)
        baseline = (b_sites, b_form)
    name = args.criterion
    if name == "robust":
        name = "robust_relative" if baseline is None else "robust_ratio"
    if name == "robust_ratio" and baseline is None:
        raise ValueError("robust_ratio needs a --baseline (not 'none')")

    def make(key, estimator, n_draws):
        return ec.entry_model(key, args.form, m, estimator=estimator, n_draws=n_draws,
                              statistic=args.statistic, quantile=args.quantile, dofs=dofs,
                              baseline=baseline if name == "robust_ratio" else None)

    return name, make


def _entry_table(sites, em) -> list[dict]:
    """Per-entry rows {case, dof, value, reference, baseline} of a layout (fresh draws)."""
    stat, _ = jax.jit(ec.entry_statistics)(sites, em)
    names = {v: k for k, v in DOF_INDEX.items()}
    stat = np.asarray(stat)
    tip = np.asarray(em.tip)
    base = None if em.baseline is None else np.asarray(em.baseline)
    return [{"case": c, "dof": names[d], "value": float(stat[i, j]),
             "reference": float(tip[i, d]),
             "baseline": None if base is None else float(base[i, j])}
            for i, c in enumerate(("A", "B", "C")) for j, d in enumerate(em.dofs)]
