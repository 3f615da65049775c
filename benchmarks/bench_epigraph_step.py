"""Cost of one proximal epigraph step of the gap search, piece by piece, against its baselines.

A step (jifem.optim.maxmin) takes the forward-mode Jacobian of the pairwise eigenvalue distances
of A(z) with respect to the layout vector z (2 m coordinates), then solves a small QP twice.
Measured per layout, on a batch of random layouts (one tilted row), float64:

- ``jacobian``: ``jax.vmap(jax.jacfwd(pieces))`` with the eigenvalues from
  ``jifem.eig.eigvals_lapack`` (its own derivative X^-1 dA X: one decomposition for every
  tangent) against the same with ``jnp.linalg.eigvals`` (JAX's derivative rule): the baseline.
- ``qp``: ``jifem.optim.maxmin.dual_weights`` (unrolled Cholesky of the Newton systems'
  positive definite block) against the same interior-point iterations with a dense
  ``jnp.linalg.solve`` of the whole Newton system (``newton="dense"``, the previous version):
  the baseline. Inputs: the 12 closest pairs and their gradients at the random layouts.
- ``step``: one whole ``maxmin_step`` (no baseline; ``ratio`` 1).
- ``search``: a whole ``jifem place --criterion gap`` command (``SEARCH`` sizes), a second
  command with the compilation cache warm, once with jifem's derivative and once with JAX's rule
  swapped in (the baseline); same seed, so the same trajectory and value. ``median_s`` is the
  command's ``search_seconds``.

``ratio`` = baseline time / jifem time (> 1: jifem faster).

    python benchmarks/bench_epigraph_step.py --size small
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import _common as C  # noqa: E402

SIZES = {"tiny": dict(batch=8, forms=(("end", 6),), repeats=3),
         "small": dict(batch=64, forms=(("end", 6), ("distributed", 8)), repeats=10)}
SIZES["full"] = dict(SIZES["small"], batch=256)
#: ``jifem place`` sizes of the ``search`` rows: (swarms, particles, iterations, epigraph steps).
SEARCH = {"tiny": (4, 6, 5, 5), "small": (64, 20, 25, 50), "full": (256, 20, 25, 100)}
#: Runs the CLI, with JAX's derivative rule for eigvals swapped in when argv[1] is "jax-rule".
_RUN = """
import sys
import jax.numpy as jnp
import jifem.eig.kernel as kernel
if sys.argv[1] == "jax-rule":
    kernel._geev = jnp.linalg.eigvals
from jifem.cli import main
sys.exit(main(sys.argv[2:]))
"""


def place_command(rule: str, form: str, m: int, sizes, cache: str) -> dict:
    """``jifem place`` JSON of one command with the given eigenvalue derivative rule."""
    S, P, K, E = sizes
    env = dict(os.environ, JIFEM_CACHE_DIR=cache,
               PYTHONPATH=C._ROOT + os.pathsep + os.environ.get("PYTHONPATH", ""))
    env.pop("JIFEM_NO_CACHE", None)
    cmd = [sys.executable, "-c", _RUN, rule, "place", "--form", form, "--sensors", str(m),
           "--criterion", "gap", "--swarms", str(S), "--particles", str(P), "--iterations",
           str(K), "--epigraph-steps", str(E), "--seed", "1", "--report-draws", "0", "--json"]
    r = subprocess.run(cmd, env=env, capture_output=True, text=True, check=True)
    return json.loads(r.stdout)


def main(argv=None) -> int:
    args = C.parser(__doc__.splitlines()[0]).parse_args(argv)
    jax = C.setup_jax()
    import jax.numpy as jnp  # noqa: PLC0415

    from jifem import eig  # noqa: PLC0415
    from jifem.optim import maxmin as mm  # noqa: PLC0415
    from jifem.placement import space as lay  # noqa: PLC0415
    from jifem.placement import stages as pl  # noqa: PLC0415
    from jifem.placement import registry  # noqa: PLC0415

    cfg = SIZES[args.size]
    repeats = args.repeats or cfg["repeats"]
    rep = C.Reporter("epigraph_step", args.size, args.out)
    B = cfg["batch"]
    for form, m in cfg["forms"]:
        problem = registry.make_problem(form, eig_method="lapack")
        space = lay.tube_space(m, n_tilted=1)
        lower, upper = lay.bounds(space)
        z = lower + (upper - lower) * jax.random.uniform(jax.random.key(0), (B, lower.shape[0]))
        case = f"{form} form, {m} gratings, batch {B}"

        def pieces_with(eigvals):
            def pieces(z):
                w = eigvals(registry.matrix(lay.decode(z, space, 0), problem))
                return jnp.sqrt(eig.pair_sq_distances(w))
            return pieces

        ours = jax.jit(jax.vmap(jax.jacfwd(pieces_with(lambda a: eig.eigvals_lapack(a)[0]))))
        theirs = jax.jit(jax.vmap(jax.jacfwd(pieces_with(jnp.linalg.eigvals))))
        c_o, t_o, G = C.time_jax(lambda: ours(z), repeats, min_time=0.2)
        c_t, t_t, G_t = C.time_jax(lambda: theirs(z), repeats, min_time=0.2)
        agree = float(jnp.max(jnp.abs(G - G_t)) / jnp.max(jnp.abs(G_t)))
        rep.emit(impl="jifem-eigvals-lapack", part="jacobian", form=form, batch=B, case=case,
                 median_s=t_o, compile_s=c_o, per_layout_us=1e6 * t_o / B, ratio=t_t / t_o,
                 max_rel_difference=agree)
        rep.emit(impl="jax-eigvals-rule", part="jacobian", form=form, batch=B, case=case,
                 median_s=t_t, compile_s=c_t, per_layout_us=1e6 * t_t / B, ratio=1.0)

        d = jax.jit(jax.vmap(pieces_with(lambda a: eig.eigvals_lapack(a)[0])))(z)
        idx = jnp.argsort(d, axis=-1)[:, :mm.N_ACTIVE]
        d_a = jnp.take_along_axis(d, idx, axis=-1)
        G_a = jnp.take_along_axis(G, idx[..., None], axis=1) * (upper - lower)
        rho = jnp.full((B,), 1e-3)
        new = jax.jit(jax.vmap(mm.dual_weights))
        old = jax.jit(jax.vmap(lambda d, G, r: mm.dual_weights(d, G, r, newton="dense")))
        c_n, t_n, lam_n = C.time_jax(lambda: new(d_a, G_a, rho), repeats, min_time=0.2)
        c_d, t_d, lam_d = C.time_jax(lambda: old(d_a, G_a, rho), repeats, min_time=0.2)
        def qp_value(lam):  # the weights are not unique (conjugate pairs tie): compare values
            return jnp.sum(lam * d_a, -1) + rho / 2 * jnp.sum(
                jnp.einsum("bk,bkn->bn", lam, G_a) ** 2, -1)

        # a minimisation: jifem's value above the baseline's would be jifem's error (the
        # dense LU is the one that fails on nearly singular systems: NaN or far too high)
        ok = jnp.all(jnp.isfinite(lam_d), -1)
        excess = (qp_value(lam_n) - qp_value(lam_d)) / jnp.abs(qp_value(lam_d))
        rep.emit(impl="jifem-dual-weights", part="qp", form=form, batch=B, case=case,
                 median_s=t_n, compile_s=c_n, per_layout_us=1e6 * t_n / B, ratio=t_d / t_n,
                 max_rel_excess_over_baseline=float(jnp.max(jnp.where(ok, excess, -jnp.inf))),
                 baseline_worse=float(jnp.mean(ok & (excess < -1e-9))),
                 finite=float(jnp.mean(jnp.all(jnp.isfinite(lam_n), -1))),
                 baseline_finite=float(jnp.mean(ok)), iterations=mm.QP_ITERATIONS)
        rep.emit(impl="dense-lu", part="qp", form=form, batch=B, case=case, median_s=t_d,
                 compile_s=c_d, per_layout_us=1e6 * t_d / B, ratio=1.0, iterations=30)

        fixed = lay.make_fixed_pieces(lambda s: registry.get("gap").pieces(s, problem), space)
        choices = jnp.zeros((B,), jnp.int32)
        state = mm.maxmin_init_jit(fixed, z, choices, lower, upper)
        periodic = jnp.asarray(lay.periodic_mask(space))
        step = jax.jit(lambda st: mm.maxmin_step(st, fixed, choices, mm.MaxMinParams(), lower,
                                                 upper, periodic))
        c_s, t_s, _ = C.time_jax(lambda: step(state), repeats, min_time=0.2)
        rep.emit(impl="jifem-maxmin-step", part="step", form=form, batch=B, case=case,
                 median_s=t_s, compile_s=c_s, per_layout_us=1e6 * t_s / B, ratio=1.0)

        sizes = SEARCH[args.size]
        runs = {}
        with tempfile.TemporaryDirectory() as cache:
            for rule in ("jifem", "jax-rule"):
                place_command(rule, form, m, sizes, cache)  # fills the cache
                runs[rule] = place_command(rule, form, m, sizes, cache)
        for rule, impl in (("jifem", "jifem-eigvals-lapack"), ("jax-rule", "jax-eigvals-rule")):
            r = runs[rule]
            rep.emit(impl=impl, part="search", form=form,
                     case=f"{form} form, {m} gratings, jifem place {'/'.join(map(str, sizes))} "
                          f"(swarms/particles/iterations/epigraph steps)",
                     median_s=r["search_seconds"], compile_s=r["compile_seconds"], best=r["best"],
                     evaluations=r["evaluations"],
                     ratio=runs["jax-rule"]["search_seconds"] / r["search_seconds"])
    return 0


if __name__ == "__main__":
    sys.exit(main())
