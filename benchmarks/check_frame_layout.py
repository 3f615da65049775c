"""A chosen frame layout against a baseline on fresh draws, as ``jifem robustness --model``
measures them: per u, v, w the p95 RMSD of the worst load case, and its ratio to the baseline's
(the same model and draws), for several seeds.

    python benchmarks/check_frame_layout.py MODEL.toml LAYOUT.json C3 [--seeds 1,2,3,4] [--draws 2000]
    python benchmarks/check_frame_layout.py MODEL.toml C4 C4 --forms end   # C4's sites in the end form

Prints one JSON line per seed and a last line with each ratio's range over the seeds;
``--record F --name N`` appends them to F, each with ``name``, ``model``, ``layout`` and
``baseline`` (docs/placement.md's frame table is such a record).
"""

import argparse
import json

from jifem.config import enable_x64

enable_x64()

from jifem.io.model_file import load_model  # noqa: E402
from jifem.studies.frame import DOFS, frame_robustness  # noqa: E402


def searched(layout: str) -> dict:
    """What a ``jifem place --model --json`` layout file says of its search: the gratings, the
    forms and counts per piece, its decided value and its command's seconds ({} for C1..C4)."""
    if not layout.endswith(".json"):
        return {}
    with open(layout) as f:
        d = json.load(f)
    c = d.get("criteria", {})
    return {"gratings": len(d["layout"]), "forms": c.get("forms"), "counts": c.get("counts"),
            "best": d.get("best"), "seconds": d.get("seconds")}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("model")
    ap.add_argument("layout", help="a layout file (jifem place --model --json) or C1..C4")
    ap.add_argument("baseline", help="C1..C4 repeated, or a layout file")
    ap.add_argument("--seeds", default="1,2,3,4")
    ap.add_argument("--draws", type=int, default=2000)
    ap.add_argument("--record", default=None, help="append the lines to this JSONL file")
    ap.add_argument("--name", default=None, help="the layout's name in the record")
    ap.add_argument("--forms", default=None, choices=("end", "distributed"),
                    help="one form for every member of the layout (default: its own; the "
                         "baseline keeps its own)")
    a = ap.parse_args(argv)
    tag = {"name": a.name or a.layout, "model": a.model, "layout": a.layout, "baseline": a.baseline,
           **searched(a.layout), **({"layout_forms": a.forms} if a.forms else {})}

    def say(line: dict) -> None:
        print(json.dumps(line), flush=True)
        if a.record:
            with open(a.record, "a") as f:
                f.write(json.dumps({**tag, **line}) + "\n")

    model = load_model(a.model)
    ratios = {d: [] for d in DOFS}
    for seed in (int(s) for s in a.seeds.split(",")):
        found = frame_robustness(model, a.layout, draws=a.draws, seed=seed, forms=a.forms)["rmsd"]
        base = frame_robustness(model, a.baseline, draws=a.draws, seed=seed)["rmsd"]
        row = {d: found[d]["p95"] / base[d]["p95"] for d in DOFS}
        for d in DOFS:
            ratios[d].append(row[d])
        say({"seed": seed, "draws": a.draws, "ratio": row,
             "p95": {d: found[d]["p95"] for d in DOFS},
             "baseline_p95": {d: base[d]["p95"] for d in DOFS}})
    say({"ratio_range": {d: [min(v), max(v)] for d, v in ratios.items()}})
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
