"""``jifem robustness``: Monte Carlo of misplaced gratings and noisy strains (paper Tables 5-7).

Every draw misplaces each grating (dx ~ U[-0.05 L, 0.05 L], dtheta, dbeta ~ U[-9, 9] deg), reads
the forward model's exact strains at the actual sites and adds Gaussian noise (3 sigma = 5 %);
the inverse operator of the NOMINAL layout reconstructs the tip. Reported per tip dof: the worst
draw (largest |error| of that dof: its value, absolute and percentage error), and the mean and
95th percentile of the absolute and percentage errors. With --coordinator/--num-processes/
--process-id (or under srun) N processes split the draws and process 0 prints.
"""

from __future__ import annotations

from jifem import __version__, paper
from jifem.cli import _distributed
from jifem.cli._checks import refuse_flags
from jifem.cli._common import format_table, json_units, print_json
from jifem.cli._frame import add_model_arguments
from jifem.cli._frame import run_robustness as run_frame_robustness
from jifem.names import DOF_NAMES, FORMS


def register(sub) -> None:
    p = sub.add_parser("robustness", help="Monte Carlo of misplaced gratings and noisy strains "
                       "(Tables 5-7)", description=__doc__)
    p.add_argument("--case", choices=sorted(paper.LOAD_CASES), default="A", help="load case")
    p.add_argument("--layout", default="C3",
                   help="C1..C4 or a JSON/CSV file of [x_over_L, theta_deg, beta_deg] rows")
    p.add_argument("--form", choices=sorted(FORMS), default=None,
                   help="section-strain form (default: the layout's; for a file 6 -> end, "
                        "8 -> distributed)")
    p.add_argument("--draws", type=int, default=1000, help="Monte-Carlo draws (paper: 1000)")
    p.add_argument("--seed", type=int, default=0, help="PRNG seed")
    p.add_argument("--elements", type=int, default=paper.N_ELEMENTS,
                   help="forward reference mesh (paper: 200)")
    p.add_argument("--gauge-sigma", type=float, default=0.0,
                   help="std of a per-grating gauge-factor error, fraction (default 0: off)")
    p.add_argument("--drift-ue", type=float, default=0.0,
                   help="std of a common apparent strain (temperature drift), microstrain "
                        "(default 0: off)")
    p.add_argument("--json", action="store_true", help="print one JSON object (with its units)")
    _distributed.add_flags(p)
    add_model_arguments(p, place=False)
    p.set_defaults(func=run)


def _fmt(v, spec="{:.4g}"):
    return "-" if v is None else spec.format(v)


def run(args) -> int:
    from jifem.config import x64_enabled  # noqa: PLC0415
    from jifem.studies import cantilever as study  # noqa: PLC0415

    if args.model is not None:
        return run_frame_robustness(args)
    refuse_flags(args, "without --model", {"--forms": None})
    rt = _distributed.start(args)  # before any JAX work; process 0 alone prints
    out = study.robustness_case(args.case, args.layout, draws=args.draws, seed=args.seed,
                                form=args.form, n_elements=args.elements,
                                gauge_sigma=args.gauge_sigma, drift=args.drift_ue * 1e-6)
    out.update(x64=x64_enabled(), version=__version__)
    if not rt.is_main:
        return 0
    if args.json:
        print_json(out, units=json_units(
            strain="strain", pct="%", seconds="s", rows="[x/L, deg, deg]",
            perturbation="dtheta, dbeta rad; temperature_sigma strain; the others fractions"))
        return 0
    pw = out["paper_worst"]
    rows = []
    for d in DOF_NAMES:
        w, m, q = out["worst"][d], out["mean"][d], out["p95"][d]
        rows.append((d, _fmt(out["reference"][d]), _fmt(out["nominal"][d]), _fmt(w["value"]),
                     _fmt(w["abs"]), _fmt(w["pct"], "{:.1f}%"), _fmt(m["abs"]),
                     _fmt(q["abs"]), _fmt(q["pct"], "{:.1f}%"),
                     _fmt(pw[d]) if pw else "-"))
    print(f"robustness: case {out['case']}, layout {out['layout']} ({out['form']} form), "
          f"{out['draws']} draws, seed {out['seed']} (mm, rad)")
    print(format_table(("dof", "reference", "noise-free", "worst", "worst AE", "worst PE",
                        "mean AE", "p95 AE", "p95 PE", "paper worst"), rows))
    s = out["seconds"]
    print(f"\n{out['draws']} draws: {1e3 * s['first_call']:.0f} ms first call (compile), "
          f"{1e3 * s['steady_state']:.1f} ms steady state")
    return 0
