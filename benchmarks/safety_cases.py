"""The user slips of issue 24, each run as a user would, one markdown table row per case.

    python benchmarks/safety_cases.py            # every case
    python benchmarks/safety_cases.py 3 7        # only cases 3 and 7

Each row: the case, the command, its exit code and the outcome: the first warning or error line
of stderr, else the key number of its output (the tip v of ``jifem sense``, the v worst of
``jifem robustness``, ...). The fixtures (model files, strain and layout files) are made in a
temporary folder from the examples; ``$DIR`` in a command stands for it. Run with the
``PYTHONPATH`` of the tree to judge (the "before" table: an unmodified copy of the branch).
"""

from __future__ import annotations

import csv
import json
import os
import pathlib
import re
import shutil
import signal
import socket
import subprocess
import sys
import tempfile

ROOT = pathlib.Path(__file__).resolve().parents[1]
CANT = ROOT / "examples" / "cantilever"
STEEL = ROOT / "examples" / "steel-tube" / "model.toml"
TINY = ("--swarms 1 --particles 4 --iterations 2 --refine-steps 0 --polish-steps 0 "
        "--epigraph-steps 0 --report-draws 0")


def _model(d: pathlib.Path, name: str, edit) -> str:
    text = edit((CANT / "model.toml").read_text())
    (d / name).write_text(text)
    return name


def _radians(t: str) -> str:
    for deg, rad in (("-120.0", "-2.0943951"), ("120.0", "2.0943951")):
        t = t.replace(f"theta = {deg}", f"theta = {rad}")
    return t.replace("beta = 45.0", "beta = 0.7853982")


def _metres(t: str) -> str:
    t = t.replace("[660.0, 0.0, 0.0]", "[0.66, 0.0, 0.0]")
    for x in ("132.0", "330.0", "528.0", "660.0"):
        t = t.replace(f"x = {x}", f"x = {float(x) / 1000:g}")
    return t


def _wavelengths(d: pathlib.Path) -> str:
    rows = list(csv.reader((CANT / "strains.csv").read_text().splitlines()))
    with open(d / "wavelengths.csv", "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(rows[0])
        for r in rows[1:]:  # eq. 30, lambda = lambda0 (1 + 0.78 eps), lambda0 = 1550 nm
            w.writerow([f"{1550.0 * (1 + 0.78 * float(v) * 1e-6):.6f}" for v in r])
    return "wavelengths.csv"


def setup(d: pathlib.Path) -> None:
    shutil.copy(CANT / "strains.csv", d / "strains.csv")
    _model(d, "radians.toml", _radians)
    _model(d, "beta450.toml", lambda t: t.replace("beta = 45.0", "beta = 450.0"))
    _model(d, "metres.toml", _metres)
    _wavelengths(d)
    c4 = [[0.2, -120, 0], [0.2, 0, 0], [0.2, 120, 0], [0.5, -120, 0], [0.5, 0, 0],
          [0.8, -120, 0], [0.8, 0, 45], [0.8, 120, 0]]
    (d / "mm.json").write_text(json.dumps([[r[0] * 660, r[1], r[2]] for r in c4]))
    rad = [[r[0], round(r[1] * 3.141592653589793 / 180, 7), round(r[2] * 3.141592653589793 / 180,
                                                                   7)] for r in c4]
    (d / "rad.json").write_text(json.dumps(rad))
    (d / "objects.json").write_text(json.dumps(
        {"layout": [{"x_over_L": r[0], "theta_deg": r[1], "beta_deg": r[2]} for r in c4]}))
    (d / "comma.json").write_text(json.dumps(c4)[:-1] + ",]")
    (d / "empty.json").write_text("")
    (d / "x15.json").write_text(json.dumps([[1.5 if i == 3 else r[0], r[1], r[2]]
                                            for i, r in enumerate(c4)]))
    (d / "xnan.json").write_text(json.dumps(c4).replace("0.5, -120", "NaN, -120"))
    (d / "toml.json").write_text((CANT / "model.toml").read_text())
    (d / "empty-model.json").write_text("")
    (d / "existing.txt").write_text("keep me\n")
    (d / "folder.csv").mkdir()


SENSE = "jifem sense $DIR/{m} $DIR/{s} -o $DIR/out.csv"
EXAMPLE = "jifem sense {m} $DIR/{s} -o $DIR/out.csv".replace("{m}", f"{CANT}/model.toml")
RENAME = ("python -c \"import os, sys; from jifem.cli import main; "
          "os.replace = lambda a, b: (_ for _ in ()).throw(PermissionError(13, 'Permission "
          "denied', a, None, b)); sys.exit(main(sys.argv[1:]))\" sense "
          f"{CANT}/model.toml $DIR/strains.csv -o $DIR/out.csv")
RECON = ("python -c \"from jifem.config import enable_x64; enable_x64(); import numpy as np; "
         "from jifem import paper, inverse; "
         "op = inverse.build_operator(paper.structures.cantilever_inverse_frame(), "
         "paper.layout_sites('C3'), ('end',)); print(inverse.reconstruct(op, np.zeros(6)[:5]))\"")

#: (case, command, what to report: 'tip' (tip.v of out.csv), 'v worst', 'best', or None[,
#: timeout s]).
CASES = [
    ("angles in radians in a model file", SENSE.format(m="radians.toml", s="strains.csv"), "tip"),
    ("beta = 450.0 (typo for 45.0)", SENSE.format(m="beta450.toml", s="strains.csv"), "tip"),
    ("lengths in metres, R and t in mm", SENSE.format(m="metres.toml", s="strains.csv"), "tip"),
    ("wavelength file (~1550 nm) read as microstrain",
     EXAMPLE.format(s="wavelengths.csv"), "tip"),
    ("tube layout file with x in mm", "jifem robustness --case A --layout $DIR/mm.json "
     "--draws 50", "v worst"),
    ("tube layout file with angles in radians", "jifem robustness --case A --layout "
     "$DIR/rad.json --draws 50", "v worst"),
    ("spacing no layout can meet", f"jifem place --criterion cond --min-spacing 10000 {TINY}",
     "best"),
    ("more gratings than the search can hold", f"jifem place --model {STEEL} --gratings 100000 "
     "--criterion robust --swarms 1 --particles 4 --iterations 2", None, 60),
    ("layout rows as JSON objects", "jifem robustness --layout $DIR/objects.json --draws 50",
     None),
    ("paper --out onto an existing file", "jifem paper --quick --no-figures --out "
     "$DIR/existing.txt", None, 300),
    ("a folder as the strain file", EXAMPLE.format(s="folder.csv"), None),
    ("the final rename of the output fails", RENAME, None),
    ("layout file with a trailing comma", "jifem robustness --layout $DIR/comma.json --draws 50",
     None),
    ("empty layout file", "jifem robustness --layout $DIR/empty.json --draws 50", None),
    ("layout x/L = 1.5", "jifem robustness --layout $DIR/x15.json --draws 50", None),
    ("layout x/L = NaN", "jifem robustness --layout $DIR/xnan.json --draws 50", None),
    ("unknown --baseline C9", f"jifem place --criterion robust --baseline C9 {TINY}", None),
    ("--threshold nan", f"jifem place --threshold nan {TINY}", "best"),
    ("--threshold 1e9 (not reached)", f"jifem place --threshold 1e9 {TINY}", "best"),
    ("--form with --model", f"jifem place --model {STEEL} --gratings 6 --criterion robust "
     f"--form distributed {TINY}", None),
    ("--sensors with --model", f"jifem place --model {STEEL} --gratings 6 --criterion robust "
     f"--sensors 8 {TINY}", None),
    ("coordinator port in use", "jifem robustness --draws 20 --coordinator 127.0.0.1:$PORT "
     "--num-processes 2 --process-id 0 --timeout 8", None),
    ("waiting for a peer that never starts", "jifem robustness --draws 20 --coordinator "
     "127.0.0.1:$FREE --num-processes 2 --process-id 0 --timeout 12", "lines"),
    ("TOML content in a .json model", SENSE.format(m="toml.json", s="strains.csv"), None),
    ("empty .json model", SENSE.format(m="empty-model.json", s="strains.csv"), None),
    ("Python reconstruct(op, eps[:5])", RECON, None),
]

TIMEOUT = 180


def _tip_v(d: pathlib.Path) -> str:
    out = d / "out.csv"
    if not out.exists():
        return ""
    rows = list(csv.DictReader(out.read_text().splitlines()))
    return f"tip v {float(rows[-1]['tip.v']):.5g} mm" if rows else ""


def _key(kind, stdout: str, stderr: str, d: pathlib.Path) -> str:
    if "Segmentation" in stderr or "core dumped" in stderr:
        return "crash (segmentation fault)"
    if kind == "tip":
        return _tip_v(d)
    if kind == "v worst":
        for line in stdout.splitlines():
            f = line.split()
            if f and f[0] == "v":
                return f"v worst {f[3]} mm"
    if kind == "best":
        m = re.search(r"best \S+ = [^;(]*", stdout)
        return m.group(0).strip() if m else ""
    if kind == "lines":
        n = sum(1 for ln in stderr.splitlines() if "wait" in ln.lower())
        return f"{n} waiting line(s) on stderr"
    return ""


def _first(stderr: str) -> str:
    lines = [ln.strip() for ln in stderr.splitlines() if ln.strip()]
    for ln in lines:
        if re.search(r"error|warning|Traceback|Error|Segmentation", ln):
            if ln.startswith("Traceback"):
                return "Traceback: " + lines[-1]
            return ln
    return ""


def run_case(i: int, d: pathlib.Path, listener_port: int, free_port: int) -> str:
    name, cmd, kind, timeout = (CASES[i] + (TIMEOUT,))[:4]
    shown = cmd.replace(str(ROOT) + "/", "")
    cmd = (cmd.replace("$DIR", str(d)).replace("$PORT", str(listener_port))
           .replace("$FREE", str(free_port)))
    if cmd.startswith("jifem "):
        cmd = f"{sys.executable} -m jifem " + cmd[len("jifem "):]
    (d / "out.csv").unlink(missing_ok=True)
    p = subprocess.Popen(cmd, shell=True, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                         text=True, cwd=d, start_new_session=True)
    try:
        out, err = p.communicate(timeout=timeout)
        rc = str(p.returncode)
    except subprocess.TimeoutExpired:
        os.killpg(p.pid, signal.SIGKILL)  # the shell and the jifem process it started
        out, err = p.communicate()
        rc = f"timeout {timeout} s"
    parts = (_first(err), _key(kind, out, err, d))
    what = "; ".join(s for s in (parts[::-1] if kind == "lines" else parts) if s)
    if not what:
        what = (out.strip().splitlines() or [""])[0]
    what = what.replace(str(d), "$DIR").replace("|", "\\|")[:220]
    return f"| {i + 1} | {name} | `{shown}` | {rc} | {what} |"


def main(argv) -> int:
    which = [int(a) - 1 for a in argv] or range(len(CASES))
    print(f"jifem from {os.path.dirname(__import__('jifem').__file__)}")
    print("| # | case | command | exit | outcome |")
    print("|---|---|---|---|---|")
    with tempfile.TemporaryDirectory() as tmp:
        d = pathlib.Path(tmp)
        setup(d)
        listener = socket.socket()
        listener.bind(("127.0.0.1", 0))
        listener.listen()
        free = socket.socket()
        free.bind(("127.0.0.1", 0))
        free_port = free.getsockname()[1]
        free.close()
        try:
            for i in which:
                print(run_case(i, d, listener.getsockname()[1], free_port), flush=True)
        finally:
            listener.close()
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
