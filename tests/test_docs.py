"""The documentation site's promises that a test can keep (the strict build itself runs in
``.ci/run``: ``mkdocs build --strict``, with the ``docs`` extra).

- The code of the getting-started and how-to pages runs: every fenced ``python`` block right
  after a ``<!-- run -->`` line, the blocks of a page in order in one fresh temporary folder
  that sees the repository's ``examples/`` (a later block may read what an earlier one wrote),
  one namespace per block.
- Every public function and class (named in its module's ``__all__``, defined there) has a
  docstring of its own, and states units where it takes physical quantities: a callable with a
  parameter (or a NamedTuple or dataclass field) named in ``PHYSICAL`` must name a unit from
  ``UNITS`` in its docstring (or say it is unit-free). Modules of pure numerics or presentation
  (``NUMERIC_MODULES``) carry no physical quantities.
- Every public module has an API page (``docs/reference/api/*.md``, a ``::: module`` line).
"""

import dataclasses
import importlib
import inspect
import pathlib
import pkgutil
import re

import pytest
from conftest import json_reference_keys

import jifem

ROOT = pathlib.Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs"
#: The pages whose marked code must run.
RUN_PAGES = ["getting-started.md", *sorted(p.relative_to(DOCS).as_posix()
                                           for p in (DOCS / "howto").glob("*.md"))]
_RUN_BLOCK = re.compile(r"^<!-- run -->\n```python\n(.*?)^```", re.MULTILINE | re.DOTALL)

#: Parameter and field names that carry a physical quantity (a length, an angle, a strain, a
#: force, a modulus, a wavelength, a standard deviation of one of them).
PHYSICAL = frozenset("""
    x xs theta beta length lengths radius radii R thickness nu eps strains strain sigma
    sensor_sigma strain_sigma gauge_sigma temperature_sigma drift wavelength wavelength0
    reference0 nodal member_uniform forces displacement displacements rotation kg Iy Iz J k2
    section_length span chord main_radius rear_radius rib_radius rib_thickness min_spacing
    dx_over_L dtheta dbeta noise_3sigma angles_deg theta_bounds_deg beta_bounds_deg
    beta_tilted_deg beta_axial_deg x_bounds_over_L eval_x point_x std rmsd nodes m_y m_z
    widths""".split())
#: What counts as stating a unit.
UNITS = re.compile(r"\bmm\b|\bN\b|MPa|\brad\b|\bdeg\b|degree|microstrain|mm/mm|\bnm\b|\bkg\b|"
                   r"N/mm|N mm|N·mm|mm\^-1|dimensionless|unit-free|unitless|no unit|fraction|"
                   r"ratio|seconds|%|per cent")
#: Pure numerics (eigenvalues, optimisers) and the report's presentation: no physical inputs.
NUMERIC_MODULES = ("jifem.eig", "jifem.optim", "jifem.report")


def public_modules():
    """Every public module of the library: one with ``__all__``, no part of its name private,
    outside the command line (whose reference is its ``--help``)."""
    out = []
    for info in pkgutil.walk_packages(jifem.__path__, "jifem."):
        if any(part.startswith("_") for part in info.name.split(".")):
            continue
        if info.name == "jifem.cli" or info.name.startswith("jifem.cli."):
            continue
        module = importlib.import_module(info.name)
        if hasattr(module, "__all__"):
            out.append(module)
    return out


def public_callables():
    """(module, name, object) of every public function and class defined in its module."""
    for module in public_modules():
        for name in module.__all__:
            obj = getattr(module, name)
            if (inspect.isfunction(obj) or inspect.isclass(obj)) and \
                    getattr(obj, "__module__", None) == module.__name__:
                yield module, name, obj


def own_doc(obj) -> str:
    """The object's own docstring ("" for a class that only inherits one, or the NamedTuple
    and dataclass defaults "Name(a, b)")."""
    doc = obj.__dict__.get("__doc__") if inspect.isclass(obj) else obj.__doc__
    if not doc or (inspect.isclass(obj) and doc.startswith(obj.__name__ + "(")):
        return ""
    return inspect.cleandoc(doc)


def physical_names(obj) -> set:
    try:
        names = set(inspect.signature(obj).parameters)
    except (TypeError, ValueError):
        names = set()
    if inspect.isclass(obj):
        names |= set(getattr(obj, "_fields", ()))
        if dataclasses.is_dataclass(obj):
            names |= {f.name for f in dataclasses.fields(obj)}
    return names & PHYSICAL


def run_blocks(page: str) -> list[str]:
    """The code of the page's blocks marked to run, in order."""
    return _RUN_BLOCK.findall((DOCS / page).read_text())


def test_the_pages_have_code_to_run():
    pages = [page for page in RUN_PAGES if run_blocks(page)]
    assert "getting-started.md" in pages and len(pages) >= 5, pages


@pytest.mark.parametrize("page", [p for p in RUN_PAGES if run_blocks(p)])
def test_the_code_of_the_page_runs(page, tmp_path, monkeypatch, capsys):
    (tmp_path / "examples").symlink_to(ROOT / "examples", target_is_directory=True)
    monkeypatch.chdir(tmp_path)
    for i, code in enumerate(run_blocks(page)):
        exec(compile(code, f"docs/{page} (block {i + 1})", "exec"), {"__name__": "__docs__"})
        assert capsys.readouterr().out.strip(), f"docs/{page}: block {i + 1} prints nothing"


def test_the_run_blocks_leave_the_criteria_registry_as_it_was():
    """docs/howto/custom-criterion.md registers a criterion and removes it again."""
    from jifem.placement import CRITERIA
    assert "a_scaled" not in CRITERIA


def test_every_public_callable_has_a_docstring():
    missing = [f"{m.__name__}.{n}" for m, n, obj in public_callables() if not own_doc(obj)]
    assert not missing, f"public without a docstring: {missing}"


def test_docstrings_state_units_of_physical_quantities():
    silent = []
    for module, name, obj in public_callables():
        if module.__name__.startswith(NUMERIC_MODULES):
            continue
        names = physical_names(obj)
        if names and not UNITS.search(own_doc(obj)):
            silent.append(f"{module.__name__}.{name} ({', '.join(sorted(names))})")
    assert not silent, f"docstrings that take physical quantities and name no unit: {silent}"


def test_the_units_rule_catches_a_silent_docstring():
    def strain_at(x, theta):
        """The strain at a site."""

    def strain_in(x, theta):
        """The strain at a site (x mm, theta rad), mm/mm."""

    assert physical_names(strain_at) == {"x", "theta"}
    assert not UNITS.search(own_doc(strain_at)) and UNITS.search(own_doc(strain_in))


def test_every_public_module_has_an_api_page():
    documented = set()
    for page in (DOCS / "reference" / "api").glob("*.md"):
        documented |= set(re.findall(r"^::: ([\w.]+)", page.read_text(), re.MULTILINE))
    missing = sorted(m.__name__ for m in public_modules() if m.__name__ not in documented)
    assert not missing, f"public modules without an API page (docs/reference/api): {missing}"


@pytest.mark.parametrize("argv, section, expected_extra", [
    (["table1"], "jifem table1 --json", {"C1", "C2", "C3", "C4"}),
    (["forward", "--case", "A", "--elements", "4", "--layout", "C3"], "jifem forward --json", set()),
])
def test_the_json_reference_lists_the_keys_of_the_output(argv, section, expected_extra, capsys):
    import json

    from jifem.cli import main
    assert main([*argv, "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    documented = json_reference_keys(section) - {"C1", "C2", "C3", "C4"} | expected_extra
    assert set(out) == documented, f"docs/reference/json.md, {section}: {sorted(documented)}"


def test_every_json_section_is_checked_against_its_command():
    """Each ``## `jifem ... --json` `` section of docs/reference/json.md is named by a test
    that runs the command and compares its top-level keys with the page's
    (:func:`conftest.json_reference_keys`)."""
    text = (DOCS / "reference" / "json.md").read_text()
    sections = [s for s in re.findall(r"^## `([^`]+)`", text, re.MULTILINE) if "--json" in s]
    tests = "\n".join(p.read_text() for p in (ROOT / "tests").glob("test_*.py"))
    unchecked = [s for s in sections if f'"{s}"' not in tests]
    assert len(sections) >= 6 and not unchecked, f"json.md sections no test checks: {unchecked}"
