"""Run every notebook small (JIFEM_QUICK=1) with nbclient and check one key number each.

Each notebook's last cell prints ``KEY=<value>`` (03 also ``PSO=`` and ``LAYOUT=``); the tests
parse the executed notebook's outputs and check the value against the library, computed here
independently, or against a closed form. nbclient is in the ``dev`` extra, so CI runs them: a
missing nbclient is an error, never a skip. The notebooks themselves must be stored clean.
"""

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


def run_notebook(name: str, cwd: pathlib.Path, monkeypatch) -> dict:
    """Execute a notebook with JIFEM_QUICK=1 (this checkout's jifem first on the path) in ``cwd``;
    return the ``NAME=value`` lines its cells printed."""
    monkeypatch.setenv("JIFEM_QUICK", "1")
    path = os.environ.get("PYTHONPATH")
    monkeypatch.setenv("PYTHONPATH", str(ROOT) + (os.pathsep + path if path else ""))
    nb = _read(name)
    nbclient.NotebookClient(nb, timeout=CELL_TIMEOUT, kernel_name="python3",
                            resources={"metadata": {"path": str(cwd)}}).execute()
    found = {}
    for cell in nb.cells:
        for out in cell.get("outputs", []):
            if out.get("output_type") == "stream" and out.get("name") == "stdout":
                found.update(dict(_LINE.findall(out["text"])))
    assert "KEY" in found, f"{name}: no KEY=<value> line in the outputs"
    return found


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
    """The refined gap is no worse than the swarm's and is the gap of the printed layout."""
    from jifem import conditioning, paper
    from jifem.section_fits import sites_matrix
    from jifem.sensors import sites_from_degrees

    out = run_notebook("03_placement_study", tmp_path, monkeypatch)
    refined, pso = float(out["KEY"]), float(out["PSO"])
    assert np.isfinite(refined) and refined >= pso - 1e-12 * abs(pso), (refined, pso)
    sites = sites_from_degrees(json.loads(out["LAYOUT"]), paper.LENGTH)
    A = sites_matrix(sites, paper.section(), paper.material(), "end")
    assert float(conditioning.eig_gap(A)) == pytest.approx(refined, rel=1e-7)


def test_04_realtime_monitoring(tmp_path, monkeypatch):
    """The streamed tip v of the strain file's last sample equals its one-by-one reconstruction
    (and the forward reference within 1 %)."""
    from jifem.inverse import reconstruct
    from jifem.inverse.io import load_model, model_operator

    v = float(run_notebook("04_realtime_monitoring", tmp_path, monkeypatch)["KEY"])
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
