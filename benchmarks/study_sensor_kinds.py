"""Issue #27 study: one displacement sensor beside the wing's gratings (docs/sensor-kinds.md).

The wing with one inverse element over the main spar (``examples/wing-frame/model-spar.toml``, its
18 gratings: C3 on each of the three sections) under its 11 load steps, the perturbation model of
the paper (gratings misplaced 0.05 of their piece, 9 deg, 9 deg, strain noise 3 sigma = 5 %) and
a displacement sensor reading v (global y, the load's direction) with noise 3 sigma = 0.05 mm:

1. the sensor's place along the span by a scan (``--positions`` stations, the analytic error
   model: quadrature moments, Wilson-Hilferty p95 of the RMSD over the 16 points); the best place
   is where the worst load step's ratio of |(p95 v, p95 w)| to the 18 gratings' alone is
   smallest;
2. the 18 gratings alone against the 18 plus the sensor at the best place: the p95 RMSD of v and w
   per load step on ``--draws`` Monte-Carlo draws (the same draws of the gratings for both);
3. a figure of the error against the sensor's position (``--figure``).

    python benchmarks/study_sensor_kinds.py --draws 20000 --figure docs/figures/sensor_position.png

Load steps that are multiples of one shape share its forward solution; the error of a step is
its multiple of the shape's under the sensor noise divided by that multiple (the gratings' errors
scale with the load, the sensor's noise does not). One JSON object on stdout.
"""

from __future__ import annotations

import argparse
import dataclasses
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
DOFS = (1, 2)  # v, w
SIGMA = 0.05 / 3.0  # mm: 3 sigma = 0.05 mm


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--draws", type=int, default=20000, help="Monte-Carlo draws (default 20000)")
    p.add_argument("--positions", type=int, default=20, help="sensor positions scanned")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--figure", default=None, help="PNG of the error against the position")
    args = p.parse_args(argv)
    enable_x64()
    from jifem.inverse import build_operator
    from jifem.io import load_model
    from jifem.placement.problem import model_problem, piece_table
    from jifem.sensors import make_point_sensors
    from jifem.uncertainty import statistics as st
    from jifem.uncertainty.moments import setup_moments
    from jifem.uncertainty.perturbation import paper_perturbation
    from jifem.uncertainty.readout import readout
    from jifem.uncertainty.sampling import draw_outputs

    t0 = time.perf_counter()
    model = load_model(MODEL)
    problem = model_problem(model)
    pieces = piece_table(problem)
    sites, pert = model.sites, paper_perturbation()
    n_pts = len(problem.points)
    scale = np.abs(np.asarray(problem.load_scale))
    shape = np.asarray(problem.load_shape)
    ref = np.asarray(problem.reference)[..., list(DOFS)]  # (n_shapes, n_pts, 2)

    def operator(sensors):
        op = build_operator(model.frame, sites, model.forms, elements=model.elements,
                            points=model.points, solve=model.solve, sensors=sensors)
        return jnp.asarray(op.G_points)[:, list(DOFS), :].reshape(n_pts * len(DOFS), -1)

    def setups(sensors):
        G = operator(sensors)
        for step in range(scale.size):
            k = int(shape[step])
            sol = jax.tree_util.tree_map(lambda a: a[k], problem.solutions)
            sc = None if sensors is None else dataclasses.replace(
                sensors, sigma=sensors.sigma / scale[step])
            yield readout(problem.model, sol, problem.chain, sites, pieces, G, ref[k], sc)

    @jax.jit
    def p95(setup):
        mom = setup_moments(setup, pert)
        b = mom.bias.reshape(n_pts, len(DOFS)).T
        C = jnp.moveaxis(jnp.diagonal(mom.cov.reshape(n_pts, len(DOFS), n_pts, len(DOFS)),
                                      axis1=1, axis2=3), -1, 0)
        return st.rmsd_over_moments(b, C, "quantile", 0.95)

    def analytic(sensors):  # (n_steps, 2) p95 RMSD, mm
        return np.stack([np.asarray(p95(setup)) * scale[step]
                         for step, setup in enumerate(setups(sensors))])

    def montecarlo(sensors, key):  # (n_steps, 2) p95 RMSD, mm, on the same draws
        out = []
        for step, setup in enumerate(setups(sensors)):
            err = draw_outputs(key, setup, pert, args.draws) - setup.reference
            err = err.reshape(args.draws, n_pts, len(DOFS))
            rmsd = np.sqrt(np.mean(np.asarray(err) ** 2, axis=1))  # (draws, 2)
            out.append(np.quantile(rmsd, 0.95, axis=0) * scale[step])
        return np.stack(out)

    def laser(x):
        return make_point_sensors("displacement", [0], [x], [0.0, 1.0, 0.0], SIGMA)

    L = float(np.linalg.norm(np.diff(np.asarray(model.frame.nodes)[:2], axis=0)))
    xs = np.linspace(L / args.positions, L, args.positions)
    alone_a = analytic(None)
    scan = np.stack([analytic(laser(x)) for x in xs])  # (n_x, n_steps, 2)
    # the worst load step's ratio of |(p95 v, p95 w)| to the gratings' alone
    worst = np.max(np.linalg.norm(scan, axis=2) / np.linalg.norm(alone_a, axis=1)[None], axis=1)
    best = int(np.argmin(worst))
    key = jax.random.key(args.seed)
    alone_mc = montecarlo(None, key)
    with_mc = montecarlo(laser(xs[best]), key)
    res = {
        "model": str(MODEL.relative_to(ROOT)), "gratings": int(sites.n_sites),
        "sensor": {"kind": "displacement", "direction": [0.0, 1.0, 0.0], "sigma_mm": SIGMA,
                   "best_x_mm": float(xs[best]), "best_x_over_L": float(xs[best] / L)},
        "draws": args.draws, "load_steps": list(problem.load_names),
        "p95_rmsd_mm": {"alone": {"v": alone_mc[:, 0].tolist(), "w": alone_mc[:, 1].tolist()},
                        "with_sensor": {"v": with_mc[:, 0].tolist(), "w": with_mc[:, 1].tolist()}},
        "ratio_worst_step": {"v": float(np.max(with_mc[:, 0]) / np.max(alone_mc[:, 0])),
                             "w": float(np.max(with_mc[:, 1]) / np.max(alone_mc[:, 1]))},
        "scan": {"x_mm": xs.tolist(), "worst_ratio": worst.tolist(),
                 "worst_step_p95_v_mm": scan[:, :, 0].max(axis=1).tolist(),
                 "worst_step_p95_w_mm": scan[:, :, 1].max(axis=1).tolist(),
                 "alone_worst_step_p95_mm": alone_a.max(axis=0).tolist()},
        "seconds": round(time.perf_counter() - t0, 1),
    }
    if args.figure:
        import matplotlib
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
        fig, ax = plt.subplots(figsize=(6.4, 3.8))
        for j, (d, c) in enumerate((("v", "C0"), ("w", "C1"))):
            ax.plot(xs, scan[:, :, j].max(axis=1), "o-", color=c, ms=3,
                    label=f"{d}: 18 gratings + sensor")
            ax.axhline(alone_a[:, j].max(), color=c, ls="--", label=f"{d}: 18 gratings alone")
        ax.axvline(xs[best], color="0.5", lw=0.8)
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
