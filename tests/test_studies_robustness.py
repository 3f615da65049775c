"""Robustness Monte Carlo (paper Tables 5-7): the draws, the fixed operator, the summary, the CLI."""

import json

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from conftest import json_reference_keys

from jifem import paper
from jifem.cli import main
from jifem.frame import DOF_NAMES
from jifem.inverse import build_operator
from jifem.io.layout_file import read_layout_file
from jifem.paper import cantilever_inverse_frame, cantilever_reference
from jifem.studies import cantilever as study
from jifem.uncertainty import perturbation as pert
from jifem.uncertainty import sampling as mc

jax.config.update("jax_enable_x64", True)

N_ELEMENTS = 20  # a coarse forward mesh keeps compilation cheap; the same totals as the paper's


@pytest.fixture(scope="module")
def reference():
    return cantilever_reference(N_ELEMENTS, cases=("A", "B"))


@pytest.fixture(scope="module")
def setup_c3(reference):
    return study.cantilever_setup(reference, "A", paper.layout_sites("C3"), "end")


def test_zero_perturbation_gives_the_noise_free_answer(setup_c3):
    res = study.run_robustness(jax.random.key(1), setup_c3, pert.NO_PERTURBATION, n_draws=16)
    np.testing.assert_allclose(res.values, jnp.broadcast_to(res.nominal, res.values.shape),
                               rtol=1e-13, atol=1e-15)
    s = study.summarize(res)
    np.testing.assert_allclose(s.worst_value, res.nominal, rtol=1e-13, atol=1e-15)


def test_nominal_equals_the_inverse_operator_path(reference, setup_c3):
    # The cheap tip operator of the Monte Carlo and the full inverse operator agree.
    sites = paper.layout_sites("C3")
    op = build_operator(cantilever_inverse_frame(), sites, "end")
    eps = mc.nominal_strains(setup_c3)
    np.testing.assert_allclose(mc.nominal_outputs(setup_c3), op.G[-6:] @ eps, rtol=1e-9,
                               atol=1e-12)
    # C3 (end form) is exact for the end load A up to the shear-flow strain model.
    np.testing.assert_allclose(mc.nominal_outputs(setup_c3)[1:3], reference.tip["A"][1:3],
                               rtol=1e-3)


def loop_outputs(key, setup, perturbation, n_draws, first):
    """mc.draw_outputs one draw at a time in a Python loop, the first ``first`` of ``n_draws``."""
    out = []
    for k in jax.random.split(key, n_draws)[:first]:
        d = pert.draw_one(k, setup.s.shape[0], setup.s.dtype)
        one = jax.tree_util.tree_map(lambda a: jnp.asarray(a)[None], d)  # a batch of one draw
        out.append(setup.G @ mc.measured_strains(one, setup, perturbation)[0])
    return jnp.stack(out)


def test_vmap_over_draws_equals_a_loop(setup_c3):
    key = jax.random.key(7)
    perturbation = pert.Perturbation(gauge_sigma=0.01, temperature_sigma=2e-6)
    np.testing.assert_allclose(mc.draw_outputs(key, setup_c3, perturbation, 16)[:4],
                               loop_outputs(key, setup_c3, perturbation, 16, first=4), rtol=1e-12,
                               atol=1e-14)


def test_misplacements_are_uniform_with_the_stated_bounds(setup_c3):
    n = 4000
    draws = pert.draw(jax.random.key(3), n, setup_c3.s.shape[0])
    actual = pert.perturb_sites(mc._nominal_sites(setup_c3), draws, pert.Perturbation(),
                               setup_c3.length)
    d = {"x": np.asarray(actual.x - setup_c3.s), "theta": np.asarray(actual.theta - setup_c3.theta),
         "beta": np.asarray(actual.beta - setup_c3.beta)}
    half = {"x": 0.05 * paper.LENGTH, "theta": np.deg2rad(9.0), "beta": np.deg2rad(9.0)}
    for k, a in half.items():
        assert np.all(np.abs(d[k]) <= a)
        assert np.abs(d[k]).max() > 0.99 * a  # the bounds are reached
        np.testing.assert_allclose(d[k].mean(), 0.0, atol=0.03 * a)
        np.testing.assert_allclose(d[k].var(), a * a / 3, rtol=0.04)  # U[-a, a]: a^2 / 3


def test_strain_noise_is_gaussian_with_3_sigma_5_percent(setup_c3):
    n = 4000
    perturbation = pert.Perturbation(0.0, 0.0, 0.0, 0.05, 0.0, 0.0)  # noise only
    draws = pert.draw(jax.random.key(4), n, setup_c3.s.shape[0])
    eps = mc.measured_strains(draws, setup_c3, perturbation)
    rel = np.asarray(eps / mc.nominal_strains(setup_c3) - 1.0)  # (n, n_sites)
    np.testing.assert_allclose(rel.std(), 0.05 / 3, rtol=0.03)
    np.testing.assert_allclose(rel.mean(), 0.0, atol=3e-4)
    assert np.mean(np.abs(rel) <= 0.05) == pytest.approx(0.9973, abs=0.003)  # 3 sigma


def test_summary_picks_the_worst_draw_per_dof():
    errors = jnp.asarray([[0.0, 1.0, -5.0, 0, 0, 0], [0.1, -3.0, 1.0, 0, 0, 0],
                          [0.0, 2.0, 0.5, 0, 0, 0]])
    ref = jnp.asarray([0.0, -10.0, 10.0, 0.0, -0.03, -0.03])
    s = study.summarize(study.RobustnessResult(values=ref + errors, errors=errors, reference=ref,
                                               nominal=ref))
    np.testing.assert_array_equal(s.worst_index[:3], [1, 1, 0])
    np.testing.assert_allclose(s.worst_value[1:3], [-13.0, 5.0])
    np.testing.assert_allclose(s.worst_pct[1:3], [30.0, 50.0])
    assert np.isnan(s.worst_pct[0]) and np.isnan(s.worst_pct[3])  # reference ~0: no percentage
    np.testing.assert_allclose(s.mean_abs[1], 2.0)


def test_robustness_json_has_exactly_the_specified_fields(capsys):
    assert main(["robustness", "--case", "A", "--layout", "C3", "--draws", "16", "--seed", "2",
                 "--elements", str(N_ELEMENTS), "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert set(out) == json_reference_keys("jifem robustness --case ... --json")
    assert out["units"]["length"] == "mm" and out["units"]["angle"] == "rad"
    assert out["units"]["pct"] == "%" and out["units"]["strain"] == "strain"
    assert out["case"] == "A" and out["layout"] == "C3" and out["draws"] == 16 and out["seed"] == 2
    for stat in ("worst", "mean", "p95"):
        assert set(out[stat]) == set(DOF_NAMES)
        for d in DOF_NAMES:
            keys = {"abs", "pct"} | ({"value", "draw"} if stat == "worst" else set())
            assert set(out[stat][d]) == keys
            assert out[stat][d]["abs"] >= 0
        assert out[stat]["u"]["pct"] is None and out[stat]["theta_x"]["pct"] is None
        assert out[stat]["v"]["pct"] > 0
    assert out["p95"]["v"]["abs"] <= out["worst"]["v"]["abs"]


def test_layout_files_json_and_csv(tmp_path, capsys):
    rows = [list(r) for r in paper.LAYOUTS["C3"]]
    (tmp_path / "l.json").write_text(json.dumps({"best": 1.0, "layout": rows}))
    (tmp_path / "l.csv").write_text("x_over_L,theta_deg,beta_deg\n"
                                    + "\n".join(",".join(map(str, r)) for r in rows))
    for f in ("l.json", "l.csv"):
        np.testing.assert_allclose(read_layout_file(str(tmp_path / f)), rows)
    assert main(["robustness", "--layout", str(tmp_path / "l.csv"), "--draws", "16",
                 "--elements", str(N_ELEMENTS), "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["form"] == "end"  # six gratings -> the end-load form
    (tmp_path / "bad.json").write_text("[[0.5, 0]]")
    assert main(["robustness", "--layout", str(tmp_path / "bad.json"), "--draws", "8"]) == 2

