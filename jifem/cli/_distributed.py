"""The multi-process flags shared by ``jifem place`` and ``jifem robustness`` (docs/cluster.md)."""

from __future__ import annotations

import sys

from typing import TYPE_CHECKING

from jifem.names import DEFAULT_TIMEOUT

if TYPE_CHECKING:
    from jifem import distributed


def add_flags(parser) -> None:
    """Add ``--coordinator``, ``--num-processes``, ``--process-id`` and ``--timeout``."""
    g = parser.add_argument_group(
        "several processes (docs/cluster.md)",
        "Run N copies of the same command, one per process: the swarms or draws are split over "
        "them, results gathered, and process 0 alone prints. Give all three of --coordinator, "
        "--num-processes, --process-id, or none: under SLURM (srun) and similar launchers the "
        "environment is detected; otherwise the command runs alone.")
    g.add_argument("--coordinator", metavar="HOST:PORT", default=None,
                   help="address of process 0, reachable from every process (process 0 listens "
                        "on its port)")
    g.add_argument("--num-processes", metavar="N", type=int, default=None,
                   help="number of cooperating processes")
    g.add_argument("--process-id", metavar="I", type=int, default=None,
                   help="this process's index, 0..N-1 (0 prints the results)")
    g.add_argument("--timeout", metavar="SECONDS", type=float, default=DEFAULT_TIMEOUT,
                   help="give up with an error after waiting this long for the coordinator or "
                        f"another process (default {DEFAULT_TIMEOUT:g})")


def start(args) -> distributed.Runtime:
    """Join the other processes as the flags (or the environment) say; call before any JAX work.

    Raises:
      jifem.distributed.DistributedError: bad flags, or the coordinator was not reached in time.
    """
    from jifem import distributed  # noqa: PLC0415 (imports JAX)

    rt = distributed.initialize(args.coordinator, args.num_processes, args.process_id,
                                timeout=args.timeout)
    if rt.num_processes > 1 and rt.is_main:
        sys.stderr.write(f"jifem {args.command}: {rt.num_processes} processes, coordinator "
                         f"{rt.coordinator} (from the {rt.source}); process 0 prints\n")
    return rt
