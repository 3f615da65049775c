"""Two trees of jifem side by side on the default gap command: ``jifem place --criterion gap``
with its defaults and with ``--threshold T`` (the time to a target), seeds one after another,
the two trees alternating (so that the machine's load falls on both alike).

Each tree gets its own persistent cache and program store, filled by one first command of each
kind (seed 9) before the timed ones; every timed command is a second command with the store warm,
as a user's is. One JSON line per command: ``tree`` ("old" or "new"), ``commit``, ``form``,
``seed``, ``mode`` ("default" or "target"), ``target``, ``best``, ``seconds`` (the command as
it reports itself: the interpreter's start apart), ``search_seconds``, ``compile_seconds``,
``evaluations``, ``wall_s``.

    git worktree add /tmp/old <commit>
    python benchmarks/ab_gap_commands.py --old /tmp/old --form end --target 127.998 \\
        --out benchmarks/results/gap_ab_end.jsonl
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import _common as C  # noqa: E402
from bench_time_to_quality import jifem_cmd  # noqa: E402

_ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def _commit(tree: str) -> str:
    return subprocess.run(["git", "-C", tree, "rev-parse", "--short", "HEAD"],
                          capture_output=True, text=True, check=True).stdout.strip()


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--old", required=True, help="checkout of the baseline tree")
    p.add_argument("--new", default=_ROOT, help="checkout of the tree measured (this one)")
    p.add_argument("--form", default="end", choices=("end", "distributed"))
    p.add_argument("--target", type=float, required=True,
                   help="the --threshold of the target commands (DE's best-of-four)")
    p.add_argument("--seeds", default="0,1,2,3,4")
    p.add_argument("--out", default=None, help="JSON-lines file to append to")
    args = p.parse_args(argv)
    trees = {"old": os.path.abspath(args.old), "new": os.path.abspath(args.new)}
    commits = {k: _commit(t) for k, t in trees.items()}
    modes = {"default": [], "target": ["--threshold", repr(args.target)]}
    with tempfile.TemporaryDirectory() as tmp:
        caches = {k: os.path.join(tmp, k) for k in trees}
        for k, t in trees.items():  # fill each tree's cache and store
            for extra in modes.values():
                jifem_cmd(args.form, 9, extra, caches[k], root=t)
        rows = []
        for seed in (int(s) for s in args.seeds.split(",")):
            for mode, extra in modes.items():
                for k, t in trees.items():
                    out = jifem_cmd(args.form, seed, extra, caches[k], root=t)
                    row = dict(tree=k, commit=commits[k], form=args.form, seed=seed, mode=mode,
                               target=args.target, best=out["best"], seconds=out["seconds"],
                               search_seconds=out["search_seconds"],
                               compile_seconds=out["compile_seconds"],
                               evaluations=out["evaluations"], wall_s=out["wall_s"])
                    rows.append(row)
                    print(f"{args.form} seed {seed} {mode:7s} {k}: {row['best']:.3f} in "
                          f"{row['seconds']:.2f} s", flush=True)
                    C.append_jsonl(args.out, [row])
    for mode in modes:
        for k in trees:
            s = sorted(r["seconds"] for r in rows if r["tree"] == k and r["mode"] == mode)
            print(f"{mode:7s} {k} ({commits[k]}): median {s[len(s) // 2]:.2f} s, "
                  f"{s[0]:.2f}-{s[-1]:.2f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
