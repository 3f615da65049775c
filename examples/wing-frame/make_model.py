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
    title = ("# Wing frame main spar (Zhao et al. 2018, Section 4.2) as ONE inverse member; the "
             "sections' ends\n# are joints of the forward frame. 6 gratings per section (C3).")
    top, members, form, pattern = [xs[0], xs[-1]], [(0, 1)], "end", "C3"
    # main-spar nodes in order along the span: root, the joints ([forward] nodes 2..), tip
    main = [0] + list(range(2, 2 + n_sec - 1)) + [1]
    joints = xs[1:-1]
else:
    title = ("# Wing frame main spar (Zhao et al. 2018, Section 4.2): 3 sections, 8 gratings "
             "each (C4).")
    top, members, form, pattern = xs, [(m, m + 1) for m in range(n_sec)], "distributed", "C4"
    main, joints = list(range(len(xs))), []
lines = [title, "# Written by make_model.py.", 'solve = "global"',
         "nodes = [" + ", ".join(f"[{x!r}, 0.0, 0.0]" for x in top) + "]", "",
         "[material]", f"E = {E!r}", "nu = 0.3",
         "G = 28846.153846153847" if factor == 1.0 else f"G = {E / 2.6!r}", "",
         "[sections.main]", "R = 13.0", "t = 1.5", "k2 = 0.531", "",
         "[sections.rear]", "R = 11.5", "t = 1.5", "k2 = 0.531", ""]
for a, b in members:
    lines += ["[[members]]", f"nodes = [{a}, {b}]", 'section = "main"', f'form = "{form}"', ""]
lines += ["[supports]", '0 = "clamped"', "", "[strains]", 'unit = "microstrain"', ""]


def on_member(x):
    """(inverse member, x along it) of a position x along the span, mm."""
    if spar:
        return 0, x
    m = min(int(x // (xs[1] - xs[0])), n_sec - 1)
    return m, x - xs[m]


k = 0
for sec in range(n_sec):
    Lm = xs[sec + 1] - xs[sec]
    for xl, th, be in paper.LAYOUTS[pattern]:
        k += 1
        m, x = (0, xs[sec] + xl * Lm) if spar else (sec, xl * Lm)
        lines += ["[[gratings]]", f'name = "s{sec + 1}g{k}"', f"member = {m}", f"x = {x!r}",
                  f"theta = {float(th)!r}", f"beta = {float(be)!r}"]
lines.append("")
for i, x in enumerate(inv.eval_x):
    m, xm = on_member(float(x))
    lines += ["[[points]]", f'name = "p{i + 1}"', f"member = {m}", f"x = {float(xm)!r}"]
# The forward frame: [the main spar's joints, then] the rear spar nodes (clamped at the root),
# the rear spar and the ribs.
n = len(top) + len(joints)
extra = [[x, 0.0, 0.0] for x in joints] + [[x, 0.0, chord] for x in xs]
lines += ["", "# The forward frame where it differs: "
          + ("the main spar's joints (nodes 2-3), " if spar else "")
          + f"rear spar (nodes {n}-{n + n_sec}) and ribs.", "[forward]",
          "nodes = [" + ", ".join("[" + ", ".join(repr(float(c)) for c in p) + "]"
                                  for p in extra) + "]",
          "elements = 20", f'supports = {{{n} = "clamped"}}']
for m in range(n_sec):
    lines += ["", "[[forward_members]]", f"nodes = [{n + m}, {n + m + 1}]", 'section = "rear"']
for m in range(n_sec + 1):
    lines += ["", "[[forward_members]]", f"nodes = [{main[m]}, {n + m}]", 'section = "rear"',
              "elements = 1"]
lines += ["", "# Table 8's load steps in global -Y: N on the tip node, N/mm along the main spar."]
for kind, label, kg in LOAD_STEPS:
    W = kg * paper.GRAVITY
    lines += ["", "[[loads]]", f'name = "{kind}-{label}"']
    if kind == "tip":
        lines.append(f"nodal = [[{main[-1]}, 0.0, {-W!r}, 0.0]]")
    else:
        lines.append("distributed = [" + ", ".join(f"[{m}, 0.0, {-W / span!r}, 0.0]"
                                                   for m in range(len(members))) + "]")
if factor != 1.0:
    lines.insert(2, f"# Calibrated: E times {factor:g} (a stiffness factor fitted to Table 8's NDI).")
name = ("model-spar.toml" if spar else "model.toml") if factor == 1.0 else (
    "model-spar-calibrated.toml" if spar else "model-calibrated.toml")
(here / name).write_text("\n".join(lines) + "\n")
print(f"wrote {here / name}")
