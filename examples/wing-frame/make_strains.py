"""Regenerate strains.csv: the model file's own forward frame (two spars, ribs: its [forward] and
[[forward_members]]) under its own [[loads]] (Table 8's end-node steps i-vi and distributed steps
i-v, N and N/mm in global -Y), the grating strains (thin-wall shear flow) at its 24 gratings in
microstrain; reference.csv holds the forward v, w of the main spar at its 16 points (mm). What
`jifem sense` reconstructs from strains.csv is then what `jifem place --model` and `jifem
robustness --model` simulate."""

import csv
import pathlib

from jifem.config import enable_x64

enable_x64()

import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402

from jifem.forward import build_model, locate_sites, site_strains, solve  # noqa: E402
from jifem.forward.member_chain import member_chain  # noqa: E402
from jifem.forward.recovery import chain_state  # noqa: E402
from jifem.io.model_forward import model_forward  # noqa: E402
from jifem.io.strain_csv import load_model  # noqa: E402

here = pathlib.Path(__file__).parent
model = load_model(here / "model.toml")
forward, loads = model_forward(model)
fwd = build_model(forward)
sites = locate_sites(forward, model.frame, model.sites)
chain, offsets = member_chain(forward, model.frame)
s = jnp.asarray([offsets[m] + x for m, x in model.points])
rows, refs = [], []
for case, load in zip(model.loads, loads):
    sol = solve(fwd, load)
    rows.append(np.asarray(site_strains(fwd, sol, sites, "flow")) * 1e6)
    d = np.asarray(chain_state(fwd, sol, chain, s).displacement_global)  # (n_points, 3)
    refs.append([case.name] + list(d[:, 1]) + list(d[:, 2]))
with open(here / "strains.csv", "w", newline="") as fh:
    w = csv.writer(fh)
    w.writerow(model.names)
    w.writerows([[f"{v:.8g}" for v in r] for r in rows])
with open(here / "reference.csv", "w", newline="") as fh:
    w = csv.writer(fh)
    w.writerow(["load"] + [f"{p}.{d}" for d in ("v", "w") for p in model.point_names])
    w.writerows([[r[0]] + [f"{v:.8g}" for v in r[1:]] for r in refs])
print(f"wrote {len(rows)} samples to {here / 'strains.csv'}")
