"""``jifem robustness``: Monte Carlo of misplaced gratings and noisy strains (paper Tables 5-7).

Every draw misplaces each grating (dx ~ U[-0.05 L, 0.05 L], dtheta, dbeta ~ U[-9, 9] deg), reads
the forward model's exact strains at the actual sites and adds Gaussian noise (3 sigma = 5 %);
the inverse operator of the NOMINAL layout reconstructs the tip. Reported per tip dof: the worst
draw (largest |error| of that dof: its value, absolute and percentage error), and the mean and
95th percentile of the absolute and percentage errors.
"""

from __future__ import annotations

import csv
import json
import pathlib
import time

import jax
import numpy as np

from jifem import __version__, paper
from jifem import perturbation as pert
from jifem.cli._common import format_table, print_json
from jifem.config import x64_enabled
from jifem.forward.reference import cantilever_reference
from jifem.section_fits import FORMS
from jifem.sensors import Sites, sites_from_degrees
from jifem.studies import cantilever as study

#: Default form by number of gratings.
FORM_BY_COUNT = {6: "end", 8: "distributed"}


def read_layout_file(path: str) -> np.ndarray:
    """Rows [x_over_L, theta_deg, beta_deg] from a JSON or CSV file.

    JSON: an object with a "layout" list (as ``jifem place --json`` prints it), or a bare list of
    rows. CSV (or whitespace-separated text): one row per grating; lines that do not parse as
    three numbers (a header, comments) are skipped.

    Raises:
      FileNotFoundError: if the file does not exist.
      ValueError: if no (n, 3) rows can be read.
    """
    p = pathlib.Path(path)
    text = p.read_text()
    rows = None
    try:
        obj = json.loads(text)
    except json.JSONDecodeError:
        obj = None
    if obj is not None:
        rows = obj.get("layout") if isinstance(obj, dict) else obj
        if rows is None:
            raise ValueError(f"{path}: a JSON layout file needs a 'layout' list of "
                             "[x_over_L, theta_deg, beta_deg] rows")
    else:
        rows = []
        dialect = "excel" if "," in text else "excel-tab"
        lines = text.splitlines() if dialect == "excel" else [" ".join(ln.split()) for ln in
                                                               text.splitlines()]
        reader = csv.reader(lines, delimiter="," if dialect == "excel" else " ")
        for rec in reader:
            try:
                vals = [float(v) for v in rec if v.strip()]
            except ValueError:
                continue
            if len(vals) == 3:
                rows.append(vals)
    arr = np.asarray(rows, float)
    if arr.ndim != 2 or arr.shape[1] != 3 or arr.shape[0] == 0:
        raise ValueError(f"{path}: expected rows of [x_over_L, theta_deg, beta_deg], got shape "
                         f"{arr.shape}")
    return arr


def resolve_layout(layout: str, form: str | None) -> tuple[str, Sites, str, np.ndarray]:
    """(name, sites, form, rows) of a Table 1 name or a layout file."""
    if layout in paper.LAYOUTS:
        rows = np.asarray(paper.LAYOUTS[layout], float)
        return layout, paper.layout_sites(layout), form or paper.LAYOUT_FORM[layout], rows
    rows = read_layout_file(layout)
    if form is None:
        if rows.shape[0] not in FORM_BY_COUNT:
            raise ValueError(f"{layout}: {rows.shape[0]} gratings; give --form end|distributed")
        form = FORM_BY_COUNT[rows.shape[0]]
    if rows.shape[0] < FORMS[form]:
        raise ValueError(f"{layout}: the {form!r} form needs at least {FORMS[form]} gratings, the "
                         f"file has {rows.shape[0]}")
    return layout, sites_from_degrees(rows, paper.LENGTH), form, rows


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
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=run)


def robustness_case(case: str, layout: str, *, draws: int = 1000, seed: int = 0,
                    form: str | None = None, n_elements: int = paper.N_ELEMENTS,
                    gauge_sigma: float = 0.0, drift: float = 0.0, reference=None) -> dict:
    """The ``--json`` object of one run (also used by ``jifem paper``).

    Args:
      case: load case; layout: C1..C4 or a file; draws, seed: Monte Carlo; form: override.
      n_elements: forward mesh; gauge_sigma: fraction; drift: mm/mm.
      reference: a prebuilt :class:`~jifem.forward.reference.CantileverReference` (reused).
    """
    if draws < 1:
        raise ValueError(f"--draws must be >= 1, got {draws}")
    name, sites, form, rows = resolve_layout(layout, form)
    reference = reference or cantilever_reference(n_elements, cases=(case,))
    setup = study.cantilever_setup(reference, case, sites, form)
    perturbation = pert.paper_perturbation(gauge_sigma=gauge_sigma, temperature_sigma=drift)
    t0 = time.perf_counter()
    res = study.run_robustness(jax.random.key(seed), setup, perturbation, draws)
    jax.block_until_ready(res.values)
    first = time.perf_counter() - t0
    t0 = time.perf_counter()
    jax.block_until_ready(study.run_robustness(jax.random.key(seed), setup, perturbation, draws).values)
    steady = time.perf_counter() - t0
    summ = study.summarize(res)
    return study.robustness_json(
        summ, case=case, layout=name, form=form, rows=rows.tolist(), draws=int(draws),
        seed=int(seed), perturbation={k: float(v) for k, v in perturbation._asdict().items()},
        n_elements=int(np.asarray(reference.model.frame.members).shape[0]),
        paper_worst=paper.PAPER_WORST.get(case, {}).get(name),
        seconds={"first_call": first, "steady_state": steady},
        x64=x64_enabled(), version=__version__)


def _fmt(v, spec="{:.4g}"):
    return "-" if v is None else spec.format(v)


def run(args) -> int:
    out = robustness_case(args.case, args.layout, draws=args.draws, seed=args.seed,
                          form=args.form, n_elements=args.elements, gauge_sigma=args.gauge_sigma,
                          drift=args.drift_ue * 1e-6)
    if args.json:
        print_json(out)
        return 0
    pw = out["paper_worst"]
    rows = []
    for d in study.DOFS:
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
