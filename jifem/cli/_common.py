"""Small helpers shared by the subcommands."""

from __future__ import annotations

import json
import os
import sys
import time

from jifem.config import compile_seconds  # noqa: F401 (the subcommands import it here)

_IMPORTED = time.perf_counter()  # the fallback start of the process (see process_start)


def process_start() -> float:
    """The :func:`time.perf_counter` value of this process's start, so that a budget counts the
    interpreter's start and the imports too: Linux's start time of the process (/proc, to
    1/100 s); elsewhere the first import of this module (the interpreter's own start, some
    0.05 s, then not counted)."""
    try:
        with open("/proc/self/stat") as f:
            started = float(f.read().rsplit(")", 1)[1].split()[19]) / os.sysconf("SC_CLK_TCK")
        with open("/proc/uptime") as f:
            up = float(f.read().split()[0])
    except (OSError, ValueError, IndexError):
        return _IMPORTED
    return time.perf_counter() - max(up - started, 0.0)


def finish_reserve(budget: float) -> float:
    """Seconds of a ``--budget`` kept for what follows the search (the best layout's criteria,
    the output, the exit): a tenth of it, between 0.3 and 2 s."""
    return min(2.0, max(0.3, 0.1 * float(budget)))


#: The start-up records beside the program store: lines "seconds load_average cores".
STARTUP_FILE = "startup.seconds"
#: Records a start-up estimate reads (the last ones).
STARTUP_RECORDS = 5


def _share(load: float, cores: int) -> float:
    """The share of a core a process gets at 1-minute load average ``load`` on ``cores``."""
    return min(1.0, cores / max(load, 1e-9))


def record_startup(folder: str | None, seconds: float) -> None:
    """Add one start-up (the process's start to its search: the interpreter, JAX's and the
    library's imports, s) to ``folder``'s records, with the load average and core count it met;
    only the last :data:`STARTUP_RECORDS` are kept, so the file never grows (nothing without a
    folder; a read-only disk is ignored)."""
    if folder is None:
        return
    path = os.path.join(folder, STARTUP_FILE)
    try:
        load, cores = os.getloadavg()[0], os.cpu_count() or 1
        os.makedirs(folder, exist_ok=True)
        try:
            with open(path) as f:
                lines = f.readlines()
            kept = lines[max(0, len(lines) - STARTUP_RECORDS + 1):]
        except FileNotFoundError:
            kept = []
        with open(path, "w") as f:
            f.writelines(kept + [f"{seconds:.3f} {load:.2f} {cores}\n"])
    except OSError:
        pass


#: Seconds of the start-up on a free core when nothing is recorded: twice the 1.4 s measured
#: (2.8 s at load average 4 on the 2 cores), since the load average lags (a cold command at load
#: 13 expected 9.8 s by 1.5 s and took most of a minute); without records the store is cold, and
#: a cold search fits no unit of a short budget anyway.
DEFAULT_STARTUP_SECONDS = 3.0


def expected_startup(folder: str | None) -> float | None:
    """Seconds the start-up is expected to take now: the median of the last
    :data:`STARTUP_RECORDS` records, each scaled by the share of a core it had over the share
    the load average gives now (without records, or without a folder,
    :data:`DEFAULT_STARTUP_SECONDS` on a free core, scaled the same way); None where the load
    average cannot be read."""
    try:
        now = _share(os.getloadavg()[0], os.cpu_count() or 1)
    except OSError:
        return None
    rows = []
    try:
        if folder is not None:
            with open(os.path.join(folder, STARTUP_FILE)) as f:
                rows = [line.split() for line in f.readlines()[-STARTUP_RECORDS:]]
    except OSError:
        rows = []
    scaled = []
    for row in rows:
        try:
            scaled.append(float(row[0]) * _share(float(row[1]), int(row[2])) / now)
        except (IndexError, ValueError):
            continue  # a torn line
    if not scaled:
        return DEFAULT_STARTUP_SECONDS / now
    scaled.sort()
    return scaled[len(scaled) // 2]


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
