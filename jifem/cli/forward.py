"""``jifem forward``: the forward Timoshenko reference model of the paper's cantilever.

    jifem forward --case A|B|C [--elements N] [--layout C1|C2|C3|C4]
                  [--shear-model flow|kinematic] [--json]

JSON (stable): {"tip": {"u", "v", "w", "theta_x", "theta_y", "theta_z"}, "strains": [...],
"units"} (strains only with --layout, one per site in layout order). Units mm, rad and strain
(mm/mm; the text table prints microstrain), as "units" says.
"""

from __future__ import annotations

from jifem import paper
from jifem.cli._common import format_table, json_units, print_json
from jifem.names import DOF_NAMES


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "forward", help="forward Timoshenko model of the cantilever: tip values, grating strains",
        description="Solve the paper's cantilever (L = 660 mm tube) under load case A, B or C with "
                    "the forward 3D Timoshenko frame model; print the tip displacements beside the "
                    "paper's ANSYS values, and the strains of a Table 1 layout.")
    p.add_argument("--case", required=True, choices=sorted(paper.LOAD_CASES), help="load case")
    p.add_argument("--elements", type=int, default=paper.N_ELEMENTS,
                   help="number of elements (default 200; per-node forces scale by 200/N)")
    p.add_argument("--layout", choices=sorted(paper.LAYOUTS), default=None,
                   help="also print the strains at the sites of this Table 1 layout")
    p.add_argument("--shear-model", choices=("flow", "kinematic"), default="flow",
                   help="grating shear model (default flow: thin-wall shear flow)")
    p.add_argument("--json", action="store_true",
                   help="print one JSON object (strains in mm/mm, not microstrain: see its units)")
    p.set_defaults(func=run)


def run(args) -> int:
    from jifem.studies.cantilever import forward_case  # noqa: PLC0415

    if args.elements < 1:
        raise ValueError(f"--elements must be >= 1, got {args.elements}")
    out = forward_case(args.case, args.elements, args.layout, args.shear_model)
    if args.json:
        print_json(out, units=json_units(strain="strain"))
        return 0
    ref = paper.PAPER_TIP[args.case]
    print(f"Load case {args.case}: cantilever L = {paper.LENGTH:g} mm, {args.elements} Timoshenko "
          f"elements (mm, rad)")
    rows = [(k, out["tip"][k], float(ref[k]), out["tip"][k] - float(ref[k])) for k in DOF_NAMES]
    print(format_table(("dof", "jifem", "paper ANSYS", "difference"), rows, "{:.4f}"))
    if "strains" in out:
        print(f"\nStrains at layout {args.layout} ({args.shear_model} shear model), micro-strain:")
        srows = [(i + 1, r[0], r[1], r[2], 1e6 * e)
                 for i, (r, e) in enumerate(zip(paper.LAYOUTS[args.layout], out["strains"]))]
        print(format_table(("sensor", "x/L", "theta_deg", "beta_deg", "strain_ue"), srows,
                           "{:.3f}"))
    return 0
