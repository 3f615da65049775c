"""Start-up of the command line: cold and warm runs of each command, and their share of start-up.

Each command is run as a fresh process (``subprocess``), ``--repeats`` times:

- ``cold``: a new, empty cache folder (``JIFEM_CACHE_DIR``) for every run: nothing compiled or
  exported before;
- ``warm``: the same cache folder after one priming run (the persistent compilation cache and
  the exported search programs, jifem/placement/programs.py, are filled).

Rows (JSON lines): ``case`` (the command), ``impl`` ("cold"/"warm"), ``median_s`` (median
wall-clock of the whole process), ``ratio`` (cold wall / warm wall), ``seconds`` (median of the command's own ``--json`` ``seconds``, from its start
in ``run``: the computation plus tracing and compilation; None where the command does not print
it), ``compile_s`` (median ``compile_seconds``: tracing, lowering and compiling or loading from
the cache, during the search), ``startup_s`` = median_s - seconds (interpreter, imports, parser,
exit) and ``startup_share`` = (startup_s + compile_s) / median_s: the share of the command that is
not computing. The ``import`` row: ``python -c "import jifem.cli"`` (median), and
``jax_imported``: whether that import pulls in jax. Written to
``benchmarks/results/startup_<size>.jsonl`` (not at tiny, unless ``--out``).

    nice -n 10 python benchmarks/bench_startup.py --size small
"""

from __future__ import annotations

import json
import os
import statistics
import subprocess
import sys
import tempfile
import time

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import _common as C  # noqa: E402

#: The commands timed: name -> the arguments after ``jifem``.
COMMANDS = {
    "help": ["--help"],
    "bad-argument": ["place", "--sensors", "six"],
    "place-gap-6": ["place", "--sensors", "6", "--report-draws", "0", "--json"],
    "place-robust": ["place", "--criterion", "robust", "--report-draws", "0", "--json"],
    "reconstruct": ["reconstruct", "--case", "A", "--layout", "C3", "--json"],
}
#: Smaller searches of the same programs (tiny: a smoke test of the script).
TINY = {"place-gap-6": ["--swarms", "4", "--iterations", "5", "--epigraph-steps", "4"],
        "place-robust": ["--swarms", "1", "--particles", "8", "--iterations", "5",
                         "--rounds", "1", "--refine-steps", "2", "--draws", "200"]}
SIZES = {"tiny": dict(repeats=1, commands=("help", "bad-argument")),
         "small": dict(repeats=3, commands=tuple(COMMANDS)),
         "full": dict(repeats=5, commands=tuple(COMMANDS))}


def run_once(args, cache: str) -> tuple[float, dict | None]:
    """(wall seconds, the --json object or None) of one ``python -m jifem ARGS``."""
    env = C.command_env(cache)
    t = time.perf_counter()
    proc = subprocess.run([sys.executable, "-m", "jifem", *args], env=env, capture_output=True,
                          text=True, timeout=3600)
    wall = time.perf_counter() - t
    if "--json" not in args:
        return wall, None
    if proc.returncode != 0:
        raise RuntimeError(f"jifem {' '.join(args)} failed:\n{proc.stderr[-2000:]}")
    return wall, json.loads(proc.stdout.strip().splitlines()[-1])


def _median(values):
    values = [v for v in values if v is not None]
    return statistics.median(values) if values else None


def time_command(name: str, args, repeats: int, state: str) -> dict:
    walls, secs, comps = [], [], []
    with tempfile.TemporaryDirectory(prefix="jifem-cache-") as warm_dir:
        if state == "warm":
            run_once(args, warm_dir)  # fills the cache
        for _ in range(repeats):
            with tempfile.TemporaryDirectory(prefix="jifem-cache-") as cold_dir:
                wall, out = run_once(args, warm_dir if state == "warm" else cold_dir)
            walls.append(wall)
            secs.append(out.get("seconds") if out else None)
            comps.append(out.get("compile_seconds") if out else None)
    wall, sec, comp = _median(walls), _median(secs), _median(comps)
    startup = None if sec is None else wall - sec
    share = None if startup is None else (startup + (comp or 0.0)) / wall
    return dict(bench="startup", command=name, state=state, args=" ".join(args), wall_s=wall,
                seconds=sec, compile_s=comp, startup_s=startup, startup_share=share,
                walls=walls)


def import_time(repeats: int) -> dict:
    code = "import sys, jifem.cli; print(int('jax' in sys.modules))"
    walls, flag = [], None
    for _ in range(repeats):
        t = time.perf_counter()
        out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
        walls.append(time.perf_counter() - t)
        flag = out.stdout.strip() == "1"
    return dict(bench="startup", command="import jifem.cli", state="-", import_s=_median(walls),
                jax_imported=flag, walls=walls)


def main(argv=None) -> int:
    p = C.parser(__doc__.split("\n\n")[0])
    p.add_argument("--commands", default=None,
                   help=f"comma-separated from {','.join(COMMANDS)} (default by size)")
    p.add_argument("--searches", choices=("default", "tiny"), default=None,
                   help="sizes of the place commands: the defaults, or tiny ones (the same "
                        "programs, small sizes: start-up and compilation dominate); default: "
                        "tiny at --size tiny, else the defaults")
    a = p.parse_args(argv)
    cfg = SIZES[a.size]
    repeats = a.repeats or cfg["repeats"]
    names = a.commands.split(",") if a.commands else cfg["commands"]
    out = a.out or (None if a.size == "tiny" else os.path.join(
        os.path.dirname(os.path.abspath(__file__)), "results", f"startup_{a.size}.jsonl"))
    C.setup_jax()
    rep = C.Reporter("startup", a.size, out)
    r = import_time(repeats)
    rep.emit(impl="import", case="import jifem.cli", median_s=r["import_s"], compile_s=0.0,
             ratio=1.0, jax_imported=r["jax_imported"], walls=r["walls"])
    for name in names:
        tiny = (a.searches or ("tiny" if a.size == "tiny" else "default")) == "tiny"
        args = COMMANDS[name] + (TINY.get(name, []) if tiny else [])
        cold = None
        for state in ("cold", "warm"):
            r = time_command(name, args, repeats, state)
            wall = r.pop("wall_s")
            cold = wall if state == "cold" else cold
            rep.emit(impl=state, case=name, median_s=wall, compile_s=r.pop("compile_s") or 0.0,
                     ratio=cold / wall, **{k: v for k, v in r.items()
                                           if k not in ("bench", "command", "state")})
    return 0


if __name__ == "__main__":
    sys.exit(main())
