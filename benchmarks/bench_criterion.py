"""Throughput of the paper's gap criterion f(A) = min_{j!=k} |lambda_j - lambda_k| (eq. 24).

The matrices are the sensor maps A of random layouts (x in [L/5, 4L/5], theta uniform, exactly one
grating at 45 deg), 6x6 (end-load form, 6 gratings) and 8x8 (distributed form, 8 gratings), built
once with jifem.section_fits.sensor_matrix; the benchmark times the criterion on a batch of B of them:

- ``jifem-kernel``: conditioning.eig_gap(A, method="kernel") (jifem.eig, batched plain jnp), jitted;
  skipped (with a note) while jifem.eig does not exist yet;
- ``jifem-lapack``: conditioning.eig_gap(A, method="lapack") (jnp.linalg.eigvals = LAPACK geev), jitted;
- ``numpy-batched``: np.linalg.eigvals on the (B, m, m) stack + the same min gap in numpy
  (the baseline every ratio is taken against);
- ``numpy-loop``: one np.linalg.eigvals per matrix in a Python loop, timed on at most
  ``LOOP_CAP`` matrices and extrapolated linearly (``extrapolated: true`` in the line).

Output: one JSON line per (form, batch, impl) with median_s, compile_s, rate (evaluations/s) and
ratio (rate / numpy-batched rate at the same batch), plus ``agree`` (fraction of gaps equal to
numpy's within 1e-6 relative); and the scaling curve figures/criterion_scaling.png.

    python benchmarks/bench_criterion.py --size small
"""

from __future__ import annotations

import os
import sys

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import _common as C  # noqa: E402

BATCHES = {"tiny": (100, 1000), "small": (100, 1000, 10_000, 100_000),
           "full": (100, 1000, 10_000, 100_000, 1_000_000)}
REPEATS = {"tiny": 3, "small": 5, "full": 5}
LOOP_CAP = {"tiny": 100, "small": 10_000, "full": 10_000}
FORMS = {"tiny": ("end", "distributed"), "small": ("end", "distributed"),
         "full": ("end", "distributed")}


def random_matrices(key, form: str, n: int):
    """(n, m, m) sensor maps of random layouts in the paper's search space (one tilted row)."""
    import jax  # noqa: PLC0415
    import jax.numpy as jnp  # noqa: PLC0415

    from jifem import paper  # noqa: PLC0415
    from jifem.placement import make_problem  # noqa: PLC0415
    from jifem.section_fits import FORMS as NPAR, sensor_matrix  # noqa: PLC0415

    m = NPAR[form]
    pb = make_problem(form)
    L = paper.LENGTH
    kx, kt, kc = jax.random.split(key, 3)
    x = jax.random.uniform(kx, (n, m), minval=0.2 * L, maxval=0.8 * L)
    th = jax.random.uniform(kt, (n, m), minval=-jnp.pi, maxval=jnp.pi)
    tilt = jax.random.randint(kc, (n,), 0, m)
    beta = jnp.where(jnp.arange(m)[None, :] == tilt[:, None], jnp.pi / 4, 0.0)
    build = jax.jit(lambda x, t, b: sensor_matrix(x, t, b, form, radius=pb.radius, nu=pb.nu,
                                                  m_y=pb.m_y, m_z=pb.m_z))
    return np.asarray(build(x, th, beta))


def numpy_gap(A: np.ndarray) -> np.ndarray:
    """Batched numpy criterion: eigvals of the stack, min pairwise |difference|."""
    w = np.linalg.eigvals(A)
    j, k = np.triu_indices(A.shape[-1], 1)
    return np.min(np.abs(w[..., j] - w[..., k]), axis=-1)


def loop_gap(A: np.ndarray) -> np.ndarray:
    """One matrix at a time (the naive Python baseline)."""
    m = A.shape[-1]
    j, k = np.triu_indices(m, 1)
    out = np.empty(A.shape[0])
    for i in range(A.shape[0]):
        w = np.linalg.eigvals(A[i])
        out[i] = np.min(np.abs(w[j] - w[k]))
    return out


def main(argv=None) -> int:
    args = C.parser(__doc__.splitlines()[0]).parse_args(argv)
    jax = C.setup_jax()
    import jax.numpy as jnp  # noqa: PLC0415

    from jifem import conditioning  # noqa: PLC0415

    rep = C.Reporter("criterion", args.size, args.out)
    repeats = args.repeats or REPEATS[args.size]
    batches = BATCHES[args.size]
    mt = 0.0 if args.size == "tiny" else 0.2
    impls = [f"jifem-{m}" for m in C.eig_methods(args)]
    curves: dict[str, dict[str, list]] = {}
    for form in FORMS[args.size]:
        A_all = random_matrices(jax.random.key(0), form, max(batches))
        m = A_all.shape[-1]
        fns = {impl: jax.jit(lambda A, meth=impl.split("-")[1]: conditioning.eig_gap(A, meth))
               for impl in impls}
        for B in batches:
            A = A_all[:B]
            A_dev = jax.device_put(jnp.asarray(A))
            base_s, ref = C.time_numpy(lambda: numpy_gap(A), repeats, min_time=mt)
            base_rate = B / base_s
            rep.emit(case=f"{m}x{m}", form=form, batch=B, impl="numpy-batched", median_s=base_s,
                     compile_s=0.0, rate=base_rate, ratio=1.0, repeats=repeats)
            curves.setdefault(f"numpy batched {m}x{m}", {})[B] = base_s
            n_loop = min(B, LOOP_CAP[args.size])
            loop_s, _ = C.time_numpy(lambda: loop_gap(A[:n_loop]), 1 if n_loop >= 1000 else repeats)
            loop_rate = n_loop / loop_s
            rep.emit(case=f"{m}x{m}", form=form, batch=B, impl="numpy-loop", median_s=B / loop_rate,
                     compile_s=0.0, rate=loop_rate, ratio=loop_rate / base_rate,
                     extrapolated=n_loop < B, measured_batch=n_loop, repeats=1)
            curves.setdefault(f"python loop {m}x{m}", {})[B] = B / loop_rate
            for impl in impls:
                fn = fns[impl]
                comp, med, out = C.time_jax(lambda: fn(A_dev), repeats, min_time=mt)
                out = np.asarray(out)
                agree = float(np.mean(np.abs(out - ref) <= 1e-6 * np.maximum(np.abs(ref), 1e-12)
                                      + 1e-9))
                rate = B / med
                rep.emit(case=f"{m}x{m}", form=form, batch=B, impl=impl, median_s=med,
                         compile_s=comp, rate=rate, ratio=rate / base_rate, agree=agree,
                         n_nan=int(np.sum(~np.isfinite(out))), repeats=repeats)
                curves.setdefault(f"{impl} {m}x{m}", {})[B] = med
    fig_dir = C.figures_dir(args.figures)
    if fig_dir and args.size != "tiny":
        xs = list(batches)
        series = {k: np.array([v[b] for b in xs]) for k, v in curves.items()}
        path = C.save_scaling(os.path.join(fig_dir, "criterion_scaling.png"), np.array(xs), series,
                              xlabel="batch size (matrices)", ylabel="time per batch (s)",
                              title=f"gap criterion, {rep.env['device']}, {rep.env['dtype']}")
        C.note(f"wrote {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
