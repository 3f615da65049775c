"""Every reconstruction with its uncertainty: ``jifem reconstruct``'s "std" against the Monte
Carlo of ``jifem robustness``, the noise-only closed form, and ``jifem sense --uncertainty``'s
``_std`` columns (docs/inverse.md)."""

import csv
import json
import pathlib

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from conftest import check, doc_table

from jifem import paper
from jifem.inverse.plan import make_plan
from jifem.io import load_model, model_operator
from jifem.io.model_forward import model_pieces
from jifem.io.strain_csv import sample_std, sense
from jifem.paper.reference import cantilever_reference
from jifem.studies.cantilever import (cantilever_setup, layout_strains, reconstruct_tip,
                                      run_robustness)
from jifem.uncertainty import moments as error_model
from jifem.uncertainty import perturbation as pert
from jifem.uncertainty.measured import measured_std, setup_std, strain_jacobian_map
from jifem.uncertainty.moments import setup_moments
from jifem.uncertainty.readout import make_pieces, site_lengths

#: A small forward mesh: the model and the Monte Carlo see the same one.
N_ELEMENTS = 20
DRAWS = 2000
EXAMPLE = pathlib.Path(__file__).resolve().parents[1] / "examples" / "cantilever"


@pytest.fixture(scope="module")
def ref():
    return cantilever_reference(N_ELEMENTS, cases=tuple(paper.LOAD_CASES))


@pytest.mark.parametrize("case", sorted(paper.LOAD_CASES))
def test_std_within_10_percent_of_the_monte_carlo(ref, case):
    """The Must-show: "std" of the tip v and w of C1-C4 under loads A-C within 10 % of the
    standard deviation of 2000 Monte-Carlo draws (the same perturbation model, same mesh)."""
    ratios = {}
    for name in paper.LAYOUT_ORDER:
        res = reconstruct_tip(case, name, reference=ref)
        setup = cantilever_setup(ref, case, paper.layout_sites(name), paper.LAYOUT_FORM[name])
        mc = np.asarray(run_robustness(jax.random.key(7), setup, pert.paper_perturbation(),
                                       DRAWS).values).std(axis=0, ddof=1)
        for i, d in ((1, "v"), (2, "w")):
            ratios[name, d] = res.std[d] / mc[i]
    bad = {k: round(r, 3) for k, r in ratios.items() if abs(r - 1.0) > 0.10}
    assert not bad, bad
    # docs/inverse.md prints these ratios' range over C1-C4 for this case, to its digits
    row = doc_table("docs/inverse.md", "| load | std ratio, tip v")[case]
    for d, cell in zip("vw", row):
        lo, hi = cell.split("-")
        got = [ratios[name, d] for name in paper.LAYOUT_ORDER]
        check(lo, min(got), f"docs/inverse.md: lowest std ratio of {d} under {case}")
        check(hi, max(got), f"docs/inverse.md: highest std ratio of {d} under {case}")
    # the test can fail: the noise alone is far below the Monte Carlo's spread
    noise = reconstruct_tip(case, "C4", reference=ref, uncertainty="noise").std["v"]
    assert noise < 0.5 * reconstruct_tip(case, "C4", reference=ref).std["v"]


def test_noise_only_std_is_the_closed_form(ref):
    """sqrt(sum_i G_ki^2 eps_i^2 sigma_n^2), sigma_n = 5 % / 3, for every tip dof."""
    sites = paper.layout_sites("C3")
    setup = cantilever_setup(ref, "B", sites, "end")
    eps = np.asarray(layout_strains(ref, "B", sites))
    G = np.asarray(setup.G)
    want = np.sqrt((G ** 2) @ (eps ** 2)) * 0.05 / 3.0
    got = np.asarray(setup_std(setup, uncertainty="noise"))
    np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-300)
    tip = reconstruct_tip("B", "C3", reference=ref, uncertainty="noise")
    np.testing.assert_allclose([tip.std[d] for d in tip.ifem], want, rtol=1e-12)
    full = np.asarray(setup_std(setup))
    assert np.all(full[1:3] > 3.0 * want[1:3])  # misplacement dominates the tip v and w


def test_setup_std_is_differentiable_in_the_sites(ref):
    """grad of the full tip-v std w.r.t. the nominal x of the gratings equals central
    differences (the operator held fixed)."""
    setup = cantilever_setup(ref, "A", paper.layout_sites("C4"), "distributed")

    def f(x):
        return setup_std(setup._replace(s=x))[1]

    x0 = setup.s
    g = jax.grad(f)(x0)
    h = 1e-3
    e = jnp.zeros_like(x0).at[3].set(h)
    fd = (f(x0 + e) - f(x0 - e)) / (2 * h)
    assert np.isfinite(np.asarray(g)).all()
    assert float(g[3]) == pytest.approx(float(fd), rel=1e-4, abs=1e-12)


def test_measured_model_matches_the_forward_model_for_c4(ref):
    """Without a forward model (measured strains, the fitted field's site Jacobian) the tip v
    and w std of the example's layout (C4) is within 5 % of the quadrature model's under every
    load; the Taylor model with the true Jacobian is not under load B (the shear staircase)."""
    model = load_model(EXAMPLE / "model.toml")
    op = model_operator(model)
    G = np.concatenate([np.asarray(op.G), np.asarray(op.G_points).reshape(-1, op.G.shape[1])])
    std = sample_std(model, G)
    sites = paper.layout_sites("C4")
    np.testing.assert_allclose(np.asarray(model.sites.x), np.asarray(sites.x))
    printed = doc_table("docs/inverse.md", "| load | measured-strain, v")
    for case in sorted(paper.LOAD_CASES):
        eps = np.asarray(layout_strains(ref, case, sites))
        got = std(eps[None])[0, -6:]  # the "tip" point
        setup = cantilever_setup(ref, case, sites, "distributed")
        want = np.asarray(setup_std(setup))
        np.testing.assert_allclose(got[1:3], want[1:3], rtol=0.05, err_msg=case)
        taylor = np.asarray(setup_moments(setup, pert.paper_perturbation(), "taylor", 1).std)
        for cell, value in zip(printed[case], [*(got[1:3] / want[1:3]), *(taylor[1:3] / want[1:3])]):
            check(cell, value, f"docs/inverse.md: the std ratios under {case}")
        if case == "B":
            assert abs(taylor[2] / want[2] - 1.0) > 0.10


def test_measured_std_jit_vmap_grad():
    """measured_std: jit equals eager; a batch equals row by row; noise alone is the closed
    form; its gradient in the strains equals central differences."""
    model = load_model(EXAMPLE / "model.toml")
    op = model_operator(model)
    G = np.asarray(op.G)
    p = pert.paper_perturbation()
    plan = make_plan(model.frame, model.sites, model.forms)
    K = strain_jacobian_map(plan, model.frame, model.sites.x, model.sites.theta, model.sites.beta)
    w = error_model.half_widths(p, site_lengths(model.sites, make_pieces(model_pieces(model))),
                                plan.n_sites)
    eps = jnp.asarray(np.random.default_rng(0).normal(size=(3, plan.n_sites)) * 1e-4)
    f = jax.jit(lambda e: measured_std(G, K, e, w, p))
    np.testing.assert_allclose(f(eps), measured_std(G, K, eps, w, p), rtol=1e-12)
    np.testing.assert_allclose(f(eps)[1], jax.vmap(f)(eps[:, None])[1, 0], rtol=1e-12)
    noise = measured_std(G, K, eps, w, p, "noise")
    np.testing.assert_allclose(noise, np.sqrt(eps ** 2 @ (G ** 2).T) * 0.05 / 3, rtol=1e-12)
    g = jax.grad(lambda e: f(e[None])[0, 7])(eps[0])
    h = 1e-9
    e1 = jnp.zeros_like(eps[0]).at[2].set(h)
    fd = (f((eps[0] + e1)[None])[0, 7] - f((eps[0] - e1)[None])[0, 7]) / (2 * h)
    assert float(g[2]) == pytest.approx(float(fd), rel=1e-5)


def _read(path):
    with open(path, newline="") as fh:
        rows = list(csv.reader(fh))
    return rows[0], np.asarray(rows[1:], float)


@pytest.mark.parametrize("which", ["full", "noise"])
def test_sense_std_columns_only_with_the_flag(tmp_path, which, capsys):
    """Without --uncertainty the output has no _std column; with it, the same value columns
    byte for byte, then one <column>_std per column equal to the library's std."""
    from jifem.cli import main
    plain, with_std = tmp_path / "plain.csv", tmp_path / "std.csv"
    args = ["sense", str(EXAMPLE / "model.toml"), str(EXAMPLE / "strains.csv")]
    assert main(args + ["-o", str(plain)]) == 0
    assert main(args + ["-o", str(with_std), "--uncertainty", which]) == 0
    h0, a0 = _read(plain)
    h1, a1 = _read(with_std)
    assert not any(c.endswith("_std") for c in h0)
    values = [c for c in h0 if c != "sample"]
    assert h1 == h0 + [f"{c}_std" for c in values]
    lines0 = plain.read_text().splitlines()
    lines1 = with_std.read_text().splitlines()
    for l0, l1 in zip(lines0[1:], lines1[1:]):
        assert l1.startswith(l0 + ",")
    model = load_model(EXAMPLE / "model.toml")
    op = model_operator(model)
    G = np.concatenate([np.asarray(op.G), np.asarray(op.G_points).reshape(-1, op.G.shape[1])])
    _, strains = _read(EXAMPLE / "strains.csv")
    want = sample_std(model, G, which)(strains * 1e-6)
    np.testing.assert_allclose(a1[:, len(h0):], want, rtol=1e-9, atol=1e-15)
    tip_v = h0.index("tip.v")
    assert np.all(a1[:, len(h0) + tip_v - 1] > 0)
    # library call, same file
    lib = tmp_path / "lib.csv"
    sense(EXAMPLE / "model.toml", EXAMPLE / "strains.csv", lib, uncertainty=which)
    assert lib.read_text() == with_std.read_text()


def test_reconstruct_json_and_text_show_std(ref, capsys, monkeypatch):
    """--json has "std" by dof (left out with --uncertainty none); the text has its column."""
    from jifem.cli import main
    import jifem.studies.cantilever as cstudy
    monkeypatch.setattr(cstudy, "cantilever_reference", lambda n, cases=None: ref)
    assert main(["reconstruct", "--case", "A", "--layout", "C4", "--json", "--uncertainty",
                 "noise"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert set(out["std"]) == set(out["ifem"])
    assert all(v >= 0 for v in out["std"].values()) and out["std"]["v"] > 0
    assert main(["reconstruct", "--case", "A", "--layout", "C4", "--uncertainty", "none",
                 "--json"]) == 0
    assert "std" not in json.loads(capsys.readouterr().out)
    assert main(["reconstruct", "--case", "A", "--layout", "C4", "--uncertainty", "noise"]) == 0
    text = capsys.readouterr().out
    assert "std (noise)" in text and "strain noise alone" in text
