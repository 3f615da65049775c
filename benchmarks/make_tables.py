"""Markdown tables of the README from the benchmarks' JSON lines.

    python benchmarks/make_tables.py benchmarks/results/*.jsonl > /tmp/tables.md
"""

from __future__ import annotations

import json
import sys
from collections import defaultdict


def fmt(v, digits=3):
    if v is None:
        return "-"
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, (int, float)):
        a = abs(v)
        if a == 0:
            return "0"
        if a >= 1e5 or a < 1e-3:
            return f"{v:.{digits - 1}e}"
        return f"{v:.{digits}g}"
    return str(v)


def table(rows, cols, heads):
    out = ["| " + " | ".join(heads) + " |", "|" + "---|" * len(heads)]
    for r in rows:
        out.append("| " + " | ".join(fmt(r.get(c)) if not callable(c) else c(r) for c in cols) + " |")
    return "\n".join(out)


def criterion(rows):
    out = []
    for case in sorted({r["case"] for r in rows}):
        rs = [r for r in rows if r["case"] == case]
        batches = sorted({r["batch"] for r in rs})
        impls = [i for i in ("numpy-batched", "numpy-loop", "jifem-lapack", "jifem-kernel")
                 if any(r["impl"] == i for r in rs)]
        heads = ["batch"] + [f"{i} rate (1/s)" for i in impls] + [f"{i} / numpy" for i in impls[1:]]
        lines = ["| " + " | ".join(heads) + " |", "|" + "---|" * len(heads)]
        for b in batches:
            by = {r["impl"]: r for r in rs if r["batch"] == b}
            cells = [f"{b:.0e}"] + [fmt(by[i]["rate"]) + ("*" if by[i].get("extrapolated") else "")
                                    if i in by else "-" for i in impls]
            cells += [fmt(by[i]["ratio"]) if i in by else "-" for i in impls[1:]]
            lines.append("| " + " | ".join(cells) + " |")
        comp = defaultdict(list)
        for r in rs:
            if r["impl"].startswith("jifem"):
                comp[r["impl"]].append(r["compile_s"])
        out.append(f"**{case}** (first call, compile + run, per batch shape: "
                   + ", ".join(f"{k} {min(v):.1f}-{max(v):.1f} s" for k, v in comp.items())
                   + "; * = loop extrapolated from 1e4 matrices)\n\n" + "\n".join(lines))
    return "\n\n".join(out)


def pso(rows):
    cols = ["impl", "swarms", "median_s", "compile_s", "ratio", "best", "tt_target_s",
            "tt_target_ratio", "best_within_budget", "evaluations"]
    heads = ["impl", "swarms", "run (s)", "compile (s)", "speed-up vs pyswarms", "best gap",
             "time to DE's best (s)", "/ DE's time", "best within DE's time", "evaluations"]
    return table(rows, cols, heads)


def generic(rows, cols, heads):
    return table(rows, cols, heads)


def main(paths):
    by = defaultdict(list)
    for p in paths:
        for line in open(p):
            line = line.strip()
            if line.startswith("{"):
                r = json.loads(line)
                by[r["bench"]].append(r)
    for bench, rows in by.items():
        r0 = rows[0]
        print(f"### {bench} (--size {r0['size']}, {r0['device']}, jax {r0['jax_version']}, "
              f"{r0['dtype']}, {r0.get('cpu_count')} cores)\n")
        if bench == "criterion":
            print(criterion(rows))
        elif bench == "pso":
            print(pso(rows))
        elif bench == "robustness":
            print(generic(rows, ["case", "draws", "impl", "median_s", "compile_s", "rate", "ratio",
                                 "max_abs_diff"],
                          ["case", "draws", "impl", "median (s)", "compile (s)", "draws/s",
                           "speed-up vs numpy loop", "max |diff| vs jifem"]))
        elif bench == "processes":
            print(generic(rows, ["case", "impl", "median_s", "compile_s", "wall_s", "ratio",
                                 "ratio_wall"],
                          ["work", "impl", "median (s)", "first call (s)", "whole command (s)",
                           "speed-up (steady)", "speed-up (whole command)"]))
        elif bench == "realtime":
            print(generic(rows, ["model", "batch", "impl", "median_s", "compile_s", "rate", "ratio"],
                          ["model", "batch", "impl", "median (s)", "compile (s)", "samples/s",
                           "speed-up vs numpy solve"]))
        elif bench == "scaling":
            fw = [r for r in rows if "elements" in r]
            iv = [r for r in rows if "inverse_elements" in r]
            print(generic(fw, ["elements", "n_dof", "impl", "median_s", "compile_s", "ratio"],
                          ["elements", "free dof", "impl", "median (s)", "first call (s)",
                           "numpy dense solve / this"]))
            print()
            print(generic(iv, ["inverse_elements", "n_sites", "impl", "median_s", "compile_s",
                               "ratio", "break_even_samples"],
                          ["inverse elements", "gratings", "impl", "median (s)", "first call (s)",
                           "numpy G build / this", "break-even samples"]))
        print()


if __name__ == "__main__":
    main(sys.argv[1:])
