"""The numbers docs/placement.md and docs/paper.md print for layouts they print: each layout's
criteria and Monte-Carlo tip errors, re-evaluated from the rows as printed (rounded) to the
digits printed. The searches that found the layouts (minutes each, their commands beside the
tables) are not rerun here."""

import json
import pathlib
import re

import jax
import numpy as np
import pytest
from conftest import check, doc_table, search

from jifem import paper
from jifem.placement import criteria, greedy, registry, tube_problem
from jifem.placement.space import tube_space
from jifem.sensors import sites_from_degrees

ROOT = pathlib.Path(__file__).resolve().parents[1]
PLACEMENT_MD = (ROOT / "docs" / "placement.md").read_text()
FORMS = {"end": 6, "distributed": 8}
#: The rows of each table, by its label in docs/placement.md and in docs/paper.md.
PAPER_ROWS = {"end": {"C1": "C1 (quoted)", "C3": "C3 (paper's optimum)"},
              "distributed": {"C2": "C2 (quoted)", "C4": "C4 (paper's optimum)"}}
CRITERIA = ("gap", "cond", "sigma_min", "logdet")


def printed_rows(label: str) -> np.ndarray:
    """The (x/L, theta deg, beta deg) rows docs/placement.md prints after ``label``."""
    text = PLACEMENT_MD.split(label, 1)[1].split("\n- ", 1)[0].split("\n\n", 1)[0]
    rows = re.findall(r"\(([\d.]+)L, ([−\-\d.]+), (\d+)\)", text)
    return np.array([[float(a), float(t.replace("−", "-")), float(b)] for a, t, b in rows])


def layouts(form: str) -> dict:
    """{row label in docs/placement.md: layout rows}."""
    out = {f"{c} (paper, {'quoted' if c in ('C1', 'C2') else 'optimum'})": np.asarray(paper.LAYOUTS[c])
           for c in PAPER_ROWS[form]}
    out["optimum of `gap`"] = printed_rows("- `gap_end` (gap" if form == "end" else "- `gap_dist` (gap")
    for c in ("cond", "sigma_min", "logdet", "robust"):
        out[f"optimum of `{c}`"] = printed_rows(f"- `{c}`, {form}:")
    return out


@pytest.fixture(scope="module", params=sorted(FORMS))
def evaluated(request):
    """(form, {label: [gap, cond, sigma_min, logdet, p95, worst]}) on the tables' 1000 draws."""
    form = request.param
    m = FORMS[form]
    rm = criteria.robust_model(tube_problem(form), [0] * m, jax.random.key(2026),
                               estimator="montecarlo", n_draws=1000, dofs=("v", "w"))
    problem = registry.make_problem(form)
    norms_of = jax.jit(criteria.error_norm_draws)
    out = {}
    for label, rows in layouts(form).items():
        assert rows.shape == (m, 3), (label, rows)
        sites = sites_from_degrees(rows, paper.LENGTH)
        values = registry.evaluate_all(sites, problem, names=CRITERIA)
        norms = np.asarray(norms_of(sites, rm)[0])  # (load cases, draws) |(dv, dw)|, mm
        # p95: the robust criterion (the 95th percentile per load case, the worst case's)
        out[label] = [*(values[c] for c in CRITERIA),
                      float(np.quantile(norms, 0.95, axis=1).max()), float(norms.max())]
    return form, out


def test_the_criteria_tables_are_the_printed_layouts_values(evaluated):
    form, values = evaluated
    heading = {"end": "End-load form, 6 gratings:", "distributed": "Distributed-load form, 8 gratings:"}
    table = doc_table("docs/placement.md", heading[form])
    assert set(table) == set(values)
    twin = doc_table("docs/paper.md", f"| {'end, 6' if form == 'end' else 'distributed, 8'} gratings | gap")
    for label, got in values.items():
        for printed, value, column in zip(table[label], got, (*CRITERIA, "p95", "worst")):
            check(printed, value, f"docs/placement.md, {form}: {label}, {column}")
        paper_label = PAPER_ROWS[form].get(label.split(" ")[0], label)
        assert twin[paper_label] == table[label], (form, label, twin[paper_label])
    # the claim the tables make: only the robust optimum beats the paper's optimum on both
    best = {"end": "C3 (paper, optimum)", "distributed": "C4 (paper, optimum)"}[form]
    beats = [k for k, v in values.items() if v[4] < values[best][4] and v[5] < values[best][5]]
    assert beats == ["optimum of `robust`"], beats


def test_the_fisher_criteria_of_the_paper_s_layouts():
    m = search(r"On the paper's layouts \(end form, σ = 1 µε\): C3 d (\S+), a (\S+) µε², e (\S+) "
               r"µε⁻²; C1 d (\S+), a (\S+), e (\S+) \(", PLACEMENT_MD)
    problem = registry.make_problem("end")
    got = []
    for name in ("C3", "C1"):
        v = registry.evaluate_all(sites_from_degrees(np.asarray(paper.LAYOUTS[name]), paper.LENGTH),
                                  problem, names=("d_optimal", "a_optimal", "e_optimal"))
        got += [float(v["d_optimal"]), float(v["a_optimal"]), float(v["e_optimal"])]
    for printed, value in zip(m.groups(), got):
        check(printed, value, "docs/placement.md: the Fisher criteria of C3 and C1")


def test_the_sentences_under_the_tables_quote_them(evaluated):
    """The values the sentences under the criteria tables quote, re-evaluated as the tables are;
    the gaps as found are the gap searches' records."""
    form, values = evaluated
    columns = (*CRITERIA, "p95", "worst")
    paper_opt = "C3 (paper, optimum)" if form == "end" else "C4 (paper, optimum)"
    quoted = "C1 (paper, quoted)" if form == "end" else "C2 (paper, quoted)"
    i = 0 if form == "end" else 1
    found = {json.loads(ln)["name"]: json.loads(ln)["best"]
             for ln in (ROOT / "benchmarks" / "results" / "gap_searches.jsonl").read_text().splitlines()}
    found = found["gap_end" if form == "end" else "gap_dist"]

    def value(label, column):
        return values[label][columns.index(column)]

    m = search(r"the gap optimum's (\S+) and (\S+) are (\S+) and (\S+) at the printed rows", PLACEMENT_MD)
    check(m.group(1 + i), found, "the gap optimum as found")
    check(m.group(3 + i), value("optimum of `gap`", "gap"), "the gap optimum at its printed rows")
    m = search(r"both the 95th percentile and the worst case: (\S+) / (\S+) mm against (\S+) / (\S+) for "
               r"the paper's C3, and (\S+) / (\S+) against (\S+) / (\S+) for C4\.", PLACEMENT_MD)
    got = m.groups()[4 * i:4 * i + 4]
    for printed, (label, column) in zip(got, [("optimum of `robust`", "p95"), ("optimum of `robust`", "worst"),
                                              (paper_opt, "p95"), (paper_opt, "worst")]):
        check(printed, value(label, column), f"{form}: {label}, {column}")
    m = search(r"Its optima have gaps (\S+) and (\S+) times C3's and C4's \((\S+) and (\S+) as found\), "
               r"yet they are \*less\* robust than the paper's layouts: p95 (\S+) against (\S+) mm for 6 "
               r"gratings, and (\S+) against (\S+) mm for 8,", PLACEMENT_MD)
    check(m.group(1 + i), found / value(paper_opt, "gap"), "the gap optimum's ratio to the paper's")
    check(m.group(3 + i), found, "the gap optimum as found")
    check(m.group(5 + 2 * i), value("optimum of `gap`", "p95"), "the gap optimum's p95")
    check(m.group(6 + 2 * i), value(paper_opt, "p95"), "the paper's optimum's p95")
    m = search(r"are the least robust \(p95 (\S+) and (\S+) mm\)", PLACEMENT_MD)
    check(m.group(1 + i), value(quoted, "p95"), "the quoted layout's p95")


def test_the_greedy_pick_s_d_optimality():
    m = search(r"\(d_optimal (\S+) against C3's (\S+)\)", PLACEMENT_MD)
    problem = registry.make_problem("end")
    pick = greedy.greedy_d_optimal(problem, tube_space(6, "end"))
    c3 = sites_from_degrees(np.asarray(paper.LAYOUTS["C3"]), paper.LENGTH)
    for printed, sites in zip(m.groups(), (pick, c3)):
        check(printed, registry.evaluate_all(sites, problem, ("d_optimal",))["d_optimal"],
              "docs/placement.md: the greedy pick's and C3's d_optimal")


def test_the_wing_s_stiffness_factor():
    """The calibrated wing's factor: the bare model's largest |v| per Table 8 step (its forward
    solve) fitted by least squares, d / k against the NDI maxima; residuals, their RMS and the
    factors of the tip and the distributed steps alone."""
    from jifem.forward.solve import build_model, solve
    from jifem.io.model_file import load_model
    from jifem.io.model_forward import model_forward
    from jifem.studies.wing import PAPER_MAX_V

    number = r"([+\-−]?[\d.]+)"
    m = search(rf"maximum deflections, is k = {number} .*?residuals \(model - NDI, mm\) tip i-vi "
               + ", ".join([number] * 6) + ", distributed i-v " + ", ".join([number] * 5)
               + rf" \(RMS {number} mm\)\. Separate factors per load kind would be {number} \(tip\) "
               rf"and {number} \(distributed\)", PLACEMENT_MD.replace("\n", " "))
    frame, loads = model_forward(load_model(ROOT / "examples" / "wing-frame" / "model.toml"))
    fm = build_model(frame)
    d = np.array([np.abs(np.asarray(solve(fm, case).displacements)[:, 1]).max() for case in loads])
    n = np.asarray(PAPER_MAX_V["NDI"])

    def factor(i):
        return float(d[i] @ d[i] / (d[i] @ n[i]))

    k = factor(slice(None))
    r = d / k - n
    got = [k, *r, float(np.sqrt(np.mean(r ** 2))), factor(slice(0, 6)), factor(slice(6, None))]
    for printed, value in zip(m.groups(), got):
        check(printed, value, "docs/placement.md: the wing's stiffness factor")
    m = search(r"Our bare two-tube frame deflects (\S+) mm at the main spar's tip under tip vi; the "
               r"paper's plated frame measured (\S+) mm \(Table 8, NDI\)\. The NDI maxima are not "
               r"proportional to the load \((\S+) mm/kg at tip i, (\S+) mm/kg at tip vi\)", PLACEMENT_MD)
    kg = paper.WING_TIP_KG
    for printed, value in zip(m.groups(), (d[5], n[5], n[0] / kg[0], n[5] / kg[5])):
        check(printed, value, "docs/placement.md: the wing's deflection against the NDI's")
