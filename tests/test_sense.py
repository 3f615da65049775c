"""Monitoring from files: jifem sense (model file + strain CSV -> displacements CSV)."""

import jax

jax.config.update("jax_enable_x64", True)

import csv  # noqa: E402
import io  # noqa: E402
import os  # noqa: E402
import pathlib  # noqa: E402

import numpy as np  # noqa: E402
import pytest  # noqa: E402

from jifem.cli import main  # noqa: E402
from jifem.inverse import reconstruct  # noqa: E402
from jifem.inverse.io import load_model, model_operator, output_columns, sense  # noqa: E402
from jifem.sensors import strain_to_wavelength  # noqa: E402

EXAMPLE = pathlib.Path(__file__).parent.parent / "examples" / "cantilever"
MODEL = EXAMPLE / "model.toml"


@pytest.fixture(scope="module")
def model():
    return load_model(MODEL)


def write_csv(path, header, rows, comment=None):
    with open(path, "w", newline="") as fh:
        if comment:
            fh.write(comment + "\n")
        w = csv.writer(fh)
        w.writerow(header)
        w.writerows(rows)


def read_out(path):
    with open(path, newline="") as fh:
        r = list(csv.reader(fh))
    return r[0], np.asarray(r[1:], float)


def test_sense_matches_operator_in_chunks_with_progress(model, tmp_path):
    rng = np.random.default_rng(0)
    micro = rng.normal(scale=200.0, size=(7, len(model.names)))
    names = list(model.names)[::-1]  # column order is free
    write_csv(tmp_path / "s.csv", names, micro[:, ::-1])
    bar = io.StringIO()
    n = sense(MODEL, tmp_path / "s.csv", tmp_path / "out.csv", chunk=3, progress=True, stream=bar)
    assert n == 7 and "7/7 samples" in bar.getvalue()
    header, out = read_out(tmp_path / "out.csv")
    assert header == ["sample"] + output_columns(model)
    rec = reconstruct(model_operator(model), micro * 1e-6)
    want = np.concatenate([np.asarray(rec.nodes).reshape(7, -1),
                           np.asarray(rec.points).reshape(7, -1)], axis=1)
    np.testing.assert_allclose(out[:, 1:], want, rtol=1e-8, atol=1e-12)
    np.testing.assert_array_equal(out[:, 0], np.arange(7))


def test_wavelength_input_equals_microstrain(model, tmp_path):
    import tomllib
    d = tomllib.loads(MODEL.read_text())
    lam0 = 1530.0 + np.arange(len(model.names))
    for g, l0 in zip(d["gratings"], lam0):
        g["wavelength0"] = float(l0)
    from jifem.inverse.model_file import parse_model
    m = parse_model(d)
    eps = np.random.default_rng(1).normal(scale=1e-4, size=(2, len(m.names)))
    lam = np.asarray(strain_to_wavelength(eps, lam0))
    op = model_operator(m)
    want = np.asarray(reconstruct(op, eps).nodes).reshape(2, -1)
    # through the file path: the model file with wavelength0, a CSV in nm (header comment unit)
    import json
    (tmp_path / "m.json").write_text(json.dumps(d))
    write_csv(tmp_path / "nm.csv", list(m.names), lam, comment="# unit = nm")
    sense(tmp_path / "m.json", tmp_path / "nm.csv", tmp_path / "o.csv", progress=False)
    _, out = read_out(tmp_path / "o.csv")
    np.testing.assert_allclose(out[:, 1:want.shape[1] + 1], want, rtol=1e-7, atol=1e-9)


@pytest.mark.parametrize("edit,match", [
    (lambda h, r: (h[:-1], [x[:-1] for x in r]), r"missing column\(s\) \['g8'\]"),
    (lambda h, r: (h + ["extra"], [x + [0.0] for x in r]), r"unexpected column\(s\) \['extra'\]"),
    (lambda h, r: (h, r[:1] + [r[1][:2] + ["abc"] + r[1][3:]]), r"line 3, column 'g3': 'abc'"),
])
def test_bad_strain_files_name_the_fault_and_leave_no_output(model, tmp_path, edit, match):
    rows = [[1.0] * len(model.names), [2.0] * len(model.names)]
    header, rows = edit(list(model.names), rows)
    write_csv(tmp_path / "bad.csv", header, rows)
    out = tmp_path / "out.csv"
    with pytest.raises(ValueError, match=match):
        sense(MODEL, tmp_path / "bad.csv", out, progress=False)
    assert not out.exists() and os.listdir(tmp_path) == ["bad.csv"]


def test_unknown_unit_and_unsolvable_layout_via_cli(model, tmp_path, capsys):
    write_csv(tmp_path / "s.csv", list(model.names), [[1.0] * 8], comment="# unit = kN")
    assert main(["sense", str(MODEL), str(tmp_path / "s.csv"), "-o", str(tmp_path / "o.csv")]) == 2
    assert "unknown strain unit 'kN'" in capsys.readouterr().err
    flat = MODEL.read_text().replace("beta = 45.0", "beta = 0.0")  # every beta = 0: singular
    (tmp_path / "flat.toml").write_text(flat)
    write_csv(tmp_path / "s.csv", list(model.names), [[1.0] * 8])
    assert main(["sense", str(tmp_path / "flat.toml"), str(tmp_path / "s.csv"), "-o",
                 str(tmp_path / "o.csv")]) == 2
    assert "member 0 cannot be solved" in capsys.readouterr().err
    assert not (tmp_path / "o.csv").exists()


def test_cli_sense_on_the_example_reproduces_the_forward_tip(tmp_path):
    out = tmp_path / "d.csv"
    assert main(["sense", str(MODEL), str(EXAMPLE / "strains.csv"), "-o", str(out)]) == 0
    header, got = read_out(out)
    with open(EXAMPLE / "reference.csv", newline="") as fh:
        ref = list(csv.DictReader(fh))
    v = got[:, header.index("tip.v")]
    v_ref = np.asarray([float(r["tip.v"]) for r in ref])
    np.testing.assert_allclose(v, v_ref, rtol=1e-4)  # C4 under A, B, C: < 0.01 % (Tables 2-4)
