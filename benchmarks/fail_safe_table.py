"""Losing any one grating: the ordinary robust optimum, the fail-safe one and the paper's repeated
layouts (issue #25).

Tube (the paper's cantilever, loads A-C, tip v, w): for each ``--cases`` entry FORM:M (end form
against C3, distributed against C4), two searches of ``jifem place --criterion robust``
(:func:`jifem.placement.search.place_robust`, small sizes, ``--tilted`` gratings of the tilt
rule): the ordinary one and ``fail_safe=1``; and the paper's layouts (C3 in the end form, C4 in
the end and the distributed form). Each layout is measured on fresh Monte-Carlo draws: the p95
of the tip error |(dv, dw)|, worst load case, intact (the price) and at its worst over the loss
of any one grating (:func:`jifem.placement.criteria.error_norm` with ``fail_safe=1``; infinite
where a loss leaves the section unobservable: a square fit, or the tilt rule's one tilted
grating, whose loss loses torsion).

Wing (``--wing``; ``examples/wing-frame/model-spar.toml``, one inverse member over the main
spar, end form, Table 8's 11 load steps): the chosen 24 gratings (``layout-24-spar.json``, the
ordinary robust optimum against C4) and the paper's repeated layouts on the same spar (C4 per
section, 24 gratings; C3 per section, the model's own 18): the p95 RMSD over the 16 points of v
and w, worst load step (:func:`jifem.placement.criteria.rmsd_statistics`), intact and at its
worst over the loss of any one grating. No fail-safe search on the wing here.

Rows are appended to ``--out`` as they come (``--fresh`` starts the file anew).

    nice -n 10 python benchmarks/fail_safe_table.py --cases end:8 distributed:9 distributed:10 \
        --iterations 10 --steps 5 --wing
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import _common as C  # noqa: E402


def _rows(sites, length):
    return np.column_stack([np.asarray(sites.x) / length, np.rad2deg(np.asarray(sites.theta)),
                            np.rad2deg(np.asarray(sites.beta))]).round(4).tolist()


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cases", nargs="*", default=["end:7"],
                    help="FORM:M tube searches (end:7 end:8 distributed:9 distributed:10)")
    ap.add_argument("--draws", type=int, default=2000, help="fresh draws of the measurement")
    ap.add_argument("--iterations", type=int, default=20)
    ap.add_argument("--steps", type=int, default=10, help="corrected-polish steps")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--tilted", type=int, nargs="+", default=[2],
                    help="tilted gratings of the tilt rule (a fail-safe layout needs >= 2; with "
                         "1 only the ordinary search is run)")
    ap.add_argument("--paper", action="store_true", help="the tube rows of C3 and C4")
    ap.add_argument("--wing", action="store_true", help="the wing rows")
    ap.add_argument("--wing-draws", type=int, default=500)
    ap.add_argument("--wing-layout", action="append", default=[], metavar="NAME=FILE",
                    help="with --wing: also a layout file of the spar's 24 gratings (a `jifem "
                         "place --model ... --json` output), e.g. the fail-safe optimum")
    ap.add_argument("--wing-only-extra", action="store_true",
                    help="with --wing-layout: only those layouts")
    ap.add_argument("--fresh", action="store_true", help="start --out anew")
    ap.add_argument("--out", default=os.path.join(os.path.dirname(os.path.abspath(__file__)),
                                                  "results", "fail_safe.jsonl"))
    args = ap.parse_args(argv)
    jax = C.setup_jax()
    from jifem import paper  # noqa: PLC0415
    from jifem.placement import criteria as rc  # noqa: PLC0415
    from jifem.placement.configs import CorrectedConfig, SwarmConfig  # noqa: PLC0415
    from jifem.placement.problem import tube_problem  # noqa: PLC0415
    from jifem.placement.search import place_robust  # noqa: PLC0415
    from jifem.placement.space import tube_space  # noqa: PLC0415

    if args.out:
        os.makedirs(os.path.dirname(args.out), exist_ok=True)
        if args.fresh and os.path.exists(args.out):
            os.unlink(args.out)

    def emit(row):
        print(json.dumps(row), flush=True)
        if args.out:
            with open(args.out, "a") as f:
                f.write(json.dumps(row) + "\n")

    key = jax.random.key(args.seed + 1000)
    problems = {}

    def tube(form):
        if form not in problems:
            problems[form] = tube_problem(form)
        return problems[form]

    def measure_tube(sites, form):
        member = np.zeros(np.asarray(sites.x).size, np.int32)
        out = []
        for k in (0, 1):
            fm = rc.robust_model(tube(form), member, key, estimator="montecarlo",
                                 n_draws=args.draws, dofs=("v", "w"), fail_safe=k)
            out.append(float(jax.jit(rc.error_norm)(sites, fm)))
        return out

    search = dict(swarm=f"2 x 16 x {args.iterations}", polish_steps=args.steps, rounds=1,
                  decision_draws=500)
    for case in args.cases:
        form, m = case.split(":")
        m = int(m)
        base = paper.layout_sites("C3" if form == "end" else "C4")
        for t in args.tilted:
            space = tube_space(m, form, n_tilted=t)
            for k in ((0,) if t <= 1 else (0, 1)):
                t0 = time.perf_counter()
                res = place_robust(jax.random.key(args.seed), tube(form), [space], base,
                                   swarm=SwarmConfig(2, 16, args.iterations),
                                   corrected=CorrectedConfig(steps=args.steps, rounds=1,
                                                             candidates=2, draws=500),
                                   against="entry",
                                   model={"dofs": ("v", "w"), **({"fail_safe": k} if k else {})})
                secs = time.perf_counter() - t0
                intact, lost = measure_tube(res.sites, form)
                emit(dict(structure=f"tube, {form} form, {m} gratings, {t} tilted",
                          layout="fail-safe optimum" if k else "ordinary robust optimum",
                          p95_tip_intact_mm=intact, p95_tip_worst_loss_of_one_mm=lost,
                          search_seconds=secs, search=search, draws=args.draws,
                          baseline="C3" if form == "end" else "C4",
                          layout_rows=_rows(res.sites, paper.LENGTH)))
    if args.paper:
        for pattern, form in (("C3", "end"), ("C4", "end"), ("C4", "distributed")):
            sites = paper.layout_sites(pattern)
            intact, lost = measure_tube(sites, form)
            emit(dict(structure=f"tube, {form} form, {np.asarray(sites.x).size} gratings",
                      layout=f"paper {pattern}", p95_tip_intact_mm=intact,
                      p95_tip_worst_loss_of_one_mm=lost, draws=args.draws,
                      layout_rows=_rows(sites, paper.LENGTH)))
    if args.wing:
        from jifem.io.model_file import load_model  # noqa: PLC0415
        from jifem.placement.baselines import repeated_pattern, structure_of  # noqa: PLC0415
        from jifem.placement.problem import model_problem  # noqa: PLC0415

        chosen = C.wing_spar_24()
        spar = load_model(C.WING_SPAR)
        problem = model_problem(chosen)
        c4, _ = repeated_pattern("C4", structure_of(spar))
        from jifem.io.layout_file import read_layout_file  # noqa: PLC0415
        from jifem.sensors import sites_from_degrees  # noqa: PLC0415

        layouts = [] if args.wing_only_extra else [
            ("chosen 24 (layout-24-spar.json, ordinary robust optimum)", chosen.sites),
            ("paper C4 repeated per section", c4),
            ("paper C3 repeated per section (model-spar.toml)", spar.sites)]
        length = float(np.linalg.norm(np.diff(np.asarray(spar.frame.nodes)[:2], axis=0)))
        for item in args.wing_layout:
            name, path = item.split("=", 1)
            rows = read_layout_file(path, width=4)
            layouts.append((name, sites_from_degrees(rows[:, 1:], length,
                                                     rows[:, 0].astype(int))))
        for name, sites in layouts:
            member = np.asarray(sites.member)
            out = []
            for k in (0, 1):
                fm = rc.robust_model(problem, member, key, estimator="montecarlo",
                                     n_draws=args.wing_draws, fail_safe=k)
                stat, ok = jax.jit(rc.rmsd_statistics)(sites, fm)
                stat = np.where(bool(ok), np.asarray(stat), np.nan)
                out.append(dict(zip(("u", "v", "w"), np.max(stat, axis=0)[:3].tolist())))
                n_loads = stat.shape[0]
            emit(dict(structure=f"wing spar, end form, {member.size} gratings", layout=name,
                      p95_rmsd_intact_mm=out[0], p95_rmsd_worst_loss_of_one_mm=out[1],
                      draws=args.wing_draws, load_cases=n_loads))
    return 0


if __name__ == "__main__":
    sys.exit(main())
