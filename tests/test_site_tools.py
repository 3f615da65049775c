"""The documentation site's build tools (site_tools/, mkdocs.yml): the griffe extension that
splits multi-name ``Args:`` entries, and the hook that rewrites repository links to the site's
paths. They need the ``docs`` extra (griffe, mkdocs): skipped without it (CI installs it)."""

import importlib.util
import pathlib

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[1]


def _load(name: str):
    spec = importlib.util.spec_from_file_location(f"site_tools_{name}",
                                                  ROOT / "site_tools" / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_a_multi_name_entry_becomes_one_entry_per_name():
    pytest.importorskip("griffe")
    ext = _load("griffe_jifem")
    doc = ("Search.\n\nArgs:\n  key: PRNG key.\n  lower, upper: bounds, (n_dims,),\n"
           "    each in mm.\n  n: count.\n\nReturns:\n  a, b: not an Args entry.")
    assert ext.split_entries(doc) == (
        "Search.\n\nArgs:\n  key: PRNG key.\n  lower: bounds, (n_dims,),\n    each in mm.\n"
        "  upper: bounds, (n_dims,),\n    each in mm.\n  n: count.\n\nReturns:\n"
        "  a, b: not an Args entry.")


def test_repository_links_become_site_links():
    pytest.importorskip("mkdocs")
    hooks = _load("hooks")
    md = ("[a](../benchmarks/README.md) [b](faults.md#measured) [c](https://x.org/y.md) "
          "[d](#here) ![e](figures/wing.png) [f](../jifem/frame.py)")
    assert hooks._rewrite_links(md, "docs/paper.md", "paper.md") == (
        "[a](benchmarks/README.md) [b](faults.md#measured) [c](https://x.org/y.md) "
        "[d](#here) ![e](figures/wing.png) [f](../jifem/frame.py)")  # f: left for strict to name
    assert hooks._rewrite_links("[g](../docs/checks.md)", "benchmarks/README.md",
                                "benchmarks/README.md") == "[g](../checks.md)"
    assert hooks._rewrite_links("[h](../paper.md)", "docs/howto/monitor.md",
                                "howto/monitor.md") == "[h](../paper.md)"
