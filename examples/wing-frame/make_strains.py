"""Regenerate strains.csv: the wing frame (two spars, ribs; jifem.forward.wing_frame) under the
paper's Table 8 load steps (end-node loads i-vi, distributed loads i-v, kg in global -Y), grating
strains (thin-wall shear flow) at the model's 24 gratings in microstrain; reference.csv holds the
forward v, w of the main spar at the 16 points (mm)."""

import csv
import pathlib

from jifem.config import enable_x64

enable_x64()

import numpy as np  # noqa: E402

from jifem import paper  # noqa: E402
from jifem.forward import (build_model, locate_sites, site_strains, solve, wing_frame,  # noqa: E402
                           wing_loads)
from jifem.inverse import wing_inverse_frame  # noqa: E402
from jifem.inverse.io import load_model  # noqa: E402

here = pathlib.Path(__file__).parent
model = load_model(here / "model.toml")
wing, inv = wing_frame(), wing_inverse_frame()
fwd = build_model(wing.frame)
sites = locate_sites(wing.frame, inv.frame, model.sites)
main_x = np.asarray(wing.frame.nodes)[wing.main_nodes, 0]
steps = [("tip", kg) for kg in paper.WING_TIP_KG] + [("distributed", kg) for kg in
                                                     paper.WING_DISTRIBUTED_KG]
rows, refs = [], []
for kind, kg in steps:
    sol = solve(fwd, wing_loads(wing, kind, kg))
    rows.append(np.asarray(site_strains(fwd, sol, sites, "flow")) * 1e6)
    d = np.asarray(sol.displacements)[wing.main_nodes]
    refs.append([f"{kind}-{kg}kg"] + [np.interp(x, main_x, d[:, k]) for k in (1, 2)
                                      for x in inv.eval_x])
with open(here / "strains.csv", "w", newline="") as fh:
    w = csv.writer(fh)
    w.writerow(model.names)
    w.writerows([[f"{v:.8g}" for v in r] for r in rows])
with open(here / "reference.csv", "w", newline="") as fh:
    w = csv.writer(fh)
    w.writerow(["load"] + [f"p{i + 1}.{d}" for d in ("v", "w") for i in range(len(inv.eval_x))])
    w.writerows([[r[0]] + [f"{v:.8g}" for v in r[1:]] for r in refs])
print(f"wrote {len(rows)} samples to {here / 'strains.csv'}")
