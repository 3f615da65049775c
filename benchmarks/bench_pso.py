"""The whole placement search at the paper's size: jifem PSO against pyswarms and scipy DE.

Problem (identical for every optimiser): 6 gratings, end-load form (6x6 A), maximise the paper's
gap f(A) (eq. 24) over z = (x_1..x_6 in [L/5, 4L/5] mm, theta_1..theta_6 in [-pi, pi]) with exactly
one grating at 45 deg: each evaluation tries all 6 choices of the tilted row and keeps the best
(jifem.placement.make_objective does this vmapped; the numpy objective below does the same on a
(n_points * 6, 6, 6) stack, and the script checks that both give the same values).

- ``jifem-lapack`` / ``jifem-kernel``: jifem.optim.pso_run (one jit, lax.scan) on the jax objective
  with criteria method "lapack" (geev) or "kernel" (jifem.eig, when it exists); multi-swarm runs
  ``pso_run_swarms`` (vmapped over keys).
- ``pyswarms``: pyswarms.single.GlobalBestPSO, the same 50 particles x 1000 iterations, the same
  w, c1, c2 and velocity clamp (in unit-box coordinates), the numpy objective batched over particles.
- ``scipy-de``: scipy.optimize.differential_evolution(vectorized=True, updating="deferred",
  polish=False) on the same numpy objective, default popsize (15 x 12 = 180), its own stopping rule.

Reported per implementation (JSON lines): median_s of the whole run (steady state; jifem's
compile_s apart), evaluations, best value, ``ratio`` = pyswarms time / this time (speed-up over
pyswarms), the time to reach the target (DE's final best, computed from the per-iteration history
as iterations-to-target x time per iteration; ``tt_target_ratio`` = that time / DE's time to its
best) and the best value reached within a fixed time budget (the DE run's time).

    python benchmarks/bench_pso.py --size small
"""

from __future__ import annotations

import os
import sys
import time

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import _common as C  # noqa: E402

#: (n_particles, n_iterations, swarm counts, DE maxiter, repeats)
SIZES = {
    "tiny": dict(particles=10, iterations=20, swarms=(2,), de_maxiter=5, repeats=1),
    "small": dict(particles=50, iterations=1000, swarms=(8,), de_maxiter=1000, repeats=3),
    "full": dict(particles=50, iterations=1000, swarms=(8, 32), de_maxiter=1000, repeats=3),
}
# jifem's PSOParams defaults (Clerc's constriction), used for pyswarms too.
W, C1, C2, VCLAMP = 0.7298, 1.49618, 1.49618, 0.25


class NumpyGap:
    """The gap objective in numpy, batched over points, all tilt choices (minimise -gap).

    Points are in the unit box u in [0, 1]^12 (z = lower + u (upper - lower)), so that
    pyswarms' scalar velocity clamp equals jifem's per-dimension one; ``cost_z`` takes z directly.
    """

    def __init__(self, form="end"):
        from jifem import paper  # noqa: PLC0415
        from jifem.section_fits import FORMS, shear_ratios  # noqa: PLC0415

        if form != "end":
            raise ValueError("the numpy baseline implements the end-load form (6x6) only")
        self.m = FORMS[form]
        m_y, m_z = shear_ratios(paper.section(), paper.material())
        self.m_y, self.m_z = float(m_y), float(m_z)
        self.R, self.nu = paper.RADIUS, paper.POISSON
        L = paper.LENGTH
        self.lower = np.r_[np.full(self.m, 0.2 * L), np.full(self.m, -np.pi)]
        self.upper = np.r_[np.full(self.m, 0.8 * L), np.full(self.m, np.pi)]
        self.betas = np.where(np.eye(self.m, dtype=bool), np.pi / 4, 0.0)  # (n_choices, m)
        self.j, self.k = np.triu_indices(self.m, 1)
        self.evaluations = 0

    def matrices(self, z: np.ndarray) -> np.ndarray:
        """(P, n_choices, m, m) sensor maps of search vectors z (P, 2 m)."""
        m = self.m
        x, th = z[:, None, :m], z[:, None, m:]  # (P, 1, m)
        b = self.betas[None]  # (1, n_choices, m)
        c, s = np.cos(b), np.sin(b)
        kax = c * c - self.nu * s * s
        cs = c * s
        st, ct = np.sin(th), np.cos(th)
        R = self.R
        cols = [kax + 0 * x, kax * R * st * x + cs * ct * self.m_y,
                kax * R * ct * x - cs * st * self.m_z, kax * R * st + 0 * x, kax * R * ct + 0 * x,
                cs * R + 0 * x]
        return np.stack(cols, axis=-1)  # (P, n_choices, m, 6)

    def cost_z(self, z: np.ndarray) -> np.ndarray:
        z = np.atleast_2d(z)
        self.evaluations += z.shape[0]
        w = np.linalg.eigvals(self.matrices(z))  # (P, n_choices, m)
        gap = np.min(np.abs(w[..., self.j] - w[..., self.k]), axis=-1)
        cost = -np.max(np.where(np.isfinite(gap), gap, -np.inf), axis=-1)
        return np.where(np.isfinite(cost), cost, np.inf)

    def cost_u(self, u: np.ndarray) -> np.ndarray:
        """pyswarms: u (n_particles, 12) -> (n_particles,)."""
        return self.cost_z(self.lower + u * (self.upper - self.lower))

    def cost_de(self, u: np.ndarray) -> np.ndarray:
        """scipy DE vectorized: u (12, S) -> (S,)."""
        return self.cost_z(self.lower + u.T * (self.upper - self.lower))


def jax_objective(method: str):
    from jifem.placement import bounds, make_problem  # noqa: PLC0415
    from jifem.placement.space import make_objective, tube_space  # noqa: PLC0415
    from jifem.placement import registry  # noqa: PLC0415

    pb = make_problem("end", eig_method=method)
    space = tube_space(6)
    crit = registry.get("gap")
    obj = make_objective(lambda s: crit.value(s, pb), space, "max", all_choices=True)
    return obj, bounds(space)


def run_pyswarms(f: NumpyGap, particles: int, iterations: int, seed: int):
    import logging  # noqa: PLC0415

    import pyswarms as ps  # noqa: PLC0415

    logging.getLogger("pyswarms").setLevel(logging.ERROR)
    np.random.seed(seed)  # pyswarms draws from the global numpy state
    dims = 2 * f.m
    opt = ps.single.GlobalBestPSO(
        n_particles=particles, dimensions=dims, options={"c1": C1, "c2": C2, "w": W},
        bounds=(np.zeros(dims), np.ones(dims)), velocity_clamp=(-VCLAMP, VCLAMP),
        bh_strategy="nearest", vh_strategy="zero")
    cost, _ = opt.optimize(f.cost_u, iters=iterations, verbose=False)
    return -float(cost), -np.asarray(opt.cost_history, float)


def run_de(f: NumpyGap, maxiter: int, seed: int):
    from scipy.optimize import differential_evolution  # noqa: PLC0415

    times, values = [], []
    t0 = time.perf_counter()

    def cb(intermediate_result):
        times.append(time.perf_counter() - t0)
        values.append(-float(intermediate_result.fun))

    res = differential_evolution(f.cost_de, [(0.0, 1.0)] * (2 * f.m), vectorized=True,
                                 updating="deferred", polish=False, maxiter=maxiter, seed=seed,
                                 callback=cb)
    total = time.perf_counter() - t0
    return -float(res.fun), total, np.asarray(times), np.asarray(values), int(res.nfev), int(res.nit)


def iterations_to(history: np.ndarray, target: float) -> int | None:
    """First iteration (1-based count of iterations done) whose best value >= target."""
    hit = np.flatnonzero(history >= target * (1 - 1e-9))
    return int(hit[0]) + 1 if hit.size else None


def main(argv=None) -> int:
    args = C.parser(__doc__.splitlines()[0]).parse_args(argv)
    jax = C.setup_jax()
    import jax.numpy as jnp  # noqa: PLC0415

    from jifem.optim import pso_run, pso_run_swarms  # noqa: PLC0415

    cfg = SIZES[args.size]
    P, N = cfg["particles"], cfg["iterations"]
    repeats = args.repeats or cfg["repeats"]
    rep = C.Reporter("pso", args.size, args.out)
    f = NumpyGap("end")
    n_choices = f.m
    case = f"{P}x{N} end-form gap, 6 tilt choices"
    methods = C.eig_methods(args)

    # Same objective? Compare the numpy and jax costs on random points.
    obj, (lo, hi) = jax_objective("lapack")
    z = np.asarray(lo) + np.random.default_rng(1).random((64, 12)) * np.asarray(hi - lo)
    diff = np.max(np.abs(np.asarray(jax.vmap(obj)(jnp.asarray(z))) - f.cost_z(z)))
    C.note(f"numpy vs jax objective: max |difference| = {diff:.3g} over 64 points")

    # scipy DE: its final best is the target, its time the budget.
    de_runs = []
    for r in range(repeats):
        f.evaluations = 0
        de_best, de_total, de_t, de_v, _, de_nit = run_de(f, cfg["de_maxiter"], seed=0)
        k = iterations_to(de_v, de_best)
        de_runs.append((de_total, float(de_t[k - 1]) if k else de_total))
    de_nfev = f.evaluations
    de_runs.sort()
    de_s, de_tt = de_runs[len(de_runs) // 2]  # the run with the median time (same seed: same path)
    target = de_best
    budget = de_s

    # pyswarms (the baseline of the speed ratios).
    ps_times = []
    for r in range(repeats):
        t0 = time.perf_counter()
        ps_best, ps_hist = run_pyswarms(f, P, N, seed=0)
        ps_times.append(time.perf_counter() - t0)
    ps_s = float(np.median(ps_times))
    common = dict(case=case, particles=P, iterations=N, repeats=repeats, target=target,
                  budget_s=budget, objective_max_diff=float(diff))

    def tt_fields(hist_best: np.ndarray, run_s: float, compile_s: float = 0.0, evals_per_it=None):
        it = iterations_to(hist_best, target)
        per_it = run_s / len(hist_best)
        tt = it * per_it if it else None
        within = int(min(len(hist_best), max(1, int(budget / per_it))))
        return dict(tt_target_s=tt, tt_target_iterations=it,
                    tt_target_ratio=(tt / de_tt) if tt else None,
                    tt_target_with_compile_s=(tt + compile_s) if tt else None,
                    best_within_budget=float(hist_best[within - 1]),
                    budget_run_complete=bool(per_it * len(hist_best) <= budget))

    rep.emit(impl="scipy-de", swarms=1, median_s=de_s, compile_s=0.0, ratio=ps_s / de_s,
             best=de_best, evaluations=de_nfev * n_choices, generations=de_nit,
             popsize=15 * 2 * f.m, tt_target_s=de_tt, tt_target_ratio=1.0,
             best_within_budget=de_best, **common)
    rep.emit(impl="pyswarms", swarms=1, median_s=ps_s, compile_s=0.0, ratio=1.0, best=ps_best,
             evaluations=P * (N + 1) * n_choices, rate=P * (N + 1) * n_choices / ps_s,
             **tt_fields(ps_hist, ps_s), **common)

    for method in methods:
        obj, (lo, hi) = jax_objective(method)
        comp, med, res = C.time_jax(lambda: pso_run(jax.random.key(0), obj, lo, hi, n_particles=P,
                                                    n_iterations=N), repeats)
        hist = -np.asarray(res.history)
        evals = P * (N + 1) * n_choices
        rep.emit(impl=f"jifem-{method}", swarms=1, median_s=med, compile_s=comp, ratio=ps_s / med,
                 best=float(hist[-1]), evaluations=evals, rate=evals / med,
                 **tt_fields(hist, med, comp), **common)
        for S in cfg["swarms"]:
            keys = jax.random.split(jax.random.key(1), S)
            comp, med, res = C.time_jax(lambda: pso_run_swarms(keys, obj, lo, hi, n_particles=P,
                                                               n_iterations=N), repeats)
            hist = -np.asarray(res.history)  # (S, N)
            best_over = hist.max(axis=0)
            evals = S * P * (N + 1) * n_choices
            rep.emit(impl=f"jifem-{method}", swarms=S, median_s=med, compile_s=comp,
                     ratio=S * ps_s / med, ratio_note="S pyswarms runs / this run",
                     best=float(best_over[-1]), best_median_swarm=float(np.median(hist[:, -1])),
                     evaluations=evals, rate=evals / med, **tt_fields(best_over, med, comp),
                     **common)
    return 0


if __name__ == "__main__":
    sys.exit(main())
