"""The wing's global and sequential solves agree (docs/inverse.md): noise-free, every load step.

The wing frame of :mod:`jifem.studies.wing` (C4 per section, 24 gratings, distributed fits), its
inverse main spar solved globally and section by section, once with each member's default
element (the distributed-load element) and once with the end-load element on the distributed
fits (a mismatched element). Reported per element: the largest |difference| between the two
solves' reconstructed displacements over the 16 points and every step (mm), and between their
RMSD (mm). One JSON object on stdout and in ``--out``.

    python benchmarks/check_wing_solves.py
"""

from __future__ import annotations

import argparse
import json
import pathlib
import sys

sys.path.insert(1, str(pathlib.Path(__file__).resolve().parents[1]))

import numpy as np  # noqa: E402

from jifem.config import enable_x64  # noqa: E402

HERE = pathlib.Path(__file__).resolve().parent


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--out", default=str(HERE / "results" / "wing_solves.json"))
    args = p.parse_args(argv)
    enable_x64()
    from jifem.inverse import build_operator  # noqa: PLC0415
    from jifem.studies import wing  # noqa: PLC0415

    out = {"layout": "C4 per section (24 gratings), distributed fits", "steps": len(wing.LOAD_STEPS)}
    for label, element in (("default", None), ("end_element", "end")):
        study = wing.make_wing_study(layouts=("C4",))
        if element is not None:
            sites, form = study.sites["C4"]
            points = wing._eval_points(study.inverse)
            ops = {("C4", how): build_operator(study.inverse.frame, sites, form, points=points,
                                               solve=how, elements=element)
                   for how in wing.SOLVES}
            study = study._replace(operators=ops)
        res = wing.run_wing(study)
        g, s = res.reconstructed["C4", "global"], res.reconstructed["C4", "sequential"]
        out[label] = {"max_abs_displacement_diff_mm": float(np.max(np.abs(g - s))),
                      "max_abs_rmsd_diff_mm": float(np.max(np.abs(
                          res.rmsd["C4", "global"] - res.rmsd["C4", "sequential"]))),
                      "max_rmsd_v_mm": float(np.max(res.rmsd["C4", "global"][:, 1]))}
    print(json.dumps(out, indent=1))
    if args.out:
        pathlib.Path(args.out).write_text(json.dumps(out, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
