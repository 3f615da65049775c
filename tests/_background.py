"""Subprocesses of the test session that run in the background: the notebook executions
(test_notebooks.py) and the benchmark scripts at --size tiny (test_benchmarks_smoke.py).

Both are mostly compilation, single-threaded, while the in-process tests leave a core idle: as
soon as the tests are collected, tests/conftest.py queues the jobs of the collected modules (the
notebooks first: their tests run sooner) and ``WORKERS`` of them at a time run in the background,
``NICE`` nicer than this process, in queue order. When a test module asks for its results, its
jobs not yet started start then (``at_once`` at a time) and every one must end within the timeout
of that moment (a hang fails there). Run alone, a module queues its jobs when it first asks.

``JIFEM_TEST_BACKGROUND`` sets ``WORKERS`` (default 1; 0: nothing runs before it is asked for).
"""

from __future__ import annotations

import atexit
import os
import shutil
import subprocess
import tempfile
import threading
import time
from pathlib import Path
from typing import NamedTuple

__all__ = ["Job", "WORKERS", "NICE", "jobs"]

WORKERS = int(os.environ.get("JIFEM_TEST_BACKGROUND", "1"))
NICE = 10


class Job(NamedTuple):
    """One subprocess: its argv, working folder and full environment."""

    argv: list
    cwd: Path
    env: dict


class _Jobs:
    """The session's queue: each job's output goes to files (a full pipe cannot block it)."""

    def __init__(self):
        self.tmp = Path(tempfile.mkdtemp(prefix="jifem-test-background-"))
        self.queued: dict[str, Job] = {}
        self.pending: list[str] = []
        self.procs: dict[str, subprocess.Popen] = {}
        self.lock = threading.Lock()
        self.workers = 0
        atexit.register(self._stop)

    def folder(self, name: str) -> Path:
        """A fresh folder of the session for ``name`` (a job's working folder)."""
        d = self.tmp / "cwd" / name
        d.mkdir(parents=True, exist_ok=True)
        return d

    def add(self, jobs: dict[str, Job]) -> None:
        """Queue ``{name: job}`` (a name already queued is kept) and start the workers."""
        with self.lock:
            for name, job in jobs.items():
                if name not in self.queued:
                    self.queued[name] = job
                    self.pending.append(name)
            while self.workers < WORKERS:
                self.workers += 1
                threading.Thread(target=self._work, daemon=True).start()

    def _start(self, name: str, nice: int) -> subprocess.Popen:
        job = self.queued[name]
        safe = name.replace("/", "_")
        with open(self.tmp / f"{safe}.out", "w") as so, open(self.tmp / f"{safe}.err", "w") as se:
            p = subprocess.Popen(job.argv, cwd=job.cwd, env=job.env, stdout=so, stderr=se,
                                 text=True)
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
                    self.workers -= 1
                    return
                p = self._start(self.pending.pop(0), NICE)
            p.wait()

    def results(self, names, timeout: float, at_once: int | None = None) -> dict:
        """{name: (returncode, stdout, stderr)} of the queued jobs ``names``: those not yet
        started start now, ``at_once`` at a time (None: all); one still running ``timeout`` s
        after this call is killed (its returncode then is not 0)."""
        names, t0 = list(names), time.monotonic()
        while True:
            with self.lock:
                running = sum(self.procs[n].poll() is None for n in names if n in self.procs)
                todo = [n for n in self.pending if n in names]
                for n in todo[:max(0, (at_once or len(todo)) - running)]:
                    self.pending.remove(n)
                    self._start(n, 0)
                if not todo:
                    break
            if time.monotonic() - t0 > timeout:
                break
            time.sleep(0.2)
        out = {}
        for name in names:
            safe = name.replace("/", "_")
            p = self.procs.get(name)
            if p is None:  # the timeout ran out before it started
                out[name] = (None, "", f"{name} never started within {timeout} s")
                continue
            try:
                p.wait(timeout=max(1.0, timeout - (time.monotonic() - t0)))
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait()
            out[name] = (p.returncode, (self.tmp / f"{safe}.out").read_text(),
                         (self.tmp / f"{safe}.err").read_text())
        return out

    def _stop(self):
        with self.lock:
            self.pending.clear()
            for p in self.procs.values():
                if p.poll() is None:
                    p.kill()
                    p.wait()
        shutil.rmtree(self.tmp, ignore_errors=True)


_JOBS: _Jobs | None = None


def jobs() -> _Jobs:
    """The session's queue (made on first use)."""
    global _JOBS
    if _JOBS is None:
        _JOBS = _Jobs()
    return _JOBS
