"""jifem's placement searches against the optimisers and placement tools a user would pick instead,
at equal wall-clock budgets (issue 26).

Problems (``--problems``):

- ``tube-c3-rule``, ``tube-c3-free``: the paper's tube, end form, 6 gratings, minimise the robust
  ratio (the worst entry, load cases A-C x tip v, w, of the p95 error over misplacement and noise
  divided by C3's same entry); the one-45-degree rule, or free angles in [0, 90] deg;
- ``tube-c4-rule``, ``tube-c4-free``: the same in the distributed form, 8 gratings, against C4;
- ``gap-6``, ``gap-8``: maximise the paper's eigenvalue gap (eq. 24), end form 6 gratings and
  distributed form 8, one grating at 45 deg, the tilted row a search variable.

(The wing's 24 gratings is not wired in yet: its layout spaces are per member assignment.)

The objective every peer gets is one plain numpy callable ``cost(U) -> (n,)`` of points U (n, d)
of the unit box (minimised; the gap negated): the robust problems the Monte-Carlo worst ratio on
``--peer-draws`` fixed draws (C3/C4 on the same draws), +1e3 where a layout cannot be solved or
breaks the spacing; the gap the jitted gap with the tilted row as the last coordinate (as in
bench_time_to_quality). It evaluates one point or chunks of 16 (the last padded), both compiled
before any peer's clock starts, so that no population size compiles on a peer's clock. jifem runs as whole
commands (``jifem place ... --budget B --json``, the default sizes, a subprocess, the stored
programs, the stored set-up and the persistent cache warm from one priming command of the same
shapes with short stages and no effective budget, another seed: :data:`PRIME_FLAGS`): its ``seconds`` is the command's wall clock from the
process's start, which is what ``--budget`` bounds. ``jifem-api`` is the
same anytime search called in the benchmark's process (``deadline``), its programs compiled by
a first search (one chunk of swarm iterations, every later stage once) before the clock starts,
as the peers' objective is.

Peers: ``scipy-de`` (differential_evolution, vectorised, popsize 20, deferred updating, no
polish), ``scipy-da`` (dual_annealing), ``cma`` (CMA-ES with restarts, doubled population),
``evosax-cma`` (evosax's CMA_ES, jitted ask/eval/tell on the jax objective), ``pyswarms``
(GlobalBestPSO, the paper's 50 particles, w 0.7298, c1 = c2 = 1.49618), ``pysensors-qr``
(PySensors SSPOR, QR pivoting on the candidate rows of the sensor-to-parameter map A, identity
basis) and ``greedy-dopt`` (jifem's greedy D-optimal pick, :mod:`jifem.placement.greedy`: each
step adds the candidate row that most raises log det of the Fisher information of the readings
under the grating noise, the parameters in the strain they cause; the one ``--init greedy``
seeds the swarms with). The two greedy tools pick from a candidate grid (x: 25 stations in the
bounds; theta: 24 angles; beta: 0 and 45 deg, or 0..90 deg in 15-deg steps for free angles)
under the rule (exactly one 45-degree row), once: the same layout at every budget.

Budgets (``--budgets``, s): the iterative peers run once per seed for the largest budget and the
best point found by each budget is that budget's layout (they are anytime: a smaller budget
would have stopped there). jifem: one command per budget with ``--budget B`` (the anytime
search: the best layout found by B s from the command's start); a command whose wall clock
exceeds B has no value at B (its layout is kept in ``..._layouts.jsonl``). Every final layout is judged on the same fresh draws
(``--judge-draws``, a key no search saw; ``criteria.worst_ratio`` of a Monte-Carlo robust model,
the baseline on the same draws), the gap exactly.

One JSON object a line per (problem, tool, budget, seed) in
``benchmarks/results/placement_peers_<size>.jsonl`` (not at tiny, unless ``--out``) with exactly the keys ``problem``, ``tool``,
``budget_s``, ``seconds`` (time the tool had used when it found that layout; jifem: the
command's wall clock), ``value`` (judged) and ``better`` ("max"/"min"); the same lines with
``seed`` and ``layout`` (rows x/L, theta deg, beta deg) in ``..._layouts.jsonl``, jifem's also
with ``judged`` (its layout's value even when the command ran over its budget), ``cpu_s``,
``command_s`` and ``skipped`` (:func:`jifem_runs`). ``--figures``: value against seconds, one line per tool, per problem.
``--judge FILE`` (no run): every jifem line of a layouts file without ``judged`` (one written
before the ladder judged late commands) judged as above, the line with ``judged`` appended to
``--out``.

Needs the peers (``pip install -e ".[peers]"``, in a venv of its own). Example (reduced ladder):

    nice -n 10 python benchmarks/bench_placement_peers.py --budgets 5,15,60 --seeds 0 \\
        --problems tube-c3-rule,gap-6
"""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
import tempfile
import time

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import _common as C  # noqa: E402

PROBLEMS = {
    "tube-c3-rule": dict(kind="robust", form="end", m=6, baseline="C3", beta="rule"),
    "tube-c3-free": dict(kind="robust", form="end", m=6, baseline="C3", beta="free"),
    "tube-c4-rule": dict(kind="robust", form="distributed", m=8, baseline="C4", beta="rule"),
    "tube-c4-free": dict(kind="robust", form="distributed", m=8, baseline="C4", beta="free"),
    "gap-6": dict(kind="gap", form="end", m=6),
    "gap-8": dict(kind="gap", form="distributed", m=8),
}
TOOLS = ("jifem", "jifem-api", "scipy-de", "scipy-da", "cma", "evosax-cma", "pyswarms", "pysensors-qr",
         "greedy-dopt")
#: The priming command: a budget nothing reaches (a paced command skips what it would have to
#: compile or build past its budget, so a primer under a budget stores nothing it cannot fit)
#: and short stages of the same shapes (two chunks of swarm iterations, one polish round, the
#: epigraph's rounds cut short): every program and set-up value the timed commands use is stored.
PRIME_BUDGET = 100000.0
PRIME_FLAGS = {"robust": ["--iterations", "10", "--rounds", "1", "--restarts", "0"],
               "gap": ["--iterations", "10", "--epigraph-steps", "4"]}
#: jifem's flags besides --budget (the defaults; the budget stops the anytime search).
JIFEM_FLAGS = {"robust": [], "gap": []}
SIZES = {"tiny": dict(budgets=(2.0,), seeds=(0,), problems=("gap-6",),
                      tools=("scipy-de", "greedy-dopt"), peer_draws=200, judge_draws=500),
         "small": dict(budgets=(5.0, 15.0, 60.0, 240.0), seeds=(0,), problems=tuple(PROBLEMS),
                       tools=TOOLS, peer_draws=1000, judge_draws=4000),
         "full": dict(budgets=(5.0, 15.0, 60.0, 240.0), seeds=(0, 1, 2), problems=tuple(PROBLEMS),
                      tools=TOOLS, peer_draws=1000, judge_draws=4000)}
CHUNK = 16  # points per evaluation of the objective (a population is evaluated in chunks)
BAD = 1e3  # the cost of an unusable layout (finite: CMA-ES and annealing need numbers)


class OutOfTime(Exception):
    """Raised by the objective once the largest budget is spent: every peer stops there."""


class Problem:
    """One problem: the unit-box objective (numpy and jax), decoding, judging."""

    def __init__(self, name: str, peer_draws: int, judge_draws: int):
        import jax  # noqa: PLC0415
        import jax.numpy as jnp  # noqa: PLC0415

        from jifem import paper  # noqa: PLC0415
        from jifem.placement import criteria as rc  # noqa: PLC0415
        from jifem.placement import registry  # noqa: PLC0415
        from jifem.placement import space as sp  # noqa: PLC0415
        from jifem.placement.problem import tube_problem  # noqa: PLC0415

        self.name, self.cfg = name, PROBLEMS[name]
        cfg, self.jnp, self.jax = self.cfg, jnp, jax
        self.m, self.form = cfg["m"], cfg["form"]
        self.better = "max" if cfg["kind"] == "gap" else "min"
        free = cfg.get("beta") == "free"
        self.space = sp.tube_space(self.m, self.form, free_beta=free)
        self.sp, self.rc, self.length = sp, rc, paper.LENGTH
        if cfg["kind"] == "gap":
            pb = registry.make_problem(self.form)
            crit = registry.get("gap")
            self.value_fn = lambda s: crit.value(s, pb)  # noqa: E731
            obj = sp.make_slot_objective(self.value_fn, self.space, "max")
            lo, hi = sp.slot_bounds(self.space)
            cost = obj
        else:
            self.tube = tube_problem(self.form)
            self.baseline = paper.layout_sites(cfg["baseline"])
            fm = rc.robust_model(self.tube, self.space.site_member(), jax.random.key(7),
                                 estimator="montecarlo", n_draws=peer_draws,
                                 baseline=self.baseline, dofs=(1, 2))
            space = self.space

            def cost(z):
                v = rc.worst_ratio(sp.decode(z, space), fm)
                return jnp.where(jnp.isfinite(v) & sp.feasible(z, space), v, BAD)

            lo, hi = sp.bounds(self.space)
        self.lo, self.hi = np.asarray(lo), np.asarray(hi)
        self.dim = self.lo.size
        lo_j, hi_j = jnp.asarray(lo), jnp.asarray(hi)
        self._batch = jax.jit(jax.vmap(lambda u: cost(lo_j + jnp.clip(u, 0, 1) * (hi_j - lo_j))))
        for n in (1, CHUNK):  # the only two shapes ever evaluated: compiled before any clock
            self._batch(jnp.full((n, self.dim), 0.5)).block_until_ready()
        if cfg["kind"] == "robust":  # fresh draws no search saw, the baseline on the same draws
            fj = rc.robust_model(self.tube, self.space.site_member(), jax.random.key(20261221),
                                 estimator="montecarlo", n_draws=judge_draws,
                                 baseline=self.baseline, dofs=(1, 2))
            ratio = jax.jit(rc.worst_ratio)
            self.judge_fn = lambda s: ratio(s, fj)  # noqa: E731
        else:
            self.judge_fn = jax.jit(self.value_fn)

    def cost_jax(self, U):
        """Costs of points U (n, dim) of the unit box, jax: one point, or chunks of CHUNK (the
        last padded), so that no population size compiles a program on a peer's clock."""
        jnp = self.jnp
        U = jnp.atleast_2d(jnp.asarray(U))
        n = U.shape[0]
        if n == 1:
            return self._batch(U)
        pad = (-n) % CHUNK
        if pad:
            U = jnp.concatenate([U, jnp.broadcast_to(U[:1], (pad, U.shape[1]))])
        out = [self._batch(U[i:i + CHUNK]) for i in range(0, U.shape[0], CHUNK)]
        return jnp.concatenate(out)[:n]

    # --- decoding and judging -------------------------------------------------------------
    def sites_of_u(self, u):
        z = self.lo + np.clip(u, 0, 1) * (self.hi - self.lo)
        if self.cfg["kind"] == "gap":
            return self.sp.decode(z[:-1], self.space, int(self.sp.slot_of(z, self.space)))
        return self.sp.decode(z, self.space)

    def judge(self, sites) -> float:
        """The gap, or the worst ratio of the p95 tip error (v, w; cases A-C) to the baseline's
        on the fresh draws (what ``jifem place`` reports as robust_ratio, one jitted program)."""
        return float(self.judge_fn(sites))

    def rows(self, sites) -> list:
        s = self.jax.tree_util.tree_map(np.asarray, sites)
        return [[float(x / self.length), float(np.degrees(t)), float(np.degrees(b))]
                for x, t, b in zip(s.x, s.theta, s.beta)]


class Clock:
    """The numpy objective a peer calls: counts, keeps the best point and, for each budget, the
    best point among the evaluations finished within it; raises OutOfTime past the largest."""

    def __init__(self, pb: Problem, budgets):
        self.pb, self.budgets = pb, sorted(budgets)
        self.restart()

    def restart(self):
        """Start the clock (again): after a peer's own compilation, before its first step."""
        self.t0 = time.perf_counter()
        self.best_c, self.best_u, self.best_t = math.inf, None, 0.0
        self.snap = {}  # budget -> (seconds, u)
        self.evaluations = 0

    def _close(self, now: float):
        for b in self.budgets:
            if now > b and b not in self.snap:
                self.snap[b] = (self.best_t, self.best_u)
        if now > self.budgets[-1]:
            raise OutOfTime

    def batch(self, U) -> np.ndarray:
        self._close(time.perf_counter() - self.t0)
        U = np.atleast_2d(np.asarray(U, float))
        c = np.asarray(self.pb.cost_jax(self.pb.jnp.asarray(U)))
        c = np.where(np.isfinite(c), c, BAD)
        self.evaluations += U.shape[0]
        now = time.perf_counter() - self.t0
        self._close(now)  # budgets that ran out during this batch keep the earlier best
        i = int(np.argmin(c))
        if c[i] < self.best_c:
            self.best_c, self.best_u, self.best_t = float(c[i]), U[i].copy(), now
        return c

    def one(self, u) -> float:
        return float(self.batch(np.asarray(u)[None])[0])

    def finish(self):
        for b in self.budgets:
            self.snap.setdefault(b, (self.best_t, self.best_u))
        return self.snap


# --- the iterative peers: each runs until OutOfTime -----------------------------------------
def run_scipy_de(clk: Clock, seed: int):
    from scipy.optimize import differential_evolution  # noqa: PLC0415

    while True:  # restarts with new seeds until the time is spent
        differential_evolution(lambda U: clk.batch(U.T), [(0.0, 1.0)] * clk.pb.dim,
                               vectorized=True, updating="deferred", popsize=20, maxiter=100000,
                               tol=1e-12, polish=False, seed=seed)
        seed += 1000


def run_scipy_da(clk: Clock, seed: int):
    from scipy.optimize import dual_annealing  # noqa: PLC0415

    while True:
        dual_annealing(clk.one, [(0.0, 1.0)] * clk.pb.dim, maxiter=100000, seed=seed)
        seed += 1000


def run_cma(clk: Clock, seed: int):
    import cma  # noqa: PLC0415

    pop, rng = None, np.random.default_rng(seed)
    while True:  # IPOP: restart with a doubled population
        opts = {"bounds": [0.0, 1.0], "seed": int(rng.integers(1, 2**31)), "verbose": -9,
                "maxfevals": 10**9}
        if pop is not None:
            opts["popsize"] = pop
        es = cma.CMAEvolutionStrategy(rng.uniform(0.2, 0.8, clk.pb.dim), 0.3, opts)
        while not es.stop():
            X = es.ask()
            es.tell(X, list(clk.batch(np.asarray(X))))
        pop = 2 * es.popsize


def run_evosax(clk: Clock, seed: int):
    import jax  # noqa: PLC0415
    import jax.numpy as jnp  # noqa: PLC0415
    from evosax.algorithms import CMA_ES  # noqa: PLC0415

    pb, dim = clk.pb, clk.pb.dim
    pop = 4 + int(3 * np.log(dim))
    key = jax.random.key(seed)
    while True:
        es = CMA_ES(population_size=pop, solution=jnp.zeros(dim))
        params = es.default_params
        if hasattr(params, "std_init"):
            params = params.replace(std_init=0.3)

        @jax.jit
        def step(k, state, es=es, params=params):
            k1, k2 = jax.random.split(k)
            x, state = es.ask(k1, state, params)
            f = pb.cost_jax(x)
            f = jnp.where(jnp.isfinite(f), f, BAD)
            state, _ = es.tell(k2, x, f, state, params)
            return state, x, f

        key, k0 = jax.random.split(key)
        state = es.init(k0, jax.random.uniform(k0, (dim,), minval=0.2, maxval=0.8), params)
        if clk.best_u is None and not clk.snap:  # its compilation is not timed (nor the objective's)
            jax.block_until_ready(step(k0, state))
            clk.restart()
        last, stall = math.inf, 0
        while stall < 200:
            key, k = jax.random.split(key)
            state, x, f = step(k, state)
            c = clk.batch(np.asarray(x))  # the Clock records the population's best (re-evaluated)
            stall = 0 if c.min() < last - 1e-9 else stall + 1
            last = min(last, float(c.min()))
        pop *= 2


def run_pyswarms(clk: Clock, seed: int):
    import logging  # noqa: PLC0415

    import pyswarms as ps  # noqa: PLC0415

    logging.getLogger("pyswarms").setLevel(logging.ERROR)
    np.random.seed(seed)
    n = clk.pb.dim
    opt = ps.single.GlobalBestPSO(n_particles=50, dimensions=n,
                                  options={"c1": 1.49618, "c2": 1.49618, "w": 0.7298},
                                  bounds=(np.zeros(n), np.ones(n)), velocity_clamp=(-0.25, 0.25),
                                  bh_strategy="nearest", vh_strategy="zero")
    while True:
        opt.optimize(clk.batch, iters=20, verbose=False)


ITERATIVE = {"scipy-de": run_scipy_de, "scipy-da": run_scipy_da, "cma": run_cma,
             "evosax-cma": run_evosax, "pyswarms": run_pyswarms}


# --- the greedy pickers on a candidate grid -------------------------------------------------
def candidates(pb: Problem):
    """(x mm, theta rad, beta rad) of the candidate rows, and whether each is tilted."""
    L = pb.length
    x = np.linspace(0.2 * L, 0.8 * L, 25)
    th = np.linspace(-np.pi, np.pi, 24, endpoint=False)
    free = pb.cfg.get("beta") == "free"
    betas = np.radians(np.arange(0, 91, 15)) if free else np.radians([0.0, 45.0])
    X, T, B = (a.ravel() for a in np.meshgrid(x, th, betas, indexing="ij"))
    return X, T, B, np.isclose(B, np.pi / 4)


def sensor_rows(pb: Problem, X, T, B) -> np.ndarray:
    """The candidates' rows of the sensor-to-parameter map A, columns scaled to unit norm
    (built once per problem, before a greedy tool's clock starts, as the objective is)."""
    key = (X.size, pb.cfg.get("beta"), pb.form)
    if key in _ROWS:
        return _ROWS[key]
    from jifem import paper  # noqa: PLC0415
    from jifem.section_fits import column_scales, shear_ratios, sensor_matrix  # noqa: PLC0415

    sec, mat = paper.section(), paper.material()
    m_y, m_z = shear_ratios(sec, mat)
    A = np.asarray(sensor_matrix(X, T, B, pb.form, radius=sec.R, nu=mat.nu, m_y=m_y, m_z=m_z))
    _ROWS[key] = A * np.asarray(column_scales(A))
    return _ROWS[key]


_ROWS: dict = {}


def _pick_with_rule(order, tilted, pb: Problem) -> np.ndarray:
    """The first rows of a ranking that satisfy the rule: one tilted, m - 1 axial (free angles:
    the first m rows)."""
    if pb.cfg.get("beta") == "free":
        return np.asarray(order[:pb.m])
    t = [i for i in order if tilted[i]][:1]
    a = [i for i in order if not tilted[i]][:pb.m - 1]
    return np.asarray(t + a)


def pick_pysensors(pb: Problem, seed: int) -> np.ndarray:
    import pysensors as pys  # noqa: PLC0415

    X, T, B, tilted = candidates(pb)
    A = sensor_rows(pb, X, T, B)  # (n_cand, p)
    model = pys.SSPOR(basis=pys.basis.Identity(n_basis_modes=A.shape[1]), n_sensors=pb.m)
    model.fit(A.T, seed=seed)  # samples = the p parameter directions, features = candidates
    order = list(np.asarray(model.get_all_sensors()))
    sel = _pick_with_rule(order, tilted, pb)
    return np.stack([X[sel], T[sel], B[sel]])


def pick_dopt(pb: Problem, seed: int) -> np.ndarray:
    """jifem's greedy D-optimal pick (:func:`jifem.placement.greedy.greedy_d_optimal`, the one
    ``--init greedy`` seeds the swarms with) on the same grid: 25 stations, 24 angles."""
    from jifem.placement import greedy, registry  # noqa: PLC0415

    s = greedy.greedy_d_optimal(registry.make_problem(pb.form), pb.space)
    return np.stack([np.asarray(s.x), np.asarray(s.theta), np.asarray(s.beta)])


GREEDY = {"pysensors-qr": pick_pysensors, "greedy-dopt": pick_dopt}


def sites_of_rows(pb: Problem, xtb: np.ndarray):
    from jifem.sensors import make_sites  # noqa: PLC0415

    order = np.lexsort((xtb[1], xtb[0]))
    x, t, b = (np.asarray(v)[order] for v in xtb)
    return make_sites(x, t, b)


# --- jifem as whole commands ----------------------------------------------------------------
def jifem_runs(pb: Problem, seed: int, cache: str, budgets) -> list[tuple[float, object, dict]]:
    """(wall seconds, sites, what else the command said) of ``jifem place ... --budget B`` at
    each budget B (the store warm from one priming command of the same shapes, another seed,
    :data:`PRIME_FLAGS`, :data:`PRIME_BUDGET`). The third item, kept in the layouts file:
    the command's CPU seconds (user + system: on a loaded machine the wall clock is mostly
    waiting for a core), its own ``seconds`` (from the parser on) and ``skipped``."""
    import resource  # noqa: PLC0415

    from jifem.sensors import sites_from_degrees  # noqa: PLC0415

    cfg = pb.cfg
    base = ["place", "--form", cfg["form"], "--sensors", str(cfg["m"]), "--report-draws", "0",
            "--json", *JIFEM_FLAGS[cfg["kind"]]]
    if cfg["kind"] == "gap":
        base += ["--criterion", "gap"]
    else:
        base += ["--criterion", "robust", "--baseline", cfg["baseline"], "--beta", cfg["beta"]]
    env = C.command_env(cache)
    cmd = [sys.executable, "-m", "jifem", *base]
    t = time.perf_counter()
    subprocess.run([*cmd, "--seed", str(seed + 100), "--budget", str(PRIME_BUDGET),
                    *PRIME_FLAGS[cfg["kind"]]], env=env,
                   capture_output=True, check=True)  # primes the store (cold)
    print(f"  jifem priming (cold, {' '.join(PRIME_FLAGS[cfg['kind']])}): "
          f"{time.perf_counter() - t:.1f} s",
          flush=True)
    out = []
    for b in budgets:
        before = resource.getrusage(resource.RUSAGE_CHILDREN)
        t = time.perf_counter()
        r = subprocess.run([*cmd, "--seed", str(seed), "--budget", str(b)], env=env,
                           capture_output=True, text=True, check=True)
        wall = time.perf_counter() - t
        after = resource.getrusage(resource.RUSAGE_CHILDREN)
        cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
        res = json.loads(r.stdout)
        rows = np.asarray(res["layout"], float)
        said = dict(cpu_s=cpu, command_s=res.get("seconds"), skipped=res.get("skipped"))
        out.append((wall, sites_from_degrees([tuple(row) for row in rows], pb.length), said))
        print(f"  jifem --budget {b:g}: {wall:.1f} s ({cpu:.1f} s of CPU); skipped "
              f"{res.get('skipped')}", flush=True)
    return out


def jifem_api_runs(pb: Problem, seed: int, budgets) -> list[tuple[float, object]]:
    """(seconds, sites) of the library's anytime search (``place`` / ``place_robust`` with
    ``deadline``, the default sizes, chunks of 5 iterations) at each budget, in this process:
    its programs compiled before any clock, as the peers' objective is, by a first search of the
    same sizes but one chunk of swarm iterations and a deadline no stage reaches (another seed:
    every later stage runs once in the pieces a deadline cuts it into, so no program compiles
    on a clock)."""
    import jax  # noqa: PLC0415

    from jifem.placement import configs as cf  # noqa: PLC0415
    from jifem.placement import presets, registry  # noqa: PLC0415
    from jifem.placement.search import place, place_robust  # noqa: PLC0415

    cfg = pb.cfg
    if cfg["kind"] == "gap":
        problem, kw = registry.make_problem(pb.form), cf.from_sizes(presets.GAP)

        def run(key, deadline, kw=kw):
            return place(key, "gap", problem, pb.space, chunk=5, deadline=deadline, **kw).sites
    else:
        kw = cf.from_sizes(presets.sizes("robust", free_beta=cfg["beta"] == "free"))

        def run(key, deadline, kw=kw, restarts=presets.RESTARTS):
            return place_robust(key, pb.tube, [pb.space], pb.baseline, model={"dofs": (1, 2)},
                                chunk=5, deadline=deadline, restarts=restarts, **kw).sites
    t = time.perf_counter()
    # under a deadline (one far off): the stages run in the pieces a deadline cuts them into,
    # the programs the timed searches call
    warm = dict(kw, swarm=kw["swarm"]._replace(n_iterations=5))
    run(jax.random.key(seed + 100), t + 1e5, warm, *([] if cfg["kind"] == "gap" else [0]))
    print(f"  jifem-api warm-up: {time.perf_counter() - t:.1f} s", flush=True)
    out = []
    for b in budgets:
        t = time.perf_counter()
        s = run(jax.random.key(seed), t + b)
        out.append((time.perf_counter() - t, s))
        print(f"  jifem-api deadline {b:g} s: {out[-1][0]:.1f} s", flush=True)
    return out


def run_problem(name: str, tools, budgets, seeds, peer_draws, judge_draws, emit,
                jifem_budgets=None):
    """Every tool on problem ``name`` at ``budgets`` (jifem's whole commands at
    ``jifem_budgets`` where given: a long peer run beside short commands, ``--reach``)."""
    pb = Problem(name, peer_draws, judge_draws)
    for seed in seeds:
        for tool in tools:
            print(f"{name} {tool} seed {seed}", flush=True)
            if tool == "jifem":
                mine = budgets if jifem_budgets is None else jifem_budgets
                with tempfile.TemporaryDirectory(prefix="jifem-peers-") as cache:
                    runs = jifem_runs(pb, seed, cache, mine)
                for b, (w, s, said) in zip(mine, runs):  # over its budget: no value
                    late = pb.judge(s)  # the layout's value all the same (layouts file)
                    emit(pb, tool, b, w, late if w <= b else None, s, seed,
                         extra=dict(said, judged=late))
            elif tool == "jifem-api":
                for b, (w, s) in zip(budgets, jifem_api_runs(pb, seed, budgets)):
                    emit(pb, tool, b, w, pb.judge(s) if w <= b else None, s, seed)
            elif tool in GREEDY:
                sensor_rows(pb, *candidates(pb)[:3])  # the candidate map, untimed
                t = time.perf_counter()
                s = sites_of_rows(pb, GREEDY[tool](pb, seed))
                sec = time.perf_counter() - t
                v = pb.judge(s)
                for b in budgets:
                    emit(pb, tool, b, sec, v, s, seed, candidates(pb)[0].size)
            else:
                clk = Clock(pb, budgets)
                try:
                    ITERATIVE[tool](clk, seed)
                except OutOfTime:
                    pass
                for b, (sec, u) in sorted(clk.finish().items()):
                    if u is None:
                        emit(pb, tool, b, None, None, None, seed)
                        continue
                    s = pb.sites_of_u(u)
                    emit(pb, tool, b, sec, pb.judge(s), s, seed, clk.evaluations)


def judge_file(path: str, out: str, peer_draws: int, judge_draws: int) -> list:
    """The jifem lines of the layouts file ``path`` that lack ``judged``, each with its layout's
    value on the fresh draws (:meth:`Problem.judge`, late commands included), appended to
    ``out``; returns them."""
    with open(path) as f:
        lines = [json.loads(ln) for ln in f if ln.strip()]
    problems, done = {}, []
    for r in lines:
        if r["tool"] != "jifem" or "judged" in r or r.get("layout") is None:
            continue
        if r["problem"] not in problems:
            problems[r["problem"]] = Problem(r["problem"], peer_draws, judge_draws)
        pb = problems[r["problem"]]
        rows = np.asarray(r["layout"], float)  # x/L, theta deg, beta deg, in the search's order
        from jifem.sensors import make_sites  # noqa: PLC0415

        sites = make_sites(rows[:, 0] * pb.length, np.radians(rows[:, 1]), np.radians(rows[:, 2]))
        done.append(dict(r, judged=pb.judge(sites), judged_from=os.path.basename(path)))
        print(f"  {r['problem']} at {r['budget_s']:g} s: {done[-1]['judged']:.4g}", flush=True)
        if out:
            with open(out, "a") as f:
                f.write(json.dumps(done[-1]) + "\n")
    return done


def _median_rows(rows):
    """{(problem, tool, budget): (seconds, value)}: the median over seeds (value; its seconds)."""
    groups = {}
    for r in rows:
        if r["value"] is not None:
            groups.setdefault((r["problem"], r["tool"], r["budget_s"]), []).append(r)
    out = {}
    for k, rs in groups.items():
        rs = sorted(rs, key=lambda r: r["value"])
        mid = rs[len(rs) // 2]
        out[k] = (mid["seconds"], mid["value"])
    return out


def figures(rows, folder):
    """Value against seconds, one line per tool, one figure per problem."""
    import matplotlib  # noqa: PLC0415

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt  # noqa: PLC0415

    os.makedirs(folder, exist_ok=True)
    med = _median_rows(rows)
    for problem in sorted({r["problem"] for r in rows}):
        fig, ax = plt.subplots(figsize=(6.4, 4.2))
        for tool in TOOLS:
            pts = sorted((max(s, 1e-2), v) for (pr, t, b), (s, v) in med.items()
                         if pr == problem and t == tool)
            if pts:
                xs, ys = zip(*pts)
                ax.plot(xs, ys, marker="o", label=tool, lw=2.5 if tool == "jifem" else 1.2,
                        drawstyle="steps-post")
        ax.set_xscale("log")
        ax.set_xlabel("seconds to the layout (jifem: the whole command)")
        ax.set_ylabel("robust ratio on fresh draws (lower is better)" if "tube" in problem
                      else "gap (higher is better)")
        ax.set_title(f"{problem}: value against time")
        ax.legend(fontsize=7)
        fig.tight_layout()
        fig.savefig(os.path.join(folder, f"placement_peers_{problem}.png"), dpi=110)
        plt.close(fig)


def table(rows) -> str:
    """Markdown: per problem and budget, each tool's value (median over seeds), and each jifem
    line's margin over the best peer (positive: jifem better)."""
    med = _median_rows(rows)
    better = {r["problem"]: r["better"] for r in rows}
    tools = [t for t in TOOLS if any(r["tool"] == t for r in rows)]
    ours = [t for t in ("jifem", "jifem-api") if t in tools]
    lines = ["| problem | budget (s) | " + " | ".join(tools) + " | "
             + " | ".join(f"{t} - best peer" for t in ours) + " |",
             "|---|---|" + "---|" * (len(tools) + len(ours))]
    for problem in sorted(better):
        for b in sorted({k[2] for k in med if k[0] == problem}):
            vals = {t: med.get((problem, t, b)) for t in tools}
            cells = ["-" if v is None else f"{v[1]:.4g}" for v in vals.values()]
            sign = 1 if better[problem] == "max" else -1
            peers = [v[1] for t, v in vals.items() if not t.startswith("jifem") and v is not None]
            best = None if not peers else (max if sign > 0 else min)(peers)
            for t in ours:
                j = vals.get(t)
                cells.append("-" if j is None or best is None else f"{sign * (j[1] - best):+.4g}")
            lines.append(f"| {problem} | {b:g} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


#: The robust ratios a 30-CPU-minute differential evolution on the Monte Carlo reached (an
#: earlier study, docs/placement.md): the targets of :func:`reach_table`.
DE_LONG = {"tube-c3-rule": 0.97, "tube-c3-free": 0.88, "tube-c4-rule": 0.86, "tube-c4-free": 0.80}


def reach_table(rows, targets=None) -> str:
    """Markdown: per robust problem, the seconds each tool took to a layout at or below the
    target (:data:`DE_LONG`): jifem, the wall clock of its first command (in budget order)
    whose layout reaches it; a peer, when the best-so-far of the first budget that reaches it
    was found ("> B s": not within its largest budget B); their ratio (a lower bound where the
    peer never reached it)."""
    targets = DE_LONG if targets is None else targets
    lines = ["| problem | target | jifem: seconds (value) | scipy-de: seconds (value at its "
             "largest budget) | scipy-de / jifem |", "|---|---|---|---|---|"]
    for problem, target in targets.items():
        mine = sorted((r for r in rows if r["problem"] == problem), key=lambda r: r["budget_s"])
        if not mine:
            continue

        def first(tool):
            for r in mine:
                if r["tool"] == tool and r["value"] is not None and r["value"] <= target:
                    return r
            return None

        j, d = first("jifem"), first("scipy-de")
        de_rows = [r for r in mine if r["tool"] == "scipy-de"]
        last = de_rows[-1] if de_rows else None
        jt = "not reached" if j is None else f"{j['seconds']:.1f} ({j['value']:.4g})"
        if d is not None:
            dt = f"{d['seconds']:.1f} ({d['value']:.4g})"
            rel = "" if j is None else f"{d['seconds'] / j['seconds']:.3g}"
        elif last is not None:
            held = "-" if last["value"] is None else f"{last['value']:.4g}"
            dt = f"> {last['budget_s']:g} ({held})"
            rel = "" if j is None else f"> {last['budget_s'] / j['seconds']:.3g}"
        else:
            dt, rel = "-", ""
        lines.append(f"| {problem} | {target:g} | {jt} | {dt} | {rel} |")
    return "\n".join(lines)


def main(argv=None) -> int:
    p = C.parser(__doc__.split("\n\n")[0])
    p.add_argument("--budgets", default=None, help="wall-clock budgets, s, comma-separated")
    p.add_argument("--jifem-budgets", default=None,
                   help="jifem's whole commands at these budgets, s (default --budgets): e.g. "
                        "short commands beside a peer run to the largest of --budgets")
    p.add_argument("--problems", default=None, help=f"comma-separated from {','.join(PROBLEMS)}")
    p.add_argument("--tools", default=None, help=f"comma-separated from {','.join(TOOLS)}")
    p.add_argument("--seeds", default=None, help="comma-separated seeds")
    p.add_argument("--peer-draws", type=int, default=None)
    p.add_argument("--judge-draws", type=int, default=None)
    p.add_argument("--report", default=None, metavar="FILE",
                   help="no run: the markdown table and the figures of a results file")
    p.add_argument("--reach", default=None, metavar="FILE",
                   help="no run: the seconds each tool took to the 30-CPU-minute DE's robust "
                        "ratios (DE_LONG) in a results file")
    p.add_argument("--judge", default=None, metavar="FILE",
                   help="no run: judge the jifem layouts of a layouts file that lack 'judged' "
                        "(late commands included), appended with it to --out")
    a = p.parse_args(argv)
    if a.judge:
        cfg = SIZES[a.size]
        C.setup_jax()
        judge_file(a.judge, a.out, a.peer_draws or cfg["peer_draws"],
                   a.judge_draws or cfg["judge_draws"])
        return 0
    if a.reach:
        with open(a.reach) as f:
            print(reach_table([json.loads(line) for line in f if line.strip()]))
        return 0
    if a.report:
        with open(a.report) as f:
            rows = [json.loads(line) for line in f if line.strip()]
        print(table(rows))
        if a.figures != "none":
            figures(rows, a.figures or os.path.join(os.path.dirname(os.path.abspath(__file__)),
                                                    "figures"))
        return 0
    cfg = SIZES[a.size]
    budgets = ([float(b) for b in a.budgets.split(",")] if a.budgets else list(cfg["budgets"]))
    problems = a.problems.split(",") if a.problems else cfg["problems"]
    tools = a.tools.split(",") if a.tools else cfg["tools"]
    seeds = [int(s) for s in a.seeds.split(",")] if a.seeds else cfg["seeds"]
    for name in problems:
        if name not in PROBLEMS:
            p.error(f"--problems: unknown problem {name!r}; choose from {sorted(PROBLEMS)}")
    for t in tools:
        if t not in TOOLS:
            p.error(f"--tools: unknown tool {t!r}; choose from {list(TOOLS)}")
    C.setup_jax()
    out = a.out or (None if a.size == "tiny" else os.path.join(
        os.path.dirname(os.path.abspath(__file__)), "results", f"placement_peers_{a.size}.jsonl"))
    rep = C.Reporter("placement_peers", a.size)  # stdout: the benchmarks' common fields
    rows = []

    def emit(pb, tool, budget, seconds, value, sites, seed, evaluations=None, extra=None):
        row = dict(problem=pb.name, tool=tool, budget_s=budget, seconds=seconds, value=value,
                   better=pb.better)
        rows.append(row)
        rate = (None if not evaluations or not seconds else evaluations / seconds)
        rep.emit(impl=tool, case=f"{pb.name} at {budget:g} s", median_s=seconds, compile_s=0.0,
                 rate=rate, **{k: row[k] for k in ("problem", "budget_s", "value", "better")},
                 seed=seed)
        if out:
            os.makedirs(os.path.dirname(os.path.abspath(out)), exist_ok=True)
            with open(out, "a") as f:
                f.write(json.dumps(row) + "\n")
            with open(out.replace(".jsonl", "_layouts.jsonl"), "a") as f:
                f.write(json.dumps(dict(row, seed=seed, layout=None if sites is None
                                        else pb.rows(sites), **(extra or {}))) + "\n")

    for name in problems:
        run_problem(name, tools, budgets, seeds, a.peer_draws or cfg["peer_draws"],
                    a.judge_draws or cfg["judge_draws"], emit,
                    [float(b) for b in a.jifem_budgets.split(",")] if a.jifem_budgets else None)
    # At --size tiny (the smoke test) the figures go only where --figures says: the repository's
    # figures are the measured run's.
    if a.figures != "none" and (a.figures or a.size != "tiny"):
        figures(rows, a.figures or os.path.join(os.path.dirname(os.path.abspath(__file__)),
                                                "figures"))
    return 0


if __name__ == "__main__":
    sys.exit(main())
