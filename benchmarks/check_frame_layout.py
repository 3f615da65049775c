"""A chosen frame layout against a baseline on fresh draws, as ``jifem robustness --model``
measures them: per u, v, w the p95 RMSD of the worst load case, and its ratio to the baseline's
(the same model and draws), for several seeds.

    python benchmarks/check_frame_layout.py MODEL.toml LAYOUT.json C3 [--seeds 1,2,3,4] [--draws 2000]

Prints one JSON line per seed and a last line with each ratio's range over the seeds.
"""

import argparse
import json

from jifem.config import enable_x64

enable_x64()

from jifem.io.model_file import load_model  # noqa: E402
from jifem.studies.frame import DOFS, frame_robustness  # noqa: E402


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("model")
    ap.add_argument("layout", help="a layout file (jifem place --model --json) or C1..C4")
    ap.add_argument("baseline", help="C1..C4 repeated, or a layout file")
    ap.add_argument("--seeds", default="1,2,3,4")
    ap.add_argument("--draws", type=int, default=2000)
    a = ap.parse_args(argv)
    model = load_model(a.model)
    ratios = {d: [] for d in DOFS}
    for seed in (int(s) for s in a.seeds.split(",")):
        found = frame_robustness(model, a.layout, draws=a.draws, seed=seed)["rmsd"]
        base = frame_robustness(model, a.baseline, draws=a.draws, seed=seed)["rmsd"]
        row = {d: found[d]["p95"] / base[d]["p95"] for d in DOFS}
        for d in DOFS:
            ratios[d].append(row[d])
        print(json.dumps({"seed": seed, "draws": a.draws, "ratio": row,
                          "p95": {d: found[d]["p95"] for d in DOFS},
                          "baseline_p95": {d: base[d]["p95"] for d in DOFS}}), flush=True)
    print(json.dumps({"ratio_range": {d: [min(v), max(v)] for d, v in ratios.items()}}))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
