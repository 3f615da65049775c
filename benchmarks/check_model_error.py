"""The wing's noise-free model error (docs/placement.md, "The wing with one inverse element per
spar"): each layout read at its nominal sites, exact strains, no noise, reconstructed by the
model's inverse frame; the RMSD of u, v, w over the points per load step, mm (the error of the
inverse model alone: round-off where the model can follow the forward displacements).

    python benchmarks/check_model_error.py --out benchmarks/results/wing_model_error.jsonl
"""

from __future__ import annotations

import argparse
import json
import os
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import _common  # noqa: E402  (also puts the repository root on sys.path)

SPAR, SECTIONS = "examples/wing-frame/model-spar.toml", "examples/wing-frame/model.toml"
#: (label, model file, layout) of each line.
CASES = (("chosen 18 (spar)", SPAR, "examples/wing-frame/layout-18-spar.json"),
         ("C3 (spar)", SPAR, "C3"), ("C3 (sections)", SECTIONS, "C3"))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", default=None, help="append the JSON lines to this file")
    args = ap.parse_args(argv)
    from jifem.config import enable_x64

    enable_x64()
    from jifem.io.model_file import load_model
    from jifem.studies.frame import DOFS, frame_robustness
    from jifem.uncertainty.perturbation import NO_PERTURBATION

    lines = []
    for label, model, layout in CASES:
        r = frame_robustness(load_model(model), layout, draws=2, perturbation=NO_PERTURBATION)
        line = {"layout": label, "model": model, "file": layout,
                "rmsd_noise_free": {pl["load"]: {d: pl[d]["worst"] for d in DOFS} for pl in r["per_load"]},
                "units": "mm"}
        lines.append(line)
        print(json.dumps(line), flush=True)
    _common.append_jsonl(args.out, lines)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
