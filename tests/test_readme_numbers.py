"""Every number the README and docs/ quote beside a command is what that command gives (the
paper's tables live in docs/paper.md).

The numbers are read from the documents (markdown tables and sentences), the commands run
in-process (``jifem.cli.main`` with ``--json``, or the Python call the document prints), and each
quoted number must equal the output rounded to the digits it is printed with. Nonzero values
printed below 1e-9 are round-off (they change with the BLAS): for them only "below 1e-9" is
checked.
Not checked here: the placement rows (other tests and runs own them), the speed rows (timings),
and the tables only ``jifem paper`` (full size, minutes) produces: its Tables 5-7 and the wing's
noisy rows. All ``jifem`` calls share one cantilever reference (200 elements, loads A-C).
"""

import contextlib
import io
import json
import pathlib
import re

import numpy as np
import pytest

from conftest import NUMBER, check, numpy_end_form_map, numpy_gap, search, table_rows

from jifem import paper
from jifem.cli import main
from jifem.frame import DOF_NAMES
from jifem.paper.reference import cantilever_reference
from jifem.studies import cantilever as cstudy
from jifem.studies import wing

ROOT = pathlib.Path(__file__).resolve().parents[1]
README = (ROOT / "README.md").read_text()
#: The paper's tables, moved out of the README (docs/paper.md).
PAPER_MD = (ROOT / "docs" / "paper.md").read_text()
FORWARD_MD = (ROOT / "docs" / "forward.md").read_text()
INVERSE_MD = (ROOT / "docs" / "inverse.md").read_text()
STUDIES_MD = (ROOT / "docs" / "studies.md").read_text()
@pytest.fixture(scope="module")
def cli():
    """``cli(*argv)`` -> the parsed ``--json`` output of ``jifem *argv --json`` (which must carry
    its "units"), every run on one shared 200-element cantilever reference."""
    shared = cantilever_reference(paper.N_ELEMENTS, cases=tuple(paper.LOAD_CASES))

    def reference(n_elements, cases=None):
        return shared if n_elements == paper.N_ELEMENTS else cantilever_reference(n_elements, cases)

    cache = {}

    def run(*argv):
        if argv not in cache:
            buf = io.StringIO()
            with contextlib.redirect_stdout(buf):
                assert main([*argv, "--json"]) == 0, argv
            out = json.loads(buf.getvalue())
            assert out["units"]["length"] == "mm" and out["units"]["angle"] == "rad", argv
            cache[argv] = out
        return cache[argv]

    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(cstudy, "cantilever_reference", reference)
        yield run


def test_table1_in_the_readme(cli):
    out = cli("table1")
    block = PAPER_MD.split("`jifem table1`")[1].split("```")[1]
    rows = [ln.split() for ln in block.splitlines() if re.match(r"\s*C[1-4]\s", ln)]
    assert [r[0] for r in rows] == list(paper.LAYOUT_ORDER)
    for name, form, gap, paper_gap, cond, cond_scaled in rows:
        assert form == out[name]["form"]
        for printed, key in ((gap, "gap"), (paper_gap, "paper_gap"), (cond, "cond"),
                             (cond_scaled, "cond_scaled")):
            check(printed, out[name][key], f"Table 1 {name} {key}")


def test_the_printed_sin_theta_claim():
    """"with the paper's printed +sin θ, C1 would read 2.85 and C3 would not change"."""
    m = search(rf"printed \+sin θ, C1 would read ({NUMBER}) and C3 would not change", PAPER_MD)
    check(m.group(1), numpy_gap(numpy_end_form_map(paper.LAYOUTS["C1"], e5_sign=+1.0)),
          "C1's gap with +sin(theta)")
    c3 = paper.LAYOUTS["C3"]
    assert numpy_gap(numpy_end_form_map(c3, +1.0)) == pytest.approx(numpy_gap(numpy_end_form_map(c3)))


@pytest.mark.parametrize("doc", ["docs/paper.md"])
def test_forward_tips(cli, doc):
    text = (ROOT / doc).read_text()
    for case in paper.LOAD_CASES:
        rows = {r[1]: r for r in table_rows(text, case)}
        ours, theirs = rows["jifem"], rows["paper (ANSYS)"]
        tip = cli("forward", "--case", case)["tip"]
        for d, printed, printed_paper in zip(DOF_NAMES, ours[2:], theirs[2:]):
            check(printed, tip[d], f"{doc}: forward tip {d} under {case}")
            check(printed_paper, paper.PAPER_TIP[case][d], f"{doc}: ANSYS tip {d} under {case}")


def test_forward_mesh_and_wing_tips_in_forward_md(cli):
    m = search(rf"C with 10 elements: v = ({NUMBER}), w = ({NUMBER}) mm", FORWARD_MD)
    tip = cli("forward", "--case", "C", "--elements", "10")["tip"]
    check(m.group(1), tip["v"], "case C, 10 elements, v")
    check(m.group(2), tip["w"], "case C, 10 elements, w")


def test_tables_2_4_in_the_readme(cli):
    header = [r for r in table_rows(PAPER_MD, "layout") if r[1].startswith("A (ref.")][0]
    cases = [h.split()[0] for h in header[1:]]
    assert cases == list(paper.LOAD_CASES)
    pair = rf"({NUMBER}) / ({NUMBER})"
    for case, cell in zip(cases, header[1:]):
        ref = cli("reconstruct", "--case", case, "--layout", "C1")["reference"]
        v, w = re.search(pair, cell).groups()
        check(v, ref["v"], f"reference v {case}")
        check(w, ref["w"], f"reference w {case}")
    for name in paper.LAYOUT_ORDER:
        (row,) = [r for r in table_rows(PAPER_MD, name) if "(" in r[1]]
        for case, cell in zip(cases, row[1:]):
            m = re.fullmatch(rf"{pair} \({pair}\)", cell)
            out = cli("reconstruct", "--case", case, "--layout", name)["ifem"]
            check(m.group(1), out["v"], f"iFEM v, {name} under {case}")
            check(m.group(2), out["w"], f"iFEM w, {name} under {case}")
            check(m.group(3), paper.PAPER_IFEM[case][name]["v"], f"paper v, {name} {case}")
            check(m.group(4), paper.PAPER_IFEM[case][name]["w"], f"paper w, {name} {case}")


def test_the_readme_s_claims_on_tables_2_4(cli):
    def pct(name, cases, dofs):
        return [cli("reconstruct", "--case", c, "--layout", name)["pct_error"][d]
                for c in cases for d in dofs]

    every = ("v", "w", "theta_y", "theta_z")
    m = search(rf"C4 within ({NUMBER}) % everywhere, C3 within ({NUMBER}) %", PAPER_MD)
    assert max(pct("C4", "ABC", every)) <= float(m.group(1))
    assert max(pct("C3", "ABC", every)) <= float(m.group(2))
    lo, hi = search(r"C1 loses (\d+)-(\d+) % under B and C", PAPER_MD).groups()
    assert all(int(lo) - 0.5 <= p < int(hi) + 0.5 for p in pct("C1", "BC", ("v", "w")))
    m = search(rf"C1 errs by ({NUMBER}) % although", PAPER_MD)
    for p in pct("C1", "A", ("v", "w")):
        check(m.group(1), p, "C1's error under A")


def test_tables_2_4_in_inverse_md(cli):
    """Each row: layout, dof, reference, iFEM, abs. error, % error, paper iFEM, paper ANSYS."""
    n = 0
    for case, table in zip(paper.LOAD_CASES, INVERSE_MD.split("### Table ")[1:4]):
        assert f"--case {case}" in table
        for name in paper.LAYOUT_ORDER:
            out = cli("reconstruct", "--case", case, "--layout", name)
            for row in table_rows(table, name):
                d = row[1]
                for printed, value in zip(row[2:], (
                        out["reference"][d], out["ifem"][d], out["abs_error"][d],
                        out["pct_error"][d], paper.PAPER_IFEM[case][name][d],
                        paper.PAPER_TIP[case][d])):
                    check(printed, value, f"docs/inverse.md Table {case}: {name} {d}")
                n += 1
    assert n == 48
    m = search(rf"largest \|theta_x\| = ({NUMBER}) rad, (C\d) under ([ABC])", INVERSE_MD)
    twist = {(c, name): abs(cli("reconstruct", "--case", c, "--layout", name)["ifem"]["theta_x"])
             for c in paper.LOAD_CASES for name in paper.LAYOUT_ORDER}
    worst = max(twist, key=twist.get)
    assert worst == (m.group(3), m.group(2))
    check(m.group(1), twist[worst], "largest |theta_x|")


def test_one_robustness_entry_in_the_readme(cli):
    m = search(r"`(jifem robustness --case A --layout C3 --draws 1000 --seed 0)` runs"
               rf"(?s:.*?)for v it gives worst ({NUMBER}) mm \(AE ({NUMBER}), PE ({NUMBER}) %\), "
               rf"mean AE ({NUMBER}), p95 AE ({NUMBER}) \(({NUMBER}) %\)", PAPER_MD)
    out = cli(*m.group(1).split()[1:])
    got = (out["worst"]["v"]["value"], out["worst"]["v"]["abs"], out["worst"]["v"]["pct"],
           out["mean"]["v"]["abs"], out["p95"]["v"]["abs"], out["p95"]["v"]["pct"])
    for printed, value, what in zip(m.groups()[1:], got, ("worst", "AE", "PE", "mean", "p95",
                                                          "p95 PE")):
        check(printed, value, f"jifem robustness, v {what}")


@pytest.fixture(scope="module")
def wing_result():
    """``jifem.studies.wing.run_wing(jifem.studies.wing.make_wing_study())``, as printed."""
    return wing.run_wing(wing.make_wing_study())


STEP_COLUMNS = [f"{'T' if kind == 'tip' else 'D'}-{label}" for kind, label, _ in wing.LOAD_STEPS]


@pytest.mark.parametrize("doc", ["docs/paper.md", "docs/studies.md"])
def test_wing_noise_free_rmsd_and_paper_rows(wing_result, doc):
    text = (ROOT / doc).read_text()
    assert "wing.run_wing(jifem.studies.wing.make_wing_study())" in PAPER_MD
    (header,) = table_rows(text, "layout/solve")
    assert header[2:] == STEP_COLUMNS
    (kg,) = table_rows(text, "load (kg)")
    assert [float(k) for k in kg[2:]] == [s[2] for s in wing.LOAD_STEPS]
    n = 0
    for name in ("C3", "C4"):
        for how in ("global", "sequential"):
            (row,) = [r for r in table_rows(text, f"{name}/{how}") if r[1] == "v noise-free"]
            for step, printed in enumerate(row[2:]):
                check(printed, wing_result.rmsd[name, how][step, 1], f"{doc}: {name}/{how} {step}")
                n += 1
        (row,) = table_rows(text, f"paper {name} (NDI)")
        for printed, value in zip(row[2:], wing.PAPER_RMSD[name]["v"]):
            check(printed, value, f"{doc}: the paper's RMSD of {name}")
    assert n == 44


def test_wing_values_in_inverse_md_and_studies_md(wing_result):
    """docs/inverse.md's per-step table (C4) and docs/studies.md's maximum v (Table 8)."""
    rows = table_rows(INVERSE_MD, "load step")
    body = [ln for ln in INVERSE_MD.split("| load step |")[1].splitlines()[2:13]]
    assert len(rows) == 1 and len(body) == len(wing.LOAD_STEPS)
    for step, line in enumerate(body):
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        ref_v, ifem_v, glob, seq, rmsd_w = cells[1:]
        check(ref_v, wing_result.reference[step, -1, 1], f"tip v reference, step {step}")
        check(ifem_v, wing_result.reconstructed["C4", "global"][step, -1, 1], f"tip v, {step}")
        check(glob, wing_result.rmsd["C4", "global"][step, 1], f"RMSD v global, step {step}")
        check(seq, wing_result.rmsd["C4", "sequential"][step, 1], f"RMSD v seq., step {step}")
        check(rmsd_w, wing_result.rmsd["C4", "global"][step, 2], f"RMSD w, step {step}")
    for label, values in (("forward (ours)", wing_result.max_reference[:, 1]),
                          ("iFEM C3/global", wing_result.max_reconstructed["C3", "global"][:, 1]),
                          ("iFEM C4/global", wing_result.max_reconstructed["C4", "global"][:, 1]),
                          ("paper NDI", wing.PAPER_MAX_V["NDI"])):
        (row,) = table_rows(STUDIES_MD, label)
        for step, (printed, value) in enumerate(zip(row[1:], values)):
            check(printed, value, f"docs/studies.md max v {label}, step {step}")
    for text in (STUDIES_MD, PAPER_MD):  # the sign of v against Table 8 (reference.md section 0)
        search(r"our v is negative where the paper", text)


def test_wing_tips_in_forward_md(wing_result):
    m = search(rf"tip moves v = ({NUMBER}) mm under the 5.57 kg tip load and ({NUMBER}) mm under "
               r"the 6.02 kg distributed load", FORWARD_MD)
    tip_vi = [s[:2] for s in wing.LOAD_STEPS].index(("tip", "vi"))
    dist_v = [s[:2] for s in wing.LOAD_STEPS].index(("distributed", "v"))
    check(m.group(1), wing_result.reference[tip_vi, -1, 1], "wing tip v, 5.57 kg")
    check(m.group(2), wing_result.reference[dist_v, -1, 1], "wing tip v, 6.02 kg")


def test_convergence_slopes_in_inverse_md():
    """docs/inverse.md: under a linearly varying load (outside both elements' spans), fed the
    exact station strains, the end-load element's tip error falls as h^2 (one log-log slope over
    1..16 elements) and the distributed-load element's about as h^4 (the slope of each halving)."""
    from numpy.polynomial import Polynomial as Poly

    from conftest import L, cantilever_field, line_frame, scaled_err, station_strains
    from jifem.inverse import solve_station_strains

    strains, disp = cantilever_field(q=(0.0, Poly([0, -2.0 / L]), Poly([0, 3.0 / L])))
    ns = [1, 2, 4, 8, 16]
    errs = {}
    for form in ("end", "distributed"):
        errs[form] = []
        for n in ns:
            cuts = np.linspace(0.0, L, n + 1)
            rec = solve_station_strains(line_frame(cuts), station_strains(strains, cuts, 6), form)
            errs[form].append(scaled_err(rec.nodes[-1:], disp(cuts[-1:])))
    m = search(rf"measured log-log slope ({NUMBER}) for 1, 2, 4, 8, 16 elements", INVERSE_MD)
    check(m.group(1), np.polyfit(np.log(ns), np.log(errs["end"]), 1)[0], "end-load slope")
    m = search(rf"\(slopes ({NUMBER}), ({NUMBER}), ({NUMBER}), ({NUMBER}) over 1..16 elements",
               INVERSE_MD)
    halvings = np.diff(np.log(errs["distributed"])) / np.log(2.0)
    for printed, value in zip(m.groups(), halvings):
        check(printed, value, "distributed-load slope per halving")
