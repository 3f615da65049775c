"""Issue #27 check: the analytic std with mixed sensor kinds against a Monte Carlo of 20,000 draws.

The paper's tube (20 forward elements) with C3 in the end form under each load case A-C, plus a
laser reading w at the tip (3 sigma = 0.05 mm) and an inclinometer reading theta_y at mid-span
(sigma 2e-5 rad): ``jifem.uncertainty.measured.setup_std`` (quadrature over the misplacement box,
each sensor's noise) against the standard deviation of ``--draws`` draws of the same perturbation
model, for the tip v and w. One JSON object on stdout; ``max_rel_diff`` must stay below 0.05.

    python benchmarks/check_sensor_std.py --draws 20000
"""

from __future__ import annotations

import argparse
import json
import pathlib
import sys

sys.path.insert(1, str(pathlib.Path(__file__).resolve().parents[1]))

import jax  # noqa: E402
import numpy as np  # noqa: E402

from jifem.config import enable_x64  # noqa: E402


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--draws", type=int, default=20000)
    p.add_argument("--seed", type=int, default=0)
    args = p.parse_args(argv)
    enable_x64()
    from jifem import paper
    from jifem.inverse import build_operator
    from jifem.paper import cantilever_inverse_frame
    from jifem.paper.reference import cantilever_reference
    from jifem.sensors import make_point_sensors
    from jifem.studies.cantilever import cantilever_setup, run_robustness
    from jifem.uncertainty.measured import setup_std
    from jifem.uncertainty.perturbation import paper_perturbation

    L = paper.LENGTH
    sensors = make_point_sensors(["displacement", "rotation"], [0, 0], [L, L / 2],
                                 [[0, 0, 1], [0, 1, 0]], [0.05 / 3, 2e-5])
    ref = cantilever_reference(20, cases=tuple(paper.LOAD_CASES))
    sites = paper.layout_sites("C3")
    op = build_operator(cantilever_inverse_frame(), sites, "end", sensors=sensors)
    rows, worst = {}, 0.0
    for case in sorted(paper.LOAD_CASES):
        setup = cantilever_setup(ref, case, sites, "end", G=op.G[-6:], sensors=sensors)
        std = np.asarray(setup_std(setup))
        mc = np.asarray(run_robustness(jax.random.key(args.seed), setup, paper_perturbation(),
                                       args.draws).values).std(axis=0, ddof=1)
        rel = np.abs(std[1:3] / mc[1:3] - 1.0)
        worst = max(worst, float(rel.max()))
        rows[case] = {"analytic_std_mm": std[1:3].tolist(), "montecarlo_std_mm": mc[1:3].tolist(),
                      "rel_diff": rel.tolist()}
    print(json.dumps({"layout": "C3 + tip laser (w) + mid-span inclinometer (theta_y)",
                      "draws": args.draws, "dofs": ["v", "w"], "cases": rows,
                      "max_rel_diff": worst}, indent=1))
    return 0 if worst < 0.05 else 1


if __name__ == "__main__":
    raise SystemExit(main())
