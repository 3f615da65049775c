"""Monitoring from files: jifem sense (model file + strain CSV -> displacements CSV)."""

import jax

jax.config.update("jax_enable_x64", True)

import csv  # noqa: E402
import io  # noqa: E402
import os  # noqa: E402
import pathlib  # noqa: E402
import stat  # noqa: E402
import warnings  # noqa: E402

import numpy as np  # noqa: E402
import pytest  # noqa: E402

from jifem.cli import main  # noqa: E402
from jifem.inverse import reconstruct  # noqa: E402
from jifem.io.strain_csv import load_model, model_operator, output_columns, sense  # noqa: E402
from jifem.sensors import strain_to_wavelength  # noqa: E402
from conftest import write_csv  # noqa: E402

EXAMPLE = pathlib.Path(__file__).parent.parent / "examples" / "cantilever"
MODEL = EXAMPLE / "model.toml"


@pytest.fixture(scope="module")
def model():
    return load_model(MODEL)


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
    from jifem.io.model_file import parse_model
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


def plain_output(tmp_path, model):
    """Displacements of the example's strains through the plain (comma, no index) file."""
    out = tmp_path / "plain_out.csv"
    sense(MODEL, EXAMPLE / "strains.csv", out, progress=False)
    return read_out(out)


def example_rows():
    with open(EXAMPLE / "strains.csv", newline="") as fh:
        rows = list(csv.reader(fh))
    return rows[0], rows[1:]


def write_rows(path, rows, delimiter=",", encoding="utf-8"):
    with open(path, "w", newline="", encoding=encoding) as fh:
        csv.writer(fh, delimiter=delimiter).writerows(rows)


FORMS = {  # name -> (rows from (header, data), write kwargs, extra CLI args, carried header)
    "byte-order mark": (lambda h, r: [h] + r, {"encoding": "utf-8-sig"}, [], []),
    "semicolons": (lambda h, r: [h] + r, {"delimiter": ";"}, [], []),
    "tabs": (lambda h, r: [h] + r, {"delimiter": "\t"}, [], []),
    "semicolons named": (lambda h, r: [h] + r, {"delimiter": ";"}, ["--delimiter", ";"], []),
    "time column": (lambda h, r: [["time"] + h] + [[f"{0.01 * i:.2f}"] + x
                                                   for i, x in enumerate(r)], {}, [], ["time"]),
    "load column, excel": (lambda h, r: [["Load case"] + h] + [[f"case {i}"] + x
                                                             for i, x in enumerate(r)],
                           {"encoding": "utf-8-sig", "delimiter": ";"}, [], ["Load case"]),
    "named index column": (lambda h, r: [h[:3] + ["stamp"] + h[3:]]
                           + [x[:3] + [f"2024-05-01T12:00:{i:02d}"] + x[3:]
                              for i, x in enumerate(r)],
                           {"delimiter": "\t"}, ["--index-column", "stamp"], ["stamp"]),
}


@pytest.mark.parametrize("form", list(FORMS))
def test_real_world_strain_files_give_the_plain_files_displacements(model, tmp_path, form):
    make, kw, args, carried = FORMS[form]
    h, r = example_rows()
    rows = make(h, r)
    write_rows(tmp_path / "s.csv", rows, **kw)
    out = tmp_path / "o.csv"
    assert main(["sense", str(MODEL), str(tmp_path / "s.csv"), "-o", str(out)] + args) == 0
    with open(out, newline="") as fh:
        got = list(csv.reader(fh))
    assert got[0] == ["sample"] + carried + output_columns(model)
    col = [rows[0].index(c) for c in carried]
    assert [g[1:1 + len(carried)] for g in got[1:]] == [[x[c] for c in col] for x in rows[1:]]
    assert [g[0] for g in got[1:]] == [str(i) for i in range(len(r))]
    _, want = plain_output(tmp_path, model)
    np.testing.assert_array_equal(np.asarray([g[1 + len(carried):] for g in got[1:]], float),
                                  want[:, 1:])


def test_a_sample_column_of_the_input_becomes_the_outputs(model, tmp_path):
    h, r = example_rows()
    write_rows(tmp_path / "s.csv", [["sample"] + h] + [[str(100 + i)] + x for i, x in enumerate(r)])
    sense(MODEL, tmp_path / "s.csv", tmp_path / "o.csv", progress=False)
    header, got = read_out(tmp_path / "o.csv")
    assert header == ["sample"] + output_columns(model)
    np.testing.assert_array_equal(got[:, 0], 100 + np.arange(len(r)))
    np.testing.assert_array_equal(got[:, 1:], plain_output(tmp_path, model)[1][:, 1:])


def test_index_columns_named_in_the_model(model, tmp_path):
    text = MODEL.read_text().replace('unit = "microstrain"',
                                     'unit = "microstrain"\nindex_columns = ["run", "T_degC"]')
    (tmp_path / "m.toml").write_text(text)
    h, r = example_rows()
    write_rows(tmp_path / "s.csv", [["run"] + h + ["T_degC"]] + [["r1"] + x + ["21.5"] for x in r])
    sense(tmp_path / "m.toml", tmp_path / "s.csv", tmp_path / "o.csv", progress=False)
    with open(tmp_path / "o.csv", newline="") as fh:
        got = list(csv.reader(fh))
    assert got[0][:3] == ["sample", "run", "T_degC"] and got[1][1:3] == ["r1", "21.5"]


def snapshot(paths):
    return {p: (p.read_bytes(), p.stat().st_mtime_ns) for p in paths}


def refused(tmp_path, capsys, argv, match, inputs):
    """Run the CLI expecting exit 2 with ``match`` in the message; nothing written or changed."""
    listing = sorted(p.name for p in tmp_path.iterdir())
    before = snapshot(inputs)
    assert main(["sense"] + [str(a) for a in argv]) == 2
    err = capsys.readouterr().err
    assert match in err, err
    assert "Traceback" not in err and ".tmp" not in err
    assert sorted(p.name for p in tmp_path.iterdir()) == listing  # no output, no temporary
    assert snapshot(inputs) == before
    return err


def copy_example(tmp_path):
    (tmp_path / "m.toml").write_bytes(MODEL.read_bytes())
    (tmp_path / "s.csv").write_bytes((EXAMPLE / "strains.csv").read_bytes())
    return tmp_path / "m.toml", tmp_path / "s.csv"


def test_the_output_may_not_be_an_input_even_through_a_link(tmp_path, capsys, monkeypatch):
    m, s = copy_example(tmp_path)
    refused(tmp_path, capsys, [m, s, "-o", s], "is the strain file", [m, s])
    refused(tmp_path, capsys, [m, s, "-o", m], "is the model file", [m, s])
    (tmp_path / "link.csv").symlink_to(s)
    os.link(s, tmp_path / "hard.csv")
    for other in ("link.csv", "hard.csv"):
        refused(tmp_path, capsys, [m, s, "-o", tmp_path / other], "is the strain file", [m, s])
    monkeypatch.chdir(tmp_path)
    refused(tmp_path, capsys, ["m.toml", "./s.csv", "-o", "s.csv"], "is the strain file", [m, s])


def test_a_missing_output_folder_is_named(tmp_path, capsys):
    m, s = copy_example(tmp_path)
    err = refused(tmp_path, capsys, [m, s, "-o", tmp_path / "nowhere" / "o.csv"],
                  f"the output folder '{tmp_path / 'nowhere'}' does not exist", [m, s])
    assert "jifem-sense" not in err
    refused(tmp_path, capsys, [m, s, "-o", tmp_path], "is a folder", [m, s])


@pytest.mark.parametrize("case", ["strict", "absent index", "delimiter", "wrong delimiter",
                                  "decimal comma"])
def test_refused_strain_files_name_row_and_column(tmp_path, capsys, case):
    m, s = copy_example(tmp_path)
    h, r = example_rows()
    big = [x[:] for x in r]
    big[3][4] = "1e9"
    args, match = {
        "strict": (["--strict"], "strain file line 5, column 'g5': 1e+09 microstrain is beyond the "
                                 "plausible range (|strain| <= 20000 microstrain)"),
        "absent index": (["--index-column", "time"], "index column(s) ['time'] are not in the "
                                                     "header"),
        "delimiter": (["--delimiter", "|"], "unknown delimiter '|'"),
        "wrong delimiter": (["--delimiter", ","], "is the delimiter right (--delimiter)?"),
        "decimal comma": ([], "'50,73814' is not a finite number (a decimal comma? write decimal "
                              "points)"),
    }[case]
    if case == "strict":
        write_rows(s, [h] + big)
    elif case in ("wrong delimiter", "decimal comma"):
        rows = [h] + ([[c.replace(".", ",") for c in x] for x in r] if case == "decimal comma"
                      else r)
        write_rows(s, rows, delimiter=";")
    refused(tmp_path, capsys, [m, s, "-o", tmp_path / "o.csv"] + args, match, [m, s])


def test_implausible_strains_are_warned_about_with_row_and_column(model, tmp_path, capsys):
    m, s = copy_example(tmp_path)
    h, r = example_rows()
    big = [x[:] for x in r]
    big[1][2], big[6][0] = "1e9", "-3e4"
    write_rows(s, [h] + big)
    assert main(["sense", str(m), str(s), "-o", str(tmp_path / "o.csv")]) == 0
    err = capsys.readouterr().err
    assert ("jifem sense: warning: strain file line 3, column 'g3': 1e+09 microstrain is beyond "
            "the plausible range (|strain| <= 20000 microstrain); is the unit right? (1 more "
            "cell(s) beyond it)") in err
    write_rows(s, [h] + [[f"{float(c) * 1e-6:.6g}" for c in x] for x in r])  # strain, not micro
    assert main(["sense", str(m), str(s), "-o", str(tmp_path / "o.csv")]) == 0
    largest = max(abs(float(c)) for x in r for c in x) * 1e-6
    assert f"the largest |strain| is {largest:.3g} microstrain (read as 'microstrain')" in \
        capsys.readouterr().err
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        sense(MODEL, EXAMPLE / "strains.csv", tmp_path / "o.csv", progress=False)  # none here


def test_output_has_the_users_permissions(tmp_path):
    old = os.umask(0o022)
    try:
        sense(MODEL, EXAMPLE / "strains.csv", tmp_path / "a.csv", progress=False)
        os.umask(0o077)
        sense(MODEL, EXAMPLE / "strains.csv", tmp_path / "b.csv", progress=False)
    finally:
        os.umask(old)
    assert stat.S_IMODE((tmp_path / "a.csv").stat().st_mode) == 0o644
    assert stat.S_IMODE((tmp_path / "b.csv").stat().st_mode) == 0o600


def test_the_progress_line_is_ended_before_an_error(model, tmp_path):
    h, r = example_rows()
    rows = [h] + r + r
    rows[15] = ["abc"] + rows[15][1:]
    write_rows(tmp_path / "s.csv", rows)
    bar = io.StringIO()
    with pytest.raises(ValueError, match="line 16, column 'g1'"):
        sense(MODEL, tmp_path / "s.csv", tmp_path / "o.csv", chunk=2, progress=True, stream=bar)
    assert "8/18 samples" in bar.getvalue() and bar.getvalue().endswith("\n")
    assert os.listdir(tmp_path) == ["s.csv"]
