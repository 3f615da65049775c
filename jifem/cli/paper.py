"""``jifem paper``: run every study of the paper and write DIR/report.md, DIR/results.json and
PNG figures (Table 1, Tables 2-4, Tables 5-7, the placement search, the wing frame)."""

from __future__ import annotations

import json
import os
import sys
import time


def register(sub) -> None:
    p = sub.add_parser("paper", help="run every study and write a report beside the paper's values",
                       description=__doc__)
    p.add_argument("--quick", action="store_true",
                   help="small sizes (200 draws, one tiny swarm): a smoke run in under a minute")
    p.add_argument("--out", default="paper-report", help="output folder (default: paper-report)")
    p.add_argument("--seed", type=int, default=0, help="PRNG seed of every study")
    p.add_argument("--no-figures", action="store_true", help="write the report without figures")
    p.add_argument("--workers", type=int, default=None,
                   help="threads for independent studies (default: CPU count, at most 4)")
    p.set_defaults(func=run)


def run(args) -> int:
    if os.path.exists(args.out) and not os.path.isdir(args.out):
        raise ValueError(f"--out {args.out!r} is a file, not a folder; give a folder for the "
                         "report (it is created if it does not exist)")
    from jifem.report import write_report  # noqa: PLC0415
    from jifem.studies.suite import paper_config, run_studies  # noqa: PLC0415

    t0 = time.perf_counter()
    studies = run_studies(paper_config(quick=args.quick, seed=args.seed), workers=args.workers)
    path = write_report(studies, args.out, figures=not args.no_figures)
    n_figures = len(json.loads((path.parent / "results.json").read_text())["meta"]["figures"])
    print(f"wrote {path} ({n_figures} figures) in "
          f"{time.perf_counter() - t0:.1f} s", file=sys.stderr)
    print(path)
    return 0
