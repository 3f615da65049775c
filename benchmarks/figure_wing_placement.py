"""docs/figures/wing_placement.png: the wing with a chosen frame layout (the JSON of
``jifem place --model examples/wing-frame/model.toml --json``) beside the paper's pattern
repeated per section, and the p95 |error| of u, v, w along the span at the worst load step
(1000 fresh draws, seed 1).

    python benchmarks/figure_wing_placement.py LAYOUT.json C4 docs/figures/wing_placement.png

``LAYOUT.json@spar`` reads the layout on examples/wing-frame/model-spar.toml (one inverse element
over the main spar), the baseline still on model.toml:

    python benchmarks/figure_wing_placement.py examples/wing-frame/layout-18-spar.json@spar C3 \
        docs/figures/wing_placement_18.png
"""

import sys

from jifem.config import enable_x64

enable_x64()

import jax  # noqa: E402
import numpy as np  # noqa: E402

from jifem import plotting  # noqa: E402
from jifem.io.model_file import load_model  # noqa: E402
from jifem.io.model_forward import model_forward  # noqa: E402
from jifem.placement import criteria as fc  # noqa: E402
from jifem.placement import baselines as fs
from jifem.placement import problem as pr  # noqa: E402
from jifem.uncertainty.statistics import QUANTILE, rmsd  # noqa: E402

MODEL = "examples/wing-frame/model.toml"
VARIANTS = {"spar": "examples/wing-frame/model-spar.toml"}


def main(layout, baseline, out, draws=1000, seed=1):
    base_model = load_model(MODEL)
    layout, _, variant = layout.partition("@")
    forward, _ = model_forward(base_model)
    nodes, conn = np.asarray(forward.nodes), np.asarray(forward.members)
    segs = nodes[conn][:, :, [0, 2]]
    lay, span = {}, {}
    for name in (baseline, layout):
        model = load_model(VARIANTS[variant]) if name == layout and variant else base_model
        label, sites, form = fs.resolve_layout(name, fs.structure_of(model))
        forms = fs.layout_forms(fs.structure_of(model), sites, form)
        prob = pr.model_problem(model, forms)
        fm = fc.robust_model(prob, np.asarray(sites.member), jax.random.key(seed),
                            estimator="montecarlo", n_draws=draws)
        err = np.abs(np.asarray(jax.jit(fc.point_errors)(sites, fm)[0]))  # (L, D, P, 3)
        p95 = np.quantile(err, QUANTILE, axis=1)  # (L, P, 3)
        worst = int(np.argmax(np.quantile(rmsd(err, axis=2), QUANTILE, axis=1)[:, 1]))
        x = np.asarray(prob.offsets)[np.asarray(sites.member)] + np.asarray(sites.x)
        key = "chosen" if name == layout else label
        lay[key] = (x, np.rad2deg(np.asarray(sites.theta)), np.rad2deg(np.asarray(sites.beta)))
        xp = [prob.offsets[m] + xx for m, xx in prob.points]
        span[f"{key} ({prob.load_names[worst]})"] = (np.asarray(xp), p95[worst])
    on = " (one inverse element over the spar)" if variant else ""
    fig, _ = plotting.plot_frame_layouts(segs, lay, span,
                                         title=f"wing: chosen layout{on} vs {baseline} repeated")
    print(plotting.save(fig, out))


if __name__ == "__main__":
    main(*sys.argv[1:4])
