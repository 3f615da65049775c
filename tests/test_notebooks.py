"""Run every notebook small (JIFEM_QUICK=1) with nbclient and check one key number each.

Each notebook's last cell prints ``KEY=<value>`` (03 also ``PSO=`` and ``LAYOUT=``); the tests
parse the executed notebook's outputs and check the value against the library, computed here
independently, or against a closed form. nbclient is in the ``dev`` extra, so CI runs them: a
missing nbclient is an error, never a skip. The notebooks themselves must be stored clean.

The executions (each a kernel, mostly one busy core) run as subprocesses: in a whole session in
the background as soon as the tests are collected (tests/_background.py); those not yet started
when the first test that reads them runs start then, ``PARALLEL`` at a time; each test then
checks its own.
"""

import ast
import importlib
import json
import math
import os
import pathlib
import re
import sys

import numpy as np
import pytest

import _background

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

#: Notebook executions at once once a test asks, and the bound of all of them together from
#: then (a hang fails there), s.
PARALLEL = 2
RUN_TIMEOUT = 900

#: Executes one notebook (argv: path, code cells to keep (0: all), cwd, cell timeout) and prints
#: JSON: the stdout texts of its cells and the error, if one was raised.
_RUNNER = r"""
import json, sys
import nbclient, nbformat
path, n_cells, cwd, timeout = sys.argv[1], int(sys.argv[2]), sys.argv[3], int(sys.argv[4])
nb = nbformat.read(path, as_version=4)
if n_cells:
    code = [i for i, c in enumerate(nb.cells) if c.cell_type == "code"]
    nb.cells = nb.cells[:code[n_cells - 1] + 1]
error = None
try:
    nbclient.NotebookClient(nb, timeout=timeout, kernel_name="python3",
                            resources={"metadata": {"path": cwd}}).execute()
except Exception as e:
    error = {"type": type(e).__name__, "message": str(e)}
texts = [out["text"] for cell in nb.cells for out in cell.get("outputs", [])
         if out.get("output_type") == "stream" and out.get("name") == "stdout"]
print(json.dumps({"stdout": texts, "error": error}))
"""


def _read(name: str):
    return nbformat.read(NOTEBOOK_DIR / f"{name}.ipynb", as_version=4)


def _job(name, cwd, n_cells, changes) -> _background.Job:
    """One execution with JIFEM_QUICK=1 and this checkout's jifem first on the path."""
    env = dict(os.environ, JIFEM_QUICK="1")
    path = env.get("PYTHONPATH")
    env["PYTHONPATH"] = str(ROOT) + (os.pathsep + path if path else "")
    for k, v in changes.items():
        if v is None:
            env.pop(k, None)
        else:
            env[k] = v
    argv = [sys.executable, "-c", _RUNNER, str(NOTEBOOK_DIR / f"{name}.ipynb"), str(n_cells or 0),
            str(cwd), str(CELL_TIMEOUT)]
    return _background.Job(argv, cwd, env)


def queue_jobs() -> list:
    """Queue every execution in the session's background runs (tests/_background.py;
    conftest.py calls it after collection); their names there, ``notebook/<key>``."""
    runs = _background.jobs()
    folder = {d: runs.folder(f"notebook-{d}") for d in ("01", "02", "03", "04-named", "04-empty")}
    # {key: (notebook, cwd, code cells (None: all), environment changes (None: unset))}
    jobs = {
        "01": ("01_quickstart", folder["01"], None, {}),
        "02": ("02_paper_reproduced", folder["02"], None, {}),
        "03": ("03_placement_study", folder["03"], None, {"JIFEM_EXAMPLES": str(ROOT / "examples")}),
        # as a user opens it: in notebooks/, JIFEM_EXAMPLES unset (the default ../examples)
        "04": ("04_realtime_monitoring", NOTEBOOK_DIR, None, {"JIFEM_EXAMPLES": None}),
        # JIFEM_EXAMPLES names the folder (3 cells: loads the model); one without the examples
        "04-named": ("04_realtime_monitoring", folder["04-named"], 3,
                     {"JIFEM_EXAMPLES": str(ROOT / "examples")}),
        "04-empty": ("04_realtime_monitoring", folder["04-empty"], 2,
                     {"JIFEM_EXAMPLES": str(folder["04-empty"])}),
    }
    runs.add({f"notebook/{k}": _job(*job) for k, job in jobs.items()})
    return [f"notebook/{k}" for k in jobs]


@pytest.fixture(scope="module")
def executed():
    """{key: (NAME=value lines printed, error or None)} of every job of :func:`queue_jobs`."""
    out = {}
    for name, (rc, so, se) in _background.jobs().results(queue_jobs(), RUN_TIMEOUT,
                                                         PARALLEL).items():
        key = name.split("/", 1)[1]
        if rc != 0 or not so.strip():
            why = f" (killed: still running {RUN_TIMEOUT} s after the first test asked)" if rc and rc < 0 else ""
            out[key] = ({}, {"type": f"runner status {rc}{why}", "message": se[-3000:]})
            continue
        res = json.loads(so.strip().splitlines()[-1])
        found = {}
        for text in res["stdout"]:
            found.update(dict(_LINE.findall(text)))
        out[key] = (found, res["error"])
    return out


def run_notebook(executed, key: str, complete: bool = True) -> dict:
    """The ``NAME=value`` lines the execution ``key`` printed; it must have raised nothing."""
    found, error = executed[key]
    assert error is None, f"{key}: {error['type']}: {error['message'][-3000:]}"
    assert not complete or "KEY" in found, f"{key}: no KEY=<value> line in the outputs"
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


def test_01_quickstart(executed):
    """C3 under load A: the reconstructed tip v within 1 % of the closed-form Timoshenko tip."""
    from jifem import paper

    v = float(run_notebook(executed, "01")["KEY"])
    R, Ri, L, F = paper.RADIUS, paper.RADIUS - paper.THICKNESS, paper.LENGTH, -100.0
    area, inertia = math.pi * (R**2 - Ri**2), math.pi / 4 * (R**4 - Ri**4)
    exact = F * L**3 / (3 * paper.YOUNG * inertia) + F * L / (paper.K2 * paper.SHEAR_MODULUS * area)
    assert abs(v - exact) <= 0.01 * abs(exact), (v, exact)


def test_02_paper_reproduced(executed):
    """C3's gap in the notebook's Table 1 equals the gap of C3's sensor map written out in numpy
    from the reference formulas (independent of jifem's sensor map and eigenvalue code)."""
    from conftest import numpy_end_form_map, numpy_gap

    from jifem import paper

    gap = float(run_notebook(executed, "02")["KEY"])
    assert gap == pytest.approx(numpy_gap(numpy_end_form_map(paper.LAYOUTS["C3"])), rel=1e-10)


def test_03_placement_study(executed):
    """The refined gap is no worse than the swarm's and is the gap of the printed layout; the
    wing's 18 gratings: the layout chosen on one spar element beats the one chosen on three
    sections, which beats C3 repeated, in u, v and w (200 draws)."""
    from jifem import conditioning, paper
    from jifem.section_fits import sites_matrix
    from jifem.sensors import sites_from_degrees

    out = run_notebook(executed, "03")
    wing = json.loads(out["WING"])
    for d in "uvw":
        assert wing["C3 repeated (3 sections)"][d] == 1.0
        assert wing["chosen on one spar element"][d] < wing["chosen on 3 sections"][d] < 1.0, d
    refined, pso = float(out["KEY"]), float(out["PSO"])
    assert np.isfinite(refined) and refined >= pso - 1e-12 * abs(pso), (refined, pso)
    sites = sites_from_degrees(json.loads(out["LAYOUT"]), paper.LENGTH)
    A = sites_matrix(sites, paper.section(), paper.material(), "end")
    assert float(conditioning.eig_gap(A)) == pytest.approx(refined, rel=1e-7)


def test_04_realtime_monitoring(executed):
    """Run as a user opens it (in notebooks/, JIFEM_EXAMPLES unset: the default ../examples): the
    streamed tip v of the strain file's last sample equals its one-by-one reconstruction (and the
    forward reference within 1 %)."""
    from jifem.inverse import reconstruct
    from jifem.io.strain_csv import load_model, model_operator

    v = float(run_notebook(executed, "04")["KEY"])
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


def test_04_finds_the_examples_named_by_jifem_examples(executed):
    """JIFEM_EXAMPLES names the folder; one without the examples is refused with what to do."""
    run_notebook(executed, "04-named", complete=False)  # its first 3 cells: loads the model
    _, error = executed["04-empty"]  # its first 2 cells
    assert error is not None and error["type"] == "CellExecutionError", error
    assert re.search("set JIFEM_EXAMPLES", error["message"]), error["message"][-3000:]
