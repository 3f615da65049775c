"""``jifem place``: search a strain-grating layout on the paper's cantilever (PSO + optax).

    jifem place --form end --sensors 6 --criterion gap
    jifem place --form end --sensors 6 --criterion robust

Gap and the scaled criteria: S independent swarms of N particles for K iterations (vmapped;
sharded when there are several devices; the tilt slot is a per-particle variable), optionally Adam
steps on the smoothed criterion, an optional batched Nelder-Mead polish, and for the gap
proximal epigraph steps on the closest eigenvalue pairs of the swarms' bests, by successive
halving (Nelder-Mead stalls where several pairs are equally close). Robust criteria ("robust" =
the worst ratio of the p95 error per entry to --baseline's): swarms screen with the analytic
error model, the best candidates are polished on that model corrected entry by entry by a Monte
Carlo with fixed draws and decided on other draws; the report uses fresh draws. ``--beta free``
makes every grating's angle a search variable (bounded by ``--beta-bounds``) instead of the
one-45-degree rule. The layout is printed as the paper's Table 1 rows (x/L, theta deg, beta deg)
with every registry criterion.
``--threshold V`` stops the whole search as soon as V is reached; ``--budget S`` is the whole
command's wall clock from the process's start (imports included): every stage (swarm chunks,
polish rounds, epigraph steps, the robust decision candidate by candidate, the report) starts
only while it is expected to end in time, the best layout found by then is reported, and the
JSON's "skipped" lists what was cut (docs/placement.md). Progress goes to stderr (a
line every few seconds when stderr is not a terminal).

``--json`` prints {"best", "layout", "criteria", "evaluations", "seconds", "search_seconds",
"compile_seconds", "units"} (robust criteria add "criterion" and "entries"): ``best`` is the
search's own estimate; ``criteria`` are measured on the report's (fresh) draws; ``seconds`` is the
whole command, ``search_seconds`` the search, ``compile_seconds`` the time JAX spent tracing and
compiling (or loading compiled programs from the persistent cache, $JIFEM_CACHE_DIR, default
~/.cache/jifem; JIFEM_CACHE_DIR=off or JIFEM_NO_CACHE=1: no cache; its programs/ folder kept
under JIFEM_STORE_MAX_MB, default 1024). With
--coordinator/--num-processes/--process-id (or under srun) N processes split the swarms and
process 0 prints.
"""

from __future__ import annotations

import sys
import time

from jifem import paper
from jifem.cli import _checks, _distributed
from jifem.cli._common import (beta_bounds_arg, compile_seconds, expected_startup,
                               finish_reserve, format_table, json_units, print_json,
                               process_start, progress_printer, record_startup)
from jifem.cli._frame import add_model_arguments, tilted_fail_safe
from jifem.cli._frame import run_place as run_frame_place
from jifem.placement import presets
from jifem.names import FORMS, QUANTILE

#: Defaults (jifem.placement.presets): the gap's, the tube's robust search's, with --beta free.
DEFAULTS = presets.GAP
ROBUST_DEFAULTS = presets.ROBUST
FREE_BETA_DEFAULTS = presets.FREE_BETA
ROBUST_DRAWS = presets.ROBUST["draws"]
REPORT_DRAWS = presets.REPORT_DRAWS
N_POLISH = presets.ROBUST["candidates"]
#: Criteria searched by screening and deciding; "robust" means robust_ratio against --baseline
#: (robust_relative with --baseline none).
ROBUST_CRITERIA = ("robust", "robust_ratio", "robust_relative")
DOF_INDEX = {"u": 0, "v": 1, "w": 2, "theta_x": 3, "theta_y": 4, "theta_z": 5}
CHUNK = 25
#: Iterations per jitted chunk under --budget (how soon the swarms see the deadline).
BUDGET_CHUNK = 5


def _default(what: str) -> str:
    text = f"default {DEFAULTS[what]}; robust {ROBUST_DEFAULTS[what]}"
    if FREE_BETA_DEFAULTS[what] != ROBUST_DEFAULTS[what]:
        text += f", with --beta free {FREE_BETA_DEFAULTS[what]}"
    return text


def register(subparsers) -> None:
    p = subparsers.add_parser("place", help="search a grating layout (PSO + gradient refinement)",
                              description=__doc__.split("\n\n")[0])
    p.add_argument("--form", choices=sorted(FORMS), default=None,
                   help="section-strain form: end (6 parameters, default) or distributed (8)")
    p.add_argument("--sensors", type=_checks.sensors_arg, default=None,
                   help="the tube: number of gratings (default: the form's parameter count, 6 "
                        "or 8); --model: point sensors placed with the gratings, kind:count "
                        "(displacement:1, rotation:1, comma-separated; docs/sensor-kinds.md)")
    p.add_argument("--criterion", default="gap",
                   help="gap, cond, sigma_min, logdet, d_optimal, a_optimal, e_optimal (the "
                        "Fisher information of the readings), robust (the worst ratio of the "
                        "p95 per entry to --baseline's), robust_ratio or robust_relative "
                        "(default gap)")
    p.add_argument("--baseline", default="paper",
                   help="robust: layout to beat in every entry, C1..C4, a layout file, 'paper' "
                        "(C3 for the end form, C4 for distributed) or 'none' (error relative to "
                        "the reference displacement instead)")
    p.add_argument("--tilted", type=int, default=1,
                   help="number of gratings at 45 deg, the others at 0 (default 1, the paper's)")
    p.add_argument("--beta", choices=("rule", "free"), default="rule",
                   help="grating angles: rule (--tilted gratings at 45 deg, the others at 0; "
                        "default) or free (every angle a search variable in --beta-bounds; "
                        "--tilted is then ignored)")
    p.add_argument("--beta-bounds", default="0,90",
                   help="--beta free: bounds of every grating's angle, deg (default 0,90)")
    p.add_argument("--statistic", choices=("quantile", "mean", "max"), default="quantile",
                   help="robust: statistic of |error| per entry (default quantile)")
    p.add_argument("--quantile", type=float, default=QUANTILE,
                   help=f"robust: the quantile ({QUANTILE})")
    p.add_argument("--dofs", default="v,w",
                   help="robust: tip dofs of the entries, comma-separated (default v,w)")
    p.add_argument("--candidates", type=int, default=N_POLISH,
                   help=f"robust: best swarm layouts polished and judged "
                        f"(default {N_POLISH})")
    p.add_argument("--rounds", type=int, default=presets.ROBUST["rounds"],
                   help=f"robust: rounds of the polish, each one Monte-Carlo correction of the "
                        f"analytic model and --refine-steps Adam steps on it (default "
                        f"{presets.ROBUST['rounds']})")
    p.add_argument("--swarms", type=int, default=None, help=f"independent swarms ({_default('swarms')})")
    p.add_argument("--particles", type=int, default=None,
                   help=f"particles per swarm ({_default('particles')}; paper 50)")
    p.add_argument("--iterations", type=int, default=None,
                   help=f"PSO iterations ({_default('iterations')}; paper 1000)")
    p.add_argument("--refine-steps", type=int, default=None,
                   help=f"Adam steps per refined particle ({_default('refine')}: robust's are "
                        f"per round of the corrected polish; 0: none)")
    p.add_argument("--refine-particles", type=int, default=8, help="best particles refined (8)")
    p.add_argument("--polish-steps", type=int, default=None,
                   help=f"Nelder-Mead steps of the polish's first round, on every swarm's best "
                        f"({_default('polish')}; later rounds keep 1/8 of the starts for 4x the "
                        f"steps; 0: no polish)")
    p.add_argument("--epigraph-steps", type=int, default=None,
                   help=f"for the gap: proximal epigraph steps (steps on the closest eigenvalue "
                        f"pairs) of the first round, on the best {DEFAULTS['starts']} swarms' "
                        f"bests ({_default('epigraph')}; "
                        f"a second round keeps 1/8 of them for 4x the steps; 0: none)")
    p.add_argument("--threshold", type=float, default=None,
                   help="stop the whole search (swarms and polish) as soon as its best reaches "
                        "this value (paper: 1000 for the gap)")
    p.add_argument("--min-spacing", type=float, default=0.0,
                   help="minimum surface distance between gratings, mm (default 0: none)")
    p.add_argument("--draws", type=int, default=ROBUST_DRAWS,
                   help=f"robust: Monte-Carlo draws of the polish's corrections and, other "
                        f"draws, of the decision ({ROBUST_DRAWS})")
    p.add_argument("--report-draws", type=int, default=None,
                   help=f"fresh draws of the robust criteria in the report (default: robust "
                        f"--draws, others {REPORT_DRAWS}; 0: skip)")
    p.add_argument("--eig", choices=("lapack", "kernel"), default=None,
                   help="eigenvalue back end of the gap (default lapack)")
    p.add_argument("--fail-safe", type=int, default=0, metavar="K",
                   help="score each layout by its worst case over the loss of any K gratings "
                        "(the robust statistic, or cond / sigma_min / logdet; not the gap); the "
                        "report is of the intact layout (default 0: off; docs/faults.md)")
    p.add_argument("--budget", type=float, default=None, metavar="S",
                   help="wall-clock budget of the whole command from the process's start, "
                        "s: each stage starts only while it is expected to end in time, the "
                        "best layout found by then is reported and --json lists what was cut "
                        "under \"skipped\" (the robust searches: the baseline when nothing else "
                        "fits; default: none)")
    p.add_argument("--restarts", type=int, default=None, metavar="N",
                   help=f"robust: at most N more passes of the whole search, each with other "
                        f"swarm seeds and the same decision draws, the best decided kept; under "
                        f"--budget each starts only while the budget leaves time for one "
                        f"(default {presets.RESTARTS} with --budget, else 0)")
    p.add_argument("--init", choices=("random", "greedy"), default="random",
                   help="swarm start: random (uniform particles, default) or greedy (one "
                        "particle of every swarm at the greedy D-optimal layout of a candidate "
                        "grid, Fisher information with the grating noise)")
    p.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    _distributed.add_flags(p)
    add_model_arguments(p, place=True)
    p.set_defaults(func=run, before_jax=before_jax)


def _setting(args, what: str, robust: bool, minimum: int) -> int:
    """The flag's value, or the criterion's default (robust with --beta free: its own);
    out-of-range values are refused, never replaced by the default."""
    flags = {"refine": "refine-steps", "polish": "polish-steps", "epigraph": "epigraph-steps"}
    v = getattr(args, flags.get(what, what).replace("-", "_"))
    if v is None:
        table = FREE_BETA_DEFAULTS if args.beta == "free" else ROBUST_DEFAULTS
        v = (table if robust else DEFAULTS)[what]
    if v < minimum:
        raise ValueError(f"--{flags.get(what, what)} must be >= {minimum}, got {v}")
    return int(v)


def run(args) -> int:
    _checks.check_threshold(args.threshold)
    if args.budget is not None and not args.budget > 0:
        raise ValueError(f"--budget must be > 0 s, got {args.budget}")
    args.restarts = _checks.restarts(args.restarts, args.budget)
    import jax  # noqa: PLC0415
    import numpy as np  # noqa: PLC0415

    from jifem.placement import registry  # noqa: PLC0415
    from jifem.placement.criteria import robust_model  # noqa: PLC0415
    from jifem.placement.problem import tube_problem  # noqa: PLC0415
    from jifem.placement.report import tube_entries  # noqa: PLC0415
    from jifem.placement.configs import (CorrectedConfig, EpigraphConfig,  # noqa: PLC0415
                                         epigraph_starts,
                                         PolishConfig, RefineConfig, SwarmConfig)
    from jifem.placement.search import (held_layout, place, place_robust,  # noqa: PLC0415
                                        summary)
    from jifem.placement.stages import late  # noqa: PLC0415
    from jifem.placement.space import tilt_choices, tube_space  # noqa: PLC0415

    if args.model is not None:
        _checks.refuse_flags(args, "with --model (the model's members and forms: give "
                             "--gratings N and --forms)", {"--form": None, "--threshold": None})
        if isinstance(args.sensors, int):
            raise ValueError(f"--sensors {args.sensors} means nothing with --model as a number "
                             "of gratings (give --gratings N); point sensors are kind:count, "
                             "e.g. --sensors displacement:1")
        return run_frame_place(args)
    _checks.refuse_flags(args, "without --model", {
        "--gratings": None, "--forms": None, "--baseline-model": None, "--against": "entry",
        "--splits": presets.FRAME_SPLITS,
        "--x-bounds": ",".join(f"{v:g}" for v in presets.FRAME_X_BOUNDS)})
    args.form = args.form or "end"
    t0 = time.perf_counter()
    from jifem.config import compilation_cache_dir  # noqa: PLC0415

    record_startup(compilation_cache_dir(), t0 - process_start())  # what a budget expects
    # --budget: the whole command from the process's start; the search stops in time for the rest
    deadline = (None if args.budget is None
                else process_start() + args.budget - finish_reserve(args.budget))
    rt = _distributed.start(args)  # before any JAX work; process 0 alone prints
    name = args.criterion
    if args.sensors is not None:
        if not isinstance(args.sensors, int):
            raise ValueError("--sensors kind:count (point sensors) needs --model; without it "
                             "--sensors is the number of gratings on the tube")
        _checks.check_gratings(args.sensors, 1, "--sensors")
    m = registry.check_sensor_count(args.form, args.sensors, name)
    robust_name = name in ROBUST_CRITERIA
    if robust_name:
        _checks.refuse_flags(args, f"with --criterion {name} (a threshold stops the registry "
                             "criteria's search)", {"--threshold": None})
    swarms, particles, iterations, refine, polish, epigraph = _sizes(args, m, robust_name)
    _check_fail_safe(args, m)
    method = args.eig

    key = jax.random.key(args.seed)  # the only place a seed becomes a key
    k_search, k_draws, k_report = jax.random.split(key, 3)
    space = tube_space(m, args.form, min_spacing=args.min_spacing, n_tilted=args.tilted,
                       free_beta=args.beta == "free",
                       beta_bounds_deg=beta_bounds_arg(args.beta_bounds))
    seg = np.asarray(space.x_segments)
    _checks.check_spacing(args.min_spacing, m, seg[..., 1].max(-1) - seg[..., 0].min(-1),
                          np.asarray(space.radius))
    entries = robust_values = None
    report_draws = args.report_draws
    if report_draws is None:
        report_draws = args.draws if robust_name else REPORT_DRAWS
    progress = progress_printer(iterations, t0, rt.is_main)
    compile_before = compile_seconds()
    if robust_name:
        name, baseline, model_kw = _robust_setup(args, m)
        if args.fail_safe:
            model_kw["fail_safe"] = args.fail_safe
        against = "entry" if name == "robust_ratio" else "reference"
        report = registry.make_problem(args.form, eig_method=method)
        if deadline is not None:  # the report's criteria, after the search
            deadline -= _report_compile(space, report, deadline - time.perf_counter())
        sizes = dict(swarm=SwarmConfig(swarms, particles, iterations),
                     corrected=CorrectedConfig(steps=refine, rounds=args.rounds,
                                               candidates=args.candidates, draws=args.draws),
                     against=against, init=args.init)
        if late(deadline, 0.0, [lambda: tube_problem(args.form)]):  # its forward solutions
            tube = None
            result = held_layout(space, None, baseline, **sizes)
        else:
            tube = tube_problem(args.form)
            result = place_robust(k_search, tube, [space], baseline, model=model_kw,
                                  chunk=BUDGET_CHUNK if deadline else CHUNK, progress=progress,
                                  deadline=deadline, restarts=args.restarts, **sizes)
        search_compile = compile_seconds() - compile_before
        skipped = list(result.skipped)
        if report_draws > 0 and (tube is None or late(deadline)):
            skipped.append(f"report on {report_draws} fresh draws")
        elif report_draws > 0:
            entries, robust_values = tube_entries(result.sites, tube, k_report, report_draws,
                                                  baseline, model_kw)
    else:
        problem = registry.make_problem(args.form, eig_method=method, fail_safe=args.fail_safe)
        if deadline is not None and report_draws == 0:  # the report's criteria, after it
            deadline -= _report_compile(space, problem, deadline - time.perf_counter())
        result = place(k_search, name, problem, space,
                       swarm=SwarmConfig(swarms, particles, iterations),
                       refine=RefineConfig(steps=refine, n_starts=args.refine_particles),
                       polish=PolishConfig(steps=polish),
                       epigraph=EpigraphConfig(steps=epigraph, n_starts=epigraph_starts(
                           dict(DEFAULTS, swarms=swarms))),
                       threshold=args.threshold, chunk=BUDGET_CHUNK if deadline else CHUNK,
                       progress=progress, deadline=deadline, init=args.init)
        search_compile = compile_seconds() - compile_before
        report = problem
        skipped = list(result.skipped)
        if report_draws > 0 and late(deadline):
            skipped.append(f"report on {report_draws} fresh draws")
        elif report_draws > 0:
            tube = tube_problem(args.form)
            fm = robust_model(tube, np.zeros(m, np.int32), k_report, estimator="montecarlo",
                              n_draws=report_draws, dofs=("v", "w"))
            report = registry.make_problem(args.form, eig_method=method, robust=fm)
    if not np.isfinite(result.value) and args.min_spacing > 0:
        raise ValueError(f"no layout the search found keeps --min-spacing {args.min_spacing:g} mm "
                         f"between {m} gratings (best {name} = {result.value:g}); lower the "
                         "spacing or search longer")
    if args.threshold is not None and not result.reached and rt.is_main:
        print(f"jifem place: warning: --threshold {args.threshold:g} was not reached: the best {name} "
              f"is {result.value:.6g}", file=sys.stderr)
    # --budget: the layout's criteria only while they fit before its end (the output's margin kept)
    end = None if args.budget is None else (process_start() + args.budget
                                            - 0.5 * finish_reserve(args.budget))
    criteria = not late(end, 0.0, [lambda: registry.evaluate_all(result.sites, report)])
    if not criteria:
        skipped.append("the layout's criteria")
    out = summary(result, report, paper.LENGTH, criteria=criteria)
    if robust_values is not None:
        out["criteria"].update(robust_values)
    out["seconds"] = seconds = time.perf_counter() - t0  # the whole command, report included
    if not rt.is_main:
        return 0
    if entries is not None:
        out["criterion"], out["entries"] = name, entries
    if robust_name:
        out["passes"] = result.passes
    if args.fail_safe:
        out["fail_safe"] = args.fail_safe
    if args.budget is not None:
        out["skipped"] = skipped
    out["search_seconds"] = result.seconds
    out["compile_seconds"] = search_compile
    units = {c: registry.get(c).unit for c in out["criteria"]}
    if args.json:
        extra = {"entries": "mm"} if entries else {}
        print_json(out, units=json_units(layout=["x/L", "deg", "deg"], best=registry.get(name).unit,
                                         criteria=units, seconds="s", **extra))
        return 0
    rows, values = out["layout"], out["criteria"]
    entry = registry.get(name)
    unit = f" {entry.unit}" if entry.unit and entry.unit != "1" else ""
    print(f"jifem place: {name} ({'maximise' if entry.sense == 'max' else 'minimise'}), "
          f"{args.form} form, {m} gratings; {swarms} swarms x {particles} particles x "
          f"{iterations} iterations, {refine} refinement steps, {polish} polish steps, "
          f"{epigraph} epigraph steps, seed {args.seed}")
    if robust_name:
        print(f"best {name} = {result.value:.6g}{unit}: the search's own estimate (screened by the "
              f"analytic model, polished on it corrected by {args.draws} Monte-Carlo draws, "
              f"decided on {args.draws} others); the criteria below are measured on "
              f"{report_draws} fresh draws, not used in the search")
    else:
        rows_tilted = tilt_choices(space)[result.choice]
        tilt = (f"tilted grating in row {int(rows_tilted[0]) + 1}; " if rows_tilted.size else "")
        print(f"best {name} = {result.value:.6g}{unit} (PSO alone {result.pso_value:.6g}"
              f"{'; threshold reached' if result.reached else ''}); {tilt}"
              f"iterations reached {int(np.max(result.iterations))}")
    b_digits = 2 if space.free_beta else 0
    print(format_table(["sensor", "x/L", "theta (deg)", "beta (deg)"],
                       [[f"eps_{i + 1}", f"{r[0]:.4f}", f"{r[1]:.2f}", f"{r[2]:.{b_digits}f}"]
                        for i, r in enumerate(rows)]))
    if "robust" not in values:
        print("(robust criteria not reported: --report-draws 0)")
    elif not robust_name:
        print(f"(robust: p95 of the tip error |(dv, dw)| over {report_draws} fresh draws, worst of "
              f"loads A-C, mm)")
    print(format_table(["criterion", "value", "unit"],
                       [[k, f"{v:.6g}", units[k] or "-"] for k, v in values.items()]))
    if entries is not None:
        print(format_table(["case", "dof", f"{args.statistic} |error| (mm)", "reference (mm)",
                            "baseline (mm)"],
                           [[e["case"], e["dof"], f"{e['value']:.4g}", f"{e['reference']:.4g}",
                             "-" if e["baseline"] is None else f"{e['baseline']:.4g}"]
                            for e in entries]))
    print(f"{result.evaluations} criterion evaluations, {seconds:.1f} s (search "
          f"{result.seconds:.1f} s, of which compilation {search_compile:.1f} s)")
    if args.budget is not None:
        print(f"--budget {args.budget:g} s: " + ("; ".join(skipped) + " skipped" if skipped
                                                 else "nothing skipped"))
    return 0


def _sizes(args, m: int, robust: bool) -> tuple[int, ...]:
    """(swarms, particles, iterations, refine, polish, epigraph) of the flags or the defaults,
    every out-of-range flag refused (plain Python: the check before JAX's import too)."""
    sizes = tuple(_setting(args, w, robust, 1) for w in ("swarms", "particles", "iterations"))
    sizes += tuple(_setting(args, w, robust, 0) for w in ("refine", "polish", "epigraph"))
    for flag, v, lo in (("--draws", args.draws, 1), ("--candidates", args.candidates, 1),
                        ("--rounds", args.rounds, 0),
                        ("--refine-particles", args.refine_particles, 1),
                        ("--report-draws", args.report_draws, 0)):
        if v is not None and v < lo:
            raise ValueError(f"{flag} must be >= {lo}, got {v}")
    if not 0 < args.quantile < 1:
        raise ValueError(f"--quantile must lie in (0, 1), got {args.quantile}")
    if not 0 <= args.tilted <= m:
        raise ValueError(f"--tilted must lie in [0, {m}] for {m} gratings, got {args.tilted}")
    if args.min_spacing < 0:
        raise ValueError(f"--min-spacing must be >= 0 mm, got {args.min_spacing}")
    return sizes


def before_jax(args) -> int | None:
    """``--budget`` that cannot fit JAX's import: the baseline, before importing it.

    The start-up (the interpreter, JAX and the library) is the one part of a command no stage
    can pace; its records (:func:`jifem.cli._common.expected_startup`, scaled by the load
    average) say whether it would end past the budget's deadline. Then the robust tube search
    against a paper layout (C1-C4) returns what it holds before any unit, as
    :func:`jifem.placement.search.held_layout` would: the baseline, its worst ratio to its own
    entries 1, every stage named skipped (no criteria: they need JAX). None: the command runs
    as usual (no budget, another search, or the start-up fits)."""
    from jifem.config import compilation_cache_dir  # noqa: PLC0415
    from jifem.paper.constants import LAYOUT_FORM, LAYOUTS  # noqa: PLC0415
    from jifem.placement.held import skipped_stages  # noqa: PLC0415

    if args.budget is None or args.model is not None or not args.budget > 0:
        return None
    form = args.form or "end"
    b = {"end": "C3", "distributed": "C4"}[form] if args.baseline == "paper" else args.baseline
    m = FORMS[form]
    if (args.criterion not in ("robust", "robust_ratio") or LAYOUT_FORM.get(b) != form
            or args.sensors not in (None, m) or args.fail_safe or args.threshold is not None):
        return None
    rows = [tuple(float(v) for v in r) for r in LAYOUTS[b]]
    lo, hi = beta_bounds_arg(args.beta_bounds)
    fits = (all(lo <= r[2] <= hi for r in rows) if args.beta == "free"
            else sum(r[2] == 45.0 for r in rows) == args.tilted)
    if not fits:  # the baseline does not lie in the space: no held value without JAX
        return None
    _, _, iterations, refine, _, _ = _sizes(args, m, True)
    expected = expected_startup(compilation_cache_dir())
    start = process_start()
    if expected is None or time.perf_counter() + expected <= (start + args.budget
                                                              - finish_reserve(args.budget)):
        return None
    skipped = ["the search (JAX's import, expected to take "
               f"{expected:.1f} s, would end past the budget)"]
    skipped += skipped_stages(iterations, args.rounds, refine) + ["the layout's criteria"]
    seconds = time.perf_counter() - start
    if args.json:
        import json  # noqa: PLC0415

        out = {"best": 1.0, "layout": [list(r) for r in rows], "criteria": {}, "evaluations": 0,
               "seconds": seconds, "skipped": skipped, "search_seconds": 0.0,
               "compile_seconds": 0.0,
               "units": json_units(layout=["x/L", "deg", "deg"], best=RATIO_UNIT, criteria={},
                                   seconds="s")}
        json.dump(out, sys.stdout)
        sys.stdout.write("\n")
        return 0
    print(f"jifem place: robust_ratio (minimise), {form} form, {m} gratings: --budget "
          f"{args.budget:g} s holds the baseline {b} (worst ratio 1 to itself)")
    print(format_table(["sensor", "x/L", "theta (deg)", "beta (deg)"],
                       [[f"eps_{i + 1}", f"{r[0]:.4f}", f"{r[1]:.2f}", f"{r[2]:.0f}"]
                        for i, r in enumerate(rows)]))
    print(f"--budget {args.budget:g} s: " + "; ".join(skipped) + " skipped")
    return 0


#: The robust ratio's unit (jifem.placement.registry's "robust_ratio" entry: a pure number).
RATIO_UNIT = "-"


def _check_fail_safe(args, m: int) -> None:
    """--fail-safe K: an integer in [0, m - 1], not with the gap (a square A loses its rank)."""
    from jifem.placement import registry  # noqa: PLC0415
    if not 0 <= args.fail_safe < m:
        raise ValueError(f"--fail-safe must lie in [0, {m - 1}] for {m} gratings, got "
                         f"{args.fail_safe}")
    if args.fail_safe and registry.get(args.criterion).needs_square:
        raise ValueError(f"--fail-safe with --criterion {args.criterion}: the gap needs a square "
                         "sensor map, which the loss of any grating leaves singular; use "
                         "cond, sigma_min, logdet or robust with more gratings (--sensors)")
    tilted_fail_safe(args)


def _robust_setup(args, m: int):
    """(criterion name, baseline sites or None, robust_model keywords) of the robust flags."""
    from jifem.io.layout_file import resolve_layout  # noqa: PLC0415

    try:
        dofs = tuple(DOF_INDEX[d.strip()] for d in args.dofs.split(",") if d.strip())
    except KeyError as e:
        raise ValueError(f"--dofs: unknown dof {e.args[0]!r}; choose from {list(DOF_INDEX)}") from None
    if not dofs:
        raise ValueError(f"--dofs names no dof; choose from {list(DOF_INDEX)}")
    baseline = None
    if args.baseline != "none":
        b = {"end": "C3", "distributed": "C4"}[args.form] if args.baseline == "paper" else args.baseline
        _, b_sites, b_form, _ = resolve_layout(b, None)
        if b_form != args.form:
            raise ValueError(f"--baseline {b} is a {b_form}-form layout; the search is in the "
                             f"{args.form} form (give --form {b_form} or another baseline)")
        baseline = b_sites
    name = args.criterion
    if name == "robust":
        name = "robust_relative" if baseline is None else "robust_ratio"
    if name == "robust_ratio" and baseline is None:
        raise ValueError("robust_ratio needs a --baseline (not 'none')")
    if name == "robust_relative":
        baseline = None
    return name, baseline, dict(statistic=args.statistic, quantile=args.quantile,
                                dofs=dofs)


def _report_compile(space, problem, within: float) -> float:
    """Seconds the report's criteria (:func:`jifem.placement.registry.evaluate_all` of the best
    layout) must compile after the search: 0 where their program is compiled or stored; a
    ``--budget`` keeps them free."""
    import jax  # noqa: PLC0415

    from jifem.optim.stored import pending  # noqa: PLC0415
    from jifem.placement import registry  # noqa: PLC0415
    from jifem.placement.space import bounds, decode  # noqa: PLC0415

    if within <= 0:
        return 0.0  # no time left for anything: the criteria are skipped at the end anyway
    # the layout's shapes only (traced, not run: no small program compiled for it)
    sites = jax.eval_shape(lambda: decode(bounds(space)[0], space, 0))
    return pending(lambda: registry.evaluate_all(sites, problem), within=within)
