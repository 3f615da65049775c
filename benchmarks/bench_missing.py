"""Gratings not read: ``jifem sense --missing reconstruct`` against the same file complete.

The model: the wing with one inverse member over the main spar and the 24 gratings chosen on it
(``examples/wing-frame/model-spar.toml``, ``layout-24-spar.json``; end form, 6 parameters). A
strain file of N samples (random strains, 300 microstrain rms) is written twice: complete, and
with 1 % of its cells empty at random. Both go through :func:`jifem.io.strain_csv.sense` (the
whole file: read, strains, operator, write; alternated, the fastest of 2 runs each at ``small``;
every run's time and the load average before and after, ``runs_s``, ``load_before``,
``load_after``: the machine is shared), the complete one as it always did (one operator),
the other with ``missing="reconstruct"`` (the samples grouped by their pattern of missing
gratings, one operator per pattern, :mod:`jifem.inverse.patterns`). Reported: samples per second
of each, their ratio (target >= 0.5), the number of patterns, and the check that every sample's
output equals a reconstruction from a model WITHOUT that sample's missing gratings
(``max_rel_diff``, largest |difference| over the largest |output|, in memory (``_memory``) and as
written to 10 digits (``_csv``); target 1e-9).

    python benchmarks/bench_missing.py --size small    # the issue's 200,000 samples
"""

from __future__ import annotations

import csv
import os
import sys
import tempfile
import time

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import _common as C  # noqa: E402

SIZES = {"tiny": 2000, "small": 200_000, "full": 200_000}
REPEATS = {"tiny": 1, "small": 2, "full": 3}
FRACTION = 0.01
TARGET_RATIO = 0.5
TARGET_DIFF = 1e-9


def write_file(path, names, micro, holes=None):
    with open(path, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(names)
        for k, row in enumerate(micro):
            cells = [f"{v:.6f}" for v in row]
            if holes is not None:
                for j in np.flatnonzero(holes[k]):
                    cells[j] = ""
            w.writerow(cells)


def read_outputs(path, n_out):
    with open(path, newline="") as fh:
        r = csv.reader(fh)
        next(r)
        return np.asarray([row[1:1 + n_out] for row in r], float)


def main(argv=None) -> int:
    args = C.parser(__doc__.splitlines()[0]).parse_args(argv)
    C.setup_jax()
    from jifem.io.model_file import model_operator, output_columns  # noqa: PLC0415
    from jifem.io.model_writer import write_model  # noqa: PLC0415
    from jifem.io.strain_csv import apply_patterns, missing_patterns, sense  # noqa: PLC0415
    from jifem.inverse.patterns import group_patterns  # noqa: PLC0415
    from jifem.sensors import Sites  # noqa: PLC0415

    n = SIZES[args.size]
    rep = C.Reporter("missing", args.size, args.out)
    model = C.wing_spar_24()
    n_sites = len(model.names)
    rng = np.random.default_rng(0)
    micro = rng.normal(scale=300.0, size=(n, n_sites))
    holes = rng.random((n, n_sites)) < FRACTION
    tmp = tempfile.mkdtemp(prefix="jifem-bench-missing-")
    mpath = os.path.join(tmp, "model.toml")
    write_model(model, mpath)
    full, gaps = os.path.join(tmp, "complete.csv"), os.path.join(tmp, "missing.csv")
    write_file(full, model.names, micro)
    write_file(gaps, model.names, micro, holes)
    n_out = len(output_columns(model))
    # warm-up: the operator's and the patterns' fits compile once per process
    warm = os.path.join(tmp, "warm.csv")
    write_file(warm, model.names, micro[:50], holes[:50])
    sense(mpath, warm, os.path.join(tmp, "w.csv"), progress=False, missing="reconstruct")
    times = {"complete": [], "missing": []}
    load_before = os.getloadavg()
    for _ in range(REPEATS[args.size]):  # alternated, the fastest of each: the machine is shared
        for what, src, kw in (("complete", full, {}),
                              ("missing", gaps, {"missing": "reconstruct"})):
            t0 = time.perf_counter()
            sense(mpath, src, os.path.join(tmp, f"out-{what}.csv"), progress=False, **kw)
            times[what].append(time.perf_counter() - t0)
    load_after = os.getloadavg()
    runs = {k: [round(t, 3) for t in v] for k, v in times.items()}
    times = {k: min(v) for k, v in times.items()}
    ratio = times["complete"] / times["missing"]
    # the check: every sample against a model without its missing gratings
    op = model_operator(model)
    Gall = np.concatenate([np.asarray(op.G), np.asarray(op.G_points).reshape(-1, n_sites)])
    eps = np.where(holes, np.nan, np.round(micro, 6) * 1e-6)
    u_mem, status = apply_patterns(missing_patterns(model, Gall), eps, None, model.names)
    u_csv = read_outputs(os.path.join(tmp, "out-missing.csv"), n_out)
    patterns, inverse = group_patterns(holes)
    want = np.empty_like(u_mem)
    t0 = time.perf_counter()
    s = model.sites
    for k, pat in enumerate(patterns):
        rows = np.flatnonzero(inverse == k)
        keep = ~pat
        red = model._replace(sites=Sites(x=s.x[keep], theta=s.theta[keep], beta=s.beta[keep],
                                         member=s.member[keep]),
                             names=tuple(np.asarray(model.names)[keep]))
        try:
            o = model_operator(red)
        except ValueError:  # unobservable without them: NaN, as sense writes
            want[rows] = np.nan
            continue
        G = np.concatenate([np.asarray(o.G), np.asarray(o.G_points).reshape(-1, keep.sum())])
        want[rows] = eps[np.ix_(rows, np.flatnonzero(keep))] @ G.T
    reduced_s = time.perf_counter() - t0
    scale = np.nanmax(np.abs(want))
    same_nan = bool(np.array_equal(np.isnan(want), np.isnan(u_mem)))
    d_mem = float(np.nanmax(np.abs(u_mem - want)) / scale)
    d_csv = float(np.nanmax(np.abs(u_csv - want)) / scale)
    common = dict(case="wing-spar-24", model="wing spar, 24 gratings (layout-24-spar.json)",
                  samples=n,
                  n_sites=n_sites, n_out=n_out, fraction_missing=FRACTION,
                  runs_s=runs, load_before=list(load_before), load_after=list(load_after))
    rep.emit(impl="sense-complete", median_s=times["complete"], compile_s=0.0,
             rate=n / times["complete"], **common)
    rep.emit(impl="sense-missing-reconstruct", median_s=times["missing"], compile_s=0.0,
             rate=n / times["missing"], ratio=ratio, target_ratio=TARGET_RATIO,
             target_met=bool(ratio >= TARGET_RATIO), patterns=len(patterns),
             samples_with_missing=int(holes.any(axis=1).sum()),
             unobservable=sum(str(v).startswith("unobservable") for v in status),
             max_rel_diff_memory=d_mem, max_rel_diff_csv=d_csv, same_nan=same_nan,
             target_diff=TARGET_DIFF, diff_met=bool(d_mem <= TARGET_DIFF and same_nan),
             reduced_models_s=reduced_s, **common)
    return 0


if __name__ == "__main__":
    sys.exit(main())
