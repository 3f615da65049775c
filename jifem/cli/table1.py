"""``jifem table1``: the paper's Table 1 (eigenvalue gap of layouts C1-C4) recomputed."""

from __future__ import annotations

from jifem.cli._common import format_table, json_units, print_json
from jifem import paper
from jifem.names import EIG_METHODS


def register(sub) -> None:
    p = sub.add_parser("table1", help="eigenvalue gap of the paper's layouts C1-C4 (Table 1)",
                       description=__doc__)
    p.add_argument("--json", action="store_true",
                   help='print one JSON object keyed C1..C4, and "units"')
    p.add_argument("--eig", choices=EIG_METHODS, default=None,
                   help="eigenvalue back end (default: the library default)")
    p.set_defaults(func=run)


def table1_units() -> dict:
    """The "units" of ``jifem table1 --json``: A is built in mm (docs/reference.md section 4), so
    the gap, its eigenvalues and cond(A) carry the paper's mm-based scale; the column-scaled
    criteria are pure numbers (the units of :data:`jifem.placement.CRITERIA`)."""
    from jifem.placement import registry  # noqa: PLC0415

    gap = registry.get("gap").unit
    return json_units(gap=gap, paper_gap=gap, eigenvalues=gap, cond="- (of A in mm)",
                      cond_scaled=registry.get("cond").unit,
                      sigma_min=registry.get("sigma_min").unit, logdet=registry.get("logdet").unit)


def run(args) -> int:
    from jifem.studies.table1 import table1  # noqa: PLC0415

    res = table1(args.eig)
    if args.json:
        print_json(res, units=table1_units())
        return 0
    rows = [(n, res[n]["form"], res[n]["gap"], res[n]["paper_gap"], res[n]["cond"],
             res[n]["cond_scaled"]) for n in paper.LAYOUT_ORDER]
    print("Table 1: eigenvalue gap f(A) = min |lambda_j - lambda_k| (paper convention: mm, k2 = 0.531,"
          " sensor order)")
    print(format_table(("layout", "form", "gap", "paper gap", "cond(A)", "cond(AD)"), rows))
    print("\neigenvalues of A (re, im):")
    for n in paper.LAYOUT_ORDER:
        ev = ", ".join(f"{re:.4g}{im:+.3g}j" if abs(im) > 0 else f"{re:.4g}"
                       for re, im in res[n]["eigenvalues"])
        print(f"  {n}: {ev}")
    return 0
