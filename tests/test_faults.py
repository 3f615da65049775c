"""Faulty readings: the residual test (jifem.uncertainty.residuals) and jifem sense --check."""

import jax

jax.config.update("jax_enable_x64", True)

import csv  # noqa: E402
import pathlib  # noqa: E402

import numpy as np  # noqa: E402
import pytest  # noqa: E402

from jifem.cli import main  # noqa: E402
from jifem.io.model_file import load_model, model_operator, output_columns  # noqa: E402
from jifem.io.strain_csv import missing_patterns  # noqa: E402
from jifem.uncertainty.residuals import chi2_sf, null_basis, residual_check  # noqa: E402
from conftest import write_csv  # noqa: E402

MODEL = pathlib.Path(__file__).parent.parent / "examples" / "cantilever" / "model.toml"


@pytest.fixture(scope="module")
def end(tmp_path_factory):
    """The cantilever's 8 gratings in the end form (6 parameters, 2 spare readings): path,
    model, its pattern cache."""
    path = tmp_path_factory.mktemp("m") / "end.toml"
    path.write_text(MODEL.read_text().replace('form = "distributed"', 'form = "end"'))
    model = load_model(path)
    op = model_operator(model)
    G = np.concatenate([np.asarray(op.G), np.asarray(op.G_points).reshape(-1, 8)])
    return path, model, missing_patterns(model, G)


def test_null_basis_and_chi2():
    A = np.random.default_rng(0).normal(size=(7, 3)) * [1.0, 1e3, 1e-3]
    N = null_basis(A)
    assert N.shape == (7, 4)
    np.testing.assert_allclose(N.T @ N, np.eye(4), atol=1e-12)
    np.testing.assert_allclose(N.T @ A / np.linalg.norm(A, axis=0), 0.0, atol=1e-12)
    # P(chi2_2 > t) = exp(-t / 2); P(chi2_1 > 3.841) = 0.05
    np.testing.assert_allclose(chi2_sf([0.0, 1.0, 4.0], 2), np.exp(-np.array([0, 1, 4]) / 2))
    assert chi2_sf(3.841458820694124, 1) == pytest.approx(0.05, rel=1e-9)


def test_statistic_is_chi_square_and_an_offset_is_found(end):
    """Readings of the section's own field plus independent errors of variance v: the statistic
    has the chi-square's mean (k = 2) and false-alarm rate; an offset of 10 sigma on one grating
    is flagged and that grating named."""
    _, model, cache = end
    pb = cache.basis
    A = pb.blocks[0].A
    rng = np.random.default_rng(3)
    n = 4000
    p = rng.normal(size=(n, 8)) * 3e-4 @ np.linalg.pinv(A).T  # parameters of plausible fields
    clean = p @ A.T
    v = (0.02 * np.abs(clean) + 5e-6) ** 2
    eps = clean + rng.normal(size=clean.shape) * np.sqrt(v)
    chk = residual_check(pb, eps, v, alpha=0.05, test="chi2")
    assert chk.dof.tolist() == [2] and chk.tested.all()
    assert np.mean(chk.stat) == pytest.approx(2.0, rel=0.08)
    assert 0.035 < chk.fault.mean() < 0.065
    # the w-test: each w_j is N(0, 1); Bonferroni over the gratings keeps false alarms <= alpha
    chk = residual_check(pb, eps, v, alpha=0.05)
    w = chk.w[np.isfinite(chk.w[:, 0]), 0]
    assert np.std(w) == pytest.approx(1.0, rel=0.05)
    assert 0.01 < chk.fault.mean() < 0.055
    j = 3
    bad = eps.copy()
    bad[:, j] += 10 * np.sqrt(v[:, j])
    chk = residual_check(pb, bad, v, alpha=0.05)
    # some gratings share the residual direction in a 2-dimensional residual space; g4 does not
    assert chk.fault.mean() > 0.95 and np.mean(chk.suspect[chk.fault] == j) > 0.9
    # the statistic without the suspect is stat - w^2
    k = int(np.flatnonzero(chk.fault)[0])
    keep = np.ones(8, bool)
    keep[chk.suspect[k]] = False
    one = residual_check(pb, bad[k:k + 1], v[k:k + 1], missing=~keep)
    assert one.stat[0, 0] == pytest.approx(chk.stat[k, 0] - chk.w[k, chk.suspect[k]] ** 2,
                                           rel=1e-6)
    with pytest.raises(ValueError, match="alpha"):
        residual_check(pb, eps, v, alpha=1.5)
    with pytest.raises(ValueError, match="unknown residual test"):
        residual_check(pb, eps, v, test="z")


def test_sense_check_names_and_excludes_the_offset_grating(end, tmp_path):
    path, model, cache = end
    A = cache.basis.blocks[0].A
    rng = np.random.default_rng(5)
    p = rng.normal(size=(3, 8)) * 3e-4 @ np.linalg.pinv(A).T
    micro = p @ A.T * 1e6  # the end form's own fields: nothing to explain
    micro[1, 3] += 300.0  # g4 reads 300 microstrain too much
    write_csv(tmp_path / "s.csv", list(model.names), micro)
    out = tmp_path / "o.csv"
    assert main(["sense", str(path), str(tmp_path / "s.csv"), "-o", str(out), "--check",
                 "--exclude-suspect", "--no-progress"]) == 0
    with open(out, newline="") as fh:
        rows = list(csv.reader(fh))
    assert rows[0][-3:] == ["status", "suspect", "p_value"]
    assert [r[-3] for r in rows[1:]] == ["ok", "excluded", "ok"]
    assert [r[-2] for r in rows[1:]] == ["", "g4", ""]
    assert float(rows[2][-1]) < 1e-6
    n_out = len(output_columns(model))
    u = np.asarray([r[1:1 + n_out] for r in rows[1:]], float)
    clean = micro.copy()
    clean[1, 3] -= 300.0
    G = cache.basis.G
    np.testing.assert_allclose(u, clean * 1e-6 @ G.T, rtol=1e-7, atol=1e-9)  # as if no fault
    # without --exclude-suspect: flagged, the outputs as read
    assert main(["sense", str(path), str(tmp_path / "s.csv"), "-o", str(out), "--check", "0.01",
                 "--no-progress"]) == 0
    with open(out, newline="") as fh:
        rows = list(csv.reader(fh))
    assert rows[2][-3:-1] == ["fault", "g4"]
    np.testing.assert_allclose(np.asarray(rows[2][1:1 + n_out], float), micro[1] * 1e-6 @ G.T,
                               rtol=1e-8, atol=1e-9)


def test_check_on_a_square_fit_is_unchecked(tmp_path):
    """The distributed form with 8 gratings has no spare reading: nothing can be tested."""
    model = load_model(MODEL)
    write_csv(tmp_path / "s.csv", list(model.names), [[100.0 * (i + 1) for i in range(8)]])
    out = tmp_path / "o.csv"
    assert main(["sense", str(MODEL), str(tmp_path / "s.csv"), "-o", str(out), "--check",
                 "--no-progress"]) == 0
    with open(out, newline="") as fh:
        rows = list(csv.reader(fh))
    assert rows[1][-3:] == ["unchecked", "", ""]
