"""Every benchmark script runs at --size tiny and prints parseable JSON lines with the fields the
README tables read (STYLE section 9). The scripts run as subprocesses (mostly compile time,
single-threaded): in a whole session they run in the background after the notebooks
(tests/_background.py) and their tests run last (tests/conftest.py); the scripts not yet started
when the first of these tests runs start then, all at once, and every script must end within
TIMEOUT of that moment (a hang fails there)."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

import _background

ROOT = Path(__file__).resolve().parents[1]
BENCH = ROOT / "benchmarks"
SCRIPTS = sorted(p.name for p in BENCH.glob("bench_*.py"))
REQUIRED = ("bench", "size", "median_s", "compile_s", "device", "jax_version", "dtype")
# bench_eigvals.py (the eigenvalue kernel's own benchmark) names these "method" and
# "evals_per_s"/"ratio_vs_numpy"; both spellings are accepted.
IMPL_KEYS = ("impl", "method")


def _has_rate(row) -> bool:
    return any(k in ("rate", "ratio") or k.startswith("ratio") or k.endswith("_per_s") for k in row)
TIMEOUT = 240


def _env() -> dict:
    env = dict(os.environ)
    env["PYTHONPATH"] = str(ROOT) + os.pathsep + env.get("PYTHONPATH", "")
    env.pop("OUT", None)
    env["MPLBACKEND"] = "Agg"
    return env


def queue_jobs() -> list:
    """Queue the scripts in the session's background runs (tests/_background.py; conftest.py
    calls it after collection); their names there."""
    runs = _background.jobs()
    names = {f"bench/{name}": name for name in SCRIPTS}
    runs.add({key: _background.Job([sys.executable, str(BENCH / name), "--size", "tiny"],
                                   runs.folder(key), _env())
              for key, name in names.items()})
    return list(names)


@pytest.fixture(scope="module")
def runs():
    got = _background.jobs().results(queue_jobs(), TIMEOUT)
    return {key.split("/", 1)[1]: v for key, v in got.items()}


def test_scripts_found():
    assert {"bench_criterion.py", "bench_pso.py", "bench_robustness.py",
            "bench_realtime.py"} <= set(SCRIPTS)


@pytest.mark.parametrize("name", SCRIPTS)
def test_bench_tiny(runs, name):
    rc, so, se = runs[name]
    assert rc == 0, f"{name} failed (rc {rc}):\n{se[-3000:]}"
    rows = [json.loads(line) for line in so.splitlines() if line.strip().startswith("{")]
    assert rows, f"{name} printed no JSON lines"
    for row in rows:
        missing = [k for k in REQUIRED if k not in row]
        assert not missing, f"{name}: missing {missing} in {row}"
        assert row["size"] == "tiny"
        assert any(k in row for k in IMPL_KEYS), f"{name}: no impl/method in {row}"
        assert _has_rate(row), f"{name}: no rate or ratio in {row}"
        assert any(k in row for k in ("case", "batch")), row
        assert row["dtype"] == "float64"
        assert row["median_s"] is None or row["median_s"] >= 0
    impls = {next(r[k] for k in IMPL_KEYS if k in r) for r in rows}
    assert len(impls) >= 2, f"{name}: a benchmark compares at least two implementations"


def test_gpu_script_runs_tiny_on_cpu(tmp_path):
    """bench_gpu.sh at tiny: uses the installed jax, writes JSON lines to $OUT."""
    if sys.platform.startswith("win"):
        pytest.skip("bash script")
    if os.environ.get("JIFEM_BENCH_GPU_SCRIPT") != "1":
        pytest.skip("reruns two benchmarks (~30 s); set JIFEM_BENCH_GPU_SCRIPT=1 to check it")
    env = _env()
    env["OUT"] = str(tmp_path / "out")
    env["PYTHON"] = sys.executable
    r = subprocess.run(["bash", str(BENCH / "bench_gpu.sh"), "tiny"], cwd=ROOT, env=env,
                       capture_output=True, text=True, timeout=TIMEOUT)
    assert r.returncode == 0, r.stderr[-3000:]
    files = sorted(os.listdir(env["OUT"]))
    assert "criterion.jsonl" in files and "pso.jsonl" in files and "env.txt" in files
    for f in ("criterion.jsonl", "pso.jsonl"):
        lines = (Path(env["OUT"]) / f).read_text().splitlines()
        assert lines and all(json.loads(x)["size"] == "tiny" for x in lines)
