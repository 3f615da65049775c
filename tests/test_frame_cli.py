"""jifem place --model and jifem robustness --model on a small frame of the user's own: JSON
fields exactly as documented, layouts from place's JSON, clear errors."""

import json
import pathlib

import pytest
from conftest import json_reference_keys

from jifem.cli import main

ROOT = pathlib.Path(__file__).parent.parent
#: Two 330 mm members along X (clamped at x = 0), a tip force and a distributed load, 2 points;
#: the forward frame adds nothing but is cut into 4 elements per member.
MODEL = """
nodes = [[0.0, 0.0, 0.0], [330.0, 0.0, 0.0], [660.0, 0.0, 0.0]]
[material]
E = 75000.0
nu = 0.3
[sections.tube]
R = 13.0
t = 1.5
[[members]]
nodes = [0, 1]
section = "tube"
form = "end"
[[members]]
nodes = [1, 2]
section = "tube"
form = "end"
[supports]
0 = "clamped"
[forward]
elements = 4
""" + "".join(f"""
[[gratings]]
name = "g{m}{i}"
member = {m}
x = {x}
theta = {th}
beta = {be}
""" for m in (0, 1) for i, (x, th, be) in enumerate(
    [(66.0, -120, 0), (66.0, 0, 0), (66.0, 120, 0), (264.0, 0, 0), (264.0, 45, 45),
     (264.0, 120, 0)])) + """
[[points]]
member = 0
x = 330.0
[[points]]
member = 1
x = 330.0
"""
LOADS = """
[[loads]]
name = "tip"
nodal = [[2, 0.0, -100.0, 80.0]]
[[loads]]
name = "spread"
distributed = [[0, 0.0, 0.1, 0.0], [1, 0.0, 0.1, 0.0]]
"""
SMALL = ["--swarms", "1", "--particles", "2", "--iterations", "1", "--refine-steps", "0",
         "--refine-particles", "1", "--candidates", "2", "--draws", "16", "--report-draws", "16"]


@pytest.fixture(scope="module")
def model(tmp_path_factory):
    p = tmp_path_factory.mktemp("frame") / "m.toml"
    p.write_text(MODEL + LOADS)
    return p


def test_place_then_robustness_on_the_printed_layout(model, tmp_path, capsys):
    assert main(["place", "--model", str(model), "--gratings", "12", "--criterion", "robust",
                 "--baseline", "C3", "--json", *SMALL]) == 0
    out = json.loads(capsys.readouterr().out)
    assert set(out) == json_reference_keys("jifem place --model ... --json") - {"sensors"}
    rows = out["layout"]
    assert len(rows) == 12 and [r[0] for r in rows] == [0] * 6 + [1] * 6
    assert all(0.05 - 1e-9 <= r[1] <= 0.95 + 1e-9 and len(r) == 4 for r in rows)  # the default
    assert out["criteria"]["counts"] == [6, 6] and out["best"] <= 1.0 + 1e-12  # C3 is a start
    f = tmp_path / "layout.json"
    f.write_text(json.dumps(out))
    # as many draws as place's report: the same programs, compiled once
    assert main(["robustness", "--model", str(model), "--layout", str(f), "--draws", "16",
                 "--seed", "3", "--json"]) == 0
    rob = json.loads(capsys.readouterr().out)
    assert set(rob) == json_reference_keys("jifem robustness --model ... --json")
    assert set(rob["rmsd"]) == {"u", "v", "w"}
    assert set(rob["rmsd"]["v"]) == {"p95", "mean", "worst"}
    assert [p["load"] for p in rob["per_load"]] == ["tip", "spread"]
    for d in "uvw":
        s = rob["rmsd"][d]
        assert 0 < s["mean"] <= s["p95"] <= s["worst"]
        assert s["p95"] == max(p[d]["p95"] for p in rob["per_load"])


def test_place_with_free_angles_and_a_point_sensor_keeps_them_in_their_bounds(model, capsys):
    """--beta free, --against dof and --splits (13 gratings: 6/7 or 7/6, the better screened
    searched); the report's draws default (1000); --sensors displacement:1: one sensor searched
    with the gratings, printed with the [[sensors]] keys, inside its member (one search: each
    CLI search costs about a minute of compilation)."""
    small = SMALL[:SMALL.index("--report-draws")]
    assert main(["place", "--model", str(model), "--gratings", "13", "--criterion", "robust",
                 "--baseline", "C3", "--beta", "free", "--beta-bounds", "0,60", "--against",
                 "dof", "--splits", "1", "--sensors", "displacement:1", "--json", *small]) == 0
    out = json.loads(capsys.readouterr().out)
    (s,) = out["sensors"]
    assert set(s) == {"name", "kind", "member", "x", "direction", "sigma"}
    assert s["kind"] == "displacement" and s["member"] in (0, 1) and 0 <= s["x"] <= 330.0
    assert s["direction"] == [0.0, 1.0, 0.0] or s["direction"] == [0.0, 0.0, 1.0]
    c = out["criteria"]
    assert c["beta"] == "free" and c["against"] == "dof" and c["report_draws"] == 1000
    # two count splits (6/7, 7/6) times the sensor's two members; the best screened searched
    assert c["splits"] == 4 and c["splits_searched"] == 1 and c["counts"] in ([6, 7], [7, 6])
    assert len(out["layout"]) == 13
    assert all(-1e-9 <= r[3] <= 60 + 1e-9 for r in out["layout"])
    assert main(["place", "--model", str(model), "--gratings", "12", "--criterion", "robust",
                 "--beta", "free", "--beta-bounds", "60,10"]) == 2
    assert "--beta-bounds" in capsys.readouterr().err


def test_robustness_uses_the_forms_a_layout_was_searched_with(model, tmp_path):
    from jifem.io.model_file import load_model
    from jifem.studies.frame import frame_robustness
    rows = [[m, x, th, be] for m in (0, 1) for x, th, be in
            [(0.2, -120, 0), (0.2, 0, 0), (0.2, 120, 0), (0.5, 60, 45), (0.8, 0, 0),
             (0.8, 45, 45), (0.8, 120, 0), (0.5, -60, 0)]]
    f = tmp_path / "searched.json"
    f.write_text(json.dumps({"layout": rows, "criteria": {"forms": ["distributed", "end"]}}))
    assert frame_robustness(load_model(model), str(f), draws=8)["forms"] == ["distributed", "end"]
    f.write_text(json.dumps({"layout": rows}))  # no record: the model's forms
    assert frame_robustness(load_model(model), str(f), draws=8)["forms"] == ["end", "end"]


@pytest.mark.parametrize("rows, match", [([[2, 0.5, 0.0, 0.0]], "member 2, which does not exist"),
                                         ([[1, 1.5, 0.0, 0.0]], "outside its member 1")])
def test_layouts_off_the_frame_are_refused(model, tmp_path, capsys, rows, match):
    f = tmp_path / "bad.json"
    f.write_text(json.dumps({"layout": [[0, 0.5, 0.0, 45.0]] * 6 + rows}))
    assert main(["robustness", "--model", str(model), "--layout", str(f), "--json"]) == 2
    assert match in capsys.readouterr().err


def test_a_model_without_loads_is_refused(tmp_path, capsys):
    p = tmp_path / "m.toml"
    p.write_text(MODEL)
    assert main(["robustness", "--model", str(p), "--layout", "C3"]) == 2
    assert "has no [[loads]]" in capsys.readouterr().err
    assert main(["place", "--model", str(p), "--gratings", "12", "--criterion", "robust"]) == 2
    assert "has no [[loads]]" in capsys.readouterr().err
