"""Markdown of the paper report (``report.md``) and of docs/studies.md, from the JSON-able
results of :func:`jifem.studies.suite.paper_results` (every number ours beside the paper's)."""

from __future__ import annotations

import pathlib

import numpy as np

from jifem import paper
from jifem.frame import DOF_NAMES
from jifem.inverse import SOLVES
from jifem.studies.cantilever import pct_scale
from jifem.studies.wing import PAPER_MAX_V, PAPER_RMSD

__all__ = ["robustness_tables", "wing_tables", "studies_markdown", "render_markdown"]

#: The sign of v against the paper's Table 8 (docs/reference.md section 0).
_V_SIGN = ("our weights act along -Y, so our v is negative where the paper prints its NDI "
           "deflections as positive numbers (docs/reference.md section 0)")


def _md(header, rows) -> str:
    lines = ["| " + " | ".join(map(str, header)) + " |",
             "|" + "|".join("---" for _ in header) + "|"]
    lines += ["| " + " | ".join(map(str, r)) + " |" for r in rows]
    return "\n".join(lines)


def _f(v, dof: str = "v") -> str:
    if v is None or (isinstance(v, float) and not np.isfinite(v)):
        return "-"
    return f"{v:.2f}" if dof in ("u", "v", "w") else f"{v:.4f}"


def _p(v) -> str:
    return "-" if v is None else f"{v:.1f}%"


def _paper_pct(values: dict, reference: dict) -> dict:
    """The paper's percentage errors per dof, recomputed from its printed values ("-" where its
    reference is ~0, :func:`jifem.studies.cantilever.pct_scale`)."""
    scale = pct_scale(np.asarray([reference[d] for d in DOF_NAMES], float))
    pct = {d: abs(values[d] - reference[d]) * s for d, s in zip(DOF_NAMES, scale)}
    return {d: _p(float(v) if np.isfinite(v) else None) for d, v in pct.items()}


def _section_table1(t1: dict) -> str:
    rows = [(n, t1[n]["form"], f"{t1[n]['gap']:.2f}", f"{t1[n]['paper_gap']:.2f}",
             f"{t1[n]['cond_scaled']:.3g}") for n in paper.LAYOUT_ORDER]
    return ("## Table 1: eigenvalue gap of the layouts\n\n`jifem table1` (paper convention: mm, "
            "k2 = 0.531, rows in sensor order).\n\n"
            + _md(("layout", "form", "gap f(A)", "paper", "cond(AD)"), rows))


def _section_noise_free(nf: dict) -> str:
    parts = ["## Tables 2-4: noise-free reconstruction of the tip\n",
             "Exact forward strains (thin-wall shear flow) at the nominal gratings through the "
             "inverse operator, as `jifem reconstruct --case A --layout C3` computes them. Cells: "
             "ours / paper. Reference: our forward Timoshenko model (200 elements) / the paper's "
             "ANSYS. PE is '-' where the reference is 0."]
    for case in paper.LOAD_CASES:
        ref, pt = nf[case]["reference"], paper.PAPER_TIP[case]
        rows = [("reference", *[f"{_f(ref[d], d)} / {_f(pt[d], d)}" for d in DOF_NAMES])]
        for n in paper.LAYOUT_ORDER:
            r, pi = nf[case][n], paper.PAPER_IFEM[case][n]
            ppct = _paper_pct(pi, pt)
            rows.append((f"iFEM {n}", *[f"{_f(r['ifem'][d], d)} / {_f(pi[d], d)}"
                                        for d in DOF_NAMES]))
            rows.append((f"PE {n}", *[f"{_p(r['pct'][d])} / {ppct[d]}" for d in DOF_NAMES]))
        parts.append(f"\n### Load {case}: {paper.LOAD_CASE_NAMES[case]}\n\n"
                     + _md(("", *DOF_NAMES), rows))
    return "\n".join(parts)


def robustness_tables(rob_res: dict, layouts=paper.LAYOUT_ORDER, paper_rows: bool = True) -> str:
    """Markdown of Tables 5-7 (worst case per dof, ours / paper) and of the mean and p95."""
    parts = []
    for case in paper.LOAD_CASES:
        pt = paper.PAPER_TIP[case]
        ref = rob_res[case][layouts[0]]["reference"]
        rows = [("reference", *[f"{_f(ref[d], d)} / {_f(pt[d], d)}" for d in DOF_NAMES])]
        for n in layouts:
            w = rob_res[case][n]["worst"]
            pw = paper.PAPER_WORST[case].get(n) if paper_rows else None
            ppct = _paper_pct(pw, pt) if pw else None
            cell = (lambda d: f"{_f(w[d]['value'], d)} / {_f(pw[d], d)}") if pw else \
                (lambda d: _f(w[d]["value"], d))
            rows.append((f"iFEM {n}", *[cell(d) for d in DOF_NAMES]))
            rows.append((f"AE {n}", *[(f"{_f(w[d]['abs'], d)} / {_f(abs(pw[d] - pt[d]), d)}"
                                       if pw else _f(w[d]["abs"], d)) for d in DOF_NAMES]))
            rows.append((f"PE {n}", *[(f"{_p(w[d]['pct'])} / {ppct[d]}" if pw else _p(w[d]["pct"]))
                                      for d in DOF_NAMES]))
        stats = []
        for n in layouts:
            m, q = rob_res[case][n]["mean"], rob_res[case][n]["p95"]
            stats.append((n, *[f"{_f(m[d]['abs'], d)} / {_f(q[d]['abs'], d)} ({_p(q[d]['pct'])})"
                               for d in ("v", "w", "theta_y", "theta_z")]))
        draws = rob_res[case][layouts[0]]["draws"]
        parts.append(f"\n### Load {case}: {paper.LOAD_CASE_NAMES[case]}, worst of {draws} draws\n\n"
                     + _md(("", *DOF_NAMES), rows)
                     + "\n\nMean / 95th percentile of the absolute error (p95 percentage error):\n\n"
                     + _md(("layout", "v (mm)", "w (mm)", "theta_y (rad)", "theta_z (rad)"), stats))
    return "\n".join(parts)


def _section_robustness(res: dict) -> str:
    return ("## Tables 5-7: robustness to misplaced gratings and strain noise\n\n"
            "Each draw misplaces every grating (dx ~ U[-0.05 L, 0.05 L], dtheta, dbeta ~ "
            "U[-9, 9] deg), reads the forward model's exact strains at the actual sites, adds "
            "Gaussian noise (3 sigma = 5 % of the value) and reconstructs through the fixed tip "
            "operator of the nominal layout. Worst case per dof = the draw with the largest "
            "|error| of that dof (value, AE, PE); cells ours / paper. The paper's PE are "
            "recomputed from its printed (rounded) values. All layouts meet the same draws "
            "(common random numbers). Per case: `jifem robustness --case A --layout C3 --draws "
            f"{res['meta']['draws']} --seed {res['meta']['seed']}`.\n"
            + robustness_tables(res["robustness"]))


def _section_placement(res: dict) -> str:
    pl = res["placement"]
    head = "## Placement search: the paper's eigenvalue gap (eq. 24)\n\n"
    rows = []
    for n in ("6", "8"):
        r = pl[n]
        rows.append((r["label"], r["form"], f"{r['gap']:.2f}", f"{r['pso_gap']:.2f}",
                     f"{r['paper_gap']:.2f} ({'C3' if n == '6' else 'C4'})", r["evaluations"],
                     f"{r['seconds']:.1f}"))
        lay = "; ".join(f"({a:.3f}L, {b:.1f}, {c:.0f})" for a, b, c in r["layout"])
        rows[-1] = rows[-1] + (lay,)
    sizes = pl["6"]["sizes"]
    text = (head + f"PSO ({sizes['n_swarms']} swarm(s) x {sizes['n_particles']} particles x "
            f"{sizes['n_iterations']} iterations, refinement {sizes['refine_steps']} Adam steps), "
            "x in [L/5, 4L/5], one grating at 45 deg. The gap depends on row order and units "
            "(docs/reference.md, section 4).\n\n"
            + _md(("layout", "form", "gap", "PSO only", "paper", "evaluations", "s",
                   "rows (x, theta deg, beta deg)"), rows))
    pr = res["placement_robustness"]
    srows = []
    for case in paper.LOAD_CASES:
        for label in pr[case]:
            q = pr[case][label]["p95"]
            base = res["robustness"][case]["C3" if label == "P6" else "C4"]["p95"]
            srows.append((case, label, f"{q['v']['abs']:.2f}", f"{q['w']['abs']:.2f}",
                          f"{base['v']['abs']:.2f}", f"{base['w']['abs']:.2f}"))
    text += ("\n\nThe found layouts under the same perturbations (p95 of the tip error, mm), "
             "beside C3 / C4:\n\n"
             + _md(("load", "layout", "p95 v", "p95 w", "p95 v (C3/C4)", "p95 w (C3/C4)"), srows))
    return text


def wing_tables(w: dict) -> str:
    """Markdown of the wing-frame RMSD (global vs sequential, with and without noise) and maxima."""
    steps = [f"{s['kind']}-{s['label']}" for s in w["steps"]]
    short = [("T" if s["kind"] == "tip" else "D") + "-" + s["label"] for s in w["steps"]]
    kg = [f"{s['kg']}" for s in w["steps"]]
    rows = [("load (kg)", "", *kg)]
    for n in w["layouts"]:
        for h in SOLVES:
            key = f"{n}/{h}"
            if key in w["rmsd"]:
                rows.append((key, "v noise-free", *[f"{w['rmsd'][key][s]['v']:.4f}" for s in steps]))
        for h in SOLVES:
            key = f"{n}/{h}"
            if key in w["rmsd_noisy"]:
                for dof in ("v", "w"):
                    rows.append((key, f"{dof} noisy (mean)",
                                 *[f"{w['rmsd_noisy'][key][s][dof]:.3f}" for s in steps]))
    for n in w["layouts"]:
        rows.append((f"paper {n} (NDI)", "v", *[f"{x:.3f}" for x in PAPER_RMSD[n]["v"]]))
    table = _md(("layout/solve", "RMSD (mm)", *short), rows)
    diffs = [abs(a[s][d] - b[s][d]) for src in ("rmsd", "rmsd_noisy") for n in w["layouts"]
             if f"{n}/global" in w[src] and f"{n}/sequential" in w[src]
             for a, b in [(w[src][f"{n}/global"], w[src][f"{n}/sequential"])]
             for s in steps for d in "uvw"]
    if diffs:
        table += (f"\n\nLargest |RMSD global - RMSD sequential| over every step, layout and dof: "
                  f"{max(diffs):.2e} mm. Noise-free RMSD of u and w: at most "
                  f"{max(w['rmsd'][k][s][d] for k in w['rmsd'] for s in steps for d in 'uw'):.1e}"
                  " mm.")
    mrows = [("forward (ours)", *[f"{w['max_reference'][s]['v']:.2f}" for s in steps])]
    for key in w["max_reconstructed"]:
        if key.endswith("/global"):
            mrows.append((f"iFEM {key}", *[f"{w['max_reconstructed'][key][s]['v']:.2f}"
                                          for s in steps]))
    mrows.append(("paper NDI", *[f"{x:.1f}" for x in PAPER_MAX_V["NDI"]]))
    for n in ("C3", "C4"):
        mrows.append((f"paper iFEM {n}", *[f"{x:.1f}" for x in PAPER_MAX_V[n]]))
    maxt = _md(("max v (mm)", *short), mrows)
    return table, maxt


def _section_wing(res: dict) -> str:
    w = res["wing"]
    table, maxt = wing_tables(w)
    return (
        "## Wing frame (Section 4.2, Tables 8-9): our simulated frame\n\n"
        "The paper's frame also had thin plates and is stiffer than our bare two-tube frame "
        "(main spar R = 13, rear spar R = 11.5, t = 1.5, 2 m, ribs at the section boundaries, "
        f"chord 200 mm, {w['elements_per_section']} forward elements per section); its test data "
        "are not available. So we simulate our own frame: our deflections are several times the "
        "paper's, and our RMSD compare iFEM with our forward model, not with NDI measurements. "
        "Gratings on the main spar only: the C3 pattern (6 per section, end-load fit) or C4 (8 per "
        "section, distributed-load fit), x as fractions of each section. Loads: Table 8's masses "
        "in -Y on the main spar (T = end-node, D = spread over its nodes); RMSD over 16 nodes "
        "(eq. 31). Noisy: mean over "
        f"{w['n_draws']} draws of the perturbation model (misplacement with dx as a fraction of "
        "the section, noise).\n\n"
        "Loads act in the frame's plane of symmetry, so u and w stay at round-off level in our "
        "frame (the paper's w came from its set-up); only v is tabulated. The global and the "
        "sequential (section-by-section) solves agree to round-off: the main spar is a "
        "statically determinate chain clamped at the root, so each section's least-squares "
        "problem only fixes its deformation, and the sequential solve reaches the same minimum "
        "as the global one (the global solve can only win on frames with closed loops of "
        "instrumented members).\n\n" + table + "\n\nMaximum v over the nodes (Table 8; "
        f"our frame is softer; {_V_SIGN}):\n\n" + maxt)


def studies_markdown(results: dict) -> str:
    """docs/studies.md: Tables 5-7 and the wing-frame RMSD, with the commands that produce them."""
    meta = results["meta"]
    w = results["wing"]
    table, maxt = wing_tables(w)
    cmd = "jifem paper" + (" --quick" if meta["quick"] else "") + f" --seed {meta['seed']}"
    return (
        "# Studies: robustness (Tables 5-7) and the wing frame (Tables 8-9)\n\n"
        f"Produced by `{cmd}` (jifem {meta['version']}, x64 = {meta['x64']}, seed "
        f"{meta['seed']}, {meta['draws']} draws; the same tables are in its `report.md`, the "
        "numbers in `results.json`). One case and layout at a time, "
        f"`jifem robustness --case A --layout C3 --draws {meta['draws']} --seed {meta['seed']}` "
        "(add `--json` for the worst/mean/p95 object) runs the same model on other draws (its "
        "key is `jax.random.key(seed)`; `jifem paper` splits its seed among its studies), so its "
        "worst cases differ from these within the spread of the tail.\n\n"
        "## Tables 5-7: worst case over the draws, ours / paper\n\n"
        "Perturbation model (paper eq. 29, `jifem.uncertainty.perturbation`): every grating "
        "misplaced by dx ~ U[-0.05 L, 0.05 L], dtheta, dbeta ~ U[-9, 9] deg while the solver "
        "assumes the "
        "nominal sites; Gaussian strain noise, 3 sigma = 5 % of the value. Strains at the actual "
        "sites come from the forward model's exact fields (thin-wall shear flow); the "
        "reconstruction is the fixed inverse operator of the nominal layout. Worst case per dof: "
        "the draw with the largest |error| of that dof (its iFEM value, AE, PE). The paper's PE "
        "are recomputed from its printed values; our reference is our forward model, the "
        "paper's is ANSYS. All layouts meet the same draws (common random numbers).\n"
        + robustness_tables(results["robustness"])
        + "\n\n## Wing frame: RMSD over 16 nodes (eq. 31), global vs sequential\n\n"
        "Our own simulated frame (the paper's had plates and is stiffer; its test data are not "
        f"available): two tube spars, ribs at the three section boundaries, "
        f"{w['elements_per_section']} forward elements per section. Gratings on the main spar "
        "in the C3 (6 per section, 18) or C4 (8 per section, 24) pattern; loads of Table 8 "
        f"in -Y (T = end node, D = spread). Noisy: mean RMSD over {w['n_draws']} draws of the "
        "perturbation model (dx relative to the section length). The paper's RMSD are against "
        "NDI measurements of its frame, ours against our forward model.\n\n"
        + table + "\n\nWhy global = sequential here: the instrumented main spar is a chain "
        "clamped at the root, so the global least squares separates into one problem per "
        "section whose minimum does not depend on the rigid motion passed on from the previous "
        "section; the sequential solve therefore reaches the same minimum. Errors do accumulate "
        "along the spar (the RMSD is dominated by the tip), in both solves alike.\n\n"
        f"Maximum v over the nodes (Table 8; {_V_SIGN}):\n\n" + maxt + "\n")


def render_markdown(results: dict, figures: list[str], figure_note: str = "") -> str:
    """The whole report.md."""
    meta = results["meta"]
    head = (f"# jifem paper report\n\njifem {meta['version']}, JAX {meta['jax']} "
            f"({meta['backend']}), x64 = {meta['x64']}, seed = {meta['seed']}, "
            f"{'quick' if meta['quick'] else 'full'} run, {meta['date']}.\n\n"
            "Study times (s): " + ", ".join(f"{k} {v:.1f}" for k, v in meta["seconds"].items())
            + ".\n\nCommand: `jifem paper" + (" --quick" if meta["quick"] else "")
            + f" --seed {meta['seed']}`. Every number is ours beside the paper's (Zhao et al., "
            "Sensors 2018) where it has one.")
    body = [head, _section_table1(results["table1"]), _section_noise_free(results["noise_free"]),
            _section_robustness(results), _section_placement(results), _section_wing(results)]
    figs = "## Figures\n\n" + (figure_note + "\n\n" if figure_note else "")
    figs += "\n".join(f"![{pathlib.Path(f).stem}]({pathlib.Path(f).name})" for f in figures)
    body.append(figs)
    return "\n\n".join(body) + "\n"
