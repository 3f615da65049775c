"""``jifem reconstruct``: the paper's Tables 2-4, the iFEM tip of the cantilever beside the
forward reference (200-element Timoshenko model, thin-wall shear-flow grating strains), with the
standard deviation of each reconstructed dof under the paper's perturbation model (misplaced
gratings, dx = 5 % L, dtheta = dbeta = 9 deg, and 3 sigma = 5 % strain noise; or the noise alone),
from the analytic error model (docs/inverse.md)."""

from __future__ import annotations

from jifem import paper
from jifem.cli._common import format_table, json_units, print_json
from jifem.names import DOF_NAMES, SOLVES, UNCERTAINTIES


def register(sub) -> None:
    p = sub.add_parser("reconstruct", help="iFEM tip of the paper's cantilever (Tables 2-4)",
                       description=__doc__)
    p.add_argument("--case", choices=sorted(paper.LOAD_CASES), required=True, help="load case")
    p.add_argument("--layout", choices=sorted(paper.LAYOUTS), required=True, help="Table 1 layout")
    p.add_argument("--solve", choices=SOLVES, default="global",
                   help="global or sequential (identical for the one-member cantilever)")
    p.add_argument("--shear-model", choices=("flow", "kinematic"), default="flow",
                   help="grating model of the forward strains (default: thin-wall shear flow)")
    p.add_argument("--uncertainty", choices=UNCERTAINTIES + ("none",), default="full",
                   help="standard deviation of each dof under misplacement and noise (full, "
                        "default), the strain noise alone (noise), or none")
    p.add_argument("--json", action="store_true",
                   help='print {"ifem", "reference", "abs_error", "pct_error", "std"} by dof, '
                        'and "units" ("std" left out with --uncertainty none)')
    p.set_defaults(func=run)


def run(args) -> int:
    from jifem.studies.cantilever import reconstruct_tip  # noqa: PLC0415

    uncertainty = None if args.uncertainty == "none" else args.uncertainty
    res = reconstruct_tip(args.case, args.layout, solve=args.solve, shear_model=args.shear_model,
                          uncertainty=uncertainty)
    if args.json:
        out = res._asdict()
        if uncertainty is None:
            del out["std"]
        print_json(out, units=json_units(pct_error="%"))
        return 0
    paper_vals = paper.PAPER_IFEM[args.case][args.layout]
    rows = []
    for k in DOF_NAMES:
        pct = res.pct_error[k]
        std = () if uncertainty is None else (res.std[k],)
        rows.append((k, res.ifem[k], *std, res.reference[k], res.abs_error[k],
                     "-" if pct is None else f"{pct:.2f} %", paper_vals[k], paper.PAPER_TIP[args.case][k]))
    print(f"load case {args.case}, layout {args.layout} ({paper.LAYOUT_FORM[args.layout]} form), "
          f"{args.solve} solve; mm and rad")
    std_head = () if uncertainty is None else (f"std ({uncertainty})",)
    print(format_table(("dof", "iFEM", *std_head, "reference", "abs error", "error", "paper iFEM",
                        "paper ANSYS"), rows))
    if uncertainty is not None:
        what = ("misplaced gratings (dx 5 % L, dtheta and dbeta 9 deg) and strain noise (3 sigma "
                "5 %)" if uncertainty == "full" else "strain noise alone (3 sigma 5 %)")
        print(f"std: standard deviation of the reconstructed dof under {what}, analytic error "
              "model")
    return 0
