"""Benchmark of jifem.eig.eigvals: evaluations per second of the eigenvalue gap, and accuracy.

Standalone: ``python benchmarks/bench_eigvals.py --size tiny|small|full``. Prints one JSON line per
measurement. Speed lines (``bench="eig_gap_speed"``) compare, in the same run and on the same
matrices, the jifem kernel (``method="jifem_qr"``), ``jnp.linalg.eigvals`` under jit
(``"jnp_lapack"``) and numpy's batched ``np.linalg.eigvals`` on a (B, m, m) array (``"numpy"``):
each is the full gap evaluation, min over pairs of |w_j - w_k|. ``median_s`` is the median of
several steady-state repeats, ``compile_s`` the first call minus one steady call.
``--devices N`` adds numpy in N threads (``numpy_threads``) and the kernel under ``shard_map`` over
N CPU devices (``jifem_qr_sharded``); ``devices`` in each line says how many the rate used. Accuracy
lines (``bench="eig_gap_accuracy"``, ``--size full`` or ``--accuracy N``) give the fraction of random
layouts whose gap agrees with LAPACK to 1e-9 relative, the fraction flagged unconverged, and the
fraction both wrong and unflagged, plus LAPACK's own reproducibility (LAPACK on A^T vs on A), and
the first-order error bound of the gap (``jifem.eig.gap_error_bound``): the fraction of layouts where
two correct solvers may differ beyond 1e-9 (twice the bound exceeds it), the fraction wrong beyond
1e-9 although the bound says they should agree, and the largest disagreement over the bound.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import time

sys.path.insert(1, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))  # repo root

import jax  # noqa: E402

jax.config.update("jax_enable_x64", True)


def _devices_arg(argv) -> int:
    """``--devices N`` read before JAX starts (the CPU device count is fixed at start-up)."""
    for i, arg in enumerate(argv):
        if arg == "--devices" and i + 1 < len(argv):
            return int(argv[i + 1])
        if arg.startswith("--devices="):
            return int(arg.split("=", 1)[1])
    return 1


N_DEVICES = _devices_arg(sys.argv[1:])
if N_DEVICES > 1:
    jax.config.update("jax_num_cpu_devices", N_DEVICES)

import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402

from jifem.eig import eigvals, gap_error_bound, min_gap  # noqa: E402
from jifem import paper  # noqa: E402
from jifem.section_fits import sensor_matrix, shear_ratios  # noqa: E402

# --- application-like matrices: the library's own sensor map on the paper's tube -------------
_M_Y, _M_Z = shear_ratios(paper.section(), paper.material())


def random_layouts(rng, n, form):
    """n random layouts (x ~ U[132, 528] mm, one gauge at 45 deg) -> (n, form, form)."""
    x = rng.uniform(132, 528, (n, form))
    th = rng.uniform(-np.pi, np.pi, (n, form))
    b = np.zeros((n, form))
    b[np.arange(n), rng.integers(0, form, n)] = np.pi / 4
    return np.asarray(sensor_matrix(x, th, b, "end" if form == 6 else "distributed",
                                    radius=paper.RADIUS, nu=paper.POISSON, m_y=_M_Y, m_z=_M_Z))


def gap_np(w):
    d = np.abs(w[..., :, None] - w[..., None, :])
    iu = np.triu_indices(w.shape[-1], 1)
    return d[..., iu[0], iu[1]].min(-1)


def _time(fn, repeats):
    """(compile_s, median_s) of a blocking callable."""
    t0 = time.perf_counter()
    fn()
    first = time.perf_counter() - t0
    ts = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t0)
    med = statistics.median(ts)
    return max(first - med, 0.0), med


def _emit(**kw):
    print(json.dumps(kw), flush=True)


def speed(size, form, batch, repeats, methods):
    rng = np.random.default_rng(batch + form)
    a_np = random_layouts(rng, batch, form)
    a = jnp.asarray(a_np)
    common = dict(
        bench="eig_gap_speed", size=size, batch=batch, m=form, device=str(jax.devices()[0]),
        jax_version=jax.__version__, dtype="float64",
    )  # fmt: skip
    res = {}
    _, t_np = _time(lambda: gap_np(np.linalg.eigvals(a_np)), repeats)
    res["numpy"] = (0.0, t_np)
    if "jnp_lapack" in methods:
        f = jax.jit(lambda x: min_gap(jnp.linalg.eigvals(x)))
        res["jnp_lapack"] = _time(lambda: f(a).block_until_ready(), repeats)
    if "jifem_qr" in methods:
        g = jax.jit(lambda x: (lambda w, ok: (min_gap(w), ok))(*eigvals(x)))
        res["jifem_qr"] = _time(lambda: jax.block_until_ready(g(a)), repeats)
    if N_DEVICES > 1:
        res.update(_on_cores(a_np, repeats))
    for method, (c, med) in res.items():
        _emit(
            **common, method=method, devices=N_DEVICES if method in _MULTI else 1,
            evals_per_s=batch / med, ratio_vs_numpy=t_np / med,
            ratio_vs_jnp_lapack=(res["jnp_lapack"][1] / med) if "jnp_lapack" in res else None,
            compile_s=c, median_s=med,
        )  # fmt: skip


_MULTI = ("numpy_threads", "jifem_qr_sharded")


def _on_cores(a_np, repeats):
    """The same gap on N cores: numpy in N threads (LAPACK releases the GIL) and the jifem kernel
    under ``shard_map`` over N CPU devices. jnp LAPACK is not sharded: a geev program on several
    host devices hangs (docs/placement.md), and it did so here too."""
    from concurrent.futures import ThreadPoolExecutor  # noqa: PLC0415
    from jax.sharding import Mesh, NamedSharding, PartitionSpec  # noqa: PLC0415

    devs = jax.devices()[:N_DEVICES]
    if len(a_np) % len(devs):
        raise SystemExit(f"--devices {len(devs)} must divide the batch {len(a_np)}")
    res = {}
    with ThreadPoolExecutor(len(devs)) as pool:
        parts = np.split(a_np, len(devs))
        res["numpy_threads"] = _time(
            lambda: list(pool.map(lambda x: gap_np(np.linalg.eigvals(x)), parts)), repeats)
    mesh = Mesh(np.array(devs), ("batch",))
    spec = PartitionSpec("batch")
    a = jax.device_put(jnp.asarray(a_np), NamedSharding(mesh, spec))
    # check_vma=False: the kernel's loop carries start as unsharded constants (no collectives)
    f = jax.jit(jax.shard_map(lambda x: min_gap(eigvals(x)[0]), mesh=mesh, in_specs=spec,
                              out_specs=spec, check_vma=False))  # fmt: skip
    res["jifem_qr_sharded"] = _time(lambda: jax.block_until_ready(f(a)), repeats)
    return res


def accuracy(size, form, n):
    rng = np.random.default_rng(1000 + form)
    a = random_layouts(rng, n, form)
    w, ok = eigvals(jnp.asarray(a))
    w, ok = np.asarray(w), np.asarray(ok)
    ref = np.linalg.eigvals(a)
    g, g_ref = gap_np(w), gap_np(ref)
    g_t = gap_np(np.linalg.eigvals(np.swapaxes(a, -1, -2)))
    rel = np.abs(g - g_ref) / g_ref
    agree = rel <= 1e-9
    # first-order error bound of the gap (jifem.eig.gap_error_bound), in chunks to bound memory
    bound_fn = jax.jit(gap_error_bound)
    step = min(n, 10_000)
    bound = np.concatenate([np.asarray(bound_fn(jnp.asarray(a[i:i + step]), jnp.asarray(w[i:i + step])))
                            for i in range(0, n, step)])  # fmt: skip
    uncertain = 2 * bound > 1e-9 * g_ref  # two correct solvers may differ beyond 1e-9 here
    _emit(
        bench="eig_gap_accuracy", size=size, batch=n, m=form, method="jifem_qr",
        frac_agree_1e9=float(agree.mean()), frac_flagged=float((~ok).mean()),
        frac_wrong_unflagged=float((~agree & ok).mean()),
        frac_agree_1e6=float((rel <= 1e-6).mean()), max_rel_unflagged=float(rel[ok].max()),
        frac_bound_uncertain_1e9=float(uncertain.mean()),
        frac_wrong_not_flagged_by_bound=float((~agree & ok & ~uncertain).mean()),
        max_diff_over_bound=float(np.max(np.abs(g - g_ref)[ok] / bound[ok])),
        lapack_AT_vs_A_frac_agree_1e9=float((np.abs(g_t - g_ref) <= 1e-9 * g_ref).mean()),
        median_diff_over_bound=float(np.median(np.abs(g - g_ref)[ok] / bound[ok])),
        abs_eig_median_min_max=[float(np.median(np.abs(ref).min(-1))),
                                float(np.median(np.abs(ref).max(-1)))],
        device=str(jax.devices()[0]), jax_version=jax.__version__, dtype="float64",
    )  # fmt: skip


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--size", choices=["tiny", "small", "full"], default="small")
    p.add_argument("--accuracy", type=int, default=None, help="layouts per form for accuracy")
    p.add_argument("--forms", default=None, help="comma-separated m values (default by size)")
    p.add_argument("--devices", type=int, default=1,
                   help="also time numpy in N threads and the kernel sharded over N CPU devices")
    args = p.parse_args(argv)
    batches = {"tiny": [1000], "small": [1000, 10_000, 100_000],
               "full": [1000, 10_000, 100_000, 1_000_000]}[args.size]  # fmt: skip
    forms = [6] if args.size == "tiny" else [6, 8]
    if args.forms:
        forms = [int(f) for f in args.forms.split(",")]
    repeats = 3 if args.size == "tiny" else 5
    for form in forms:
        for batch in batches:
            methods = ["jifem_qr", "jnp_lapack"]
            speed(args.size, form, batch, repeats if batch < 1_000_000 else 3, methods)
    n_acc = args.accuracy if args.accuracy is not None else (100_000 if args.size == "full" else 0)
    if n_acc:
        for form in forms:
            accuracy(args.size, form, n_acc)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
