"""Test configuration: float64 on (the library never flips it at import), shared fixtures, and
the closed-form Timoshenko cantilever the inverse tests check against (independent of
jifem.forward; ``from conftest import ...``)."""

import csv
import gc
import os
import pathlib
import re

# XLA's CPU backend at optimisation level 0 for the tests: the suite's time is mostly compiling
# (about three quarters of a small CLI search's CPU time is the backend compiling its programs),
# and level 0 compiles those programs in about 30 % less CPU time (measured on one robust frame
# search: 60-68 s user CPU -> 42-44 s; test_error_model + test_records: 295 s -> 250 s, the
# programs run slower but compile faster). The numbers are IEEE arithmetic either way; the
# library itself is never switched (users get XLA's default). JIFEM_TEST_XLA_OPT=default keeps
# XLA's default level.
if os.environ.get("JIFEM_TEST_XLA_OPT", "0").strip() != "default":
    os.environ["XLA_FLAGS"] = " ".join(
        [os.environ.get("XLA_FLAGS", ""), "--xla_backend_optimization_level=0"]).strip()

import jax  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402
from numpy.polynomial import Polynomial as Poly  # noqa: E402

from jifem.config import enable_x64  # noqa: E402

enable_x64()
# One persistent compilation cache for the whole session, in a fresh temporary folder (never the
# user's cache; removed at exit): a test that builds the same program again (the same search run
# twice for reproducibility, a CLI run after the library call it wraps) loads it instead of
# compiling it again; every program is still compiled once per session, from scratch. It must be
# set before the first compilation. JIFEM_TEST_SESSION_CACHE=0 switches it off.
if os.environ.get("JIFEM_TEST_SESSION_CACHE", "1").strip() != "0":
    import atexit
    import shutil
    import tempfile

    _SESSION_CACHE = tempfile.mkdtemp(prefix="jifem-test-cache-")
    atexit.register(shutil.rmtree, _SESSION_CACHE, ignore_errors=True)
    jax.config.update("jax_compilation_cache_dir", _SESSION_CACHE)
    jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.0)
    jax.config.update("jax_persistent_cache_min_entry_size_bytes", -1)
# In-process CLI tests must not fill the user's compilation cache (a test that checks the cache
# runs the CLI in a subprocess with its own JIFEM_CACHE_DIR).
os.environ.setdefault("JIFEM_NO_CACHE", "1")

from jifem import paper  # noqa: E402
from jifem.frame import make_frame  # noqa: E402
from jifem.inverse.elements import default_stations  # noqa: E402


@pytest.fixture(autouse=True, scope="module")
def _release_compiled_programs():
    """After each test module, drop JAX's in-memory compiled programs (jax.clear_caches). The
    optimisers' module-level jits keep an executable per objective and shape, and each holds
    memory maps: one session of the whole suite reached the kernel's limit (vm.max_map_count,
    65530) about 260 tests in and XLA segfaulted while compiling (5242 maps after test_pso,
    test_polish and test_refine; 665 with this). The session's persistent cache reloads what a
    later module compiles again."""
    yield
    jax.clear_caches()
    gc.collect()


def _is_bench_smoke(item) -> bool:
    return item.path.name == "test_benchmarks_smoke.py"


@pytest.hookimpl(trylast=True)
def pytest_collection_modifyitems(config, items):
    """The benchmark smoke tests run last: their scripts run meanwhile in the background."""
    items[:] = [i for i in items if not _is_bench_smoke(i)] + [i for i in items if _is_bench_smoke(i)]


#: The modules whose subprocesses run in the background (tests/_background.py), in queue order,
#: and the tests that read them.
_BACKGROUND = (("test_notebooks.py", "test_0"), ("test_benchmarks_smoke.py", "test_bench_tiny"))


def pytest_collection_finish(session):
    """Queue the notebooks, then the benchmark scripts, as soon as the tests that read them are
    collected."""
    if session.config.option.collectonly:
        return
    for file, prefix in _BACKGROUND:
        item = next((i for i in session.items
                     if i.path.name == file and i.name.startswith(prefix)), None)
        if item is not None:
            item.module.queue_jobs()


@pytest.fixture
def key():
    return jax.random.key(0)


SEC, MAT = paper.section(), paper.material()
L = paper.LENGTH


def cantilever_field(length=L, tip=(0.0, 0.0, 0.0), torque=0.0, q=(0.0, 0.0, 0.0), mx=0.0,
                     sec=SEC, mat=MAT):
    """Closed-form Timoshenko cantilever along x (clamped at 0), member axes.

    Args:
      tip: (Fx, Fy, Fz) force at x = L, N. torque: Mx at x = L, N mm.
      q: (qx, qy, qz) distributed loads, N/mm, each a number or a Polynomial in x (mm).
      mx: distributed torque, N mm / mm.

    Returns:
      (strains, disp): callables x -> (..., 6) section strains and (u, v, w, tx, ty, tz).
    """
    P = lambda c: c if isinstance(c, Poly) else Poly([float(c)])  # noqa: E731

    def beyond(load, end):  # int_x^L load + end value
        i = P(load).integ()
        return Poly([end + i(length)]) - i

    N, Qy, Qz, Mx = beyond(q[0], tip[0]), beyond(q[1], tip[1]), beyond(q[2], tip[2]), beyond(mx, torque)
    m_v = Poly([Qy.integ()(length)]) - Qy.integ()  # int_x^L Qy
    m_w = Poly([Qz.integ()(length)]) - Qz.integ()
    E, G = mat.E, mat.G
    e = [N / (E * sec.A), -m_w / (E * sec.Iy), -m_v / (E * sec.Iz), Qz / (sec.k2z * G * sec.A),
         Qy / (sec.k2y * G * sec.A), Mx / (G * sec.J)]
    ty, tz = e[1].integ(), -e[2].integ()
    d = [e[0].integ(), (e[4] + tz).integ(), (e[3] - ty).integ(), e[5].integ(), ty, tz]
    ev = lambda polys: lambda x: np.stack([p(np.asarray(x, float)) for p in polys], -1)  # noqa: E731
    return ev(e), ev(d)


def line_frame(cuts, axis=(1.0, 0.0, 0.0), orientation=None):
    """Straight frame along ``axis`` with nodes at the positions ``cuts`` (mm), clamped at 0."""
    cuts = np.asarray(cuts, float)
    nodes = cuts[:, None] * np.asarray(axis)[None, :]
    members = np.stack([np.arange(cuts.size - 1), np.arange(1, cuts.size)], 1)
    return make_frame(nodes, members, SEC, MAT, orientation=orientation, supports={0: "clamped"})


def station_strains(strains, cuts, n_st):
    cuts = np.asarray(cuts, float)
    xi = default_stations(n_st)
    x = cuts[:-1, None] + xi[None, :] * np.diff(cuts)[:, None]  # (n_members, n_st)
    return strains(x)


def scaled_err(got, want):
    """Max error per dof column divided by that column's largest exact value (at least 1e-6 of
    the largest translation, resp. rotation, so that columns that are zero compare sensibly)."""
    got, want = np.asarray(got), np.asarray(want)
    col = np.abs(want.reshape(-1, 6)).max(axis=0)
    floor = np.repeat([col[:3].max(), col[3:].max()], 3) * 1e-6
    scale = np.maximum(np.maximum(col, floor), 1e-300)
    return float((np.abs(got - want).max(axis=0) / scale).max())


END_LOADS = dict(tip=(40.0, -100.0, 80.0), torque=2.0e3)
UNIFORM = dict(tip=(10.0, 5.0, -20.0), torque=500.0, q=(0.3, -1.0, 1.5), mx=4.0)
#: Transverse uniform load only: the distributed grating fit has constant e1, e6 (docs/reference.md section 3).
TRANSVERSE = dict(tip=(10.0, 5.0, -20.0), torque=500.0, q=(0.0, -1.0, 1.5))


def numpy_end_form_map(rows, e5_sign=-1.0):
    """The end-load sensor map A written out in numpy from the formulas of docs/reference.md
    sections 2-3 (independent of jifem's strain_row, basis and sensor_matrix): tube of outer radius
    13 mm, wall 1.5 mm, E = 75000 MPa, nu = 0.3, G = E / 2.6, k^2 = 0.531, x = x/L * 660 mm."""
    R, t, E, nu, k2, L = 13.0, 1.5, 75000.0, 0.3, 0.531, 660.0
    G = E / 2.6
    area = np.pi * (R**2 - (R - t) ** 2)
    inertia = np.pi / 4 * (R**4 - (R - t) ** 4)
    m = E * inertia / (k2 * G * area)
    A = []
    for x_over_l, theta_deg, beta_deg in rows:
        x, th, be = x_over_l * L, np.radians(theta_deg), np.radians(beta_deg)
        c, s = np.cos(be), np.sin(be)
        ax = c**2 - nu * s**2
        row = np.array([ax, ax * R * np.sin(th), ax * R * np.cos(th),
                        c * s * np.cos(th), e5_sign * c * s * np.sin(th), c * s * R])
        H = np.zeros((6, 6))  # e = H p, p = (a1..a6)
        H[0, 0] = 1
        H[1, 1], H[1, 3] = x, 1
        H[2, 2], H[2, 4] = x, 1
        H[3, 1] = m
        H[4, 2] = m
        H[5, 5] = 1
        A.append(row @ H)
    return np.array(A)


def numpy_gap(A):
    """min |lambda_j - lambda_k| over the eigenvalues of A by numpy's LAPACK (paper eq. 24)."""
    w = np.linalg.eigvals(np.asarray(A))
    d = np.abs(w[:, None] - w[None])
    d[np.diag_indices(len(w))] = np.inf
    return d.min()


def write_csv(path, header, rows, comment=None):
    """Write a CSV file: an optional comment line, the header, the rows (strain files in tests)."""
    with open(path, "w", newline="") as fh:
        if comment:
            fh.write(comment + "\n")
        w = csv.writer(fh)
        w.writerow(header)
        w.writerows(rows)


def json_reference_keys(section: str) -> set:
    """The top-level keys that docs/reference/json.md's section ``## `<section>` `` lists: the
    first column of its table, leaving out the ``.field`` rows. The tests that check a command's
    ``--json`` keys take them from here, so that the page and the output cannot drift apart."""
    text = (pathlib.Path(__file__).resolve().parents[1] / "docs" / "reference" / "json.md").read_text()
    assert f"## `{section}`" in text, f"docs/reference/json.md has no section `{section}`"
    body = text.split(f"## `{section}`")[1].split("\n## ")[0]
    keys = set()
    for line in body.splitlines():
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        if line.startswith("| `") and not cells[0].startswith("`."):
            keys |= set(re.findall(r"`(\w+)`", cells[0]))
    return keys


# -- numbers quoted in the documents (tests/test_readme_numbers.py and the tests that rerun a
#    page's measured numbers) ------------------------------------------------------------------
ROUND_OFF = 1e-9
NUMBER = r"[-−]?\d+(?:\.\d+)?(?:e[-+]?\d+)?"


def agrees(printed: str, value) -> bool:
    """``value`` rounded to the digits of ``printed`` ("-14.73", "1.757e+07", "19.3%", "**8**")
    is ``printed``; a printed value in (0, 1e-9) only asks for a value below 1e-9."""
    s = printed.strip().strip("*").rstrip("%").strip().replace("−", "-")
    want = float(s)
    if value is None:
        return False
    if 0 < abs(want) < ROUND_OFF:
        return abs(value) < ROUND_OFF
    mantissa, _, exponent = s.partition("e")
    decimals = len(mantissa.partition(".")[2])
    half = 0.5 * 10.0 ** (int(exponent or 0) - decimals)
    return abs(value - want) <= half * (1 + 1e-9) + 1e-12 * abs(want)


def check(printed, value, what):
    assert agrees(printed, value), f"{what}: the document says {printed}, the command gives {value}"


def search(pattern: str, text: str):
    """``re.search`` with every space of ``pattern`` matching any run of white space (so that a
    sentence may be re-wrapped); asserts that the sentence is there."""
    m = re.search(pattern.replace(" ", r"\s+"), text)
    assert m, f"the documents no longer say {pattern!r}"
    return m


def table_rows(text: str, first: str) -> list[list[str]]:
    """The cells of the rows of the markdown table whose first cell is ``first``."""
    out = []
    for line in text.splitlines():
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        if line.startswith("|") and cells[0] == first:
            out.append(cells)
    return out




def doc_table(path: str, header: str) -> dict:
    """{first cell: the row's other cells} of the markdown table of ``path`` (relative to the
    repository) whose header line starts with ``header``, or of the first table after the
    caption ``header``."""
    text = (pathlib.Path(__file__).resolve().parents[1] / path).read_text()
    assert header in text, f"{path} no longer has the table {header!r}"
    after = text.split(header, 1)[1]
    if not header.startswith("|"):  # a caption: the first table after it
        after = after[after.index("\n|") + 1:]
        after = after[after.index("\n") + 1:]  # its header line
    body = after.split("\n\n", 1)[0]
    rows = [[c.strip() for c in ln.strip().strip("|").split("|")] for ln in body.splitlines()[1:]
            if ln.startswith("|")]
    return {r[0]: r[1:] for r in rows if not set(r[0]) <= set("-")}
