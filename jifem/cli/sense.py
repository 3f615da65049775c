"""``jifem sense MODEL STRAINS -o OUT.csv``: monitoring from files. A model file (TOML/JSON:
frame, sections, material, supports, gratings, forms, output points) and a strain CSV (one column
per grating, one row per sample; microstrain, strain, or wavelengths in nm) give the displacements
of every node and output point per sample (mm, rad), through one fixed operator G."""

from __future__ import annotations

import sys


def register(sub) -> None:
    p = sub.add_parser("sense", help="displacements from a strain CSV and a model file",
                       description=__doc__)
    p.add_argument("model", help="model file (.toml or .json)")
    p.add_argument("strains", help="strain CSV: header of grating names, one row per sample")
    p.add_argument("-o", "--output", required=True, help="output CSV (written atomically)")
    p.add_argument("--chunk", type=int, default=4096, help="rows per chunk (default 4096)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar on stderr")
    p.set_defaults(func=run)


def run(args) -> int:
    from jifem.inverse.io import sense
    if args.chunk < 1:
        raise ValueError(f"--chunk must be >= 1, got {args.chunk}")
    n = sense(args.model, args.strains, args.output, chunk=args.chunk,
              progress=False if args.no_progress else None)
    print(f"jifem sense: {n} samples -> {args.output}", file=sys.stderr)
    return 0
