"""``jifem reconstruct``: the paper's Tables 2-4, the iFEM tip of the cantilever beside the
forward reference (200-element Timoshenko model, thin-wall shear-flow grating strains)."""

from __future__ import annotations

from jifem import paper
from jifem.cli._common import format_table, json_units, print_json
from jifem.frame import DOF_NAMES
from jifem.inverse import SOLVES
from jifem.studies.cantilever import reconstruct_tip


def register(sub) -> None:
    p = sub.add_parser("reconstruct", help="iFEM tip of the paper's cantilever (Tables 2-4)",
                       description=__doc__)
    p.add_argument("--case", choices=sorted(paper.LOAD_CASES), required=True, help="load case")
    p.add_argument("--layout", choices=sorted(paper.LAYOUTS), required=True, help="Table 1 layout")
    p.add_argument("--solve", choices=SOLVES, default="global",
                   help="global or sequential (identical for the one-member cantilever)")
    p.add_argument("--shear-model", choices=("flow", "kinematic"), default="flow",
                   help="grating model of the forward strains (default: thin-wall shear flow)")
    p.add_argument("--json", action="store_true",
                   help='print {"ifem", "reference", "abs_error", "pct_error"} by dof, and "units"')
    p.set_defaults(func=run)


def run(args) -> int:
    res = reconstruct_tip(args.case, args.layout, solve=args.solve, shear_model=args.shear_model)
    if args.json:
        print_json(res._asdict(), units=json_units(pct_error="%"))
        return 0
    paper_vals = paper.PAPER_IFEM[args.case][args.layout]
    rows = []
    for k in DOF_NAMES:
        pct = res.pct_error[k]
        rows.append((k, res.ifem[k], res.reference[k], res.abs_error[k],
                     "-" if pct is None else f"{pct:.2f} %", paper_vals[k], paper.PAPER_TIP[args.case][k]))
    print(f"load case {args.case}, layout {args.layout} ({paper.LAYOUT_FORM[args.layout]} form), "
          f"{args.solve} solve; mm and rad")
    print(format_table(("dof", "iFEM", "reference", "abs error", "error", "paper iFEM", "paper ANSYS"),
                       rows))
    return 0
