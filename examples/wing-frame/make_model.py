"""Write model.toml: the wing frame's main spar (2 m, R = 13, t = 1.5) as three inverse members
of 666.7 mm clamped at the root, 8 gratings per section in the C4 pattern (24 in all), the
paper's 16 evaluation points (x = 125 mm .. 2000 mm); the forward frame where it differs (the
rear spar, R = 11.5, at z = 200 mm and the four ribs, as jifem.forward.wing_frame) and the 11
load steps of Table 8 (tip: the weight on the main spar's tip node; distributed: the weight as
a uniform load along the main spar, N/mm)."""

import pathlib
import sys

from jifem import paper
from jifem.inverse import wing_inverse_frame
from jifem.studies.wing import LOAD_STEPS

here = pathlib.Path(__file__).parent
#: ``python make_model.py 7.67`` writes model-calibrated.toml: E (and G) times this stiffness
#: factor, fitted to Table 8's NDI maximum deflections (docs/placement.md).
factor = float(sys.argv[1]) if len(sys.argv) > 1 else 1.0
E = 75000.0 * factor
inv = wing_inverse_frame()
xs = [float(n[0]) for n in inv.frame.nodes]
span, chord = xs[-1], 200.0
lines = ["# Wing frame main spar (Zhao et al. 2018, Section 4.2): 3 sections, 8 gratings each (C4).",
         "# Written by make_model.py.", 'solve = "global"',
         "nodes = [" + ", ".join(f"[{x!r}, 0.0, 0.0]" for x in xs) + "]", "",
         "[material]", f"E = {E!r}", "nu = 0.3", "G = 28846.153846153847" if factor == 1.0 else f"G = {E / 2.6!r}", "",
         "[sections.main]", "R = 13.0", "t = 1.5", "k2 = 0.531", "",
         "[sections.rear]", "R = 11.5", "t = 1.5", "k2 = 0.531", ""]
for m in range(len(xs) - 1):
    lines += ["[[members]]", f"nodes = [{m}, {m + 1}]", 'section = "main"', 'form = "distributed"', ""]
lines += ["[supports]", '0 = "clamped"', "", "[strains]", 'unit = "microstrain"', ""]
k = 0
for m in range(len(xs) - 1):
    Lm = xs[m + 1] - xs[m]
    for xl, th, be in paper.LAYOUTS["C4"]:
        k += 1
        lines += ["[[gratings]]", f'name = "s{m + 1}g{k}"', f"member = {m}", f"x = {xl * Lm!r}",
                  f"theta = {float(th)!r}", f"beta = {float(be)!r}"]
lines.append("")
for i, x in enumerate(inv.eval_x):
    m = min(int(x // (xs[1] - xs[0])), len(xs) - 2)
    lines += ["[[points]]", f'name = "p{i + 1}"', f"member = {m}", f"x = {float(x - xs[m])!r}"]
# The forward frame: rear spar nodes 4..7 (clamped at the root), rear spar and ribs.
n = len(xs)
lines += ["", "# The forward frame where it differs: rear spar (nodes 4-7) and ribs.", "[forward]",
          "nodes = [" + ", ".join(f"[{x!r}, 0.0, {chord!r}]" for x in xs) + "]",
          "elements = 20", f'supports = {{{n} = "clamped"}}']
for m in range(n - 1):
    lines += ["", "[[forward_members]]", f"nodes = [{n + m}, {n + m + 1}]", 'section = "rear"']
for m in range(n):
    lines += ["", "[[forward_members]]", f"nodes = [{m}, {n + m}]", 'section = "rear"',
              "elements = 1"]
lines += ["", "# Table 8's load steps in global -Y: N on the tip node, N/mm along the main spar."]
for kind, label, kg in LOAD_STEPS:
    W = kg * paper.GRAVITY
    lines += ["", "[[loads]]", f'name = "{kind}-{label}"']
    if kind == "tip":
        lines.append(f"nodal = [[{n - 1}, 0.0, {-W!r}, 0.0]]")
    else:
        lines.append("distributed = [" + ", ".join(f"[{m}, 0.0, {-W / span!r}, 0.0]"
                                                   for m in range(n - 1)) + "]")
if factor != 1.0:
    lines.insert(2, f"# Calibrated: E times {factor:g} (a stiffness factor fitted to Table 8's NDI).")
name = "model.toml" if factor == 1.0 else "model-calibrated.toml"
(here / name).write_text("\n".join(lines) + "\n")
print(f"wrote {here / name}")
