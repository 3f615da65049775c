"""Binary strain records: ``jifem sense`` on an .npz record against the same record as CSV.

The model: the wing with one inverse member over the main spar and the 24 gratings chosen on it
(``examples/wing-frame/model-spar.toml``, ``layout-24-spar.json``; end form; 108 output columns:
2 nodes and 16 points x 6 dofs), as ``bench_missing.py``. A record of N samples (random strains,
300 microstrain rms, written to 6 decimals) is written twice: as CSV (``time`` and one column per
grating) and as .npz (the same numbers, float64). Each is run as a whole command, in a fresh
process: ``python -m jifem sense MODEL RECORD -o OUT --no-progress``, CSV to CSV and .npz to .npz
(and .h5 to .h5 where h5py is installed), alternated, ``repeats`` times, the median of each
(every run's time and the load average before and after: the machine is shared). The same
command on a 10-sample record gives the fixed cost of a command (start-up: imports, the model,
the operator). Reported: samples per second of each (N / median time, start-up included),
their ratio (target >= 10), and the check that the .npz output equals the CSV output
(``max_rel_diff``, over the first ``CHECK_ROWS`` rows, against the largest |output|; the CSV has
10 digits) and the operator's own (``max_rel_diff_operator``, float64).

    nice -n 10 python benchmarks/bench_binary.py --size small    # the issue's 1,000,000 samples
"""

from __future__ import annotations

import csv
import itertools
import os
import statistics
import subprocess
import sys
import tempfile
import time

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import _common as C  # noqa: E402

SIZES = {"tiny": 2_000, "small": 1_000_000, "full": 1_000_000}
REPEATS = {"tiny": 1, "small": 3, "full": 5}
TARGET_RATIO = 10.0
CHECK_ROWS = 10_000  # (all of a smaller record)


def write_csv(path, names, time_s, micro):
    with open(path, "w", newline="") as fh:
        fh.write(",".join(["time"] + list(names)) + "\n")
        np.savetxt(fh, np.column_stack([time_s, micro]), fmt=["%.4f"] + ["%.6f"] * len(names),
                   delimiter=",")


def run_sense(mpath, src, out) -> float:
    """Seconds of one whole ``jifem sense`` command."""
    path = os.pathsep.join([C._ROOT] + [p for p in [os.environ.get("PYTHONPATH")] if p])
    t0 = time.perf_counter()
    done = subprocess.run([sys.executable, "-m", "jifem", "sense", mpath, src, "-o", out,
                           "--no-progress"], stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                          text=True, env=dict(os.environ, PYTHONPATH=path))
    dt = time.perf_counter() - t0
    if done.returncode:
        raise RuntimeError(f"jifem sense {src} failed: {done.stderr[-2000:]}")
    return dt


def main(argv=None) -> int:
    p = C.parser(__doc__.splitlines()[0])
    p.add_argument("--samples", type=int, default=None, help="N (default by size)")
    args = p.parse_args(argv)
    C.setup_jax()
    from jifem.io.model_file import model_operator, output_columns  # noqa: PLC0415
    from jifem.io.model_writer import write_model  # noqa: PLC0415

    n = args.samples or SIZES[args.size]
    repeats = args.repeats or REPEATS[args.size]
    rep = C.Reporter("binary", args.size, args.out)
    model = C.wing_spar_24()
    names = list(model.names)
    rng = np.random.default_rng(0)
    micro = np.round(rng.normal(scale=300.0, size=(n, len(names))), 6)
    time_s = np.round(np.arange(n) * 1e-3, 4)
    tmp = tempfile.mkdtemp(prefix="jifem-bench-binary-")
    mpath = os.path.join(tmp, "model.toml")
    write_model(model, mpath)
    srcs = {"csv": os.path.join(tmp, "record.csv"), "npz": os.path.join(tmp, "record.npz")}
    t0 = time.perf_counter()
    write_csv(srcs["csv"], names, time_s, micro)
    np.savez(srcs["npz"], time=time_s, **{g: micro[:, j] for j, g in enumerate(names)})
    try:
        import h5py  # noqa: PLC0415

        srcs["h5"] = os.path.join(tmp, "record.h5")
        with h5py.File(srcs["h5"], "w") as f:
            f["time"] = time_s
            for j, g in enumerate(names):
                f[g] = micro[:, j]
    except ImportError:
        pass
    write_s = time.perf_counter() - t0
    sizes_mb = {k: os.path.getsize(p) / 2**20 for k, p in srcs.items()}
    small = os.path.join(tmp, "ten.csv")
    write_csv(small, names, time_s[:10], micro[:10])
    outs = {k: os.path.join(tmp, f"out.{k}") for k in srcs}
    times = {k: [] for k in srcs}
    startup = []
    load_before = os.getloadavg()
    for _ in range(repeats):  # alternated: the machine is shared
        startup.append(run_sense(mpath, small, os.path.join(tmp, "ten-out.csv")))
        for k in srcs:
            times[k].append(run_sense(mpath, srcs[k], outs[k]))
    load_after = os.getloadavg()
    med = {k: statistics.median(v) for k, v in times.items()}
    # the check: the .npz output against the CSV output's first rows and the operator's own
    cols = output_columns(model)
    z = np.load(outs["npz"])
    got = np.stack([z[c][:CHECK_ROWS] for c in cols], axis=1)
    with open(outs["csv"], newline="") as fh:
        r = csv.reader(fh)
        header = next(r)
        rows = np.asarray([row for row in itertools.islice(r, CHECK_ROWS)], float)
    k0 = header.index(cols[0])
    from_csv = rows[:, k0:k0 + len(cols)]
    op = model_operator(model)
    Gall = np.concatenate([np.asarray(op.G), np.asarray(op.G_points).reshape(-1, len(names))])
    want = micro[:CHECK_ROWS] * 1e-6 @ Gall.T
    scale = np.max(np.abs(want))
    d_csv = float(np.max(np.abs(got - from_csv)) / scale)
    d_op = float(np.max(np.abs(got - want)) / scale)
    common = dict(case="wing-spar-24", samples=n, n_sites=len(names), n_out=len(cols),
                  repeats=repeats, input_mb={k: round(v, 1) for k, v in sizes_mb.items()},
                  runs_s={k: [round(t, 2) for t in v] for k, v in times.items()},
                  startup_runs_s=[round(t, 2) for t in startup],
                  startup_median_s=statistics.median(startup), write_inputs_s=write_s,
                  load_before=list(load_before), load_after=list(load_after))
    for k in srcs:
        row = dict(impl=f"sense-{k}", median_s=med[k], compile_s=0.0, rate=n / med[k],
                   **common)
        if k != "csv":
            ratio = med["csv"] / med[k]
            row.update(ratio=ratio, target_ratio=TARGET_RATIO,
                       target_met=bool(ratio >= TARGET_RATIO))
        if k == "npz":
            row.update(max_rel_diff=d_csv, max_rel_diff_operator=d_op, check_rows=CHECK_ROWS)
        rep.emit(**row)
    for p in list(srcs.values()) + list(outs.values()):
        if os.path.exists(p):
            os.unlink(p)
    return 0


if __name__ == "__main__":
    sys.exit(main())
