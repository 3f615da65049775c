"""Several cooperating processes (jifem.distributed): the block arithmetic, the flags, the
environment detection, and real 2-process runs on 127.0.0.1 (subprocesses, bounded by timeouts):
``place`` and ``robustness`` give exactly the one-process JSON, an unreachable coordinator and a
peer that dies give a clear error (status 1, naming the process and the coordinator) within the
timeout instead of a hang."""

from __future__ import annotations

import json
import os
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from jifem import distributed
from jifem.distributed import Block, DistributedError, Runtime

ROOT = Path(__file__).resolve().parents[1]
#: Bound of every subprocess run, s (a busy 2-core machine compiles slowly); a hang fails here.
RUN_TIMEOUT = 240


# ------------------------------------------------------------------ in-process, no runtime

@pytest.mark.parametrize("n,p", [(1, 1), (8, 1), (8, 2), (7, 2), (3, 4), (101, 3)])
def test_blocks_cover_every_item_once_in_order(n, p):
    blocks = [distributed.block(n, Runtime(num_processes=p, process_id=i)) for i in range(p)]
    assert len({b.size for b in blocks}) == 1
    size = blocks[0].size
    assert size == -(-n // p)
    covered = np.concatenate([np.arange(b.start, b.stop) for b in blocks])
    np.testing.assert_array_equal(covered, np.arange(n))  # contiguous, in process order
    # the padded rows of every block, cut to n after concatenation, are the items themselves
    rows = np.concatenate([np.minimum(np.arange(b.start, b.start + size), n - 1) for b in blocks])
    np.testing.assert_array_equal(rows[:n], np.arange(n))


def test_alone_take_and_gather_are_the_identity():
    import jax
    assert distributed.runtime().num_processes == 1
    keys = jax.random.split(jax.random.key(3), 5)
    assert distributed.take_block(keys) is keys
    x = jax.numpy.arange(10.0).reshape(5, 2)
    assert distributed.gather_blocks(x, 5) is x
    assert distributed.block(5) == Block(0, 5, 5)
    with distributed.deadline("nothing", 0.01):  # no-op alone: no timer that could exit
        time.sleep(0.05)


@pytest.mark.parametrize("flags, words", [
    (("127.0.0.1:1234", None, None), "go together"),
    ((None, 2, 0), "go together"),
    (("127.0.0.1", 2, 0), "HOST:PORT"),
    (("127.0.0.1:x", 2, 0), "HOST:PORT"),
    (("127.0.0.1:1234", 0, 0), "--num-processes"),
    (("127.0.0.1:1234", 2, 2), "--process-id"),
])
def test_bad_flags_are_refused_before_anything_starts(flags, words):
    with pytest.raises(DistributedError, match=words):
        distributed.initialize(*flags, timeout=5)


def test_one_process_and_no_flags_run_alone(monkeypatch):
    for var in [v for v in os.environ if v.startswith(("SLURM_", "OMPI_"))]:
        monkeypatch.delenv(var)
    assert distributed.initialize(timeout=5) == Runtime(timeout=5.0)
    assert distributed.initialize("127.0.0.1:1", 1, 0, timeout=5).num_processes == 1
    with pytest.raises(DistributedError, match="--timeout"):
        distributed.initialize(timeout=0)


def test_slurm_environment_is_detected(monkeypatch):
    """srun's variables are what jax.distributed.initialize() reads; detected_cluster() asks the
    same table, so no flags are needed under srun."""
    env = {"SLURM_JOB_ID": "4242", "SLURM_NTASKS": "4", "SLURM_PROCID": "2",
           "SLURM_LOCALID": "0", "SLURM_STEP_NODELIST": "node[01-02]", "SLURM_NODELIST": "node[01-02]"}
    for k, v in env.items():
        monkeypatch.setenv(k, v)
    assert distributed.detected_cluster() == ("SlurmCluster", 4, 2)


def test_cli_help_describes_the_flags():
    from jifem.cli import build_parser
    sub = build_parser()._subparsers._group_actions[0].choices
    for name in ("place", "robustness"):
        text = sub[name].format_help()
        for flag in ("--coordinator HOST:PORT", "--num-processes N", "--process-id I",
                     "--timeout SECONDS", "docs/cluster.md"):
            assert flag in text, (name, flag)


# ------------------------------------------------------------------ real processes

def _loopback_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _platform_reason() -> str | None:
    if sys.platform == "win32":
        return "jaxlib has no gloo CPU collectives on Windows"
    try:
        from jax._src.lib import _jax
    except ImportError:
        return None
    if not hasattr(_jax, "make_gloo_tcp_collectives"):
        return "this jaxlib has no gloo CPU collectives (multi-process CPU runs need them)"
    try:
        _loopback_port()
    except OSError as err:
        return f"no TCP on 127.0.0.1 here ({err})"
    return None


needs_processes = pytest.mark.skipif(_platform_reason() is not None,
                                     reason=str(_platform_reason()))


def _env() -> dict:
    env = dict(os.environ)
    env["PYTHONPATH"] = str(ROOT) + os.pathsep + env.get("PYTHONPATH", "")
    env["JAX_PLATFORMS"] = "cpu"
    # no forced devices from the caller; the tests' optimisation level (conftest) kept
    env["XLA_FLAGS"] = " ".join(f for f in env.get("XLA_FLAGS", "").split()
                                if f.startswith("--xla_backend_optimization_level"))
    for var in [v for v in env if v.startswith(("SLURM_", "OMPI_"))]:
        env.pop(var)
    return env


def _start(argv, cwd) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, *argv], cwd=cwd, env=_env(), stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)


def _finish(procs, timeout=RUN_TIMEOUT):
    """(returncode, stdout, stderr, seconds) of each process; kills all on a timeout (a hang)."""
    t0, out = time.monotonic(), []
    for p in procs:
        try:
            so, se = p.communicate(timeout=max(1.0, timeout - (time.monotonic() - t0)))
        except subprocess.TimeoutExpired:
            for q in procs:
                q.kill()
            pytest.fail(f"a process hung past {timeout} s: {p.args}")
        out.append((p.returncode, so, se, time.monotonic() - t0))
    return out


def _compare_one_and_two(cmd, tmp_path):
    port = _loopback_port()
    flags = ["--coordinator", f"127.0.0.1:{port}", "--num-processes", "2", "--timeout", "120"]
    one = _start(["-m", "jifem", *cmd], tmp_path)
    two = [_start(["-m", "jifem", *cmd, *flags, "--process-id", str(i)], tmp_path)
           for i in (0, 1)]
    (rc1, so1, se1, _), (rc0, so0, se0, _), (rcb, sob, seb, _) = _finish([one, *two])
    assert rc1 == 0, se1
    assert rc0 == 0 and rcb == 0, (se0, seb)
    assert sob == "", "only process 0 prints"
    assert "2 processes, coordinator 127.0.0.1" in se0
    a, b = json.loads(so1), json.loads(so0)  # stdout is pure JSON (gloo's chatter goes to stderr)
    for out in (a, b):  # timings differ from run to run
        for k in [k for k in out if k.endswith("seconds")]:
            out.pop(k)
    assert a == b  # bitwise: every float as printed by repr
    return a


@needs_processes
@pytest.mark.parametrize("extra", [["--iterations", "12"], ["--iterations", "75", "--threshold", "25"]],
                         ids=["plain", "threshold"])
def test_place_two_processes_equal_one(tmp_path, extra):
    """3 swarms on 2 processes (2 + 1, padded): the same layout, values and evaluation count as
    one process running all 3. With a threshold that a swarm of one process reaches in a later
    chunk (of 25 iterations), every process stops at that same chunk, as one process does.

    The refinement after the swarms starts from the gathered swarms' bests and from personal
    bests beyond them (8 starts for 3 swarms): it sees every gathered array. The epigraph steps
    that would follow (the gap's default) start from its output and split nothing over the
    processes, so they are left out of both runs (each process would compile them: ~10 s)."""
    out = _compare_one_and_two(["place", "--swarms", "3", "--particles", "8", *extra,
                                "--refine-steps", "5", "--epigraph-steps", "0", "--report-draws",
                                "0", "--json"], tmp_path)
    assert out["evaluations"] > 0 and len(out["layout"]) == 6


@needs_processes
def test_robustness_two_processes_equal_one(tmp_path):
    """101 draws on 2 processes (51 + 50, padded): the same worst draws, means and p95."""
    out = _compare_one_and_two(["robustness", "--draws", "101", "--elements", "20", "--json"],
                               tmp_path)
    assert out["draws"] == 101 and 0 <= out["worst"]["v"]["draw"] < 101


@needs_processes
def test_unreachable_coordinator_errors_within_the_timeout(tmp_path):
    port = _loopback_port()  # nobody listens there
    timeout = 5
    p = _start(["-m", "jifem", "robustness", "--draws", "4", "--elements", "4",
                "--coordinator", f"127.0.0.1:{port}", "--num-processes", "2", "--process-id", "1",
                "--timeout", str(timeout)], tmp_path)
    ((rc, so, se, seconds),) = _finish([p], timeout=120)
    assert rc == distributed.EXIT_STATUS, se
    assert f"process 1 of 2 (coordinator 127.0.0.1:{port})" in se, se
    assert f"within {timeout} s" in se and "joining" in se
    assert seconds < timeout + 60, seconds  # the timeout ended it (start-up is slow under load)
    assert so == ""


DIE = """
import os, sys
from jifem import distributed
distributed.initialize(sys.argv[1], 2, 1, timeout=float(sys.argv[2]))
os._exit(0)  # process 1 dies right after joining, without a word
"""


@needs_processes
def test_dead_peer_makes_process_0_error_within_the_timeout(tmp_path):
    port = _loopback_port()
    timeout = 10
    addr = f"127.0.0.1:{port}"
    zero = _start(["-m", "jifem", "robustness", "--draws", "8", "--elements", "10", "--json",
                   "--coordinator", addr, "--num-processes", "2", "--process-id", "0",
                   "--timeout", str(timeout)], tmp_path)
    one = _start(["-c", DIE, addr, str(timeout)], tmp_path)
    (rc0, so0, se0, seconds), (rc1, _, se1, _) = _finish([zero, one], timeout=180)
    assert rc1 == 0, se1
    assert rc0 == distributed.EXIT_STATUS, se0  # our error, not the runtime's abort (134)
    assert f"process 0 of 2 (coordinator {addr})" in se0, se0
    assert "the gather of the Monte-Carlo draws did not complete within 10 s" in se0, se0
    assert so0 == ""
    assert seconds < 170
