"""Does a greedy D-optimal seed (``init="greedy"``) help the swarms? The value after a short
search, seeded against random, same seeds (docs/placement.md, "Greedy seeds").

- ``gap-6``: ``place`` on the gap, 16 swarms x 20 particles x 25 iterations and 40 epigraph steps
  on the 16 swarms' bests (the final value), seeds 0-2;
- ``tube-c3-rule``: the robust search's swarm stage, 2 swarms x 24 x 40 on the analytic worst
  ratio against C3 (the value the polish starts from), seeds 0-2.

One JSON object a line to the file given (default benchmarks/results/placement_init_greedy.jsonl):
problem, init, seed, value (the gap, or the screened ratio), seconds (compilation included in a
configuration's first line).

    nice -n 10 python benchmarks/study_init_greedy.py
"""

import json
import os
import sys
import time

from jifem.config import enable_x64

enable_x64()

import jax  # noqa: E402
import numpy as np  # noqa: E402

from jifem import paper  # noqa: E402
from jifem.placement import criteria as rc  # noqa: E402
from jifem.placement import greedy, registry  # noqa: E402
from jifem.placement import space as sp  # noqa: E402
from jifem.placement.configs import EpigraphConfig, SwarmConfig  # noqa: E402
from jifem.placement.problem import tube_problem  # noqa: E402
from jifem.placement.search import _starts, place  # noqa: E402

SEEDS = (0, 1, 2)


def main(path: str) -> None:
    with open(path, "a") as out:
        def emit(**row):
            print(row, flush=True)
            out.write(json.dumps(row) + "\n")

        pb, space = registry.make_problem("end"), sp.tube_space(6, "end")
        for seed in SEEDS:
            for init in greedy.INITS:
                t = time.perf_counter()
                r = place(jax.random.key(seed), "gap", pb, space, swarm=SwarmConfig(16, 20, 25),
                          epigraph=EpigraphConfig(steps=40, n_starts=16), init=init)
                emit(problem="gap-6", init=init, seed=seed, value=r.value,
                     seconds=time.perf_counter() - t)
        tube = tube_problem("end")
        an = rc.robust_model(tube, space.site_member(), baseline=paper.layout_sites("C3"),
                             dofs=(1, 2))
        z0 = greedy.seed_vector(registry.problem_of(tube), space)[None]
        for seed in SEEDS:
            for init in greedy.INITS:
                t = time.perf_counter()
                _, screened, _, _ = _starts(jax.random.key(seed), space, an, SwarmConfig(2, 24, 40),
                                            1, None, seeds=z0 if init == "greedy" else None)
                emit(problem="tube-c3-rule", init=init, seed=seed,
                     value=float(np.min(screened)), seconds=time.perf_counter() - t)


if __name__ == "__main__":
    main(sys.argv[1] if len(sys.argv) > 1 else os.path.join(
        os.path.dirname(os.path.abspath(__file__)), "results", "placement_init_greedy.jsonl"))
