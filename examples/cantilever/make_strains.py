"""Regenerate strains.csv: the paper's load cases A, B, C at 25 %, 50 %, 100 % on the
200-element forward model, grating strains (thin-wall shear flow) at the model's gratings, in
microstrain; reference.csv holds the forward tip displacement of each sample (mm, rad)."""

import csv
import pathlib

from jifem.config import enable_x64

enable_x64()

import numpy as np  # noqa: E402

from jifem.forward import build_model, locate_sites, site_strains, solve  # noqa: E402
from jifem.forward.assembly import Loads  # noqa: E402
from jifem.frame import DOF_NAMES  # noqa: E402
from jifem.io.strain_csv import load_model  # noqa: E402
from jifem.paper import cantilever_inverse_frame, cantilever_loads, paper_cantilever  # noqa: E402

here = pathlib.Path(__file__).parent
model = load_model(here / "model.toml")
fine = paper_cantilever(200)
fwd = build_model(fine)
sites = locate_sites(fine, cantilever_inverse_frame(), model.sites)
rows, refs = [], []
for case in "ABC":
    base = cantilever_loads(fine, case)
    for scale in (0.25, 0.5, 1.0):
        sol = solve(fwd, Loads(nodal=base.nodal * scale, member_uniform=base.member_uniform))
        rows.append(np.asarray(site_strains(fwd, sol, sites, "flow")) * 1e6)
        refs.append([f"{case}{scale:g}"] + list(np.asarray(sol.displacements[-1])))
with open(here / "strains.csv", "w", newline="") as fh:
    w = csv.writer(fh)
    w.writerow(model.names)
    w.writerows([[f"{v:.8g}" for v in r] for r in rows])
with open(here / "reference.csv", "w", newline="") as fh:
    w = csv.writer(fh)
    w.writerow(["load"] + [f"tip.{d}" for d in DOF_NAMES])
    w.writerows([[r[0]] + [f"{v:.8g}" for v in r[1:]] for r in refs])
print(f"wrote {len(rows)} samples to {here / 'strains.csv'}")
