"""Write model.toml: the wing frame's main spar (2 m, R = 13, t = 1.5) as three inverse members
of 666.7 mm clamped at the root, 8 gratings per section in the C4 pattern (24 in all), the
paper's 16 evaluation points (x = 125 mm .. 2000 mm); the forward frame where it differs (the
rear spar, R = 11.5, at z = 200 mm and the four ribs, as jifem.paper.wing_frame) and the 11
load steps of Table 8 (tip: the weight on the main spar's tip node; distributed: the weight as
a uniform load along the main spar, N/mm).

``python make_model.py 7.67`` writes model-calibrated.toml: E (and G) times this stiffness
factor, fitted to Table 8's NDI maximum deflections (docs/placement.md).

``python make_model.py --spar`` writes model-spar.toml: the same wing, but ONE inverse member
(one element, end form) spans the main spar; the section boundaries are joints of the forward
frame (``[forward]`` nodes on the member, where the ribs meet it), 6 gratings per section in
the C3 pattern (18 in all).
"""

import pathlib
import sys

from jifem import paper
from jifem.io.model_writer import dumps_toml
from jifem.paper import wing_inverse_frame
from jifem.studies.wing import LOAD_STEPS

here = pathlib.Path(__file__).parent
spar = "--spar" in sys.argv[1:]
args = [a for a in sys.argv[1:] if a != "--spar"]
factor = float(args[0]) if args else 1.0
E = 75000.0 * factor
inv = wing_inverse_frame()
xs = [float(n[0]) for n in inv.frame.nodes]
span, chord = xs[-1], 200.0
n_sec = len(xs) - 1
if spar:
    title = ("Wing frame main spar (Zhao et al. 2018, Section 4.2) as ONE inverse member; the "
             "sections' ends\nare joints of the forward frame. 6 gratings per section (C3).")
    top, members, form, pattern = [xs[0], xs[-1]], [(0, 1)], "end", "C3"
    # main-spar nodes in order along the span: root, the joints ([forward] nodes 2..), tip
    main = [0] + list(range(2, 2 + n_sec - 1)) + [1]
    joints = xs[1:-1]
else:
    title = ("Wing frame main spar (Zhao et al. 2018, Section 4.2): 3 sections, 8 gratings "
             "each (C4).")
    top, members, form, pattern = xs, [(m, m + 1) for m in range(n_sec)], "distributed", "C4"
    main, joints = list(range(len(xs))), []
header = title + "\nWritten by make_model.py."
if factor != 1.0:
    header += f"\nCalibrated: E times {factor:g} (a stiffness factor fitted to Table 8's NDI)."
tube_main = {"R": 13.0, "t": 1.5, "k2": 0.531}
model = {
    "solve": "global",
    "nodes": [[x, 0.0, 0.0] for x in top],
    "material": {"E": E, "nu": 0.3, "G": 28846.153846153847 if factor == 1.0 else E / 2.6},
    "sections": {"main": tube_main, "rear": {**tube_main, "R": 11.5}},
    "members": [{"nodes": [a, b], "section": "main", "form": form} for a, b in members],
    "supports": {"0": "clamped"},
    "strains": {"unit": "microstrain"},
}


def on_member(x):
    """(inverse member, x along it) of a position x along the span, mm."""
    if spar:
        return 0, x
    m = min(int(x // (xs[1] - xs[0])), n_sec - 1)
    return m, x - xs[m]


gratings, k = [], 0
for sec in range(n_sec):
    Lm = xs[sec + 1] - xs[sec]
    for xl, th, be in paper.LAYOUTS[pattern]:
        k += 1
        m, x = (0, xs[sec] + xl * Lm) if spar else (sec, xl * Lm)
        gratings.append({"name": f"s{sec + 1}g{k}", "member": m, "x": x, "theta": float(th),
                         "beta": float(be)})
model["gratings"] = gratings
model["points"] = [{"name": f"p{i + 1}", "member": m, "x": float(xm)}
                   for i, (m, xm) in enumerate(on_member(float(x)) for x in inv.eval_x)]
# The forward frame: [the main spar's joints, then] the rear spar nodes (clamped at the root),
# the rear spar and the ribs.
n = len(top) + len(joints)
model["forward"] = {"nodes": [[x, 0.0, 0.0] for x in joints] + [[x, 0.0, chord] for x in xs],
                    "elements": 20, "supports": {str(n): "clamped"}}
model["forward_members"] = (
    [{"nodes": [n + m, n + m + 1], "section": "rear"} for m in range(n_sec)]
    + [{"nodes": [main[m], n + m], "section": "rear", "elements": 1} for m in range(n_sec + 1)])
loads = []
for kind, label, kg in LOAD_STEPS:
    W = kg * paper.GRAVITY
    case = {"name": f"{kind}-{label}"}
    if kind == "tip":
        case["nodal"] = [[main[-1], 0.0, -W, 0.0]]
    else:
        case["distributed"] = [[m, 0.0, -W / span, 0.0] for m in range(len(members))]
    loads.append(case)
model["loads"] = loads
comments = {
    "forward": "The forward frame where it differs: "
               + ("the main spar's joints (nodes 2-3), " if spar else "")
               + f"rear spar (nodes {n}-{n + n_sec}) and ribs.",
    "loads": "Table 8's load steps in global -Y: N on the tip node, N/mm along the main spar.\n",
}
name = ("model-spar.toml" if spar else "model.toml") if factor == 1.0 else (
    "model-spar-calibrated.toml" if spar else "model-calibrated.toml")
(here / name).write_text(dumps_toml(model, header, comments, compact=("gratings", "points")))
print(f"wrote {here / name}")
