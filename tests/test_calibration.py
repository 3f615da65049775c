"""Per-grating gains and offsets from a record (jifem.uncertainty.calibration, sense --calibrate)."""

import jax

jax.config.update("jax_enable_x64", True)

import json  # noqa: E402
import pathlib  # noqa: E402

import numpy as np  # noqa: E402
import pytest  # noqa: E402

from jifem.cli import main  # noqa: E402
from jifem.inverse.patterns import (leave_one_out, pattern_operator,  # noqa: E402
                                    reconstruct_missing)
from jifem.io.model_file import load_model, model_operator  # noqa: E402
from jifem.io.strain_csv import (exclude_suspects, missing_patterns, reading_widths,  # noqa: E402
                                 record_calibration)
from jifem.uncertainty.perturbation import paper_perturbation  # noqa: E402
from jifem.uncertainty.residuals import (reading_variances, record_w,  # noqa: E402
                                         residual_check, site_jacobians)
from jifem.uncertainty.calibration import (STATUSES, Installation, calibrate, correct,  # noqa: E402
                                           regress)
from jifem.uncertainty.moments import misplacement_variances  # noqa: E402
from conftest import write_csv  # noqa: E402

MODEL = pathlib.Path(__file__).parent.parent / "examples" / "cantilever" / "model.toml"


def _twelve(path):
    """The cantilever in the distributed form (8 parameters) with 12 gratings: 4 spare."""
    head = MODEL.read_text().split("[[gratings]]")[0]
    rows = []
    for i, (x, th, be) in enumerate((x, th, be) for x in (0.1, 0.35, 0.6, 0.85)
                                    for th, be in ((-120.0, 0.0), (0.0, 30.0), (120.0, -30.0))):
        rows.append(f'[[gratings]]\nname = "g{i + 1}"\nmember = 0\nx = {x * 660.0}\n'
                    f'theta = {th + 20.0 * x}\nbeta = {be}\n')
    path.write_text(head + "".join(rows))
    return path


@pytest.fixture(scope="module")
def twelve(tmp_path_factory):
    path = _twelve(tmp_path_factory.mktemp("m") / "twelve.toml")
    model = load_model(path)
    op = model_operator(model)
    n = len(model.names)
    G = np.concatenate([np.asarray(op.G), np.asarray(op.G_points).reshape(-1, n)])
    return path, model, missing_patterns(model, G)


def _record(A, T, seed):
    """(T, n) readings of smooth fields of the section's form plus independent noise of
    variance v (2 % of the strain and 5 microstrain), and v."""
    rng = np.random.default_rng(seed)
    p = rng.normal(size=(T, A.shape[1])) * 5e-4 / np.abs(A).max(axis=0)
    clean = p @ A.T
    v = (0.02 * np.abs(clean) + 5e-6) ** 2
    return clean + rng.normal(size=clean.shape) * np.sqrt(v), v


WING = pathlib.Path(__file__).parent.parent / "examples" / "wing-frame"


@pytest.fixture(scope="module")
def spar(tmp_path_factory):
    """The wing's 24 gratings (``model.toml``, three sections of 8) on the one end-form member
    over the main spar (``model-spar.toml``; 18 spare readings, the residual test's rows in the
    distributed form) as notebook 04 builds it: path, model, cache, and the forward model's
    strains at the gratings under the 11 load steps (``strains.csv``), mm/mm."""
    m3 = load_model(WING / "model.toml")
    start = np.asarray(m3.frame.nodes)[np.asarray(m3.frame.members)[:, 0], 0]
    text = (WING / "model-spar.toml").read_text()
    rest = text.index("\n[", text.rindex("[[gratings]]") + 1)
    rows = "".join(f'[[gratings]]\nname = "{nm}"\nmember = 0\nx = {start[m] + x}\n'
                   f'theta = {np.rad2deg(th)}\nbeta = {np.rad2deg(b)}\n'
                   for nm, m, x, th, b in zip(m3.names, np.asarray(m3.sites.member),
                                              np.asarray(m3.sites.x), np.asarray(m3.sites.theta),
                                              np.asarray(m3.sites.beta)))
    path = tmp_path_factory.mktemp("w") / "spar-24.toml"
    path.write_text(text[:text.index("[[gratings]]")] + rows + text[rest + 1:] + "\n")
    model = load_model(path)
    op = model_operator(model)
    G = np.concatenate([np.asarray(op.G), np.asarray(op.G_points).reshape(-1, 24)])
    lines = [r for r in (WING / "strains.csv").read_text().splitlines()
             if r and not r.startswith("#")]
    head = lines[0].split(",")
    vals = np.asarray([r.split(",") for r in lines[1:]])
    eps = 1e-6 * vals[:, [head.index(g) for g in model.names]].astype(float)
    return path, model, missing_patterns(model, G), eps


def _installed(cache, widths, eps, seed, repeats=10):
    """A record of one installation: the load steps ``eps`` each at ``repeats`` load factors
    in [0.2, 1], read by gratings misplaced once within the perturbation model's half-widths
    (the same in every sample: to first order eps + J d, J the fields' site Jacobians), with
    5 % (3 sigma) noise; mm/mm."""
    rng = np.random.default_rng(seed)
    d = rng.uniform(-1.0, 1.0, np.shape(widths)) * np.asarray(widths)
    J = np.asarray(site_jacobians(cache.basis, cache.get(cache.dropped).P, eps))
    steps = np.repeat(eps + np.einsum("tik,ik->ti", J, d), repeats, axis=0)
    steps = steps * rng.uniform(0.2, 1.0, (steps.shape[0], 1))
    return steps * (1.0 + 0.05 / 3.0 * rng.normal(size=steps.shape))


def test_installation_part_is_the_spread_over_installations(spar):
    """The systematic standard deviations of each gain and offset (systematic_sd) are their
    spread over installations: 400 installations of the wing's gratings (misplaced within the
    perturbation model's widths, first order), the same noise-free record of load factors
    (docs/faults.md quotes it: 400 installations, the gains of standard error under 0.3, 12 %)."""
    _, model, cache, eps = spar
    pb, widths = cache.basis, np.asarray(reading_widths(model))
    J = np.asarray(site_jacobians(pb, cache.get(cache.dropped).P, eps))  # (11, 24, 3)
    f = np.random.default_rng(0).uniform(0.2, 1.0, (4 * len(eps), 1))
    rec, Jr = np.repeat(eps, 4, axis=0) * f, np.repeat(J, 4, axis=0) * f[:, :, None]
    L = np.nan_to_num(np.asarray(leave_one_out(pb).L))
    rng = np.random.default_rng(1)
    gains, offsets = [], []
    for _ in range(400):
        r = rec + np.einsum("tik,ik->ti", Jr, rng.uniform(-1.0, 1.0, widths.shape) * widths)
        reg = regress(r, r @ L.T)
        gains.append(np.asarray(reg.gain))
        offsets.append(np.asarray(reg.offset1))
    inst = Installation(jac=Jr, eps=rec, var_d=misplacement_variances(widths), gauge_var=0.0, L=L)
    sys = regress(rec, rec @ L.T, None, None, inst)
    np.testing.assert_allclose(np.std(offsets, axis=0), sys.offset1_sys, rtol=0.12)
    # the gains to first order: where one can be told (se < 0.3); on the tip gratings that read
    # a few microstrain the prediction's own installation error rivals its spread (not linear)
    told = np.asarray(sys.gain_sys) < 0.3
    assert told.sum() >= 18
    np.testing.assert_allclose(np.std(gains, axis=0)[told], np.asarray(sys.gain_sys)[told],
                               rtol=0.12)


def test_defaults_call_a_sound_installation_ok_and_find_the_faults(spar):
    """A record of one misplaced installation: the misfit it leaves on sound gratings is the
    installation's systematic part, which the defaults allow for (no tolerance), so every sound
    grating is ok; a 300 microstrain offset and a 0.6 gain are found. Against the record's
    noise alone (the installation's part left out) the same sound record has suspects."""
    _, model, cache, eps = spar
    widths = reading_widths(model)
    sound = [_installed(cache, widths, eps, seed) for seed in range(4)]
    # alpha = 0.05: at most that chance that a sound record has any suspect (seed 2 has one)
    assert sum(np.any(record_calibration(cache, rec, widths).status != 0) for rec in sound) <= 1
    v = np.asarray(reading_variances(cache.basis, cache.get(cache.dropped).P, sound[0],
                                     0.0 * np.asarray(widths), paper_perturbation()))
    assert np.sum(calibrate(cache.basis, sound[0], v).status != 0) >= 2
    bad = sound[0].copy()
    bad[:, 12] *= 0.6  # s2g13 debonded
    bad[:, 4] += 300e-6  # s1g5's connector
    cal = record_calibration(cache, bad, widths)
    st = [STATUSES[k] for k in cal.status]
    assert st[12] in ("suspect gain", "suspect gain and offset") and st[4] == "suspect offset"
    assert sum(s != "ok" for s in st) == 2
    assert abs(cal.gain[12] - 0.6) < 3 * cal.gain_se[12]
    assert abs(cal.offset[4] - 300e-6) < 3 * cal.offset_se[4]


def test_leave_one_out_is_the_pattern_refit(twelve):
    _, _, cache = twelve
    pb = cache.basis
    loo = leave_one_out(pb)
    assert np.asarray(loo.ok).all()
    L = np.asarray(loo.L)
    A = pb.blocks[0].A  # the distributed form: the residual test's rows are the fit's
    eps = np.random.default_rng(1).normal(size=(4, 12)) * 1e-4
    for j in (0, 7):
        missing = np.zeros(12, bool)
        missing[j] = True
        P = pattern_operator(pb, missing).P
        np.testing.assert_allclose(eps @ L[j], eps @ (A[j] @ P).T, rtol=1e-10, atol=1e-18)
        assert L[j, j] == 0.0
    # with g2 excluded from every prediction, g2 itself is predicted from all the others
    ex = np.zeros(12, bool)
    ex[1] = True
    L2 = np.asarray(leave_one_out(pb, ex).L)
    assert np.all(L2[:, 1] == 0.0)
    P = pattern_operator(pb, ex).P
    np.testing.assert_allclose(L2[1], A[1] @ P, rtol=1e-10, atol=1e-14)


def test_gain_and_offset_recovered_within_their_standard_errors(twelve):
    """A record with g3 at gain 0.6 (a debond) and g8 reading +300 microstrain: both recovered
    within 3 standard errors and named; the ten sound gratings come out ok."""
    _, model, cache = twelve
    pb = cache.basis
    eps, v = _record(pb.blocks[0].A, 1500, 0)
    bad = eps.copy()
    bad[:, 2] *= 0.6
    bad[:, 7] += 300e-6
    cal = calibrate(pb, bad, v)
    st = [STATUSES[s] for s in cal.status]
    assert st[2] == "suspect gain" and st[7] == "suspect offset"
    assert st[:2] + st[3:7] + st[8:] == ["ok"] * 10
    assert abs(cal.gain[2] - 0.6) < 3 * cal.gain_se[2]
    assert abs(cal.offset[7] - 300e-6) < 3 * cal.offset_se[7]
    assert cal.offset_se[7] < 5e-6 and cal.gain_se[2] < 0.01
    assert cal.excluded[2] and cal.excluded[7]
    # corrected readings are the sound ones
    np.testing.assert_allclose(correct(bad, cal)[:, [2, 7]], eps[:, [2, 7]],
                               atol=3 * (cal.offset_se[7] + 1e-3 * np.abs(eps).max()))
    # without the prediction's error variance a grating far from the others reads less (the
    # errors-in-variables bias): the gains are never larger
    reg = regress(eps, eps @ np.asarray(leave_one_out(pb).L).T)
    assert np.all(np.asarray(reg.gain) < 1.0 + 3 * np.asarray(reg.gain_se))


def test_a_section_without_spare_readings_cannot_be_calibrated(tmp_path):
    """The cantilever's C4 (8 gratings, distributed form: 8 parameters) has no spare reading."""
    model = load_model(MODEL)
    op = model_operator(model)
    G = np.concatenate([np.asarray(op.G), np.asarray(op.G_points).reshape(-1, 8)])
    cache = missing_patterns(model, G)
    with pytest.raises(ValueError, match=r"member 0 \(8 gratings read for 8 parameters\)"):
        calibrate(cache.basis, np.ones((10, 8)))
    write_csv(tmp_path / "s.csv", list(model.names), np.ones((4, 8)) * 100.0)
    assert main(["sense", str(MODEL), str(tmp_path / "s.csv"), "-o", str(tmp_path / "o.csv"),
                 "--calibrate", str(tmp_path / "r.json"), "--no-progress"]) == 2
    assert not (tmp_path / "r.json").exists() and not (tmp_path / "o.csv").exists()


def test_sense_calibrate_writes_the_report(spar, tmp_path, capsys):
    """The CLI's bare defaults on a misplaced installation's record: the offset found, no sound
    grating suspect."""
    path, model, cache, eps = spar
    rec = _installed(cache, reading_widths(model), eps, 5)
    rec[:, 7] += 300e-6
    write_csv(tmp_path / "s.csv", list(model.names), rec * 1e6)
    assert main(["sense", str(path), str(tmp_path / "s.csv"), "-o", str(tmp_path / "o.csv"),
                 "--calibrate", str(tmp_path / "r.json"), "--no-progress"]) == 0
    rep = json.loads((tmp_path / "r.json").read_text())
    assert rep["samples"] == 110 and rep["suspects"] == ["s1g8"]
    g8 = rep["gratings"][7]
    assert g8["status"] == "suspect offset"
    assert abs(g8["offset_microstrain"] - 300.0) < 3 * g8["offset_se_microstrain"]
    assert set(rep["gratings"][0]) == {"name", "status", "reads_percent", "gain", "gain_se",
                                       "offset_microstrain", "offset_se_microstrain",
                                       "excluded_from_predictions"}
    assert "suspect s1g8 (suspect offset" in capsys.readouterr().err


def test_record_w_is_the_persistent_fault_over_its_standard_error(twelve):
    """A record in the section's form (no misfit) with +300 microstrain on g5: in every sample
    the residual is b a_5, so the record's w of g5 is b sqrt(sum info) exactly (the offset's
    estimate over its standard error) and no other grating's |w| is larger (Cauchy-Schwarz in
    the residual test's metric): the record names the faulty grating. Likewise a gain."""
    _, _, cache = twelve
    pb = cache.basis
    eps, v = _record(pb.blocks[0].A, 40, 3)
    P = np.asarray(cache.get(np.zeros(12, bool)).P)
    clean = eps @ P.T @ pb.blocks[0].A.T  # the record's fitted field: no residual
    bad = clean.copy()
    bad[:, 4] += 300e-6
    chk = residual_check(pb, bad, v)
    W = record_w(chk)
    assert int(np.argmax(np.abs(W))) == 4
    np.testing.assert_allclose(W[4], 300e-6 * np.sqrt(np.sum(chk.info[:, 4])), rtol=1e-8)
    assert np.all(np.abs(np.delete(W, 4)) < W[4])
    # g3 reading 60 %: with the readings as the fault's scale, W of g3 is the gain error over
    # its standard error, (g - 1) sqrt(sum eps^2 info), and the largest of every grating's
    gained = clean.copy()
    gained[:, 2] *= 0.6
    chk = residual_check(pb, gained, v)
    Wg = record_w(chk, gained)
    assert int(np.argmax(np.abs(Wg))) == 2
    np.testing.assert_allclose(Wg[2], -0.4 * np.sqrt(np.sum(clean[:, 2] ** 2 * chk.info[:, 2])),
                               rtol=1e-8)


def test_calibration_takes_out_the_grating_the_record_names(spar):
    """A 300 microstrain offset on s1g5 of three misplaced installations (the seeds where the
    largest z-score is a sound neighbour's: its prediction carries s1g5's offset, and taking it
    out first left a sound grating suspect too): the calibration takes out next the grating
    whose persistent offset explains the record best (next_excluded, the record's w-test), so
    s1g5 alone is suspect."""
    _, model, cache, eps = spar
    widths = reading_widths(model)
    for seed, sign in ((32, -1.0), (37, 1.0), (49, -1.0)):
        rec = _installed(cache, widths, eps, seed)
        rec[:, 4] += sign * 300e-6
        cal = record_calibration(cache, rec, widths)
        assert np.flatnonzero(cal.status != 0).tolist() == [4], seed
        assert abs(cal.offset[4] - sign * 300e-6) < 3 * cal.offset_se[4]


def test_exclude_suspects_leaves_the_records_suspects_out_of_every_sample(spar):
    """exclude_suspects(calibration=): the record's suspect (s1g8, +300 microstrain) is left
    out of every sample of the same installation before the per-sample check, and each sample
    is then the reconstruction of a model without it."""
    _, model, cache, eps = spar
    widths = reading_widths(model)
    rec = _installed(cache, widths, eps, 5)
    rec[:, 7] += 300e-6
    cal = record_calibration(cache, rec, widths)
    out, excluded, first = exclude_suspects(cache, rec[:11], widths, calibration=cal)
    assert np.all(excluded[:, 7]) and np.all(np.isnan(out[:, 7]))
    assert not np.any(first[0] & (first[1] == 7))  # the check never sees s1g8
    without = np.zeros(24, bool)
    without[7] = True
    rows = ~excluded[:, np.arange(24) != 7].any(axis=1)  # no per-sample exclusion besides
    assert rows.sum() >= 9
    u, _, _ = reconstruct_missing(cache, out[rows])
    np.testing.assert_allclose(u, np.where(without, 0.0, rec[:11][rows]) @ cache.get(without).G.T,
                               rtol=1e-12, atol=1e-12)
