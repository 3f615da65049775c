"""The ``jifem`` command line: ``main(argv=None) -> int``, testable in-process.

Each subcommand lives in its own module ``jifem.cli.<name>`` exposing ``register(subparsers)``,
which adds its parser and sets ``func`` to a ``run(args) -> int``. float64 and the persistent
compilation cache (``jifem.config.enable_compilation_cache``: ``$JIFEM_CACHE_DIR``, default
``$XDG_CACHE_HOME/jifem`` or ``~/.cache/jifem``; ``JIFEM_CACHE_DIR=off`` or ``JIFEM_NO_CACHE=1``
switch it off) and the store of the search's compiled programs in its ``programs`` folder
(``jifem.optim.stored``) are switched on here, after the arguments are parsed: the parsers are built from
light modules (``jifem.names``, ``jifem.paper.constants``, ``jifem.placement.presets``) and each
subcommand imports JAX and the library in its ``run``, so ``--help`` and argument errors answer
without importing JAX.
"""

from __future__ import annotations

import argparse
import functools
import importlib
import os
import sys
import warnings

from jifem import __version__

SUBCOMMANDS = ("table1", "forward", "reconstruct", "sense", "place", "robustness", "paper")


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="jifem",
        description="iFEM shape sensing of beam frames and strain-sensor placement (Zhao et al. 2018).")
    parser.add_argument("--version", action="version", version=f"jifem {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for name in SUBCOMMANDS:
        importlib.import_module(f"jifem.cli.{name}").register(sub)
    return parser


def console() -> None:
    """The ``jifem`` executable and ``python -m jifem``: :func:`main`, then the process ends as
    soon as its output is flushed, without the interpreter's teardown of JAX's runtime (about
    0.9 s of a command on the 2 shared cores; a ``--budget`` counts it). Not when several
    processes split the work: they shut down together."""
    code = main()
    try:
        sys.stdout.flush()
        sys.stderr.flush()
    except BrokenPipeError:  # e.g. `jifem table1 --json | head`
        pass
    if "jax" in sys.modules:
        from jifem import distributed  # noqa: PLC0415

        if distributed.is_split():
            sys.exit(code)
    if "jifem.optim.prefetch" in sys.modules:  # its exit hook: os._exit runs none
        sys.modules["jifem.optim.prefetch"].write_order()
    import logging  # noqa: PLC0415

    logging.shutdown()
    os._exit(code)


def main(argv=None) -> int:
    """Run the command line; returns the exit status (0 ok, 2 bad input)."""
    args = build_parser().parse_args(argv)
    early = getattr(args, "before_jax", None)  # a subcommand's answer without JAX, if any
    if early is not None:
        try:
            code = early(args)
        except ValueError as err:
            print(f"jifem {args.command}: error: {err}", file=sys.stderr)
            return 2
        if code is not None:
            return int(code)
    from jifem.config import (enable_compilation_cache, enable_program_store,  # noqa: PLC0415
                              enable_x64)
    from jifem.distributed import DistributedError  # noqa: PLC0415 (imports JAX)

    enable_x64()
    cache = enable_compilation_cache()
    enable_program_store(None if cache is None else os.path.join(cache, "programs"))
    try:
        with warnings.catch_warnings():
            warnings.showwarning = functools.partial(_show_warning, args.command)
            return int(args.func(args) or 0)
    except FileNotFoundError as err:
        print(f"jifem {args.command}: error: {_path_error(err)}", file=sys.stderr)
        return 2
    except ValueError as err:
        print(f"jifem {args.command}: error: {err}", file=sys.stderr)
        return 2
    except DistributedError as err:  # the other processes could not be joined
        print(f"jifem {args.command}: error: {err}", file=sys.stderr)
        return 1
    except BrokenPipeError:  # e.g. `jifem table1 --json | head`
        return 0
    except OSError as err:  # a folder for a file, a file for a folder, permissions: the user's path
        print(f"jifem {args.command}: error: {_path_error(err)}", file=sys.stderr)
        return 2


def _path_error(err: OSError) -> str:
    """One line naming the user's path: "'PATH': what is wrong" (the message itself when the
    error names no path)."""
    if err.filename is None:
        return str(err)
    what = {IsADirectoryError: "is a folder, not a file",
            NotADirectoryError: "is not a folder (a file is in the way)",
            FileExistsError: "already exists (and is not a folder)",
            FileNotFoundError: "no such file or folder",
            PermissionError: "permission denied"}.get(type(err), err.strerror or str(err))
    return f"{os.fspath(err.filename)!r}: {what}"


def _show_warning(command, message, category, filename, lineno, file=None, line=None):
    """Warnings on stderr as one line each, "jifem COMMAND: warning: ..."."""
    print(f"jifem {command}: warning: {message}", file=sys.stderr)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
