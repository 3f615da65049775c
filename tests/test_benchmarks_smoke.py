"""Every benchmark script runs at --size tiny and prints parseable JSON lines with the fields the
README tables read (STYLE section 9). The scripts run as subprocesses (mostly compile time,
single-threaded): in a whole session they start in the background as soon as the tests are
collected (one at a time, at a lower priority: they use the core the in-process tests leave idle)
and their tests run last (tests/conftest.py); the scripts not yet started when the first of
these tests runs start then, all at once, and every script must end within TIMEOUT of that
moment (a hang fails there)."""

from __future__ import annotations

import atexit
import json
import os
import shutil
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import pytest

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


#: Scripts run at once in the background (JIFEM_TEST_BENCH_BACKGROUND, default 1; 0: none, all
#: start when the first of their tests runs), and how much nicer than this process they run.
BACKGROUND_WORKERS = int(os.environ.get("JIFEM_TEST_BENCH_BACKGROUND", "1"))
BACKGROUND_NICE = 10


def _env() -> dict:
    env = dict(os.environ)
    env["PYTHONPATH"] = str(ROOT) + os.pathsep + env.get("PYTHONPATH", "")
    env.pop("OUT", None)
    env["MPLBACKEND"] = "Agg"
    return env


class _Runs:
    """The scripts at --size tiny as subprocesses in a temporary folder, their output in files
    (a full pipe cannot block them): ``BACKGROUND_WORKERS`` at a time, niced, until
    :meth:`results` starts the rest at once and waits for all."""

    def __init__(self):
        self.tmp = Path(tempfile.mkdtemp(prefix="jifem-bench-smoke-"))
        self.pending, self.procs = list(SCRIPTS), {}
        self.lock = threading.Lock()
        atexit.register(self._stop)
        for _ in range(BACKGROUND_WORKERS):
            threading.Thread(target=self._work, daemon=True).start()

    def _start(self, name: str, nice: int) -> subprocess.Popen:
        with open(self.tmp / f"{name}.out", "w") as so, open(self.tmp / f"{name}.err", "w") as se:
            p = subprocess.Popen([sys.executable, str(BENCH / name), "--size", "tiny"],
                                 cwd=self.tmp, env=_env(), stdout=so, stderr=se, text=True)
        if nice and hasattr(os, "setpriority"):
            try:
                now = os.getpriority(os.PRIO_PROCESS, 0)
                os.setpriority(os.PRIO_PROCESS, p.pid, min(19, now + nice))
            except OSError:
                pass
        self.procs[name] = p
        return p

    def _work(self):
        while True:
            with self.lock:
                if not self.pending:
                    return
                p = self._start(self.pending.pop(0), BACKGROUND_NICE)
            p.wait()

    def results(self, timeout: float) -> dict:
        """{script: (returncode, stdout, stderr)}; a script still running ``timeout`` s after
        this call is killed (its returncode then is not 0)."""
        with self.lock:
            while self.pending:
                self._start(self.pending.pop(0), 0)
        t0, out = time.monotonic(), {}
        for name in SCRIPTS:
            p = self.procs[name]
            try:
                p.wait(timeout=max(1.0, timeout - (time.monotonic() - t0)))
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait()
            out[name] = (p.returncode, (self.tmp / f"{name}.out").read_text(),
                         (self.tmp / f"{name}.err").read_text())
        return out

    def _stop(self):
        with self.lock:
            self.pending.clear()
            for p in self.procs.values():
                if p.poll() is None:
                    p.kill()
                    p.wait()
        shutil.rmtree(self.tmp, ignore_errors=True)


_RUNS: _Runs | None = None


def start_runs() -> _Runs:
    """Start the scripts (once per session; tests/conftest.py calls it after collection)."""
    global _RUNS
    if _RUNS is None:
        _RUNS = _Runs()
    return _RUNS


@pytest.fixture(scope="module")
def runs():
    return start_runs().results(TIMEOUT)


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
