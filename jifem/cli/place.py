"""``jifem place``: search a strain-grating layout on the paper's cantilever (PSO + optax).

    jifem place --form end --sensors 6 --criterion gap

Runs S independent swarms of N particles for K iterations (vmapped; sharded when there are
several devices; for the gap the tilt slot is a per-particle variable), optionally refines the
best particles with Adam on the smoothed criterion, polishes the swarms' bests (optionally
by batched Nelder-Mead, and for the gap by proximal epigraph steps on the closest eigenvalue
pairs, each by successive halving), and prints the layout as the paper's Table 1 rows (x/L,
theta deg, beta deg) with every registry criterion. ``--threshold V`` stops the whole search as
soon as V is reached. Progress goes to stderr, only when it is a terminal. ``--json`` prints
{"best", "layout", "criteria", "evaluations", "seconds", "search_seconds", "compile_seconds"}:
``seconds`` is the whole command, ``search_seconds`` the search, ``compile_seconds`` the time JAX
spent tracing and compiling (or loading compiled programs from the persistent cache,
$JIFEM_CACHE_DIR, default ~/.cache/jifem; JIFEM_CACHE_DIR=off or JIFEM_NO_CACHE=1: no cache).
"""

from __future__ import annotations

import sys
import time

import jax
import numpy as np

from jifem import paper
from jifem.cli._common import compile_seconds, format_table, print_json
from jifem.placement import layout as lay
from jifem.placement import registry
from jifem.placement import robust_criterion
from jifem.placement.robust_criterion import SEARCH_DRAWS
from jifem.placement.search import place, summary
from jifem.section_fits import FORMS

#: Defaults (docs/placement.md): many short swarms (the gap is very multimodal: the best layout is
#: the best of many basins), then an epigraph polish of every swarm's best by successive
#: halving (the polish, not the swarm, climbs the gap's ridges, where several eigenvalue pairs
#: are equally close and Nelder-Mead stalls).
DEFAULT_SWARMS = 256
DEFAULT_PARTICLES = 20
DEFAULT_ITERATIONS = 100
DEFAULT_REFINE = 0
DEFAULT_POLISH = 0
#: Epigraph steps of the first round on every swarm's best (a max-min criterion: the gap).
DEFAULT_EPIGRAPH = 100
#: The robust criterion is about 1000 times dearer per evaluation: smaller defaults.
ROBUST_DEFAULTS = dict(swarms=2, particles=24, iterations=60, refine=30, polish=0, epigraph=0)
#: Draws of the robust criterion in the final report (inside the search: SEARCH_DRAWS).
REPORT_DRAWS = 1000
CHUNK = 25


def register(subparsers) -> None:
    p = subparsers.add_parser("place", help="search a grating layout (PSO + gradient refinement)",
                              description=__doc__.split("\n\n")[0])
    p.add_argument("--form", choices=sorted(FORMS), default="end",
                   help="section-strain form: end (6 parameters) or distributed (8)")
    p.add_argument("--sensors", type=int, default=None,
                   help="number of gratings (default: the form's parameter count, 6 or 8)")
    p.add_argument("--criterion", default="gap",
                   help="gap, cond, sigma_min, logdet or robust (default gap)")
    p.add_argument("--swarms", type=int, default=None, help=f"independent swarms (default {DEFAULT_SWARMS})")
    p.add_argument("--particles", type=int, default=None,
                   help=f"particles per swarm (default {DEFAULT_PARTICLES}; paper 50)")
    p.add_argument("--iterations", type=int, default=None,
                   help=f"PSO iterations (default {DEFAULT_ITERATIONS}; paper 1000)")
    p.add_argument("--refine-steps", type=int, default=None,
                   help=f"Adam steps per refined particle (default {DEFAULT_REFINE}; 0: none)")
    p.add_argument("--refine-particles", type=int, default=8, help="best particles refined (8)")
    p.add_argument("--polish-steps", type=int, default=None,
                   help=f"Nelder-Mead steps of the polish's first round, on every swarm's best "
                        f"(default {DEFAULT_POLISH}, robust {ROBUST_DEFAULTS['polish']}; later "
                        f"rounds keep 1/8 of the starts for 4x the steps; 0: no polish)")
    p.add_argument("--epigraph-steps", type=int, default=None,
                   help=f"for the gap: proximal epigraph steps (steps on the closest eigenvalue "
                        f"pairs) of the first round, on every swarm's best (default "
                        f"{DEFAULT_EPIGRAPH}; a second round keeps 1/8 of them for 4x the steps; "
                        f"0: none)")
    p.add_argument("--threshold", type=float, default=None,
                   help="stop the whole search (swarms and polish) as soon as its best reaches "
                        "this value (paper: 1000 for the gap)")
    p.add_argument("--min-spacing", type=float, default=0.0,
                   help="minimum surface distance between gratings, mm (default 0: none)")
    p.add_argument("--draws", type=int, default=SEARCH_DRAWS,
                   help=f"Monte-Carlo draws of the robust criterion in the search ({SEARCH_DRAWS})")
    p.add_argument("--report-draws", type=int, default=REPORT_DRAWS,
                   help=f"draws of the robust criterion in the report ({REPORT_DRAWS}; 0: skip)")
    p.add_argument("--eig", choices=("lapack", "kernel"), default=None,
                   help="eigenvalue back end of the gap (default lapack)")
    p.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    p.add_argument("--json", action="store_true", help="print one JSON object")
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
    t0 = time.perf_counter()
    name = args.criterion
    m = registry.check_sensor_count(args.form, args.sensors, name)
    robust_name = name == "robust"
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
    polish = args.polish_steps
    if polish is None:
        polish = ROBUST_DEFAULTS["polish"] if robust_name else DEFAULT_POLISH
    if polish < 0:
        raise ValueError(f"--polish-steps must be >= 0, got {polish}")
    epigraph = args.epigraph_steps
    if epigraph is None:
        epigraph = ROBUST_DEFAULTS["epigraph"] if robust_name else DEFAULT_EPIGRAPH
    if epigraph < 0:
        raise ValueError(f"--epigraph-steps must be >= 0, got {epigraph}")
    method = args.eig

    key = jax.random.key(args.seed)  # the only place a seed becomes a key
    k_search, k_draws, k_report = jax.random.split(key, 3)
    robust = None
    if robust_name:
        robust = robust_criterion.robust_model(k_draws, args.form, m, n_draws=args.draws)
    problem = registry.make_problem(args.form, eig_method=method, robust=robust)
    space = lay.layout_space(m, min_spacing=args.min_spacing)
    compile_before = compile_seconds()
    result = place(k_search, name, problem, space, n_swarms=swarms, n_particles=particles,
                   n_iterations=iterations, refine_steps=refine, n_refine=args.refine_particles,
                   polish_steps=polish, epigraph_steps=epigraph, n_epigraph=swarms,
                   threshold=args.threshold, chunk=CHUNK,
                   progress=_progress(iterations, t0))
    search_compile = compile_seconds() - compile_before

    report = problem
    if args.report_draws > 0:
        report = registry.make_problem(args.form, eig_method=method, robust=robust_criterion.robust_model(
            k_report, args.form, m, n_draws=args.report_draws))
    out = summary(result, report, paper.LENGTH)
    out["seconds"] = seconds = time.perf_counter() - t0  # the whole command, report included
    if args.json:
        out["search_seconds"] = result.seconds
        out["compile_seconds"] = search_compile
        print_json(out)
        return 0
    rows, values = out["layout"], out["criteria"]
    entry = registry.get(name)
    print(f"jifem place: {name} ({'maximise' if entry.sense == 'max' else 'minimise'}), "
          f"{args.form} form, {m} gratings; {swarms} swarms x {particles} particles x "
          f"{iterations} iterations, {refine} refinement steps, {polish} polish steps, {epigraph} epigraph steps, "
          f"seed {args.seed}")
    print(f"best {name} = {result.value:.6g} (PSO alone {result.pso_value:.6g}"
          f"{'; threshold reached' if result.reached else ''}); "
          f"tilted grating in row {int(lay.tilt_choices(space)[result.choice][0]) + 1}; "
          f"iterations reached {int(np.max(result.iterations))}")
    print(format_table(["sensor", "x/L", "theta (deg)", "beta (deg)"],
                       [[f"eps_{i + 1}", f"{r[0]:.4f}", f"{r[1]:.2f}", f"{r[2]:.0f}"]
                        for i, r in enumerate(rows)]))
    if "robust" not in values:
        print("(robust criterion not reported: --report-draws 0)")
    print(format_table(["criterion", "value"], [[k, f"{v:.6g}"] for k, v in values.items()]))
    print(f"{result.evaluations} criterion evaluations, {seconds:.1f} s (search "
          f"{result.seconds:.1f} s, of which compilation {search_compile:.1f} s)")
    return 0
