"""Time to quality of the paper's gap search: jifem place against scipy DE and pyswarms.

Problem (identical for every optimiser): maximise the paper's gap (eq. 24) of 6 gratings (end
form, 6x6 A) and of 8 (distributed form, 8x8), x in [L/5, 4L/5], theta in [-pi, pi], one grating
at 45 deg. DE and pyswarms search y = (x, theta, s) in the unit box with the tilted row floor(s)
in [0, m) (the issue's setting); they evaluate the same jitted jax objective (batched over the
population, one call per generation), so they differ from jifem only in the optimiser.

- ``scipy-de``: ``differential_evolution(vectorized=True, updating="deferred", popsize=20,
  maxiter=1500, tol=0, polish=False)``, then Nelder-Mead (``scipy.optimize.minimize``, bounds)
  on the continuous part at DE's tilted row. Four seeds: the total time and the best of four are
  the target (``target``, ``budget_s``).
- ``pyswarms-paper``: GlobalBestPSO, 50 particles x 1000 iterations, w = 0.7298, c1 = c2 =
  1.49618; ``pyswarms-tuned``: 200 particles, w = 0.9, c1 = 2.0, c2 = 1.0 (more exploration),
  iterations to fill DE's total time. Seeds are run until DE's total time is spent.
- ``jifem-place``: the command ``jifem place --form F --criterion gap --report-draws 0 --json``
  (defaults) for seeds 0-4 with a fresh persistent cache filled by one first run (seed 0; the
  compiled programs do not depend on the seed), so every reported run is a second command,
  cache warm; and once more with ``--threshold target``: its ``seconds`` is the time to reach
  DE's best-of-four (or its best, where the defaults do not reach it). ``ratio_to_de`` = DE's four-seed time / this time.
- ``*-per-eval``: equal work at one fixed 45-degree slot (row 1), 50 particles x 1000
  iterations, 6 gratings: jifem ``pso_run`` against pyswarms with a numpy objective.

    python benchmarks/bench_time_to_quality.py --size small
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
import time

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import _common as C  # noqa: E402

SIZES = {
    "tiny": dict(forms=("end",), de_popsize=5, de_maxiter=3, de_seeds=(0,), nm_iter=20,
                 ps_iter=5, jifem_seeds=(0,), jifem_args=["--swarms", "2", "--particles", "6",
                                                          "--iterations", "5", "--polish-steps",
                                                          "10"], per_eval=(10, 20)),
    "small": dict(forms=("end", "distributed"), de_popsize=20, de_maxiter=1500,
                  de_seeds=(0, 1, 2, 3), nm_iter=20000, ps_iter=1000, jifem_seeds=(0, 1, 2, 3, 4),
                  jifem_args=[], per_eval=(50, 1000)),
}
SIZES["full"] = SIZES["small"]
PAPER_PSO = dict(particles=50, w=0.7298, c1=1.49618, c2=1.49618)
TUNED_PSO = dict(particles=200, w=0.9, c1=2.0, c2=1.0)


class SlotGap:
    """Batched jax gap cost over unit-box points u (P, 2 m + 1); counts evaluations; keeps a
    (seconds, best value) trace from the moment ``start()`` is called."""

    def __init__(self, form: str):
        import jax  # noqa: PLC0415
        import jax.numpy as jnp  # noqa: PLC0415

        from jifem.placement import space as lay  # noqa: PLC0415
        from jifem.placement import stages as pl  # noqa: PLC0415
        from jifem.placement import registry  # noqa: PLC0415

        self.m = 6 if form == "end" else 8
        pb = registry.make_problem(form)
        space = lay.tube_space(self.m)
        crit = registry.get("gap")
        vf = lambda s: crit.value(s, pb)  # noqa: E731
        obj = lay.make_slot_objective(vf, space, "max")
        lo, hi = lay.slot_bounds(space)
        self.lo, self.hi = np.asarray(lo), np.asarray(hi)
        self._batch = jax.jit(jax.vmap(lambda u: obj(lo + u * (hi - lo))))
        fixed = lay.make_fixed_cost(vf, space, "max")
        self._fixed = jax.jit(fixed)
        self.jnp = jnp
        self.start()

    def start(self):
        self.t0, self.best, self.trace, self.evaluations = time.perf_counter(), -np.inf, [], 0

    def _log(self, costs):
        b = -float(np.min(costs))
        if b > self.best:
            self.best = b
            self.trace.append((time.perf_counter() - self.t0, b))

    def cost_u(self, u: np.ndarray) -> np.ndarray:
        u = np.clip(np.atleast_2d(u), 0.0, 1.0)
        self.evaluations += u.shape[0]
        c = np.asarray(self._batch(self.jnp.asarray(u)))
        self._log(c)
        return c

    def cost_fixed(self, z: np.ndarray, slot: int) -> float:
        self.evaluations += 1
        c = float(self._fixed(self.jnp.asarray(z), slot))
        self._log(np.array([c]))
        return c


def run_de(g: SlotGap, popsize: int, maxiter: int, nm_iter: int, seed: int) -> dict:
    from scipy.optimize import differential_evolution, minimize  # noqa: PLC0415

    n = g.lo.shape[0]
    g.start()
    res = differential_evolution(lambda u: g.cost_u(u.T), [(0.0, 1.0)] * n, vectorized=True,
                                 updating="deferred", popsize=popsize, maxiter=maxiter, tol=0,
                                 polish=False, seed=seed)
    de_s, de_best, de_nfev = time.perf_counter() - g.t0, -float(res.fun), g.evaluations
    y = g.lo + res.x * (g.hi - g.lo)
    slot = int(min(np.floor(y[-1]), g.m - 1))
    bounds = list(zip(g.lo[:-1], g.hi[:-1]))
    out = minimize(lambda z: g.cost_fixed(z, slot), y[:-1], method="Nelder-Mead", bounds=bounds,
                   options=dict(maxiter=nm_iter, maxfev=nm_iter, xatol=1e-10, fatol=1e-12))
    return dict(de_s=de_s, de_best=de_best, best=max(de_best, -float(out.fun)),
                total_s=time.perf_counter() - g.t0, evaluations=g.evaluations,
                de_evaluations=de_nfev, trace=list(g.trace))


def run_pyswarms(g: SlotGap, cfg: dict, iterations: int, seed: int, budget_s: float | None):
    import logging  # noqa: PLC0415

    import pyswarms as ps  # noqa: PLC0415

    logging.getLogger("pyswarms").setLevel(logging.ERROR)
    np.random.seed(seed)
    n = g.lo.shape[0]
    opt = ps.single.GlobalBestPSO(
        n_particles=cfg["particles"], dimensions=n,
        options={"c1": cfg["c1"], "c2": cfg["c2"], "w": cfg["w"]},
        bounds=(np.zeros(n), np.ones(n)), velocity_clamp=(-0.25, 0.25),
        bh_strategy="nearest", vh_strategy="zero")
    done = 0
    chunk = max(1, iterations // 20)
    while done < iterations:  # in chunks, so that a time budget can stop it
        opt.optimize(g.cost_u, iters=chunk, verbose=False)
        done += chunk
        if budget_s is not None and time.perf_counter() - g.t0 > budget_s:
            break
    return done


def jifem_cmd(form: str, seed: int, extra: list[str], cache: str, root: str | None = None
              ) -> dict:
    """One ``jifem place`` gap command with its ``--json`` output and ``wall_s``; ``root``: a
    checkout of jifem to run instead of this one (benchmarks/ab_gap_commands.py)."""
    env = C.command_env(cache)
    env.pop("JIFEM_NO_CACHE", None)
    if root is not None:
        env["PYTHONPATH"] = root + os.pathsep + env["PYTHONPATH"]
    cmd = [sys.executable, "-m", "jifem", "place", "--form", form, "--criterion", "gap",
           "--seed", str(seed), "--report-draws", "0", "--json", *extra]
    t0 = time.perf_counter()
    r = subprocess.run(cmd, env=env, capture_output=True, text=True, check=True, cwd=root)
    out = json.loads(r.stdout)
    out["wall_s"] = time.perf_counter() - t0
    return out


def per_eval_rows(rep, P: int, N: int):
    """Equal work at one fixed slot (row 1 at 45 deg), 6 gratings: jifem pso_run vs pyswarms."""
    import jax  # noqa: PLC0415

    from bench_pso import NumpyGap  # noqa: PLC0415
    from jifem.optim import pso_run  # noqa: PLC0415
    from jifem.placement import space as lay  # noqa: PLC0415
    from jifem.placement import stages as pl  # noqa: PLC0415
    from jifem.placement import registry  # noqa: PLC0415

    f = NumpyGap("end")
    f.betas = f.betas[:1]  # one choice: row 1 tilted
    pb, space = registry.make_problem("end"), lay.tube_space(6)
    crit = registry.get("gap")
    fixed = lay.make_fixed_cost(lambda s: crit.value(s, pb), space, "max")
    obj = lambda z: fixed(z, 0)  # noqa: E731
    lo, hi = lay.bounds(space)
    comp, med, _ = C.time_jax(lambda: pso_run(jax.random.key(0), obj, lo, hi, n_particles=P,
                                              n_iterations=N), 1)
    import logging  # noqa: PLC0415

    import pyswarms as ps  # noqa: PLC0415

    logging.getLogger("pyswarms").setLevel(logging.ERROR)
    t0 = time.perf_counter()
    np.random.seed(0)
    opt = ps.single.GlobalBestPSO(n_particles=P, dimensions=12,
                                  options={"c1": PAPER_PSO["c1"], "c2": PAPER_PSO["c2"],
                                           "w": PAPER_PSO["w"]},
                                  bounds=(np.zeros(12), np.ones(12)), velocity_clamp=(-0.25, 0.25),
                                  bh_strategy="nearest", vh_strategy="zero")
    opt.optimize(f.cost_u, iters=N, verbose=False)
    ps_s = time.perf_counter() - t0
    evals = P * (N + 1)
    case = f"per evaluation: {P}x{N} PSO, end form, one fixed 45-degree slot"
    rep.emit(impl="pyswarms-per-eval", median_s=ps_s, compile_s=0.0, rate=evals / ps_s, ratio=1.0,
             evaluations=evals, case=case, form="end")
    rep.emit(impl="jifem-per-eval", median_s=med, compile_s=comp, rate=evals / med,
             ratio=ps_s / med, evaluations=evals, case=case, form="end")


def main(argv=None) -> int:
    args = C.parser(__doc__.splitlines()[0]).parse_args(argv)
    C.setup_jax()
    cfg = SIZES[args.size]
    rep = C.Reporter("time_to_quality", args.size, args.out)
    curves: dict[str, list] = {}
    for form in cfg["forms"]:
        g = SlotGap(form)
        g.cost_u(np.full((2, g.lo.shape[0]), 0.5))  # compile the objective outside the timings
        g.cost_fixed(g.lo[:-1], 0)
        case = f"gap, {form} form, {g.m} gratings, one at 45 deg"
        de = [run_de(g, cfg["de_popsize"], cfg["de_maxiter"], cfg["nm_iter"], s)
              for s in cfg["de_seeds"]]
        budget = float(sum(d["total_s"] for d in de))
        target = float(max(d["best"] for d in de))
        for s, d in zip(cfg["de_seeds"], de):
            rep.emit(impl="scipy-de", form=form, seed=s, median_s=d["total_s"], compile_s=0.0,
                     ratio=budget / d["total_s"], de_s=d["de_s"], de_best=d["de_best"],
                     best=d["best"], evaluations=d["evaluations"], case=case)
            curves.setdefault(f"{form}:scipy-de+NM", []).append(d["trace"])
        rep.emit(impl="scipy-de-4-seeds", form=form, median_s=budget, compile_s=0.0, ratio=1.0,
                 best=target, target=target, budget_s=budget, case=case)

        for name, pcfg in (("pyswarms-paper", PAPER_PSO), ("pyswarms-tuned", TUNED_PSO)):
            spent, best, seed, evals = 0.0, -np.inf, 0, 0
            while spent < budget:
                g.start()
                it = run_pyswarms(g, pcfg, cfg["ps_iter"], seed, budget - spent)
                spent += time.perf_counter() - g.t0
                best, evals = max(best, g.best), evals + g.evaluations
                curves.setdefault(f"{form}:{name}", []).append(list(g.trace))
                seed += 1
                if args.size == "tiny":
                    break
            rep.emit(impl=name, form=form, median_s=spent, compile_s=0.0, ratio=budget / spent,
                     best=best, runs=seed, last_iterations=it, evaluations=evals,
                     particles=pcfg["particles"], case=case, budget_s=budget, target=target)

        with tempfile.TemporaryDirectory() as cache:
            # the compiled programs do not depend on the seed (nor on the threshold, a traced
            # value): one first run fills the cache for every later command
            first = jifem_cmd(form, cfg["jifem_seeds"][0], cfg["jifem_args"], cache)
            for s in cfg["jifem_seeds"]:
                warm = jifem_cmd(form, s, cfg["jifem_args"], cache)
                rep.emit(impl="jifem-place", form=form, seed=s, median_s=warm["seconds"],
                         compile_s=first["seconds"] - warm["seconds"],
                         search_s=warm["search_seconds"], compile_seconds=warm["compile_seconds"],
                         first_run_s=first["seconds"], wall_s=warm["wall_s"],
                         best=warm["best"], reaches_target=bool(warm["best"] >= target),
                         ratio_to_de=budget / warm["seconds"], evaluations=warm["evaluations"],
                         ratio=budget / warm["seconds"], case=case, target=target)
                curves.setdefault(f"{form}:jifem-place", []).append([(warm["seconds"],
                                                                      warm["best"])])
            extra = cfg["jifem_args"] + ["--threshold", repr(target)]
            for s in cfg["jifem_seeds"]:
                thr = jifem_cmd(form, s, extra, cache)
                # DE's objective is compiled outside its timings: search_s - compile_seconds
                # is jifem's time on the same footing (the tracing and the cache loads apart)
                compute = thr["search_seconds"] - thr["compile_seconds"]
                rep.emit(impl="jifem-to-target", form=form, seed=s, median_s=thr["seconds"],
                         compile_s=0.0, best=thr["best"], search_s=thr["search_seconds"],
                         compile_seconds=thr["compile_seconds"], wall_s=thr["wall_s"],
                         search_minus_compile_s=compute, ratio_to_de_search=budget / compute,
                         reaches_target=bool(thr["best"] >= target),
                         ratio_to_de=budget / thr["seconds"], ratio=budget / thr["seconds"],
                         evaluations=thr["evaluations"], case=case, target=target)
    P, N = cfg["per_eval"]
    per_eval_rows(rep, P, N)
    if args.size != "tiny" and args.figures != "none":
        plot(curves, args.figures or os.path.join(os.path.dirname(__file__), "figures"))
    return 0


def plot(curves: dict, folder: str) -> None:
    import matplotlib  # noqa: PLC0415

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt  # noqa: PLC0415

    os.makedirs(folder, exist_ok=True)
    forms = sorted({k.split(":")[0] for k in curves}, key=lambda f: f != "end")
    fig, axes = plt.subplots(1, len(forms), figsize=(6 * len(forms), 4.2))
    axes = np.atleast_1d(axes)
    colours = {"scipy-de+NM": "C0", "pyswarms-paper": "C1", "pyswarms-tuned": "C2",
               "jifem-place": "C3"}
    for ax, form in zip(axes, forms):
        for key, runs in curves.items():
            f, name = key.split(":")
            if f != form:
                continue
            offset = 0.0
            for i, tr in enumerate(runs):
                if not tr:
                    continue
                t, v = np.asarray(tr).T
                lab = name if i == 0 else None
                if name == "jifem-place":
                    ax.plot(t, v, "*", ms=11, color=colours[name], label=lab)
                else:  # seeds one after the other, as they would run
                    ax.step(offset + t, v, where="post", color=colours[name], label=lab, lw=1)
                    offset += float(t[-1])
        ax.set_xscale("log")
        ax.set_xlabel("wall seconds (seeds run one after another)")
        ax.set_ylabel("best gap")
        ax.set_title(f"{form} form, {6 if form == 'end' else 8} gratings")
        ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(os.path.join(folder, "time_to_quality.png"), dpi=110)


if __name__ == "__main__":
    sys.exit(main())
