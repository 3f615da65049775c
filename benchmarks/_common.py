"""Shared helpers of the jifem benchmarks (timing, JSON lines, sizes, figures).

Every bench script is standalone (``python benchmarks/bench_x.py --size small``); running a script
puts this folder on ``sys.path``, so ``import _common`` works without installing anything.

Timing protocol (STYLE section 9): the first call of a jitted function is timed on its own
(``compile_s``: tracing + compilation + one run); the steady state is the median of ``repeats``
further calls, each ended by ``jax.block_until_ready``. numpy baselines have ``compile_s = 0``.
Every figure a script reports beside a time is a ratio against a baseline measured in the same
run, so the (noisy, shared) machine cancels out as far as it can.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import sys
import time
from typing import Any, Callable

SIZES = ("tiny", "small", "full")

# The repository root, so that ``import jifem`` works from a checkout without an install.
_ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
if _ROOT not in sys.path:
    sys.path.insert(1, _ROOT)


def parser(description: str) -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(description=description)
    p.add_argument("--size", choices=SIZES, default="small",
                   help="tiny: seconds (smoke test); small: the README tables; full: the issue's sizes")
    p.add_argument("--out", default=None,
                   help="also append the JSON lines to this file (default: $OUT/<bench>.jsonl if "
                        "$OUT is set)")
    p.add_argument("--figures", default=None,
                   help="folder for the PNG scaling curves (default: benchmarks/figures; 'none': skip)")
    p.add_argument("--repeats", type=int, default=None, help="steady-state repeats (default by size)")
    p.add_argument("--methods", default=None,
                   help="eigenvalue back ends of the jifem rows, comma-separated from lapack,kernel "
                        "(default: both where jifem.eig exists; lapack only at --size tiny, because "
                        "the kernel takes 15-90 s to compile per batch shape on a busy 2-core CPU)")
    return p


def setup_jax():
    """float64 on, then import jax (call at the top of main())."""
    import jifem.config  # noqa: PLC0415

    jifem.config.enable_x64()
    import jax  # noqa: PLC0415

    return jax


def env() -> dict[str, Any]:
    import jax  # noqa: PLC0415
    import jax.numpy as jnp  # noqa: PLC0415

    dev = jax.devices()[0]
    return {"device": f"{dev.platform}:{getattr(dev, 'device_kind', dev.platform)}",
            "n_devices": jax.device_count(), "jax_version": jax.__version__,
            "dtype": str(jnp.result_type(float)), "python": platform.python_version(),
            "cpu_count": os.cpu_count()}


class Reporter:
    """Prints one JSON line per measurement (and appends it to a file if asked)."""

    def __init__(self, bench: str, size: str, out: str | None = None):
        self.bench, self.size = bench, size
        if out is None and os.environ.get("OUT"):
            out = os.path.join(os.environ["OUT"], f"{bench}.jsonl")
        self.out = out
        self.env = env()
        self.rows: list[dict] = []

    def emit(self, **fields) -> dict:
        row = {"bench": self.bench, "size": self.size, **fields, **self.env}
        self.rows.append(row)
        line = json.dumps(row, default=_json_default)
        print(line, flush=True)
        if self.out:
            os.makedirs(os.path.dirname(os.path.abspath(self.out)), exist_ok=True)
            with open(self.out, "a") as f:
                f.write(line + "\n")
        return row


def command_env(cache: str | None = None) -> dict:
    """The environment of a timed ``python -m jifem`` command: this one, the repository on
    ``PYTHONPATH``, ``JIFEM_CACHE_DIR=cache`` (where given) and without
    ``PYTHONDONTWRITEBYTECODE``: a user's Python writes jifem's bytecode on its first import and
    reads it after, while with the variable set (as on the project's shared machines) every
    command compiles jifem's modules again (0.25-0.4 s of each command on the 2 cores)."""
    env = dict(os.environ)
    env.pop("PYTHONDONTWRITEBYTECODE", None)
    env["PYTHONPATH"] = _ROOT + os.pathsep + env.get("PYTHONPATH", "")
    if cache is not None:
        env["JIFEM_CACHE_DIR"] = cache
    return env


def append_jsonl(path: str | None, rows) -> None:
    """Append ``rows`` (dicts) to the JSON-lines file ``path`` (nothing when None)."""
    if path:
        os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
        with open(path, "a") as f:
            f.writelines(json.dumps(r, default=_json_default) + "\n" for r in rows)


def _json_default(o):
    try:
        return float(o)
    except (TypeError, ValueError):
        return str(o)


def block(x):
    import jax  # noqa: PLC0415

    return jax.block_until_ready(x)


def time_jax(fn: Callable[[], Any], repeats: int, min_time: float = 0.0) -> tuple[float, float, Any]:
    """(compile_s, median_s, last output) of a no-argument jax call.

    ``min_time``: keep repeating (up to 50 times ``repeats``) until that much steady time has
    been spent, so that very short calls get enough samples.
    """
    t0 = time.perf_counter()
    out = block(fn())
    compile_s = time.perf_counter() - t0
    ts = []
    spent = 0.0
    while len(ts) < repeats or (spent < min_time and len(ts) < 50 * repeats):
        t0 = time.perf_counter()
        out = block(fn())
        dt = time.perf_counter() - t0
        ts.append(dt)
        spent += dt
    return compile_s, statistics.median(ts), out


def time_numpy(fn: Callable[[], Any], repeats: int, min_time: float = 0.0) -> tuple[float, Any]:
    """(median_s, last output) of a no-argument numpy call (no compile step)."""
    ts, out, spent = [], None, 0.0
    while len(ts) < repeats or (spent < min_time and len(ts) < 50 * repeats):
        t0 = time.perf_counter()
        out = fn()
        dt = time.perf_counter() - t0
        ts.append(dt)
        spent += dt
    return statistics.median(ts), out


def figures_dir(arg: str | None) -> str | None:
    if arg == "none":
        return None
    d = arg or os.path.join(os.path.dirname(os.path.abspath(__file__)), "figures")
    os.makedirs(d, exist_ok=True)
    return d


def save_scaling(path: str, x, series: dict, *, xlabel: str, ylabel: str, title: str = "") -> str:
    """Scaling curve via jifem.plotting.plot_scaling, saved as PNG."""
    import matplotlib  # noqa: PLC0415

    matplotlib.use("Agg")
    from jifem import plotting  # noqa: PLC0415

    fig, ax = plotting.plot_scaling(x, series, xlabel=xlabel, ylabel=ylabel)
    if title:
        ax.set_title(title, fontsize=9)
        fig.tight_layout()
    return plotting.save(fig, path)


def eig_methods(args) -> list[str]:
    """The eigenvalue back ends to benchmark (see --methods)."""
    if args.methods:
        methods = [m.strip() for m in args.methods.split(",") if m.strip()]
    else:
        methods = ["lapack"] if args.size == "tiny" else ["lapack", "kernel"]
    if "kernel" in methods and not eig_kernel_available():
        note("jifem.eig.eigvals not available: the 'kernel' rows are skipped")
        methods.remove("kernel")
    elif "kernel" not in methods:
        note("the 'kernel' rows are skipped (pass --methods lapack,kernel to include them)")
    return methods


def eig_kernel_available() -> bool:
    """Whether jifem.eig (the plain-jnp eigenvalue kernel) is importable with ``eigvals``."""
    try:
        from jifem import eig  # noqa: PLC0415

        return hasattr(eig, "eigvals")
    except Exception:  # noqa: BLE001 (any import failure means "not there yet")
        return False


def note(msg: str) -> None:
    print(f"# {msg}", file=sys.stderr, flush=True)


WING_SPAR = os.path.join(_ROOT, "examples", "wing-frame", "model-spar.toml")
WING_SPAR_24 = os.path.join(_ROOT, "examples", "wing-frame", "layout-24-spar.json")


def wing_spar_24(names_prefix: str = "g"):
    """The wing with one inverse member over the main spar (``examples/wing-frame/
    model-spar.toml``) carrying the 24 gratings chosen on it (``layout-24-spar.json``), named
    g1..g24: a :class:`jifem.io.model_file.MonitorModel`."""
    import numpy as np  # noqa: PLC0415

    from jifem.io.layout_file import read_layout_file  # noqa: PLC0415
    from jifem.io.model_file import load_model  # noqa: PLC0415
    from jifem.sensors import sites_from_degrees  # noqa: PLC0415

    model = load_model(WING_SPAR)
    rows = read_layout_file(WING_SPAR_24, width=4)
    length = float(np.linalg.norm(np.diff(np.asarray(model.frame.nodes)[:2], axis=0)))
    sites = sites_from_degrees(rows[:, 1:], length, rows[:, 0].astype(int))
    names = tuple(f"{names_prefix}{i + 1}" for i in range(rows.shape[0]))
    return model._replace(sites=sites, names=names, source="")
