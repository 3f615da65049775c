"""Gratings not read: jifem sense --drop / --missing reconstruct, the pattern operators."""

import jax

jax.config.update("jax_enable_x64", True)

import csv  # noqa: E402
import pathlib  # noqa: E402

import numpy as np  # noqa: E402
import pytest  # noqa: E402

from jifem.cli import main  # noqa: E402
from jifem.inverse.patterns import (PatternCache, group_patterns, pattern_basis,  # noqa: E402
                                    reconstruct_missing)
from jifem.inverse.plan import make_plan  # noqa: E402
from jifem.io.model_file import load_model, model_operator, output_columns  # noqa: E402
from jifem.io.strain_csv import sense  # noqa: E402
from conftest import write_csv  # noqa: E402

MODEL = pathlib.Path(__file__).parent.parent / "examples" / "cantilever" / "model.toml"


@pytest.fixture(scope="module")
def end_model(tmp_path_factory):
    """The cantilever's 8 gratings in the end form (6 parameters: two to spare)."""
    path = tmp_path_factory.mktemp("m") / "end.toml"
    path.write_text(MODEL.read_text().replace('form = "distributed"', 'form = "end"'))
    return path


def without(path, names, out):
    """The model file at ``path`` with the [[gratings]] entries of ``names`` removed."""
    blocks = path.read_text().split("[[gratings]]")
    keep = [b for b in blocks[1:] if not any(f'name = "{n}"' in b for n in names)]
    out.write_text("[[gratings]]".join([blocks[0]] + keep))
    return out


def read_out(path):
    with open(path, newline="") as fh:
        r = list(csv.reader(fh))
    return r[0], r[1:]


def outputs(model, micro):
    op = model_operator(model)
    n = len(model.names)
    G = np.concatenate([np.asarray(op.G), np.asarray(op.G_points).reshape(-1, n)])
    return micro * 1e-6 @ G.T


def test_drop_equals_a_model_without_the_gratings(end_model, tmp_path):
    model = load_model(end_model)
    micro = np.random.default_rng(0).normal(scale=300.0, size=(5, 8))
    names = list(model.names)
    # the dropped column may be left out of the file
    write_csv(tmp_path / "s.csv", names[:2] + names[3:], np.delete(micro, 2, axis=1))
    assert main(["sense", str(end_model), str(tmp_path / "s.csv"), "-o", str(tmp_path / "o.csv"),
                 "--drop", "g3", "--no-progress"]) == 0
    header, rows = read_out(tmp_path / "o.csv")
    assert header == ["sample"] + output_columns(model)  # no status column without --missing
    reduced = load_model(without(end_model, ["g3"], tmp_path / "r.toml"))
    want = outputs(reduced, np.delete(micro, 2, axis=1))
    np.testing.assert_allclose(np.asarray(rows, float)[:, 1:], want, rtol=1e-9, atol=1e-9)
    # the same through the model file's [strains] drop
    text = end_model.read_text().replace('[strains]', '[strains]\ndrop = ["g3"]')
    (tmp_path / "d.toml").write_text(text)
    sense(tmp_path / "d.toml", tmp_path / "s.csv", tmp_path / "o2.csv", progress=False)
    _, rows2 = read_out(tmp_path / "o2.csv")
    assert rows2 == rows


def test_missing_cells_reconstruct_per_pattern_with_status(end_model, tmp_path):
    model = load_model(end_model)
    micro = np.random.default_rng(1).normal(scale=300.0, size=(6, 8))
    cells = micro.astype(object)
    cells[1, 4] = ""      # g5 not read
    cells[2, 4] = "nan"   # the same pattern
    cells[3, [0, 5]] = ""  # g1 and g6
    cells[4, [0, 1, 2]] = ""  # 5 readings for 6 parameters: unobservable
    cells[5, [0, 6]] = ""  # g1 and g7: six readings, but not independent ones
    write_csv(tmp_path / "s.csv", list(model.names), cells)
    with pytest.raises(ValueError, match="line 3, column 'g5'.*--missing reconstruct"):
        sense(end_model, tmp_path / "s.csv", tmp_path / "o.csv", progress=False)
    sense(end_model, tmp_path / "s.csv", tmp_path / "o.csv", progress=False,
          missing="reconstruct", uncertainty="full")
    header, rows = read_out(tmp_path / "o.csv")
    n_out = len(output_columns(model))
    assert header[-1] == "status" and len(header) == 2 + 2 * n_out
    status = [r[-1] for r in rows]
    assert status[0] == "ok"
    assert status[1] == status[2] == "without g5" and status[3] == "without g1;g6"
    assert status[4].startswith("unobservable: member 0 has 5 readings for 6 parameters")
    assert status[5].startswith("unobservable: the 6 readings of member 0 do not determine")
    u = np.asarray([r[1:-1] for r in rows], float)
    assert np.isnan(u[4:]).all() and np.isfinite(u[:4]).all()  # the std columns too
    np.testing.assert_allclose(u[0, :n_out], outputs(model, micro[:1])[0], rtol=1e-9, atol=1e-9)
    for k, gone in ((1, ["g5"]), (3, ["g1", "g6"])):
        red = load_model(without(end_model, gone, tmp_path / f"r{k}.toml"))
        keep = [i for i, n in enumerate(model.names) if n not in gone]
        np.testing.assert_allclose(u[k, :n_out], outputs(red, micro[k, keep]), rtol=1e-9,
                                   atol=1e-9)
        # the std columns follow the pattern: those of the model without the gratings
        sense(red.source, _one(tmp_path, red, micro[k, keep]), tmp_path / "ro.csv",
              progress=False, uncertainty="full")
        _, ref = read_out(tmp_path / "ro.csv")
        np.testing.assert_allclose(u[k, n_out:], np.asarray(ref[0][1 + n_out:], float),
                                   rtol=1e-7, atol=1e-12)


def _one(tmp_path, model, micro_row):
    write_csv(tmp_path / "one.csv", list(model.names), [micro_row])
    return tmp_path / "one.csv"


def test_refusals_unknown_grating_and_unobservable_section(end_model, tmp_path):
    write_csv(tmp_path / "s.csv", [f"g{i}" for i in range(1, 9)], [[1.0] * 8])
    with pytest.raises(ValueError, match=r"--drop: \['g33'\].*did you mean"):
        sense(end_model, tmp_path / "s.csv", tmp_path / "o.csv", drop="g1,g33")
    # the cantilever's distributed form is a square fit: one grating lost leaves it unobservable
    with pytest.raises(ValueError, match="dropping \\['g3'\\] leaves the layout unobservable: "
                                         "member 0 has 7 readings for 8 parameters"):
        sense(MODEL, tmp_path / "s.csv", tmp_path / "o.csv", drop=["g3"])
    assert not (tmp_path / "o.csv").exists()
    with pytest.raises(ValueError, match=r"\[strains\] drop = \['gx'\] names no grating"):
        text = end_model.read_text().replace('[strains]', '[strains]\ndrop = ["gx"]')
        (tmp_path / "bad.toml").write_text(text)
        load_model(tmp_path / "bad.toml")


def test_group_patterns_and_batched_reconstruction(end_model):
    model = load_model(end_model)
    op = model_operator(model)
    G = np.concatenate([np.asarray(op.G), np.asarray(op.G_points).reshape(-1, 8)])
    plan = make_plan(model.frame, model.sites, model.forms, elements=model.elements,
                     points=model.points, solve=model.solve)
    cache = PatternCache(pattern_basis(plan, model.frame, model.sites, G))
    rng = np.random.default_rng(2)
    eps = rng.normal(scale=3e-4, size=(50, 8))
    eps[rng.random(eps.shape) < 0.05] = np.nan
    patterns, inverse = group_patterns(np.isnan(eps))
    np.testing.assert_array_equal(patterns[inverse], np.isnan(eps))
    u, why, _ = reconstruct_missing(cache, eps)
    assert len(cache) == len(patterns)
    for k in range(50):  # one at a time through the cache: the same
        one = cache.get(np.isnan(eps[k]))
        want = np.nan_to_num(eps[k]) @ one.G.T
        np.testing.assert_allclose(u[k], want, rtol=1e-12, atol=1e-12, equal_nan=True)
        assert why[k] == one.why
