"""Run every notebook small (JIFEM_QUICK=1) with nbclient and check one key number each.

Each notebook's last cell prints ``KEY=<value>`` (03 also ``PSO=`` and ``LAYOUT=``); the tests
parse the executed notebook's outputs and check the value against the library, computed here
independently, or against a closed form. nbclient is in the ``dev`` extra, so CI runs them: a
missing nbclient is an error, never a skip. The notebooks themselves must be stored clean.
"""

import ast
import importlib
import json
import math
import os
import pathlib
import re

import numpy as np
import pytest

try:
    import nbclient
    import nbformat
except ImportError as err:  # never skip the notebooks silently
    raise ImportError("tests/test_notebooks.py needs nbclient and nbformat: "
                      "pip install -e '.[dev]'") from err

ROOT = pathlib.Path(__file__).resolve().parents[1]
NOTEBOOK_DIR = ROOT / "notebooks"
NOTEBOOKS = ("01_quickstart", "02_paper_reproduced", "03_placement_study",
             "04_realtime_monitoring")
CELL_TIMEOUT = 300  # s per cell
_LINE = re.compile(r"^([A-Z]+)=(.*)$", re.MULTILINE)


def _read(name: str):
    return nbformat.read(NOTEBOOK_DIR / f"{name}.ipynb", as_version=4)


def run_notebook(name: str, cwd: pathlib.Path, monkeypatch, n_cells: int | None = None) -> dict:
    """Execute a notebook (up to its ``n_cells``-th code cell; default all) with JIFEM_QUICK=1 (this
    checkout's jifem first on the path) in ``cwd``; return the ``NAME=value`` lines its cells
    printed."""
    monkeypatch.setenv("JIFEM_QUICK", "1")
    path = os.environ.get("PYTHONPATH")
    monkeypatch.setenv("PYTHONPATH", str(ROOT) + (os.pathsep + path if path else ""))
    nb = _read(name)
    if n_cells is not None:
        code = [i for i, c in enumerate(nb.cells) if c.cell_type == "code"]
        nb.cells = nb.cells[:code[n_cells - 1] + 1]
    nbclient.NotebookClient(nb, timeout=CELL_TIMEOUT, kernel_name="python3",
                            resources={"metadata": {"path": str(cwd)}}).execute()
    found = {}
    for cell in nb.cells:
        for out in cell.get("outputs", []):
            if out.get("output_type") == "stream" and out.get("name") == "stdout":
                found.update(dict(_LINE.findall(out["text"])))
    assert n_cells is not None or "KEY" in found, f"{name}: no KEY=<value> line in the outputs"
    return found


def _jifem_names(source: str):
    """Every dotted jifem name a notebook's code reaches: ``from jifem.x import y`` gives
    "jifem.x.y", ``import jifem`` and ``from jifem import forward as fw`` make ``jifem.a.b`` and
    ``fw.c`` give "jifem.a.b" and "jifem.forward.c"."""
    tree = ast.parse(source)
    alias, names = {}, []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for a in node.names:
                if a.name.split(".")[0] == "jifem":
                    alias[a.asname or a.name.split(".")[0]] = a.name if a.asname else "jifem"
        elif isinstance(node, ast.ImportFrom) and (node.module or "").split(".")[0] == "jifem":
            for a in node.names:
                alias[a.asname or a.name] = f"{node.module}.{a.name}"
                names.append(f"{node.module}.{a.name}")
    for node in ast.walk(tree):
        if isinstance(node, ast.Attribute):
            chain, n = [], node
            while isinstance(n, ast.Attribute):
                chain.append(n.attr)
                n = n.value
            if isinstance(n, ast.Name) and n.id in alias:
                names.append(".".join([alias[n.id], *reversed(chain)]))
    return names


@pytest.mark.parametrize("name", NOTEBOOKS)
def test_notebooks_call_only_the_public_api(name):
    """No private name (a leading underscore anywhere in the path), nothing from the report or the
    command line above the library (jifem/__init__.py's public-surface rule), and every name
    exists."""
    source = "\n".join(c.source for c in _read(name).cells if c.cell_type == "code")
    names = _jifem_names(source)
    assert names, name
    for dotted in names:
        parts = dotted.split(".")
        assert not any(p.startswith("_") for p in parts), f"{name}: private name {dotted}"
        assert parts[1:2] not in (["report"], ["cli"]), f"{name}: {dotted} is above the library"
        obj = importlib.import_module("jifem")
        for i, p in enumerate(parts[1:], 2):
            if not hasattr(obj, p):  # a submodule not imported by its package
                obj = importlib.import_module(".".join(parts[:i]))
            else:
                obj = getattr(obj, p)


@pytest.mark.parametrize("name", NOTEBOOKS)
def test_stored_clean(name):
    """No outputs, no execution counts; the first cell sets QUICK and switches float64 on."""
    nb = _read(name)
    nbformat.validate(nb)
    for i, cell in enumerate(nb.cells):
        if cell.cell_type == "code":
            assert cell.outputs == [], f"{name} cell {i} has outputs"
            assert cell.execution_count is None, f"{name} cell {i} has an execution count"
    first = nb.cells[0]
    assert first.cell_type == "code"
    assert 'QUICK = os.environ.get("JIFEM_QUICK") == "1"' in first.source
    assert "jifem.config.enable_x64()" in first.source
    assert "KEY=" in nb.cells[-1].source
    assert f"`{name}.ipynb`" in (NOTEBOOK_DIR / "README.md").read_text()


def test_01_quickstart(tmp_path, monkeypatch):
    """C3 under load A: the reconstructed tip v within 1 % of the closed-form Timoshenko tip."""
    from jifem import paper

    v = float(run_notebook("01_quickstart", tmp_path, monkeypatch)["KEY"])
    R, Ri, L, F = paper.RADIUS, paper.RADIUS - paper.THICKNESS, paper.LENGTH, -100.0
    area, inertia = math.pi * (R**2 - Ri**2), math.pi / 4 * (R**4 - Ri**4)
    exact = F * L**3 / (3 * paper.YOUNG * inertia) + F * L / (paper.K2 * paper.SHEAR_MODULUS * area)
    assert abs(v - exact) <= 0.01 * abs(exact), (v, exact)


def test_02_paper_reproduced(tmp_path, monkeypatch):
    """C3's gap in the notebook's Table 1 equals the gap of C3's sensor map written out in numpy
    from the reference formulas (independent of jifem's sensor map and eigenvalue code)."""
    from conftest import numpy_end_form_map, numpy_gap

    from jifem import paper

    gap = float(run_notebook("02_paper_reproduced", tmp_path, monkeypatch)["KEY"])
    assert gap == pytest.approx(numpy_gap(numpy_end_form_map(paper.LAYOUTS["C3"])), rel=1e-10)


def test_03_placement_study(tmp_path, monkeypatch):
    """The refined gap is no worse than the swarm's and is the gap of the printed layout; the
    wing's 18 gratings: the layout chosen on one spar element beats the one chosen on three
    sections, which beats C3 repeated, in u, v and w (200 draws)."""
    from jifem import conditioning, paper
    from jifem.section_fits import sites_matrix
    from jifem.sensors import sites_from_degrees

    monkeypatch.setenv("JIFEM_EXAMPLES", str(ROOT / "examples"))
    out = run_notebook("03_placement_study", tmp_path, monkeypatch)
    wing = json.loads(out["WING"])
    for d in "uvw":
        assert wing["C3 repeated (3 sections)"][d] == 1.0
        assert wing["chosen on one spar element"][d] < wing["chosen on 3 sections"][d] < 1.0, d
    refined, pso = float(out["KEY"]), float(out["PSO"])
    assert np.isfinite(refined) and refined >= pso - 1e-12 * abs(pso), (refined, pso)
    sites = sites_from_degrees(json.loads(out["LAYOUT"]), paper.LENGTH)
    A = sites_matrix(sites, paper.section(), paper.material(), "end")
    assert float(conditioning.eig_gap(A)) == pytest.approx(refined, rel=1e-7)


def test_04_realtime_monitoring(monkeypatch):
    """Run as a user opens it (in notebooks/, JIFEM_EXAMPLES unset: the default ../examples): the
    streamed tip v of the strain file's last sample equals its one-by-one reconstruction (and the
    forward reference within 1 %)."""
    from jifem.inverse import reconstruct
    from jifem.inverse.io import load_model, model_operator

    monkeypatch.delenv("JIFEM_EXAMPLES", raising=False)
    v = float(run_notebook("04_realtime_monitoring", NOTEBOOK_DIR, monkeypatch)["KEY"])
    ex = ROOT / "examples" / "cantilever"
    model = load_model(str(ex / "model.toml"))
    lines = [ln for ln in (ex / "strains.csv").read_text().splitlines() if ln.strip()]
    header = lines[0].split(",")
    last = np.asarray(lines[-1].split(","), float)[[header.index(g) for g in model.names]]
    tip = reconstruct(model_operator(model), 1e-6 * last).points[model.point_names.index("tip")]
    assert v == pytest.approx(float(tip[1]), rel=1e-8)
    ref = (ex / "reference.csv").read_text().splitlines()
    ref_v = float(ref[-1].split(",")[ref[0].split(",").index("tip.v")])
    assert abs(v - ref_v) <= 0.01 * abs(ref_v), (v, ref_v)


def test_04_finds_the_examples_named_by_jifem_examples(tmp_path, monkeypatch):
    """JIFEM_EXAMPLES names the folder; one without the examples is refused with what to do."""
    monkeypatch.setenv("JIFEM_EXAMPLES", str(ROOT / "examples"))
    run_notebook("04_realtime_monitoring", tmp_path, monkeypatch, n_cells=3)  # loads the model
    monkeypatch.setenv("JIFEM_EXAMPLES", str(tmp_path))
    with pytest.raises(nbclient.exceptions.CellExecutionError, match="set JIFEM_EXAMPLES"):
        run_notebook("04_realtime_monitoring", tmp_path, monkeypatch, n_cells=2)
