"""Small helpers shared by the subcommands."""

from __future__ import annotations

import json
import sys
import time


def json_units(**fields) -> dict:
    """The ``"units"`` object of a ``--json`` output: the library's lengths in mm and angles in rad
    (docs/reference.md section 0), plus the units of the output's own fields (e.g.
    ``strain="strain"`` for mm/mm, as the model file's ``[strains] unit`` names it; ``pct="%"``;
    ``"1"`` for a pure number)."""
    return {"length": "mm", "angle": "rad", **fields}


def print_json(obj, units: dict | None = None) -> None:
    """Print one JSON object on stdout, with ``units`` (from :func:`json_units`) as its
    ``"units"`` field."""
    from jifem.io.jsonable import to_jsonable  # noqa: PLC0415 (imports JAX)

    if units is not None:
        obj = {**obj, "units": units}
    json.dump(to_jsonable(obj), sys.stdout)
    sys.stdout.write("\n")


def format_table(header, rows, floatfmt="{:.4g}") -> str:
    """A plain aligned text table."""
    import numpy as np  # noqa: PLC0415

    cells = [[str(h) for h in header]]
    for r in rows:
        cells.append([floatfmt.format(c) if isinstance(c, (float, np.floating)) else str(c) for c in r])
    widths = [max(len(row[i]) for row in cells) for i in range(len(header))]
    lines = ["  ".join(c.rjust(w) for c, w in zip(row, widths)) for row in cells]
    lines.insert(1, "  ".join("-" * w for w in widths))
    return "\n".join(lines)


_COMPILE_EVENTS = ("/jax/core/compile/jaxpr_trace_duration",
                   "/jax/core/compile/jaxpr_to_mlir_module_duration",
                   "/jax/core/compile/backend_compile_duration")
_compile_seconds = [0.0]
_listening = [False]


def compile_seconds() -> float:
    """Seconds JAX has spent tracing, lowering and compiling (or loading from the persistent
    cache) since the first call of this function in the process (JAX's monitoring events)."""
    if not _listening[0]:
        import jax  # noqa: PLC0415

        def listen(event, duration, **kwargs):
            if event in _COMPILE_EVENTS:
                _compile_seconds[0] += float(duration)

        jax.monitoring.register_event_duration_secs_listener(listen)
        _listening[0] = True
    return _compile_seconds[0]


def beta_bounds_arg(text: str) -> tuple[float, float]:
    """(lower, upper) degrees of --beta-bounds "LO,HI"; refused unless -90 <= LO < HI <= 90."""
    try:
        lo, hi = (float(v) for v in text.split(","))
    except ValueError:
        raise ValueError(f"--beta-bounds must be two numbers LO,HI in degrees, "
                         f"got {text!r}") from None
    if not -90.0 <= lo < hi <= 90.0:
        raise ValueError(f"--beta-bounds must satisfy -90 <= LO < HI <= 90 deg, got {text!r}")
    return lo, hi


#: Seconds between progress lines when stderr is not a terminal (a log file, a batch job).
LOG_EVERY = 5.0


def progress_printer(total: int, t0: float, main: bool = True, what: str = "best"):
    """``show(iterations_done, best)`` printing the search's progress on stderr: a rewritten line
    on a terminal, else a line every LOG_EVERY s; None when this process does not print."""
    if not main:
        return None
    tty = sys.stderr.isatty()
    last = [-float("inf")]

    def show(done: int, best: float) -> None:
        now = time.perf_counter()
        msg = f"  PSO iteration {done:5d}/{total}  {what} {best:.6g}  ({now - t0:.1f} s)"
        if tty:
            sys.stderr.write("\r" + msg + ("\n" if done >= total else ""))
        elif done >= total or now - last[0] >= LOG_EVERY:
            sys.stderr.write(msg + "\n")
            last[0] = now
        sys.stderr.flush()

    return show
