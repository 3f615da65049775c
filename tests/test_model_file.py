"""The model file of jifem sense: schema page and reader agree, strict checks, units."""

import json
import pathlib
import re
import tomllib
import warnings

import jax
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from jifem.cli import main
from jifem.config import Float32Warning, warn_if_x32
from jifem.inverse import build_operator, default_element
from jifem.io.model_file import load_model, model_operator, parse_model
from jifem.io.schema import SCHEMA, schema_rows

ROOT = pathlib.Path(__file__).parent.parent
MODEL = ROOT / "examples" / "cantilever" / "model.toml"
STRAINS = ROOT / "examples" / "cantilever" / "strains.csv"
PAGE = ROOT / "docs" / "model-file.md"


def example():
    return tomllib.loads(MODEL.read_text())


def doc_rows():
    """(table, key, type, unit, default) of the schema table of docs/model-file.md."""
    rows, inside = [], False
    for line in PAGE.read_text().splitlines():
        if line.startswith("| Table | Key |"):
            inside = True
            continue
        if inside and line.startswith("|---"):
            continue
        if inside and line.startswith("|"):
            cells = [c.strip() for c in line.strip("|").split("|")]
            rows.append(tuple(cells[:5]))
        elif inside:
            break
    return rows


def test_schema_page_lists_exactly_the_keys_the_reader_accepts():
    assert doc_rows() == schema_rows()  # same tables, keys, order, types, units, defaults


def assert_same_operator(a, b):
    """Equal up to round-off (G within 1e-12 of its largest entry, mm per unit strain)."""
    for x, y in ((a.G, b.G), (a.G_points, b.G_points)):
        np.testing.assert_allclose(x, y, rtol=0, atol=1e-12 * float(np.abs(y).max()))


def every_key_model():
    """The example with every key of SCHEMA written, at values that do not change the physics."""
    d = example()
    d["material"]["G"] = 75000.0 / 2.6
    d["sections"]["tube"]["solid"] = False
    d["sections"]["rod"] = {"R": 13.0, "solid": True, "k2": 0.887}
    d["members"][0].update(element="distributed", orientation=[0.0, 1.0, 0.0])
    d["supports"] = {"0": [True] * 6}
    for i, g in enumerate(d["gratings"]):
        g["wavelength0"] = 1530.0 + i
    d["strains"].update(reference="ref", reference0=1560.0, index_columns=["time"],
                        drop=[])
    d["forward"] = {"nodes": [[660.0, 0.0, 100.0]], "elements": 1, "supports": {"2": "free"}}
    d["forward_members"] = [{"nodes": [1, 2], "section": "tube", "elements": 1}]
    d["loads"] = [{"name": "tip", "nodal": [[1, 0.0, -100.0, 80.0]],
                   "distributed": [[0, 0.0, 0.0, 0.0]]}]
    d["checks"] = {"off": []}
    # a sensor so uncertain that it does not move the strains' columns of G
    d["sensors"] = [{"name": "laser", "kind": "displacement", "member": 0, "x": 660.0,
                     "direction": [0.0, 0.0, 1.0], "sigma": 1e9}]
    return d


def test_every_documented_key_is_accepted_and_neutral_values_change_nothing():
    d = every_key_model()
    written = {("(top level)", k) for k in d if k in SCHEMA["(top level)"]}
    tables = {"material": "[material]", "strains": "[strains]", "supports": "[supports]",
              "checks": "[checks]"}
    for k, t in tables.items():
        written |= {(t, "NODE" if t == "[supports]" else key) for key in d[k]}
    written |= {("[sections.NAME]", key) for s in d["sections"].values() for key in s}
    written |= {("[forward]", key) for key in d["forward"]}
    for k in ("members", "gratings", "points", "forward_members", "loads", "sensors"):
        written |= {(f"[[{k}]]", key) for e in d[k] for key in e}
    assert written == {(t, k) for t, keys in SCHEMA.items() for k in keys}
    m = parse_model(d)
    assert m.reference == "ref" and m.index_columns == ("time",) and m.wavelength0.shape == (8,)
    op = model_operator(m)
    assert op.G.shape[1] == 9  # the sensor's reading after the 8 gratings
    assert_same_operator(op._replace(G=op.G[:, :8], G_points=op.G_points[..., :8]),
                         model_operator(parse_model(example())))


def test_G_is_derived_from_E_and_nu_when_left_out():
    d = example()
    del d["material"]["G"]
    m = parse_model(d)
    assert float(m.frame.material.G[0]) == pytest.approx(75000.0 / 2.6, rel=1e-15)
    assert_same_operator(model_operator(m), model_operator(parse_model(example())))


def test_a_member_without_element_takes_the_inverse_plans_default():
    d = example()
    d["nodes"].append([1000.0, 0.0, 0.0])
    d["members"] = [dict(d["members"][0], element="distributed"),
                    {"nodes": [1, 2], "section": "tube", "form": "stations"}]
    for x in (100.0, 250.0):  # two stations of six gratings on member 1
        for th, be in zip([0, 120, 240, 0, 120, 240], [0, 0, 0, 45, 45, -45]):
            d["gratings"].append({"name": f"s{x:g}_{th}_{be}", "member": 1, "x": x,
                                  "theta": float(th), "beta": float(be)})
    m = parse_model(d)
    assert m.elements == ("distributed", None)
    assert default_element("stations", 2) == "end"
    want = build_operator(m.frame, m.sites, m.forms, elements=("distributed", "end"),
                          points=m.points)
    np.testing.assert_array_equal(model_operator(m).G, want.G)
    with pytest.raises(ValueError):  # the reader's old rule ("distributed") cannot be built
        build_operator(m.frame, m.sites, m.forms, elements=("distributed", "distributed"))


def sub(text, old, new, count=1):
    assert old in text, old
    return text.replace(old, new, count)


BASE = MODEL.read_text()
REFUSED = [
    ("slove", sub(BASE, 'solve = "global"', 'slove = "sequential"'),
     "unknown top-level key 'slove'; did you mean 'solve'?"),
    ("kk2", sub(BASE, "\nk2 = 0.531", "\nkk2 = 0.62"),
     "[sections.tube] has no key 'kk2'; did you mean 'k2'?"),
    ("thetaa", sub(BASE, "theta = -120.0", "thetaa = -120.0"),
     "[[gratings]] entry 0 (name = 'g1') has no key 'thetaa'; did you mean 'theta'?"),
    ("units", sub(BASE, 'unit = "microstrain"', 'units = "strain"'),
     "[strains] has no key 'units'; did you mean 'unit'?"),
    ("unit", sub(BASE, 'unit = "microstrain"', 'unit = "microstrian"'),
     "[strains] unit = 'microstrian' is not one of 'microstrain', 'strain', 'nm'; did you mean "
     "'microstrain'?"),
    ("suports", sub(BASE, "[supports]", "[suports]"),
     "unknown table [suports]; did you mean [supports]?"),
    ("no-supports", sub(BASE, '[supports]\n0 = "clamped"\n', ""),
     "the file has no [supports] table, so nothing holds the frame: it keeps rigid-body modes"),
    ("support-name", sub(BASE, '0 = "clamped"', '0 = "clampd"'),
     "[supports] 0 = 'clampd' is not one of 'clamped', 'pinned', 'free'; did you mean 'clamped'?"),
    ("support-node", sub(BASE, '0 = "clamped"', '2 = "clamped"'),
     "[supports] key '2' is not a node index (0 to 1)"),
    ("x9999", sub(BASE, "x = 132.0", "x = 9999.0"),
     "[[gratings]] entry 0 (name = 'g1'): x = 9999 mm lies outside member 0 (L = 660 mm)"),
    ("x-50", sub(BASE, "x = 132.0", "x = -50.0"),
     "[[gratings]] entry 0 (name = 'g1'): x = -50 mm lies outside member 0 (L = 660 mm)"),
    ("point-x", sub(BASE, "x = 660.0", "x = 700.0"),
     "[[points]] entry 1 (name = 'tip'): x = 700 mm lies outside member 0 (L = 660 mm)"),
    ("E-Pa", sub(BASE, "E = 75000.0", "E = 75.0e9"),
     "[material] E = 7.5e+10 MPa is not a plausible Young's modulus (moduli are in MPa = N/mm^2, "
     "100 to 2e+06 MPa); it looks like Pa: write E = 75000 (MPa)"),
    ("E-GPa", sub(BASE, "E = 75000.0", "E = 75.0"), "it looks like GPa: write E = 75000 (MPa)"),
    ("G", sub(BASE, "G = 28846.153846153847", "G = 50000.0"),
     "[material] G = 50000 MPa contradicts E = 75000 MPa and nu = 0.3, which give "
     "G = E / (2 (1 + nu)) = 28846.2 MPa"),
    ("nu", sub(BASE, "nu = 0.3", "nu = 30"), "[material] nu = 30 must lie in (-1, 0.5)"),
    ("solve", sub(BASE, 'solve = "global"', 'solve = "sequental"'), "did you mean 'sequential'?"),
    ("form", sub(BASE, 'form = "distributed"', 'form = "distributd"'),
     "[[members]] entry 0 form = 'distributd' is not one of 'end', 'distributed', 'stations'; "
     "did you mean 'distributed'?"),
    ("section", sub(BASE, 'section = "tube"', 'section = "tub"'),
     "[[members]] entry 0 section = 'tub' is not a [sections.<name>] table; did you mean 'tube'?"),
    ("member", sub(BASE, "member = 0", "member = 3"),
     "[[gratings]] entry 0 (name = 'g1'): member = 3 does not exist (the file has 1 [[members]]"),
    ("x-string", sub(BASE, "x = 132.0", 'x = "132"'),
     "[[gratings]] entry 0 (name = 'g1') x must be a number (mm), got '132'"),
    ("R-metres", sub(sub(BASE, "R = 13.0", "R = 0.013"), "t = 1.5", "t = 0.0015"),
     "R = 0.013 mm is implausibly small for a member of L = 660 mm"),
    ("t", sub(BASE, "t = 1.5", "t = 15.0"),
     "[sections.tube] t = 15 mm must lie in 0 < t < R = 13 mm (for a solid rod write "
     "solid = true)"),
    ("k2", sub(BASE, "\nk2 = 0.531", "\nk2 = 5.31"),
     "[sections.tube] k2 = 5.31 must lie in (0, 1]"),
    ("reference0", sub(BASE, 'unit = "microstrain"', 'unit = "nm"\nreference = "ref"'),
     "[strains] reference = 'ref' needs reference0"),
    ("late-top-key", BASE + 'solve = "global"\n',
     "[[points]] entry 1 (name = 'tip') has no key 'solve'"),
    ("dup-grating", sub(BASE, 'name = "g2"', 'name = "g1"'), "duplicate name(s) ['g1']"),
]


@pytest.mark.parametrize("case,text,match", REFUSED, ids=[c[0] for c in REFUSED])
def test_refused_model_files_name_table_and_key_and_touch_nothing(tmp_path, capsys, case, text,
                                                                  match):
    model = tmp_path / "model.toml"
    model.write_text(text)
    strains = tmp_path / "strains.csv"
    strains.write_bytes(STRAINS.read_bytes())
    before = {p: (p.read_bytes(), p.stat().st_mtime_ns) for p in (model, strains)}
    out = tmp_path / "out.csv"
    assert main(["sense", str(model), str(strains), "-o", str(out)]) == 2
    err = capsys.readouterr().err
    assert match in err, err
    assert f"model file {model}:" in err
    assert "frame.fixed" not in err and "Traceback" not in err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["model.toml", "strains.csv"]
    assert {p: (p.read_bytes(), p.stat().st_mtime_ns) for p in before} == before


def test_json_model_files_are_checked_the_same_way(tmp_path):
    d = example()
    d["material"]["Nu"] = d["material"].pop("nu")
    (tmp_path / "m.json").write_text(json.dumps(d))
    with pytest.raises(ValueError, match=re.escape("[material] has no key 'Nu'; did you mean "
                                                   "'nu'?")):
        load_model(tmp_path / "m.json")


def test_a_byte_order_mark_in_the_model_file_is_ignored(tmp_path):
    (tmp_path / "m.toml").write_text(BASE, encoding="utf-8-sig")
    assert load_model(tmp_path / "m.toml").names == load_model(MODEL).names


def test_float32_is_warned_about_naming_enable_x64():
    assert not warn_if_x32("here")  # the tests run in float64
    jax.config.update("jax_enable_x64", False)
    try:
        with pytest.warns(Float32Warning, match=r"jifem\.config\.enable_x64\(\)"):
            parse_model(example())
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", Float32Warning)
            m = parse_model(example())
        with pytest.warns(Float32Warning, match="jifem.inverse.build_operator"):
            build_operator(m.frame, m.sites, m.forms)
    finally:
        jax.config.update("jax_enable_x64", True)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        parse_model(example())  # silent in float64


def test_a_model_file_round_trips_with_its_forward_frame_and_loads(tmp_path):
    from jifem.io.model_forward import model_pieces
    from jifem.io.model_writer import write_model
    wing = ROOT / "examples" / "wing-frame" / "model.toml"
    spar = ROOT / "examples" / "wing-frame" / "model-spar.toml"  # one member cut at 2 joints
    for src in (wing, spar, MODEL):
        a = load_model(src)
        for name in ("m.toml", "m.json"):
            write_model(a, tmp_path / name)
            b = load_model(tmp_path / name)
            leaves = jax.tree_util.tree_leaves
            for x, y in zip(leaves((a.frame, a.sites, tuple(a.forward[:3]), a.forward.elements,
                                    [tuple(c[1:]) for c in a.loads])),
                            leaves((b.frame, b.sites, tuple(b.forward[:3]), b.forward.elements,
                                    [tuple(c[1:]) for c in b.loads]))):
                np.testing.assert_allclose(np.asarray(x), np.asarray(y), rtol=1e-14, atol=1e-14)
            for f in ("names", "forms", "elements", "solve", "points", "point_names", "unit",
                      "reference", "supports", "section_names"):
                assert getattr(a, f) == getattr(b, f), f
            assert a.forward.supports == b.forward.supports
            assert [c.name for c in a.loads] == [c.name for c in b.loads]
            assert model_pieces(a) == model_pieces(b)
    assert len(load_model(wing).loads) == 11 and load_model(wing).forward.members.shape == (7, 2)


@settings(max_examples=20, deadline=None)
@given(L=st.floats(100.0, 5000.0), R=st.floats(5.0, 60.0), wall=st.floats(0.05, 0.4),
       E=st.floats(1e4, 3e5), nu=st.floats(0.1, 0.45),
       form=st.sampled_from(["end", "distributed"]),
       rows=st.lists(st.tuples(st.floats(0.0, 1.0), st.floats(-180.0, 180.0),
                               st.floats(-90.0, 90.0)), min_size=8, max_size=12),
       force=st.tuples(st.floats(-1e3, 1e3), st.floats(-1e3, 1e3), st.floats(-1e3, 1e3)),
       suffix=st.sampled_from([".toml", ".json"]))
def test_any_tube_model_round_trips_through_the_writer(tmp_path_factory, L, R, wall, E, nu,
                                                       form, rows, force, suffix):
    """write_model then load_model gives the same model (hypothesis: any tube, form, gratings
    and load), to the last digit the writer keeps."""
    from jifem.io.model_writer import write_model
    d = example()
    d["nodes"] = [[0.0, 0.0, 0.0], [L, 0.0, 0.0]]
    d["material"] = {"E": E, "nu": nu, "G": E / (2 * (1 + nu))}
    d["sections"] = {"tube": {"R": R, "t": wall * R, "k2": 0.531}}
    d["members"][0]["form"] = form
    d["gratings"] = [{"name": f"g{i}", "member": 0, "x": x * L, "theta": th, "beta": be}
                     for i, (x, th, be) in enumerate(rows)]
    d["points"] = [{"name": "tip", "member": 0, "x": L}]
    d["loads"] = [{"name": "tip", "nodal": [[1, *force]]}]
    if L < 4 * R:  # shorter than 2 diameters: meant (docs/checks.md), and written back
        d["checks"] = {"off": ["short-member"]}
    a = parse_model(d)
    path = tmp_path_factory.mktemp("rt") / f"m{suffix}"
    write_model(a, path)
    b = load_model(path)
    leaves = jax.tree_util.tree_leaves
    for x, y in zip(leaves((a.frame, a.sites, [tuple(c[1:]) for c in a.loads])),
                    leaves((b.frame, b.sites, [tuple(c[1:]) for c in b.loads]))):
        np.testing.assert_allclose(np.asarray(x), np.asarray(y), rtol=1e-14, atol=1e-12)
    for f in ("names", "forms", "points", "point_names", "unit", "section_names", "checks_off"):
        assert getattr(a, f) == getattr(b, f), f
