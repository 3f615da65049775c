"""How many gratings a target accuracy takes: the best robust error (worst entry) against the number
of gratings, both forms (least squares beyond the parameter count).

For each form and count, ``jifem place --criterion robust --baseline none`` (the worst over loads
A-C and tip v, w of the p95 error relative to the reference displacement, a unit-free number) with a
small fixed budget, then the value on fresh draws (the command's report). One JSON line per run on
stdout, a figure with ``--figure PATH``.

    python benchmarks/study_gratings.py --counts 6 8 10 12 16 --figure docs/figures/gratings.png

The budget is small (a screen of 2 swarms x 16 particles x 30 iterations, 2 candidates polished in
one round on 1000 draws): the curve is an upper bound of what a longer search finds, good enough to
read how the error falls with the count.
"""

from __future__ import annotations

import argparse
import contextlib
import io
import json
import sys
import time

from jifem.cli import main as jifem_main
from jifem.section_fits import FORMS

BUDGET = ["--swarms", "2", "--particles", "16", "--iterations", "30", "--candidates", "2",
          "--rounds", "1", "--draws", "1000", "--report-draws", "1000"]


def run(form: str, count: int, seed: int) -> dict:
    out = io.StringIO()
    t0 = time.perf_counter()
    with contextlib.redirect_stdout(out):
        rc = jifem_main(["place", "--form", form, "--sensors", str(count), "--criterion", "robust",
                         "--baseline", "none", "--seed", str(seed), *BUDGET, "--json"])
    if rc:
        raise SystemExit(f"jifem place failed for {form} {count}: exit {rc}")
    res = json.loads(out.getvalue())
    return {"form": form, "gratings": count, "seed": seed, "best": res["best"],
            "fresh": res["criteria"]["robust_relative"], "robust_mm": res["criteria"]["robust"],
            "seconds": time.perf_counter() - t0}


def figure(rows: list[dict], path: str) -> None:
    import matplotlib  # noqa: PLC0415

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt  # noqa: PLC0415

    fig, ax = plt.subplots(figsize=(6, 4))
    for form, marker in (("end", "o"), ("distributed", "s")):
        pts = sorted((r["gratings"], r["fresh"]) for r in rows if r["form"] == form)
        if pts:
            ax.plot([p[0] for p in pts], [100 * p[1] for p in pts], marker=marker,
                    label=f"{form} form ({FORMS[form]} parameters)")
    ax.set_xlabel("number of gratings")
    ax.set_ylabel("worst p95 tip error / |reference| (%)")
    ax.set_title("best robust error found against the number of gratings\n"
                 "(loads A-C, tip v and w; fresh draws)")
    ax.grid(alpha=0.3)
    ax.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=120)


def cli(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--counts", type=int, nargs="+", default=[6, 8, 10, 12, 16])
    p.add_argument("--forms", nargs="+", default=["end", "distributed"], choices=sorted(FORMS))
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--figure", default=None)
    args = p.parse_args(argv)
    rows = []
    for form in args.forms:
        for count in args.counts:
            if count < FORMS[form]:
                continue
            rows.append(run(form, count, args.seed))
            print(json.dumps(rows[-1]), flush=True)
    if args.figure:
        figure(rows, args.figure)
    return 0


if __name__ == "__main__":
    sys.exit(cli())
