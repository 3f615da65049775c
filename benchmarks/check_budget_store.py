"""The ``--budget`` cases of benchmarks/README.md ("Against the peers, compilation in the pace"):
one ``jifem place`` command per case, in a sequence of program-store states, each a fresh
process (:func:`bench_startup.run_once`).

    python -m jifem place --form end --sensors 6 --report-draws 0 --json --criterion gap --seed 0 --budget B

(robust: ``--criterion robust --baseline C3 --beta rule``). "primed": the store and cache of
earlier commands of another seed (1) in the same cache folder (``JIFEM_CACHE_DIR``); "cold": an
empty folder; "no cache": ``JIFEM_NO_CACHE=1``. Prints and, with ``--record F``, appends one JSON
line per command (the priming ones too, ``case`` "prime"): ``case``, ``store``, ``budget_s``,
``wall_s`` (the process's wall clock, s), ``load`` (the 1-min load average at its start),
``best``, ``skipped`` and the command's ``seconds``.

    nice -n 10 python benchmarks/check_budget_store.py --record benchmarks/results/budget_store.jsonl
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from bench_startup import run_once  # noqa: E402

BASE = ["place", "--form", "end", "--sensors", "6", "--report-draws", "0", "--json"]
KINDS = {"gap": ["--criterion", "gap"],
         "robust": ["--criterion", "robust", "--baseline", "C3", "--beta", "rule"]}
#: (cache folder, store label, kind, budget s, seed): seed 1 primes, seed 0 is measured.
CASES = [
    ("cold", "cold (empty cache folder)", "gap", 15, 0),
    ("nocache", "no cache (JIFEM_NO_CACHE=1)", "gap", 15, 0),
    ("primed", "prime", "gap", 20, 1),
    ("primed", "primed by --budget 20", "gap", 15, 0),
    ("primed", "primed by --budget 20", "gap", 15, 0),
    ("primed", "primed by --budget 20", "gap", 5, 0),
    ("primed", "prime", "gap", 60, 1),
    ("primed", "primed by --budget 20, then --budget 60", "gap", 15, 0),
    ("primed", "primed by --budget 20, then --budget 60", "gap", 60, 0),
    ("robust", "prime", "robust", 60, 1),
    ("robust", "robust C3 rule, primed by one cold --budget 60", "robust", 5, 0),
    ("robust", "robust C3 rule, primed by one cold --budget 60", "robust", 15, 0),
    ("robust", "robust C3 rule, primed by one cold --budget 60", "robust", 60, 0),
]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--record", default=None, help="append the JSON lines to this file")
    ap.add_argument("--cases", default=None, help="comma-separated indices of CASES (default all)")
    a = ap.parse_args(argv)
    pick = range(len(CASES)) if a.cases is None else [int(i) for i in a.cases.split(",")]
    with tempfile.TemporaryDirectory(prefix="jifem-budget-") as root:
        for i in pick:
            folder, store, kind, budget, seed = CASES[i]
            cache = os.path.join(root, folder)
            load = os.getloadavg()[0]
            args = BASE + KINDS[kind] + ["--seed", str(seed), "--budget", str(budget)]
            saved = os.environ.get("JIFEM_NO_CACHE")
            if folder == "nocache":
                os.environ["JIFEM_NO_CACHE"] = "1"
            try:
                wall, out = run_once(args, cache)
            finally:
                os.environ.pop("JIFEM_NO_CACHE", None)
                if saved is not None:
                    os.environ["JIFEM_NO_CACHE"] = saved
            line = {"case": "prime" if store == "prime" else kind, "store": store,
                    "budget_s": budget, "seed": seed, "wall_s": wall, "load": load,
                    "best": out.get("best"), "skipped": out.get("skipped"),
                    "seconds": out.get("seconds")}
            print(json.dumps(line), flush=True)
            if a.record:
                with open(a.record, "a") as f:
                    f.write(json.dumps(line) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
