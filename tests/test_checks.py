"""The plausibility checks of docs/checks.md: each slip is caught, the legitimate form passes
(with the documented override where there is one)."""

import json
import pathlib
import socket
import tomllib
import warnings

import numpy as np
import pytest

from jifem import distributed, paper
from jifem.cli import main
from jifem.cli import _checks
from jifem.inverse import build_operator, reconstruct
from jifem.io import checks
from jifem.io.layout_file import LayoutWarning, read_layout_file, resolve_layout
from jifem.io.model_file import load_model, parse_model
from jifem.io.strain_csv import StrainRangeWarning, sense
from jifem.paper.structures import cantilever_inverse_frame

ROOT = pathlib.Path(__file__).parent.parent
MODEL = ROOT / "examples" / "cantilever" / "model.toml"
STRAINS = ROOT / "examples" / "cantilever" / "strains.csv"
STEEL = ROOT / "examples" / "steel-tube" / "model.toml"
C4 = np.asarray(paper.LAYOUTS["C4"], float)


def example(**edits):
    d = tomllib.loads(MODEL.read_text())
    d.update(edits)
    return d


def with_angles(d, theta, beta):
    for g, t, b in zip(d["gratings"], theta, beta):
        g["theta"], g["beta"] = t, b
    return d


def radians(d):
    return with_angles(d, [float(np.deg2rad(g["theta"])) for g in d["gratings"]],
                       [float(np.deg2rad(g["beta"])) for g in d["gratings"]])


def metres(d):
    d["nodes"] = [[v / 1000 for v in n] for n in d["nodes"]]
    for t in ("gratings", "points"):
        for g in d[t]:
            g["x"] /= 1000
    return d


# ------------------------------------------------------------------------------ model file

def test_the_example_passes_every_check():
    assert parse_model(example()).checks_off == frozenset()


def test_lengths_in_metres_are_caught_a_stubby_beam_passes_with_the_override():
    with pytest.raises(ValueError, match=r"entry 0 .*only 0.0254 diameters.*metres"):
        parse_model(metres(example()))
    stubby = example(nodes=[[0.0, 0.0, 0.0], [40.0, 0.0, 0.0]])  # L = 1.5 D, meant
    for g in stubby["gratings"]:
        g["x"] *= 40.0 / 660.0
    stubby["points"] = [{"name": "tip", "member": 0, "x": 40.0}]
    with pytest.raises(ValueError, match="short-member"):
        parse_model(stubby)
    m = parse_model({**stubby, "checks": {"off": ["short-member"]}})
    assert m.checks_off == {"short-member"}
    assert parse_model(example(nodes=[[0.0, 0.0, 0.0], [60.0, 0.0, 0.0]],
                               points=[], gratings=[{**g, "x": g["x"] / 11} for g in
                                                    example()["gratings"]]))  # 2.3 D: a beam


@pytest.mark.parametrize("key, value", [("beta", 450.0), ("beta", -91.0), ("theta", 400.0)])
def test_angles_outside_their_documented_range_are_refused(key, value):
    d = example()
    d["gratings"][6][key] = value
    with pytest.raises(ValueError, match=rf"entry 6 \(name = 'g7'\) {key} = {value:g} deg lies "
                                         "outside"):
        parse_model(d)


def test_radians_in_degree_fields_are_caught_small_degrees_pass_with_the_override():
    with pytest.raises(ValueError, match=r"look like radians.*radian-angles"):
        parse_model(radians(example()))
    assert checks.likely_radians([-2.094, 0.0, 2.094, 0.785])  # written to 3 decimals
    # The same small values meant as degrees (a layout within a few degrees of the crown).
    small = radians(example())
    m = parse_model({**small, "checks": {"off": ["radian-angles"]}})
    np.testing.assert_allclose(np.asarray(m.sites.theta)[0], np.deg2rad(np.deg2rad(-120.0)),
                               rtol=1e-12)
    assert not checks.likely_radians([-120.0, 0.0, 120.0, 45.0])
    assert not checks.likely_radians([0.0, 0.0])  # all zero: no evidence
    assert not checks.likely_radians([1.0, 2.5, 0.0])


def test_unknown_check_names_are_refused_with_the_nearest():
    with pytest.raises(ValueError, match=r"no check 'radians-angles'; did you mean "
                                         "'radian-angles'"):
        parse_model(example(checks={"off": ["radians-angles"]}))


def test_invalid_json_and_toml_are_named_with_line_and_column(tmp_path):
    (tmp_path / "m.json").write_text(MODEL.read_text())
    with pytest.raises(ValueError, match=r"m.json: not valid JSON: .* at line \d+, column \d+; "
                                         "it looks like TOML"):
        load_model(tmp_path / "m.json")
    (tmp_path / "e.json").write_text("")
    with pytest.raises(ValueError, match="e.json: the file is empty"):
        load_model(tmp_path / "e.json")
    (tmp_path / "m.toml").write_text(MODEL.read_text().replace("E = 75000.0", "E = = 1"))
    with pytest.raises(ValueError, match=r"m.toml: not valid TOML: .*at line 7, column 5"):
        load_model(tmp_path / "m.toml")


# ------------------------------------------------------------------------------ strain file

def test_a_wavelength_file_read_as_microstrain_is_flagged(tmp_path):
    rows = np.loadtxt(STRAINS, delimiter=",", skiprows=1)
    lam = 1550.0 * (1 + 0.78 * rows * 1e-6)
    (tmp_path / "nm.csv").write_text(STRAINS.read_text().splitlines()[0] + "\n" + "\n".join(
        ",".join(f"{v:.6f}" for v in r) for r in lam) + "\n")
    out = tmp_path / "out.csv"
    with pytest.warns(StrainRangeWarning, match="look like Bragg wavelengths"):
        sense(MODEL, tmp_path / "nm.csv", out, progress=False)
    with pytest.raises(ValueError, match="wavelengths.*refused by --strict"):
        sense(MODEL, tmp_path / "nm.csv", out, progress=False, strict=True)
    off = tmp_path / "off.toml"
    off.write_text(MODEL.read_text() + '\n[checks]\noff = ["wavelength-strains"]\n')
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        sense(off, tmp_path / "nm.csv", out, progress=False)  # meant: no warning
        sense(MODEL, STRAINS, out, progress=False)  # real strains: no warning


def test_a_deflection_beyond_the_small_deflection_range_is_flagged_per_sample(tmp_path):
    msg, n = checks.large_deflection([[1.0, 0.0], [0.0, 200.0], [0.0, 0.5]], 660.0, [1, 1])
    assert n == 1 and msg.startswith("sample 1, column 1 = 200 mm, beyond 0.2 of the span")
    msg, n = checks.large_deflection([[0.0, 0.5]], 660.0, [1, 4])
    assert n == 1 and "0.5 rad, beyond 0.3 rad" in msg
    assert checks.large_deflection([[14.7, 0.03]], 660.0, [1, 4]) == ("", 0)
    # Strains five times the example's: tip w about 220 mm on the 660 mm tube.
    rows = np.loadtxt(STRAINS, delimiter=",", skiprows=1) * 5
    big = tmp_path / "big.csv"
    big.write_text(STRAINS.read_text().splitlines()[0] + "\n" + "\n".join(
        ",".join(f"{v:.6f}" for v in r) for r in rows) + "\n")
    out = tmp_path / "out.csv"
    with pytest.warns(StrainRangeWarning, match=r"strain file line 10: node1.w = 221.457 mm, "
                                                r"beyond 0.2 of the span \(660 mm\)"):
        sense(MODEL, big, out, progress=False)
    with pytest.raises(ValueError, match="small-deflection range.*refused by --strict"):
        sense(MODEL, big, out, progress=False, strict=True)
    off = tmp_path / "off.toml"
    off.write_text(MODEL.read_text() + '\n[checks]\noff = ["large-deflection"]\n')
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        sense(off, big, out, progress=False, strict=True)


# ------------------------------------------------------------------------------ layout files

def write(tmp_path, name, text):
    p = tmp_path / name
    p.write_text(text)
    return str(p)


def test_tube_layout_files_are_validated_row_by_row(tmp_path):
    mm = C4.copy()
    mm[:, 0] *= paper.LENGTH
    with pytest.raises(ValueError, match=r"row 0 puts a grating outside its member \(x_over_L = "
                                         "132.*looks like mm"):
        read_layout_file(write(tmp_path, "mm.json", json.dumps(mm.tolist())))
    nan = C4.tolist()
    nan[3][0] = float("nan")
    with pytest.raises(ValueError, match="row 3 .*x_over_L is not a finite number"):
        read_layout_file(write(tmp_path, "nan.json", json.dumps(nan)))
    with pytest.raises(ValueError, match=r"not valid JSON: .* at line 1, column \d+"):
        read_layout_file(write(tmp_path, "comma.json", json.dumps(C4.tolist())[:-1] + ",]"))
    with pytest.raises(ValueError, match="the layout file is empty"):
        read_layout_file(write(tmp_path, "empty.json", ""))
    objects = {"layout": [{"x_over_L": r[0], "theta_deg": r[1], "beta_deg": r[2]} for r in C4]}
    with pytest.raises(ValueError, match="row 0 must be a list of 3 numbers"):
        read_layout_file(write(tmp_path, "obj.json", json.dumps(objects)))
    with pytest.raises(ValueError, match=r"row 6 beta_deg = 450 deg lies outside"):
        read_layout_file(write(tmp_path, "b.json", json.dumps(
            (C4 * [1, 1, 10]).tolist())))


def test_a_near_singular_or_radian_layout_is_reported_a_good_one_is_not(tmp_path):
    rad = C4.copy()
    rad[:, 1:] = np.deg2rad(rad[:, 1:])
    with pytest.warns(LayoutWarning) as got:
        resolve_layout(write(tmp_path, "rad.json", json.dumps(rad.tolist())))
    text = " ".join(str(w.message) for w in got)
    assert "look like radians" in text and "near-singular (scaled condition number 1.47e+04" \
        in text
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        resolve_layout(write(tmp_path, "c4.json", json.dumps(C4.tolist())))


def test_unknown_layout_names_list_the_valid_ones():
    with pytest.raises(ValueError, match=r"'C9': neither a Table 1 name \(C1, C2, C3, C4\)"):
        resolve_layout("C9")


# ------------------------------------------------------------------------------ requests

def run(capsys, argv):
    rc = main(argv)
    return rc, capsys.readouterr().err.strip().splitlines()


@pytest.mark.parametrize("argv, message", [
    (["place", "--threshold", "nan"], "--threshold must be a finite number, got nan"),
    (["place", "--criterion", "cond", "--min-spacing", "10000"],
     "--min-spacing 10000 mm: no layout can meet it"),
    (["place", "--sensors", "100000"], "--sensors 100000: the search holds at most 128"),
    (["place", "--model", str(STEEL), "--criterion", "robust", "--gratings", "100000"],
     "--gratings 100000: the search holds at most 128 gratings on 1 member"),
    (["place", "--model", str(STEEL), "--gratings", "6", "--form", "distributed"],
     "--form means nothing with --model"),
    (["place", "--model", str(STEEL), "--gratings", "6", "--sensors", "8"],
     "--sensors 8 means nothing with --model as a number of gratings"),
    (["place", "--sensors", "displacement:1"], "--sensors kind:count (point sensors) needs "
     "--model"),
    (["place", "--gratings", "6"], "--gratings means nothing without --model"),
    (["place", "--x-bounds", "0.2,0.8"], "--x-bounds means nothing without --model"),
    (["place", "--criterion", "robust", "--threshold", "1"], "--threshold means nothing with "
     "--criterion robust"),
    (["place", "--criterion", "robust", "--baseline", "C9"], "neither a Table 1 name (C1, C2"),
    (["robustness", "--model", str(STEEL), "--form", "end"], "--form means nothing with --model"),
    (["robustness", "--forms", "end"], "--forms means nothing without --model"),
])
def test_impossible_or_meaningless_requests_are_refused_at_once(capsys, argv, message):
    rc, err = run(capsys, argv)
    assert rc == 2 and len(err) == 1 and message in err[0], err


def test_a_spacing_a_layout_can_meet_passes():
    _checks.check_spacing(50.0, 8, [396.0], [13.0])
    _checks.check_spacing(1e4, 1, [396.0], [13.0])  # one grating: no pair to space
    _checks.check_gratings(24, 3)


# ------------------------------------------------------------------------------ paths

def test_path_errors_are_one_line_naming_the_users_path(capsys, tmp_path, monkeypatch):
    (tmp_path / "folder.csv").mkdir()
    rc, err = run(capsys, ["sense", str(MODEL), str(tmp_path / "folder.csv"), "-o",
                           str(tmp_path / "o.csv")])
    assert rc == 2 and err == [f"jifem sense: error: '{tmp_path / 'folder.csv'}': is a folder, "
                               "not a file"]
    (tmp_path / "existing.txt").write_text("keep\n")
    rc, err = run(capsys, ["paper", "--quick", "--out", str(tmp_path / "existing.txt")])
    assert rc == 2 and len(err) == 1 and "is a file, not a folder" in err[0]

    def refuse(a, b):
        raise PermissionError(13, "Permission denied", a, None, b)

    monkeypatch.setattr("os.replace", refuse)
    out = tmp_path / "o.csv"
    rc, err = run(capsys, ["sense", str(MODEL), str(STRAINS), "-o", str(out)])
    assert rc == 2 and err == [f"jifem sense: error: cannot write the output '{out}': "
                               "Permission denied"]
    assert list(tmp_path.iterdir()) != [] and not out.exists()
    assert not [p for p in tmp_path.iterdir() if p.name.endswith(".tmp")]


# ------------------------------------------------------------------------------ processes

def test_a_coordinator_port_in_use_is_named():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        s.listen()
        port = s.getsockname()[1]
        with pytest.raises(distributed.DistributedError, match=f"port {port} is in use"):
            distributed.check_port(f"127.0.0.1:{port}")
    distributed.check_port(f"127.0.0.1:{port}")  # free again


def test_a_process_waiting_on_its_peers_says_so(capfd, monkeypatch):
    import time
    monkeypatch.setattr(distributed, "WAIT_EVERY", 0.05)
    with distributed.deadline("joining the others", 30.0, who="process 1 of 2"):
        time.sleep(0.3)
    lines = capfd.readouterr().err.splitlines()
    assert len(lines) >= 2 and lines[0].startswith("jifem: process 1 of 2: still waiting")


# ------------------------------------------------------------------------------ Python API

def test_reconstruct_names_the_gratings_and_the_strains_it_got():
    op = build_operator(cantilever_inverse_frame(), paper.layout_sites("C3"), ("end",))
    with pytest.raises(ValueError, match="the operator has 6 gratings, got 5 strains"):
        reconstruct(op, np.zeros(6)[:5])
    with pytest.raises(ValueError, match=r"6 gratings, got 5 strains \(shape \(3, 5\)\)"):
        reconstruct(op, np.zeros((3, 5)))
    assert reconstruct(op, np.zeros((3, 6))).nodes.shape[0] == 3


TINY = ["--criterion", "cond", "--swarms", "1", "--particles", "4", "--iterations", "2",
        "--refine-steps", "0", "--polish-steps", "0", "--report-draws", "0"]


def test_a_threshold_not_reached_and_a_spacing_not_kept_are_said(capsys):
    rc, err = run(capsys, ["place", *TINY, "--threshold", "1e-9"])  # cond: minimised, >= 1
    assert rc == 0 and err[-1].startswith("jifem place: warning: --threshold 1e-09 was not "
                                          "reached: the best cond is ")
    # Within the bound (398 mm on the tube) but beyond what 4 particles find for 6 gratings.
    rc, err = run(capsys, ["place", *TINY, "--min-spacing", "390"])
    assert rc == 2 and err[-1].startswith("jifem place: error: no layout the search found "
                                          "keeps --min-spacing 390 mm between 6 gratings")
