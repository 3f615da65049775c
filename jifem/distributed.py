"""Several cooperating processes (``jax.distributed``): the runtime, and the split and gather of
independent work items (PSO swarms, Monte-Carlo draws) over them (docs/cluster.md).

The model is JAX's multi-controller one: every process runs the same program. Work that consists
of ``n`` independent items, each with its own PRNG key from ONE global ``jax.random.split``, is
split into contiguous blocks, one per process (:func:`take_block`); each process evaluates its
block on its own devices, with no collective inside the computation (so a host call such as
LAPACK ``geev`` never meets a cross-device program); the small per-item results are then
gathered outside any jit (:func:`gather_blocks`, via
``jax.experimental.multihost_utils.process_allgather``, gloo on CPU). Every process ends with the
same, complete result, equal to the one-process run item for item.

With one process (the default: nothing initialised) both functions are the identity, at no
cost. Every wait on the other processes (the device-topology exchange after start-up, each
gather) has a deadline: when it passes, the process writes which wait, its process id and the
coordinator's address to stderr and exits with status 1, instead of hanging. The runtime's
heartbeat (twice the timeout, at least 100 s) is a backstop behind these deadlines.

The runtime is process-global by nature (JAX holds it); :func:`initialize` records the one of
this process so that the deadlines know it.
"""

from __future__ import annotations

import contextlib
import math
import os
import sys
import socket
import threading
import time
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from jifem.names import DEFAULT_TIMEOUT

__all__ = ["DEFAULT_TIMEOUT", "EXIT_STATUS", "WAIT_EVERY", "check_port", "DistributedError",
           "Runtime", "runtime",
           "detected_cluster", "initialize", "deadline", "Block", "block", "is_split",
           "take_block", "any_process", "gather_blocks"]

#: Exit status of a process that gave up waiting on its peers.
EXIT_STATUS = 1
#: Seconds between the "still waiting" lines of a process waiting on its peers.
WAIT_EVERY = 5.0
#: Seconds the runtime's own initialization timeout exceeds ours (it aborts without a message).
_GRACE = 5
#: Least heartbeat timeout, s (JAX's default): a backstop behind the deadlines, which come first.
_HEARTBEAT = 100


class DistributedError(RuntimeError):
    """The runtime could not be started (coordinator unreachable, bad flags, ...)."""


class Runtime(NamedTuple):
    """How this process runs.

    Attributes:
      num_processes: number of cooperating processes (1: alone).
      process_id: this process's index, 0 .. num_processes - 1 (0 prints and writes files).
      coordinator: "HOST:PORT" of the coordinator (process 0's service); None when alone.
      source: "single", "flags" or "environment (<cluster>)" (what gave the values).
      timeout: seconds of every wait on the coordinator or a peer.
    """

    num_processes: int = 1
    process_id: int = 0
    coordinator: str | None = None
    source: str = "single"
    timeout: float = DEFAULT_TIMEOUT

    @property
    def is_main(self) -> bool:
        """Whether this process is process 0, the one that prints and writes files."""
        return self.process_id == 0

    def describe(self) -> str:
        return (f"process {self.process_id} of {self.num_processes} "
                f"(coordinator {self.coordinator})")


_runtime = Runtime()


def runtime() -> Runtime:
    """The :class:`Runtime` of this process (``Runtime()`` until :func:`initialize` ran)."""
    return _runtime


def detected_cluster() -> tuple[str, int, int] | None:
    """(name, process count, process id) of the cluster environment that
    ``jax.distributed.initialize()`` would detect on its own (SLURM, Open MPI, Kubernetes, TPU
    pods), or None.

    This asks JAX's own detection table (``jax._src.clusters.ClusterEnv``, the classes that
    ``initialize`` tries in turn; the opt-in ones such as mpi4py are skipped, as ``initialize``
    does when no method is named). A module move in a later JAX gives None: name the flags then.
    """
    try:
        from jax._src import clusters  # noqa: PLC0415
        types = list(clusters.ClusterEnv._cluster_types)
    except (ImportError, AttributeError):  # pragma: no cover - JAX internals moved
        return None
    for env in types:
        if getattr(env, "opt_in_only_method", False):
            continue
        try:
            present = env.is_env_present()
        except Exception:  # noqa: BLE001 - a probe that fails means "not this one"
            present = False
        if present:
            return env.__name__, int(env.get_process_count()), int(env.get_process_id())
    return None


def _check(coordinator, num_processes, process_id) -> None:
    given = [v is not None for v in (coordinator, num_processes, process_id)]
    if any(given) and not all(given):
        raise DistributedError("--coordinator, --num-processes and --process-id go together: "
                               "give all three (or none, to use the cluster's environment)")
    if not all(given):
        return
    host, sep, port = str(coordinator).rpartition(":")
    if not sep or not host or not port.isdigit():
        raise DistributedError(f"--coordinator must be HOST:PORT, got {coordinator!r}")
    if num_processes < 1:
        raise DistributedError(f"--num-processes must be >= 1, got {num_processes}")
    if not 0 <= process_id < num_processes:
        raise DistributedError(f"--process-id must be in 0..{num_processes - 1}, got {process_id}")


def initialize(coordinator: str | None = None, num_processes: int | None = None,
               process_id: int | None = None, timeout: float = DEFAULT_TIMEOUT) -> Runtime:
    """Join the cooperating processes, before any JAX computation of this process.

    With all three of ``coordinator``, ``num_processes``, ``process_id``: those (process 0 starts
    the coordinator service on the port of ``coordinator``). With none: the cluster environment
    when :func:`detected_cluster` finds one with more than one process (``srun`` under SLURM),
    else this process runs alone and nothing is initialised. ``num_processes == 1`` also runs
    alone. CPU collectives go through gloo (``jax_cpu_collectives_implementation``).

    Args:
      coordinator: "HOST:PORT" of process 0, reachable from every process.
      num_processes: N >= 1.
      process_id: 0 .. N - 1.
      timeout: seconds: connecting to the coordinator and waiting for every process to join
        (``initialization_timeout``), the topology exchange and each gather (deadlines of this
        module), and the final shutdown barrier; a peer silent for twice this (at least 100 s)
        is declared dead by the runtime's heartbeat, which aborts the process.

    Returns:
      This process's :class:`Runtime` (also kept for :func:`runtime`).

    A process that has not joined within ``timeout`` (coordinator unreachable, a process
    missing) writes why on stderr, naming its process id and the coordinator's address, and
    exits with status 1 (:func:`deadline`; the runtime itself would abort without a message).

    Raises:
      DistributedError: incomplete or invalid flags, or the runtime refused to start (the
        message names the address and the process id).
    """
    global _runtime
    _check(coordinator, num_processes, process_id)
    if timeout <= 0:
        raise DistributedError(f"--timeout must be > 0 s, got {timeout}")
    source = "flags"
    if coordinator is None:
        found = detected_cluster()
        if found is None or found[1] <= 1:
            _runtime = Runtime(timeout=float(timeout))
            return _runtime
        source = f"environment ({found[0]})"
    elif num_processes == 1:
        _runtime = Runtime(timeout=float(timeout))
        return _runtime
    seconds = max(1, math.ceil(timeout))
    jax.config.update("jax_cpu_collectives_implementation", "gloo")
    where = (f"process {process_id} of {num_processes} (coordinator {coordinator})"
             if coordinator is not None else
             f"process {found[2]} of {found[1]} (coordinator from the {source})")
    joining = "joining the other processes through the coordinator"
    if coordinator is not None and process_id == 0:
        check_port(coordinator, where)
    # The runtime aborts the process (no Python exception) when its own initialization timeout
    # passes; our deadline, a few seconds earlier, gives the message instead.
    try:
        with deadline(joining, float(timeout), who=where):
            jax.distributed.initialize(coordinator, num_processes, process_id,
                                       initialization_timeout=seconds + _GRACE,
                                       heartbeat_timeout_seconds=max(2 * seconds, _HEARTBEAT),
                                       shutdown_timeout_seconds=seconds)
    except Exception as err:  # noqa: BLE001 - XLA raises its own runtime error types
        first = str(err).strip().splitlines()[0] if str(err).strip() else type(err).__name__
        if "Failed to start RPC server" in first:
            first += (" (is the coordinator's port in use by another program or another run? "
                      "choose another --coordinator HOST:PORT)")
        raise DistributedError(f"{where}: {joining} failed: {first}") from err
    with deadline("the exchange of devices with the other processes", float(timeout), who=where):
        jax.devices()  # creates the backend: every process publishes its devices
    _runtime = Runtime(num_processes=int(jax.process_count()), process_id=int(jax.process_index()),
                       coordinator=_settled_coordinator(coordinator), source=source,
                       timeout=float(timeout))
    return _runtime


def check_port(coordinator: str, where: str = "process 0") -> None:
    """Refuse a coordinator address whose port this host cannot listen on (in use).

    Raises:
      DistributedError: naming the port and the address.
    """
    port = int(coordinator.rsplit(":", 1)[1])
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            s.bind(("", port))
        except OSError as err:
            raise DistributedError(
                f"{where}: the coordinator's port {port} is in use on this host ({err.strerror}; "
                f"another program or another run listens there): choose another port in "
                f"--coordinator HOST:PORT") from None


def _settled_coordinator(default):
    """The coordinator address ``jax.distributed.initialize`` settled on (it may have come from
    the environment), for messages."""
    try:
        from jax._src import distributed as jd  # noqa: PLC0415
        return jd.global_state.coordinator_address or default
    except (ImportError, AttributeError):  # pragma: no cover - JAX internals moved
        return default


@contextlib.contextmanager
def deadline(what: str, timeout: float | None = None, who: str | None = None):
    """Give up (message on stderr, exit status 1) if the block waits longer than ``timeout``.

    For the waits on other processes, which would otherwise block in the runtime until it
    aborts the process (or forever) when a peer died. A no-op when this process runs alone
    (and ``who`` is not given).

    Args:
      what: the wait, for the message ("the gather of ...").
      timeout: seconds (default: the runtime's).
      who: this process, for the message (default: the runtime's process id and coordinator).
    """
    rt = _runtime
    if rt.num_processes <= 1 and who is None:
        yield
        return
    seconds = rt.timeout if timeout is None else float(timeout)
    who = rt.describe() if who is None else who

    def give_up():
        sys.stderr.write(
            f"jifem: error: {who}: {what} did not complete within {seconds:g} s: another "
            "process has died, stalled or not started, or the coordinator's address is not "
            "reachable from here (see the other processes' logs); giving up\n")
        sys.stderr.flush()
        os._exit(EXIT_STATUS)

    timer = threading.Timer(seconds, give_up)
    timer.daemon = True
    done = threading.Event()
    t0 = time.monotonic()

    def tell():  # a line every WAIT_EVERY s while the wait lasts, so that a log shows why
        while not done.wait(WAIT_EVERY):
            sys.stderr.write(f"jifem: {who}: still waiting ({time.monotonic() - t0:.0f} s of "
                             f"{seconds:g} s): {what}\n")
            sys.stderr.flush()

    teller = threading.Thread(target=tell, daemon=True)
    timer.start()
    teller.start()
    try:
        yield
    finally:
        timer.cancel()
        done.set()


@contextlib.contextmanager
def _stdout_to_stderr():
    """File descriptor 1 goes to stderr in the block: gloo prints its "[Gloo] Rank i is
    connected" lines on stdout when it connects (the first gather), which would corrupt
    ``--json`` output."""
    sys.stdout.flush()
    saved = os.dup(1)
    try:
        os.dup2(2, 1)
        yield
    finally:
        sys.stdout.flush()
        os.dup2(saved, 1)
        os.close(saved)


class Block(NamedTuple):
    """This process's share of ``n`` items: rows ``start .. stop - 1``, padded to ``size``.

    Every process holds ``size = ceil(n / P)`` rows so that the gathered arrays have one shape;
    the last process's padding repeats item ``n - 1`` and is dropped by :func:`gather_blocks`.
    """

    start: int
    stop: int
    size: int


def block(n: int, runtime_: Runtime | None = None) -> Block:
    """:class:`Block` of ``n`` items of this process (all of them when alone)."""
    rt = _runtime if runtime_ is None else runtime_
    size = -(-int(n) // rt.num_processes)
    start = min(rt.process_id * size, n)
    return Block(start=start, stop=min(start + size, n), size=size)


def _traced(x) -> bool:
    return any(isinstance(leaf, jax.core.Tracer) for leaf in jax.tree_util.tree_leaves(x))


def is_split() -> bool:
    """Whether work is split over several processes (False when alone)."""
    return _runtime.num_processes > 1


def take_block(items):
    """This process's rows of ``items`` (leading axis n; PRNG key arrays too), padded to the
    block size by repeating the last item; ``items`` itself when alone or when traced."""
    if not is_split() or _traced(items):
        return items
    n = jax.tree_util.tree_leaves(items)[0].shape[0]
    b = block(n)
    idx = np.minimum(np.arange(b.start, b.start + b.size), n - 1)
    return jax.tree_util.tree_map(lambda x: x[idx], items)


def any_process(flag: bool, what: str = "a stop decision") -> bool:
    """Whether ``flag`` is True on any process (every process gets the same answer): a decision
    taken on this process's block (e.g. "my best swarm reached the threshold") made global, so
    that all processes leave a loop at the same step. ``flag`` itself when alone.

    Args:
      flag: this process's decision (a Python bool, outside jit).
      what: for the deadline's message.
    """
    if not is_split():
        return bool(flag)
    from jax.experimental import multihost_utils  # noqa: PLC0415

    with deadline(f"the exchange of {what}"), _stdout_to_stderr():
        flags = multihost_utils.process_allgather(np.array([bool(flag)]), tiled=True)
    return bool(np.any(flags))


def gather_blocks(tree, n: int, what: str = "results"):
    """Every process's block of ``tree`` (leading axis ``block(n).size``), concatenated in
    process order and cut to ``n`` rows: the whole result, on every process.

    The gather runs outside jit (``process_allgather``), under :func:`deadline`. Identity when
    alone or traced.

    Args:
      tree: pytree of arrays with the block's leading axis.
      n: number of items in all.
      what: for the deadline's message.

    Returns:
      The pytree with leading axis ``n`` (jax arrays on this process's default device).
    """
    if not is_split() or _traced(tree):
        return tree
    from jax.experimental import multihost_utils  # noqa: PLC0415

    local = jax.tree_util.tree_map(np.asarray, tree)
    me = np.array([_runtime.process_id], np.int32)
    with deadline(f"the gather of {what}"), _stdout_to_stderr():
        order, full = multihost_utils.process_allgather((me, local), tiled=False)
    rank = np.argsort(np.asarray(order).reshape(-1))

    def join(x):
        x = np.asarray(x)[rank]  # (P, size, ...) in process order
        return jnp.asarray(x.reshape((-1,) + x.shape[2:])[:n])

    return jax.tree_util.tree_map(join, full)
