"""How the forward solve and the inverse-operator build scale with the number of elements.

Forward: the paper's cantilever meshed with n = 10 .. 800 elements, load A.
- ``jifem-build``: jifem.forward.build_model (numpy checks + jitted assembly and Cholesky);
- ``jifem-solve``: jitted jifem.forward.solve (loads, triangular solves, end forces, fields);
- ``numpy-solve``: baseline, np.linalg.solve of the reduced stiffness (jifem's assembled K,
  supported dof removed) for the same load vector (``ratio`` = numpy time / jifem time);
- ``scipy-cho``: scipy.linalg.cho_factor + cho_solve of the same system;
- ``scipy-banded``: scipy.linalg.solveh_banded on the same system stored as a band (a line of
  beam elements has half-bandwidth 11 in node order): what a sparse/banded forward solver costs.

Inverse: the cantilever as k = 1 .. 32 inverse elements, the C3 pattern (6 gratings, "end" fit)
on each; G maps 6 k gratings to 6 (k + 1) nodal dof.
- ``jifem-G-build``: jifem.inverse.build_operator, first call (``compile_s``) and again
  (``median_s``, the compiled build reused for the same topology);
- ``numpy-G-build``: baseline, the same G in numpy from jifem's element matrices (per member a
  solve of the fit for all gratings at once, station strains, assembly, one solve of K);
- ``break_even_samples``: G build time / one numpy per-sample reconstruction (bench_realtime's
  ``numpy-solve``): after that many samples, building G has paid for itself.

Figures: figures/forward_scaling.png, figures/inverse_scaling.png.

BLAS runs single-threaded here (OPENBLAS_NUM_THREADS etc. default to 1, set before numpy loads;
override them in the environment): on a shared 2-core machine multi-threaded OpenBLAS spins on
busy cores and a 150x150 solve then takes 0.1 s instead of 0.2 ms. jax's CPU LAPACK calls go
through the same library, so both sides get the same setting.

    python benchmarks/bench_scaling.py --size small
"""

from __future__ import annotations

import os
import sys
import time

for _v in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_v, "1")

import numpy as np  # noqa: E402

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import _common as C  # noqa: E402
from bench_realtime import NumpySolve  # noqa: E402

SIZES = {
    "tiny": dict(elements=(10,), inverse=(2,), repeats=3),
    "small": dict(elements=(10, 25, 50, 100, 200, 400, 800), inverse=(1, 2, 4, 8, 16, 32), repeats=5),
    "full": dict(elements=(10, 25, 50, 100, 200, 400, 800, 1600), inverse=(1, 2, 4, 8, 16, 32, 64),
                 repeats=7),
}


def numpy_G(ns: NumpySolve) -> np.ndarray:
    n_sites = sum(g.size for g in ns.groups)
    R = np.zeros((ns.n_dof, n_sites))
    for m, g in enumerate(ns.groups):
        P = np.linalg.solve(ns.A[m], np.eye(g.size)) if ns.square[m] else np.linalg.pinv(ns.A[m])
        E = np.einsum("xkp,ps->xks", ns.H[m], P)
        R[np.ix_(ns.dofs[m], g)] += np.einsum("ixk,xks->is", ns.s[m], E)
    G = np.zeros_like(R)
    G[ns.free] = np.linalg.solve(ns.K_ff, R[ns.free])
    return G


def main(argv=None) -> int:
    args = C.parser(__doc__.splitlines()[0]).parse_args(argv)
    jax = C.setup_jax()
    import scipy.linalg as sl  # noqa: PLC0415

    from jifem import paper  # noqa: PLC0415
    from jifem.forward import (assemble_loads, assemble_stiffness, build_model,  # noqa: PLC0415
                               solve)
    from jifem.frame import free_dofs  # noqa: PLC0415
    from jifem.inverse import build_operator  # noqa: PLC0415
    from jifem.paper import cantilever_loads, paper_cantilever  # noqa: PLC0415
    from jifem.sensors import make_sites  # noqa: PLC0415

    cfg = SIZES[args.size]
    repeats = args.repeats or cfg["repeats"]
    rep = C.Reporter("scaling", args.size, args.out)
    fwd: dict[str, list] = {"jifem build_model": [], "jifem solve": [], "numpy solve (dense)": [],
                            "scipy cho_factor+solve": [], "scipy solveh_banded": []}
    for n in cfg["elements"]:
        frame = paper_cantilever(n)
        loads = cantilever_loads(frame, "A")
        t0 = time.perf_counter()
        model = jax.block_until_ready(build_model(frame))
        build_first = time.perf_counter() - t0
        bt = []
        for _ in range(max(1, repeats // 2)):
            t0 = time.perf_counter()
            jax.block_until_ready(build_model(frame))
            bt.append(time.perf_counter() - t0)
        build_s = float(np.median(bt))
        comp, solve_s, sol = C.time_jax(lambda: solve(model, loads), repeats,
                                        min_time=0.0 if args.size == "tiny" else 0.3)
        K = np.asarray(assemble_stiffness(frame))
        f = np.asarray(assemble_loads(frame, loads))
        free = free_dofs(frame)
        Kf, ff = K[np.ix_(free, free)], f[free]
        mt = 0.0 if args.size == "tiny" else 0.3
        np_s, u = C.time_numpy(lambda: np.linalg.solve(Kf, ff), repeats, min_time=mt)
        sp_s, _ = C.time_numpy(lambda: sl.cho_solve(sl.cho_factor(Kf), ff), repeats, min_time=mt)
        rr, cc = np.nonzero(Kf)
        bw = int(np.max(np.abs(rr - cc)))
        ab = np.zeros((bw + 1, Kf.shape[0]))
        for d in range(bw + 1):  # upper form: ab[bw - d, j] = K[j - d, j]
            ab[bw - d, d:] = np.diagonal(Kf, d)
        sb_s, ub = C.time_numpy(lambda: sl.solveh_banded(ab, ff), repeats, min_time=mt)
        err = float(np.max(np.abs(u - np.asarray(sol.displacements).reshape(-1)[free])))
        common = dict(case=f"forward cantilever, load A", elements=n, batch=n, n_dof=int(free.size),
                      repeats=repeats)
        rep.emit(impl="numpy-solve", median_s=np_s, compile_s=0.0, ratio=1.0, **common)
        rep.emit(impl="scipy-cho", median_s=sp_s, compile_s=0.0, ratio=np_s / sp_s, **common)
        rep.emit(impl="scipy-banded", median_s=sb_s, compile_s=0.0, ratio=np_s / sb_s,
                 half_bandwidth=bw, max_abs_diff=float(np.max(np.abs(ub - u))), **common)
        rep.emit(impl="jifem-build", median_s=build_s, compile_s=build_first, ratio=np_s / build_s,
                 **common)
        rep.emit(impl="jifem-solve", median_s=solve_s, compile_s=comp, ratio=np_s / solve_s,
                 max_abs_diff=err, **common)
        for k, v in zip(fwd, (build_s, solve_s, np_s, sp_s, sb_s)):
            fwd[k].append(v)

    inv: dict[str, list] = {"jifem build_operator (compiled)": [], "jifem build_operator (first call)": [],
                            "numpy G build": [], "numpy one-sample solve": []}
    rows = np.asarray(paper.LAYOUTS["C3"], float)
    for k in cfg["inverse"]:
        frame = paper_cantilever(k)
        Lm = paper.LENGTH / k
        x = np.concatenate([rows[:, 0] * Lm for _ in range(k)])
        th = np.tile(np.deg2rad(rows[:, 1]), k)
        be = np.tile(np.deg2rad(rows[:, 2]), k)
        sites = make_sites(x, th, be, np.repeat(np.arange(k), rows.shape[0]))
        t0 = time.perf_counter()
        op = jax.block_until_ready(build_operator(frame, sites, "end"))
        first = time.perf_counter() - t0
        _, med, op = C.time_jax(lambda: build_operator(frame, sites, "end"), repeats)
        ns = NumpySolve(frame, sites, "end")
        np_s, Gn = C.time_numpy(lambda: numpy_G(ns), repeats)
        eps = np.random.default_rng(0).standard_normal((50, x.size)) * 1e-4
        one_s = C.time_numpy(lambda: ns.loop(eps), 3)[0] / eps.shape[0]
        G = np.asarray(op.G)
        rel = float(np.max(np.abs(Gn - G)) / np.max(np.abs(G)))
        common = dict(case="inverse cantilever, C3 per element", inverse_elements=k, batch=k,
                      n_sites=int(x.size), n_dof=int(G.shape[0]), repeats=repeats)
        rep.emit(impl="numpy-G-build", median_s=np_s, compile_s=0.0, ratio=1.0,
                 break_even_samples=np_s / one_s, max_rel_diff=rel, **common)
        rep.emit(impl="jifem-G-build", median_s=med, compile_s=first, ratio=np_s / med,
                 break_even_samples=med / one_s, **common)
        rep.emit(impl="numpy-one-sample", median_s=one_s, compile_s=0.0, ratio=np_s / one_s, **common)
        for key, v in zip(inv, (med, first, np_s, one_s)):
            inv[key].append(v)

    fig_dir = C.figures_dir(args.figures)
    if fig_dir and args.size != "tiny":
        env = f"{rep.env['device']}, {rep.env['dtype']}"
        p1 = C.save_scaling(os.path.join(fig_dir, "forward_scaling.png"), np.array(cfg["elements"]),
                            {k: np.array(v) for k, v in fwd.items()}, xlabel="forward elements",
                            ylabel="time (s)", title=f"forward cantilever, load A ({env})")
        p2 = C.save_scaling(os.path.join(fig_dir, "inverse_scaling.png"), np.array(cfg["inverse"]),
                            {k: np.array(v) for k, v in inv.items()}, xlabel="inverse elements",
                            ylabel="time (s)", title=f"inverse operator G build ({env})")
        C.note(f"wrote {p1}, {p2}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
