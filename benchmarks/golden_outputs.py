"""Golden outputs for refactors: run every interface command of the CLI (`--json` outputs, the
`sense` examples, `jifem paper --quick`'s results.json) and store them, or compare a new run with
stored ones (numbers to a relative tolerance; wall times and compile times ignored).

    python benchmarks/golden_outputs.py capture DIR      # before the change
    python benchmarks/golden_outputs.py compare DIR      # after: names every difference

Not a benchmark of speed (no timing is compared); the commands are the ones a refactor must keep
equal (docs/architecture.md). Each runs in a subprocess, two at a time.
"""

from __future__ import annotations

import argparse
import concurrent.futures as cf
import csv
import io
import json
import math
import os
import pathlib
import subprocess
import sys
import tempfile

ROOT = pathlib.Path(__file__).resolve().parents[1]
WING = "examples/wing-frame"
SMALL_MODEL = ["--swarms", "1", "--particles", "8", "--iterations", "5", "--refine-steps", "5",
               "--rounds", "1", "--candidates", "2", "--draws", "200", "--report-draws", "200"]

#: name -> argv after "jifem" (JSON on stdout), or ("csv", argv) for sense (CSV on stdout).
COMMANDS = {
    "table1": ["table1", "--json"],
    "forward_A": ["forward", "--case", "A", "--json"],
    "forward_C_C4": ["forward", "--case", "C", "--layout", "C4", "--json"],
    "reconstruct_B_C3": ["reconstruct", "--case", "B", "--layout", "C3", "--json"],
    "reconstruct_C_C4_noise": ["reconstruct", "--case", "C", "--layout", "C4",
                               "--uncertainty", "noise", "--json"],
    "robustness_A_C3": ["robustness", "--case", "A", "--layout", "C3", "--draws", "500",
                        "--seed", "1", "--json"],
    "robustness_model_C4": ["robustness", "--model", f"{WING}/model.toml", "--layout", "C4",
                            "--draws", "200", "--seed", "1", "--json"],
    "robustness_model_layout24": ["robustness", "--model", f"{WING}/model.toml", "--layout",
                                  f"{WING}/layout-24.json", "--draws", "200", "--json"],
    "place_gap_end": ["place", "--form", "end", "--sensors", "6", "--criterion", "gap",
                      "--swarms", "32", "--seed", "0", "--json"],
    "place_cond_end": ["place", "--form", "end", "--sensors", "7", "--criterion", "cond",
                       "--swarms", "16", "--report-draws", "200", "--seed", "0", "--json"],
    "place_robust_end": ["place", "--form", "end", "--sensors", "6", "--criterion", "robust",
                         "--seed", "0", "--json"],
    "place_robust_distributed": ["place", "--form", "distributed", "--sensors", "8",
                                 "--criterion", "robust", "--iterations", "30", "--draws",
                                 "1000", "--seed", "0", "--json"],
    # The defaults of f7d4b96 as flags (--model's x bounds and forms became the search's).
    "place_model_spar": ["place", "--model", f"{WING}/model-spar.toml", "--gratings", "18",
                         "--criterion", "robust", "--seed", "0", "--json", "--x-bounds",
                         "0.2,0.8", "--forms", "model", *SMALL_MODEL],
    "sense_cantilever": ("csv", ["sense", "examples/cantilever/model.toml",
                                 "examples/cantilever/strains.csv", "-o", "-",
                                 "--uncertainty"]),
    "sense_wing": ("csv", ["sense", f"{WING}/model.toml", f"{WING}/strains.csv", "-o", "-"]),
    "paper_quick": ("paper", ["paper", "--quick"]),
}

#: Keys whose values are wall or compile times (not compared).
TIMES = ("seconds", "search_seconds", "compile_seconds", "elapsed", "wall")


def _run(name, spec, out_dir: pathlib.Path):
    kind, argv = ("json", spec) if isinstance(spec, list) else spec
    env = dict(os.environ, JIFEM_NO_CACHE="1", MPLBACKEND="Agg")
    cmd = [sys.executable, "-m", "jifem", *argv]
    with tempfile.TemporaryDirectory() as tmp:
        if kind == "paper":
            cmd += ["--out", str(pathlib.Path(tmp) / "r")]
        if kind == "csv":
            cmd = [str(pathlib.Path(tmp) / "o.csv") if a == "-" else a for a in cmd]
        p = subprocess.run(cmd, cwd=ROOT, env=env, capture_output=True, text=True)
        if p.returncode != 0:
            return name, f"exit {p.returncode}: {p.stderr[-2000:]}"
        if kind == "json":
            data = json.loads(p.stdout)
        elif kind == "csv":
            data = list(csv.reader(io.StringIO((pathlib.Path(tmp) / "o.csv").read_text())))
        else:
            data = json.loads((pathlib.Path(tmp) / "r" / "results.json").read_text())
    (out_dir / f"{name}.json").write_text(json.dumps(data, indent=1, sort_keys=True))
    return name, "ok"


def _num(v):
    try:
        return float(v)
    except (TypeError, ValueError):
        return None


def diff(a, b, path="", rtol=1e-9, atol=1e-12, out=None):
    """Differences between two JSON trees (numbers to rtol/atol, times skipped)."""
    out = [] if out is None else out
    if isinstance(a, dict) and isinstance(b, dict):
        for k in sorted(set(a) | set(b)):
            if k in TIMES or k.endswith("_seconds"):
                continue
            if k not in a or k not in b:
                out.append(f"{path}/{k}: only in {'new' if k in b else 'old'}")
            else:
                diff(a[k], b[k], f"{path}/{k}", rtol, atol, out)
    elif isinstance(a, list) and isinstance(b, list):
        if len(a) != len(b):
            out.append(f"{path}: length {len(a)} -> {len(b)}")
        for i, (x, y) in enumerate(zip(a, b)):
            diff(x, y, f"{path}[{i}]", rtol, atol, out)
    else:
        x, y = _num(a), _num(b)
        if x is not None and y is not None:
            same = (x == y or (math.isnan(x) and math.isnan(y))
                    or abs(x - y) <= atol + rtol * max(abs(x), abs(y)))
            if not same:
                out.append(f"{path}: {a} -> {b}")
        elif a != b:
            out.append(f"{path}: {a!r} -> {b!r}")
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("mode", choices=("capture", "compare"))
    ap.add_argument("dir")
    ap.add_argument("--only", default=None, help="comma-separated names")
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--rtol", type=float, default=1e-9)
    args = ap.parse_args(argv)
    names = list(COMMANDS) if args.only is None else args.only.split(",")
    base = pathlib.Path(args.dir)
    target = base if args.mode == "capture" else pathlib.Path(tempfile.mkdtemp(prefix="golden-"))
    target.mkdir(parents=True, exist_ok=True)
    with cf.ThreadPoolExecutor(args.jobs) as ex:
        for name, status in ex.map(lambda n: _run(n, COMMANDS[n], target), names):
            print(f"{name}: {status}", flush=True)
    if args.mode == "capture":
        return 0
    bad = 0
    for name in names:
        old, new = base / f"{name}.json", target / f"{name}.json"
        if not (old.exists() and new.exists()):
            print(f"{name}: missing ({old.exists()=}, {new.exists()=})")
            bad += 1
            continue
        d = diff(json.loads(old.read_text()), json.loads(new.read_text()), rtol=args.rtol)
        print(f"{name}: {'equal' if not d else f'{len(d)} difference(s)'}")
        for line in d[:20]:
            print("   ", line)
        bad += bool(d)
    return 1 if bad else 0


if __name__ == "__main__":
    raise SystemExit(main())
