"""Issue #27 study: one displacement sensor placed with the wing's gratings (docs/sensor-kinds.md).

The wing with one inverse element over the main spar (``examples/wing-frame/model-spar.toml``)
under its 11 load steps and the perturbation model of the paper (gratings misplaced 0.05 of their
piece, 9 deg, 9 deg, strain noise 3 sigma = 5 %), two robust searches of 18 gratings against C3
repeated (``jifem.placement.report.place_model``, the same seed and sizes):

1. 18 gratings alone;
2. 18 gratings + one displacement sensor (``sensors={"displacement": 1}``: it reads v, the
   global component the evaluation points show most, 3 sigma = 0.05 mm), its x along the spar
   one more search variable.

Then, on ``--draws`` fresh Monte-Carlo draws (the placement's own model,
``jifem.placement.criteria``: the sensor's noise does not scale with the load step), the p95 RMSD
of v and w over the 16 points per load step of each, and a scan (``--positions``, the analytic
model) of the second layout's gratings with the sensor moved along the span: the figure of the
worst load step's p95 RMSD against the sensor's position (``--figure``).

    nice -n 10 python benchmarks/study_sensor_kinds.py --draws 20000 \
        --figure benchmarks/results/sensor_position.png

``--sizes`` overrides the search's sizes (``jifem.placement.presets.FRAME`` by default), e.g.
``--sizes iterations=20,rounds=2``. One JSON object on stdout.
"""

from __future__ import annotations

import argparse
import json
import pathlib
import sys
import time

ROOT = pathlib.Path(__file__).resolve().parents[1]
sys.path.insert(1, str(ROOT))

import jax  # noqa: E402
import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402

from jifem.config import enable_x64  # noqa: E402

MODEL = ROOT / "examples" / "wing-frame" / "model-spar.toml"
DOFS = ("v", "w")


def _sizes(text: str) -> dict:
    out = {}
    for part in filter(None, (p.strip() for p in text.split(","))):
        k, _, v = part.partition("=")
        out[k.strip()] = int(v)
    return out


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--gratings", type=int, default=18)
    p.add_argument("--draws", type=int, default=20000, help="fresh Monte-Carlo draws (20000)")
    p.add_argument("--positions", type=int, default=20, help="sensor positions scanned (20)")
    p.add_argument("--sizes", default="", help="search sizes, e.g. iterations=20,rounds=2")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--figure", default=None, help="PNG of the error against the position")
    p.add_argument("--searches", default=None,
                   help="a JSON file of the two searches' results: read when it exists (the "
                        "searches are skipped), else written after them")
    args = p.parse_args(argv)
    enable_x64()
    from jifem.io import load_model
    from jifem.placement import criteria as rc
    from jifem.placement import presets
    from jifem.placement import space as sp
    from jifem.placement.problem import model_problem
    from jifem.placement.report import place_model
    from jifem.sensors import make_point_sensors

    t0 = time.perf_counter()
    model = load_model(MODEL)
    problem = model_problem(model)
    sizes = dict(presets.FRAME, **_sizes(args.sizes))
    key = jax.random.key(args.seed)
    k_search, k_eval = jax.random.split(key)
    saved = pathlib.Path(args.searches) if args.searches else None
    if saved is not None and saved.exists():
        runs, seconds = (json.loads(saved.read_text())[k] for k in ("runs", "seconds"))
    else:
        runs, seconds = {}, {}
        for name, request in (("alone", None), ("with_sensor", {"displacement": 1})):
            t = time.perf_counter()
            runs[name] = place_model(model, args.gratings, k_search, forms="model", sizes=sizes,
                                     report_draws=1, sensors=request,
                                     log=lambda line: print(f"  {name}: {line}",
                                                            file=sys.stderr, flush=True))
            runs[name].pop("_report")
            seconds[name] = round(time.perf_counter() - t, 1)
        if saved is not None:
            saved.write_text(json.dumps({"runs": runs, "seconds": seconds}, indent=1))
    sensor = runs["with_sensor"]["sensors"][0]
    L = float(np.linalg.norm(np.diff(np.asarray(model.frame.nodes)[:2], axis=0)))

    def sites_of(run):
        return sp.sites_from_rows(run["layout"], model.frame)

    def laser(x):
        return make_point_sensors("displacement", [sensor["member"]], [x],
                                  sensor["direction"], sensor["sigma"])

    def p95(sites, sensors, estimator="montecarlo"):  # (n_steps, 2) mm, the same draws
        fm = rc.robust_model(problem, np.asarray(sites.member), k_eval, estimator=estimator,
                             n_draws=args.draws, dofs=DOFS, sensors=sensors)
        stat, ok = jax.jit(rc.rmsd_statistics)(sites, fm)
        assert bool(ok)
        return np.asarray(stat)

    alone, searched = sites_of(runs["alone"]), sites_of(runs["with_sensor"])
    table = {"alone": p95(alone, None),
             "with_sensor": p95(searched, laser(sensor["x"])),
             "with_sensor_gratings_only": p95(searched, None),
             "alone_plus_sensor": p95(alone, laser(sensor["x"]))}
    # The scan: the searched gratings, the sensor moved along the span (analytic model).
    xs = np.linspace(L / args.positions, L, args.positions)
    fm = rc.robust_model(problem, np.asarray(searched.member), dofs=DOFS,
                         sensors=laser(float(xs[0])))
    scan_fn = jax.jit(lambda x: rc.rmsd_statistics(searched, rc.with_sensors(fm, laser_x(x)))[0])

    def laser_x(x):
        s = fm.sensors
        return type(s)(x=jnp.reshape(x, (1,)), direction=s.direction, sigma=s.sigma,
                       kind=s.kind, member=s.member, strain_sigma=s.strain_sigma)

    scan = np.stack([np.asarray(scan_fn(jnp.asarray(x))) for x in xs])  # (n_x, n_steps, 2)
    alone_a = p95(alone, None, "analytic")
    res = {
        "model": str(MODEL.relative_to(ROOT)), "gratings": args.gratings,
        "sizes": sizes, "search_seconds": seconds,
        "sensor": {**sensor, "x_over_L": sensor["x"] / L},
        "worst_ratio_decided": {k: r["best"] for k, r in runs.items()},
        "layouts": {k: r["layout"] for k, r in runs.items()},
        "draws": args.draws, "load_steps": list(problem.load_names),
        "p95_rmsd_mm": {k: {d: v[:, j].tolist() for j, d in enumerate(DOFS)}
                        for k, v in table.items()},
        "worst_step_p95_mm": {k: {d: float(v[:, j].max()) for j, d in enumerate(DOFS)}
                              for k, v in table.items()},
        "scan": {"x_mm": xs.tolist(),
                 "worst_step_p95_v_mm": scan[:, :, 0].max(axis=1).tolist(),
                 "worst_step_p95_w_mm": scan[:, :, 1].max(axis=1).tolist(),
                 "alone_worst_step_p95_mm": alone_a.max(axis=0).tolist(),
                 "best_x_mm": float(xs[int(np.argmin(scan[:, :, 0].max(axis=1)))])},
        "seconds": round(time.perf_counter() - t0, 1),
    }
    if args.figure:
        import matplotlib
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
        fig, ax = plt.subplots(figsize=(6.4, 3.8))
        for j, (d, c) in enumerate((("v", "C0"), ("w", "C1"))):
            ax.plot(xs, scan[:, :, j].max(axis=1), "o-", color=c, ms=3,
                    label=f"{d}: searched 18 gratings + sensor at x")
            ax.axhline(alone_a[:, j].max(), color=c, ls="--", label=f"{d}: searched 18 alone")
        ax.axvline(sensor["x"], color="0.5", lw=0.8, label="the search's sensor place")
        ax.set_xlabel("sensor position along the spar, x (mm)")
        ax.set_ylabel("worst load step: p95 RMSD (mm)")
        ax.set_title("wing (model-spar.toml): one displacement sensor (v, 3 sigma 0.05 mm)",
                     fontsize=9)
        ax.legend(fontsize=7)
        fig.tight_layout()
        fig.savefig(args.figure, dpi=130)
    print(json.dumps(res, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
