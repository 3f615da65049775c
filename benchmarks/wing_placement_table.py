"""The table of docs/placement.md "Placement over a whole frame": chosen layouts (the JSON of
``jifem place --model``) against the paper's pattern repeated per section, p95 RMSD (worst load
step) of u, v, w on fresh draws (``jifem robustness --model``'s numbers), on the bare wing and
on the calibrated one (E times the fitted stiffness factor).

    python benchmarks/wing_placement_table.py P24.json C4 P18.json C3 [--seeds 1,2] [--draws 1000]

A layout written ``FILE@spar`` is evaluated on the spar variant of each model (one inverse member
spanning the main spar: model-spar.toml, model-spar-calibrated.toml), its baseline on the model
itself; each seed gives both the same draws. ``--record F`` appends each printed row to F as
one JSON line (model, layout file, baseline, seed, draws, p95 and ratio per dof at the worst
load step, and ``per_load``: each load step's p95 and ratio to the baseline's same step;
docs/placement.md's wing tables are such records).
"""

import argparse
import json

from jifem.config import enable_x64

enable_x64()

from jifem.io.model_file import load_model  # noqa: E402
from jifem.studies.frame import DOFS, frame_robustness  # noqa: E402

MODELS = {"bare": "examples/wing-frame/model.toml",
          "calibrated": "examples/wing-frame/model-calibrated.toml"}
#: The variants a layout may name after "@".
VARIANTS = {"spar": {"bare": "examples/wing-frame/model-spar.toml",
                     "calibrated": "examples/wing-frame/model-spar-calibrated.toml"}}


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("pairs", nargs="+", help="layout file, baseline name, ...")
    ap.add_argument("--seeds", default="1,2")
    ap.add_argument("--draws", type=int, default=1000)
    ap.add_argument("--models", default="bare,calibrated")
    ap.add_argument("--record", default=None, help="append each row as a JSON line to this file")
    a = ap.parse_args()
    seeds = [int(s) for s in a.seeds.split(",")]
    print("| model | layout | seed | " + " | ".join(f"p95 {d} (mm)" for d in DOFS) + " | "
          + " | ".join(f"ratio {d}" for d in DOFS) + " |")
    print("|" + "---|" * (3 + 2 * len(DOFS)))
    for mname in a.models.split(","):
        model = load_model(MODELS[mname])
        for f, base in zip(a.pairs[::2], a.pairs[1::2]):
            f, _, variant = f.partition("@")
            on = load_model(VARIANTS[variant][mname]) if variant else model
            for seed in seeds:
                b = frame_robustness(model, base, draws=a.draws, seed=seed)
                c = frame_robustness(on, f, draws=a.draws, seed=seed)
                for r, name in ((b, f"{base} repeated"), (c, f"chosen ({f})")):
                    p = [r["rmsd"][d]["p95"] for d in DOFS]
                    ratio = [r["rmsd"][d]["p95"] / b["rmsd"][d]["p95"] for d in DOFS]
                    per_load = {
                        rl["load"]: {"p95": {d: rl[d]["p95"] for d in DOFS},
                                     "ratio": {d: rl[d]["p95"] / bl[d]["p95"] for d in DOFS}}
                        for rl, bl in zip(r["per_load"], b["per_load"])}
                    if a.record:
                        with open(a.record, "a") as out:
                            out.write(json.dumps({
                                "model": mname, "layout": name, "file": f, "variant": variant,
                                "baseline": base, "seed": seed, "draws": a.draws,
                                "p95": dict(zip(DOFS, p)), "ratio": dict(zip(DOFS, ratio)),
                                "per_load": per_load}) + "\n")
                    print(f"| {mname} | {name} | {seed} | " + " | ".join(f"{v:.4g}" for v in p)
                          + " | " + " | ".join(f"{v:.3f}" for v in ratio) + " |", flush=True)


if __name__ == "__main__":
    main()
