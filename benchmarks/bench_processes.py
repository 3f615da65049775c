"""1 vs 2 local processes (jax.distributed, gloo) for a fixed amount of swarm work and of
Monte-Carlo draws.

- ``swarms``: ``jifem.optim.pso_run_swarms`` of S swarms (the paper's gap, end form, 6 gratings,
  all 6 tilt choices, LAPACK eig), split S/2 + S/2 over 2 processes and gathered.
- ``draws``: ``jifem.uncertainty.sampling.draw_outputs`` of D draws on the cantilever (C3,
  load A), split D/2 + D/2 and gathered.

``--size tiny`` (the smoke test) runs only the draws, small ones: every run is mostly start-up
and compilation. Each configuration is run ``--repeats`` times as fresh processes on 127.0.0.1 (one process, or
two that join through a coordinator); process 0 times the library call: ``compile_s`` = its first
call (trace + compile + run + gather), ``median_s`` = the median of further calls (run + gather).
Rows: ``impl`` "1-process" / "2-processes"; ``ratio`` = the 1-process steady time / this row's
(the speed-up of 2 processes; 1.0 on the 1-process row), medians over the repeats. ``wall_s``:
the whole command of process 0 (start-up, JAX import, compile), median.

What it means on this machine: 2 CPU cores shared with other users. One process of XLA CPU already
runs some operations on both cores (its thread pool), so 2 processes can at best approach 2x on
the work that one process leaves single-threaded, and two processes each compile the same program
(compile time does not shrink).
"""

from __future__ import annotations

import json
import os
import socket
import statistics
import subprocess
import sys
import time

import _common as C

SIZES = {
    "tiny": dict(swarms=2, particles=8, iterations=10, draws=200, calls=2, repeats=1,
                 kinds=("draws",)),
    "small": dict(swarms=8, particles=50, iterations=100, draws=200_000, calls=3, repeats=3,
                  kinds=("swarms", "draws")),
    "full": dict(swarms=32, particles=50, iterations=1000, draws=1_000_000, calls=3, repeats=5,
                 kinds=("swarms", "draws")),
}
TIMEOUT = 1800


def _work(kind: str, cfg: dict):
    """A no-argument function doing the fixed amount of work, and its description."""
    import jax  # noqa: PLC0415

    if kind == "swarms":
        from bench_pso import jax_objective  # noqa: PLC0415

        from jifem.optim import pso_run_swarms  # noqa: PLC0415

        obj, (lo, hi) = jax_objective("lapack")
        keys = jax.random.split(jax.random.key(1), cfg["swarms"])
        P, N = cfg["particles"], cfg["iterations"]
        return (lambda: pso_run_swarms(keys, obj, lo, hi, n_particles=P, n_iterations=N),
                f"{cfg['swarms']} swarms x {P} particles x {N} iterations, end-form gap (lapack)")
    from jifem import paper  # noqa: PLC0415
    from jifem.paper.reference import cantilever_reference  # noqa: PLC0415
    from jifem.studies.cantilever import cantilever_setup  # noqa: PLC0415
    from jifem.uncertainty.perturbation import Perturbation  # noqa: PLC0415
    from jifem.uncertainty.sampling import draw_outputs  # noqa: PLC0415

    elements = 10 if cfg["draws"] < 1000 else 40
    setup = cantilever_setup(cantilever_reference(elements, cases=("A",)), "A",
                             paper.layout_sites("C3"), "end")
    D, pert, key = cfg["draws"], Perturbation(), jax.random.key(0)
    return (lambda: draw_outputs(key, setup, pert, D),
            f"{D} draws, C3, load A, {elements} elements")


def worker(argv) -> int:
    """One process: join (when several), time the work, process 0 prints one JSON object."""
    kind, size, coordinator, n, i = argv
    n, i = int(n), int(i)
    C.setup_jax()
    from jifem import distributed  # noqa: PLC0415

    distributed.initialize(coordinator if n > 1 else None, n if n > 1 else None,
                           i if n > 1 else None, timeout=600)
    fn, case = _work(kind, SIZES[size])
    compile_s, median_s, out = C.time_jax(fn, SIZES[size]["calls"])
    if i == 0:
        print(json.dumps({"compile_s": compile_s, "median_s": median_s, "case": case}), flush=True)
    return 0


def _port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _run(kind: str, size: str, n: int) -> dict:
    """One configuration as fresh processes; process 0's timings and its wall time."""
    coordinator = f"127.0.0.1:{_port()}"
    env = dict(os.environ, JAX_PLATFORMS="cpu")
    t0 = time.perf_counter()
    procs = [subprocess.Popen([sys.executable, os.path.abspath(__file__), "--worker", kind, size,
                               coordinator, str(n), str(i)], env=env, stdout=subprocess.PIPE,
                              stderr=subprocess.PIPE, text=True) for i in range(n)]
    outs = []
    for p in procs:
        so, se = p.communicate(timeout=TIMEOUT)
        if p.returncode != 0:
            raise RuntimeError(f"worker failed ({p.returncode}): {se[-2000:]}")
        outs.append(so)
    wall = time.perf_counter() - t0
    row = json.loads([x for x in outs[0].splitlines() if x.startswith("{")][-1])
    row["wall_s"] = wall
    return row


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    if argv and argv[0] == "--worker":
        return worker(argv[1:])
    args = C.parser(__doc__.splitlines()[0]).parse_args(argv)
    C.setup_jax()
    cfg = SIZES[args.size]
    repeats = args.repeats or cfg["repeats"]
    rep = C.Reporter("processes", args.size, args.out)
    for kind in cfg["kinds"]:
        runs = {n: [_run(kind, args.size, n) for _ in range(repeats)] for n in (1, 2)}
        med = {n: {k: statistics.median(r[k] for r in rs) for k in ("median_s", "compile_s", "wall_s")}
               for n, rs in runs.items()}
        for n in (1, 2):
            rep.emit(impl="1-process" if n == 1 else f"{n}-processes", processes=n,
                     case=f"{kind}: {runs[n][0]['case']}", median_s=med[n]["median_s"],
                     compile_s=med[n]["compile_s"], wall_s=med[n]["wall_s"],
                     ratio=med[1]["median_s"] / med[n]["median_s"],
                     ratio_note="1-process steady time / this row's (speed-up)",
                     ratio_wall=med[1]["wall_s"] / med[n]["wall_s"], repeats=repeats,
                     runs_median_s=[r["median_s"] for r in runs[n]],
                     load_average=os.getloadavg()[0] if hasattr(os, "getloadavg") else None)
    return 0


if __name__ == "__main__":
    sys.exit(main())
