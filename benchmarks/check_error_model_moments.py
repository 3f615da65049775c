"""The analytic error model's moments on the paper's layouts against large Monte Carlos
(docs/placement.md, "The analytic error model"): for C1-C4 under loads A, B, C, the std of tip
v and w by the first-order Taylor model, the second-order one and the quadrature (the default),
each over a Monte Carlo's; the quadrature's p95 of |error| over the Monte Carlo's; and the
default 4 x 3 x 3 rule against a 12 x 4 x 4 one. One JSON object, one line per layout and load.

    python benchmarks/check_error_model_moments.py --draws 20000 \
        --out benchmarks/results/error_model_moments.jsonl
"""

from __future__ import annotations

import argparse
import json
import os
import sys

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import _common  # noqa: E402  (also puts the repository root on sys.path)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--draws", type=int, default=20000)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--elements", type=int, default=200)
    ap.add_argument("--out", default=None, help="append the JSON lines to this file")
    args = ap.parse_args(argv)
    import jax
    import jax.numpy as jnp

    jax.config.update("jax_enable_x64", True)
    from jifem import paper
    from jifem.forward.recovery import site_strains_on_chain
    from jifem.studies import cantilever as study
    from jifem.uncertainty import moments as em
    from jifem.uncertainty import perturbation as pert
    from jifem.uncertainty.statistics import abs_quantile

    p = pert.paper_perturbation()
    ref = study.cantilever_reference(args.elements)
    moments = jax.jit(em.setup_moments, static_argnames=("method", "order"))
    lines = []
    for name in ("C1", "C3", "C2", "C4"):
        for case in "ABC":
            setup = study.cantilever_setup(ref, case, paper.layout_sites(name), paper.LAYOUT_FORM[name])
            err = np.asarray(study.run_robustness(jax.random.key(args.seed), setup, p, args.draws).errors)
            std_mc = err.std(0)[1:3]
            p95_mc = np.quantile(np.abs(err), 0.95, axis=0)[1:3]
            quad = moments(setup, p)
            std = {m: np.asarray(moments(setup, p, method="taylor", order=o).std)[1:3]
                   for m, o in (("taylor1", 1), ("taylor2", 2))}
            std["quadrature"] = np.asarray(quad.std)[1:3]
            var = jnp.diagonal(quad.cov)
            p95 = np.asarray(abs_quantile(quad.bias, var, 0.95, quad.kappa3, quad.kappa4))[1:3]

            def strain(x, t, b, setup=setup):
                return site_strains_on_chain(setup.model, setup.solution, setup.chain, x, t, b)

            widths = em.half_widths(p, setup.length, setup.s.shape[0])
            fine = em.quadrature_moments(strain, jnp.asarray(setup.G), setup.s, setup.theta,
                                         setup.beta, widths, p, setup.reference, nodes=(12, 4, 4))
            std_fine = np.sqrt(np.diagonal(np.asarray(fine.cov)))[1:3]
            line = {"layout": name, "case": case, "draws": args.draws, "seed": args.seed,
                    "dofs": ["v", "w"], "std_montecarlo": std_mc.tolist(),
                    "p95_montecarlo": p95_mc.tolist(), "p95_quadrature": p95.tolist(),
                    "p95_quadrature_over_montecarlo_minus_1": (p95 / p95_mc - 1).tolist(),
                    **{f"std_{m}_over_montecarlo": (s / std_mc).tolist() for m, s in std.items()},
                    "std_rule_4x3x3_over_12x4x4_minus_1": (std["quadrature"] / std_fine - 1).tolist()}
            lines.append(line)
            print(json.dumps(line), flush=True)
    _common.append_jsonl(args.out, lines)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
