"""Benchmark of jifem.eig.eigvals: evaluations per second of the eigenvalue gap, and accuracy.

Standalone: ``python benchmarks/bench_eigvals.py --size tiny|small|full``. Prints one JSON line per
measurement. Speed lines (``bench="eig_gap_speed"``) compare, in the same run and on the same
matrices, the jifem kernel (``method="jifem_qr"``), ``jnp.linalg.eigvals`` under jit
(``"jnp_lapack"``) and numpy's batched ``np.linalg.eigvals`` on a (B, m, m) array (``"numpy"``):
each is the full gap evaluation, min over pairs of |w_j - w_k|. ``median_s`` is the median of
several steady-state repeats, ``compile_s`` the first call minus one steady call. Accuracy lines
(``bench="eig_gap_accuracy"``, ``--size full`` or ``--accuracy N``) give the fraction of random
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
    for method, (c, med) in res.items():
        _emit(
            **common, method=method, evals_per_s=batch / med, ratio_vs_numpy=t_np / med,
            ratio_vs_jnp_lapack=(res["jnp_lapack"][1] / med) if "jnp_lapack" in res else None,
            compile_s=c, median_s=med,
        )  # fmt: skip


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
        device=str(jax.devices()[0]), jax_version=jax.__version__, dtype="float64",
    )  # fmt: skip


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--size", choices=["tiny", "small", "full"], default="small")
    p.add_argument("--accuracy", type=int, default=None, help="layouts per form for accuracy")
    p.add_argument("--forms", default=None, help="comma-separated m values (default by size)")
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
