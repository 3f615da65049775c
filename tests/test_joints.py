"""Inverse members cut at joints: a ``[forward]`` node on an inverse member splits its forward
frame there. The forward frame is the one of a model with a member per piece; an end-form element
spanning the pieces reconstructs a tip load (linear moment) exactly; misplacement, axial bounds and
repeated patterns are per piece; ``jifem place --baseline-model`` judges the baseline on another
model and refuses one with other load cases."""

import json

import jax
import numpy as np
import pytest

from jifem.uncertainty import perturbation as pert
from jifem.cli import main
from jifem.io.model_file import load_model
from jifem.io.model_forward import model_pieces
from jifem.uncertainty.readout import make_pieces, site_lengths
from jifem.placement import criteria as fc
from jifem.placement import baselines as fs
from jifem.placement import problem as pr

HEAD = """
[material]
E = 75000.0
nu = 0.3
[sections.tube]
R = 13.0
t = 1.5
[supports]
0 = "clamped"
"""
#: Two 330 mm sections along X, clamped at x = 0, as two inverse members ...
SECTIONS = """
nodes = [[0.0, 0.0, 0.0], [330.0, 0.0, 0.0], [660.0, 0.0, 0.0]]
""", """
[[members]]
nodes = [0, 1]
section = "tube"
form = "end"
[[members]]
nodes = [1, 2]
section = "tube"
form = "end"
[forward]
elements = 4
[[points]]
member = 0
x = 165.0
[[points]]
member = 1
x = 330.0
"""
#: ... and as one inverse member with a joint at 330 mm (a [forward] node on it).
SPAN = """
nodes = [[0.0, 0.0, 0.0], [660.0, 0.0, 0.0]]
""", """
[[members]]
nodes = [0, 1]
section = "tube"
form = "end"
[forward]
nodes = [[330.0, 0.0, 0.0]]
elements = 4
[[points]]
member = 0
x = 165.0
[[points]]
member = 0
x = 660.0
"""


def _text(parts, tip_node, rows):
    """A model file: top-level nodes, then the tables."""
    return parts[0] + HEAD + parts[1] + _loads(tip_node) + _gratings(rows)


def _loads(tip_node):
    return f"""
[[loads]]
name = "tip"
nodal = [[{tip_node}, 0.0, -100.0, 80.0]]
"""


def _gratings(rows):
    return "".join(f"""
[[gratings]]
name = "g{i}"
member = {m}
x = {x}
theta = {th}
beta = {be}
""" for i, (m, x, th, be) in enumerate(rows))


C3_ROWS = [(66.0, -120, 0), (66.0, 0, 0), (66.0, 120, 0), (264.0, 0, 0), (264.0, 45, 45),
           (264.0, 120, 0)]


@pytest.fixture(scope="module")
def models(tmp_path_factory):
    d = tmp_path_factory.mktemp("joints")
    a, b = d / "sections.toml", d / "span.toml"
    a.write_text(_text(SECTIONS, 2, [(m, x, th, be) for m in (0, 1) for x, th, be in C3_ROWS]))
    b.write_text(_text(SPAN, 1, [(0, x + 330 * k, th, be) for k in (0, 1) for x, th, be in C3_ROWS]))
    return a, b


def test_a_joint_cuts_the_forward_frame_into_the_sections_models_frame(models):
    sec, span = (load_model(p) for p in models)
    assert model_pieces(span) == ((0.0, 330.0, 660.0),)
    assert model_pieces(sec) == ((0.0, 330.0), (0.0, 330.0))
    pa, pb = pr.model_problem(sec), pr.model_problem(span)
    np.testing.assert_array_equal(pa.reference, pb.reference)
    pr.check_same_cases(pb, pa)
    # misplacement per piece: 330 mm for every grating of the spanning member, not 660
    np.testing.assert_array_equal(site_lengths(span.sites, make_pieces(model_pieces(span))),
                                  np.full(12, 330.0))
    fm = fc.robust_model(pb, np.zeros(12, np.int32))
    np.testing.assert_array_equal(np.asarray(site_lengths(span.sites, fm.pieces)),
                                  np.full(12, 330.0))
    # C3 repeated per piece sits where C3 repeated per member does
    c_span, _ = fs.repeated_pattern("C3", fs.structure_of(span))
    c_sec, _ = fs.repeated_pattern("C3", fs.structure_of(sec))
    np.testing.assert_allclose(np.asarray(c_span.x),
                               np.asarray(c_sec.x) + 330.0 * np.asarray(c_sec.member), rtol=1e-14)


def test_one_end_form_element_over_the_joint_reconstructs_a_tip_load_exactly(models):
    """A tip load bends the whole span with a linear moment, which one end-form element holds:
    noise-free, the spanning model's error is round-off, as the sections model's is."""
    for path in models:
        model = load_model(path)
        prob = pr.model_problem(model)
        fm = fc.robust_model(prob, np.asarray(model.sites.member), jax.random.key(0),
                            estimator="montecarlo", n_draws=2,
                            perturbation=pert.NO_PERTURBATION)
        rmsd = np.asarray(jax.jit(fc.rmsd_statistics)(model.sites, fm)[0])
        assert np.abs(prob.reference).max() > 1.0  # mm: a real deflection
        assert rmsd.max() < 1e-9 * np.abs(prob.reference).max()


SMALL = ["--swarms", "1", "--particles", "2", "--iterations", "1", "--refine-steps", "0",
         "--candidates", "1", "--draws", "16", "--report-draws", "16"]


def test_place_on_the_spanning_model_against_the_sections_baseline(models, tmp_path, capsys):
    sec, span = (str(p) for p in models)
    assert main(["place", "--model", span, "--gratings", "12", "--criterion", "robust",
                 "--baseline", "C3", "--baseline-model", sec, "--forms", "end", "--json",
                 *SMALL]) == 0
    out = json.loads(capsys.readouterr().out)
    c = out["criteria"]
    assert c["baseline_model"] == sec and c["baseline_forms"] == ["end", "end"]
    assert c["forms"] == ["end"] and c["counts"] == [12]
    x = np.asarray([r[1] for r in out["layout"]]) * 660.0
    assert all(r[0] == 0 for r in out["layout"])
    # the default bounds, 0.05-0.95 of each piece: off the joint and the ends
    assert np.all(((x >= 16.5 - 1e-9) & (x <= 313.5 + 1e-9))
                  | ((x >= 346.5 - 1e-9) & (x <= 643.5 + 1e-9)))
    other = tmp_path / "other.toml"
    other.write_text(_text(SECTIONS, 1, [(m, x, th, be) for m in (0, 1) for x, th, be in C3_ROWS]))
    assert main(["place", "--model", span, "--gratings", "12", "--criterion", "robust",
                 "--baseline", "C3", "--baseline-model", str(other), *SMALL]) == 2
    assert "different forward displacements" in capsys.readouterr().err
