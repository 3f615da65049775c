"""The command line answers --help and argument errors without importing JAX (issue 26): the
parsers are built from light modules and each subcommand imports the library in its run."""

from __future__ import annotations

import json
import subprocess
import sys

#: (argv, exit status) answered by argparse alone.
CASES = (
    (["--help"], 0),
    (["place", "--help"], 0),
    (["place", "--sensors", "six"], 2),
    (["place", "--form", "middle"], 2),
    (["reconstruct", "--case", "Z", "--layout", "C3"], 2),
    (["robustness", "--form", "q"], 2),
    (["table1", "--eig", "x"], 2),
    (["forward", "--help"], 0),
    (["sense", "--help"], 0),
    (["paper", "--help"], 0),
    ([], 2),
)

_SCRIPT = """
import contextlib, io, json, sys
from jifem.cli import main
codes = []
for argv in json.loads(sys.argv[1]):
    with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(io.StringIO()):
        try:
            codes.append(main(argv))
        except SystemExit as e:
            codes.append(e.code)
print(json.dumps({"codes": codes, "heavy": sorted(m for m in ("jax", "jaxlib", "numpy", "optax")
                                                  if m in sys.modules)}))
"""


def test_help_and_argument_errors_import_no_jax():
    proc = subprocess.run([sys.executable, "-c", _SCRIPT, json.dumps([a for a, _ in CASES])],
                          capture_output=True, text=True, check=True)
    out = json.loads(proc.stdout)
    assert out["codes"] == [c for _, c in CASES]
    assert out["heavy"] == [], f"the parser imported {out['heavy']}"


def test_lazy_package_names_resolve_to_the_defining_modules():
    import jifem
    from jifem import paper, placement
    from jifem.placement.search import place

    assert placement.place is place
    assert paper.LAYOUTS is sys.modules["jifem.paper.constants"].LAYOUTS
    assert jifem.Frame is sys.modules["jifem.frame"].Frame
    assert set(jifem.__all__) <= set(dir(jifem))
