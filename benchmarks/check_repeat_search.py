"""Wall time and XLA compilations of a second placement search in one process.

    python benchmarks/check_repeat_search.py [--repeats 2]

Runs ``jifem.placement.search.place`` at a tiny size (the sizes of
tests/test_placement.py::test_place_returns_consistent_best_not_worse_than_swarms, with every
stage switched on: swarms, Adam refinement, Nelder-Mead polish, epigraph polish) ``repeats``
times in one process, each with a new key, for the gap (tilt slot searched, threshold: chunked
swarms) and the condition number (all at once), and prints one JSON line per call: its wall
time and the number of XLA compilations it triggered. A search whose stages are jitted once
per process compiles nothing on its second call. Not a benchmark of speed (its numbers come
from one noisy run); it shows whether a later search recompiles.
"""

from __future__ import annotations

import argparse
import json
import time


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--repeats", type=int, default=2)
    args = ap.parse_args(argv)

    import jifem.config  # noqa: PLC0415

    jifem.config.enable_x64()
    import jax  # noqa: PLC0415

    import jifem  # noqa: PLC0415
    from jifem.placement import registry  # noqa: PLC0415
    from jifem.placement import space as sp  # noqa: PLC0415
    from jifem.placement.configs import (EpigraphConfig, PolishConfig,  # noqa: PLC0415
                                         RefineConfig, SwarmConfig)
    from jifem.placement.search import place  # noqa: PLC0415

    compiles = []
    jax.monitoring.register_event_duration_secs_listener(
        lambda event, _secs, **_kw: compiles.append(event)
        if event == "/jax/core/compile/backend_compile_duration" else None)

    end = registry.make_problem("end")
    sizes = dict(swarm=SwarmConfig(2, 6, 6), refine=RefineConfig(steps=4, n_starts=2),
                 polish=PolishConfig(steps=4, n_starts=2))
    cases = {"gap": dict(space=sp.tube_space(6), epigraph=EpigraphConfig(steps=2, n_starts=2),
                         threshold=1e9),
             "cond": dict(space=sp.tube_space(7))}
    for criterion, kw in cases.items():
        kw = dict(kw)
        space = kw.pop("space")
        for i in range(args.repeats):
            n0 = len(compiles)
            t0 = time.perf_counter()
            res = place(jax.random.key(i), criterion, end, space, **sizes, **kw)
            wall = time.perf_counter() - t0
            print(json.dumps({"criterion": criterion, "call": i + 1, "wall_s": round(wall, 3),
                              "compilations": len(compiles) - n0, "value": res.value,
                              "jifem": jifem.__file__}), flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
