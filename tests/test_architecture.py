"""The package's import graph: no circles, no library module above the command line, layers kept.

Every ``import``/``from ... import`` of a ``jifem`` module in the package's sources is read with
:mod:`ast`, lazy imports inside functions included, so the test fails as soon as a module reaches
up a layer, whether or not that import runs at import time.
"""

from __future__ import annotations

import ast
import pathlib

import jifem

ROOT = pathlib.Path(jifem.__file__).parent

#: Layers, lowest first: a module may import its own layer and the layers below, never above.
#: (The package roots ``jifem`` and ``jifem.<sub>`` re-export; they are checked as their layer.)
#: The order follows the imports: paper builds its structures and reference with the forward
#: solver; uncertainty reads the paper's perturbation constants and samples forward solutions;
#: io's strain CSV (``jifem sense --uncertainty``) uses uncertainty's measured std, and its layout
#: files the paper's layouts; placement reads model files and layouts through io.
LAYERS = (
    ("base", lambda m: m in {"jifem._typing", "jifem._lazy", "jifem.config", "jifem.names"}),
    ("eig", lambda m: m.split(".")[1] == "eig"),
    ("core", lambda m: m.count(".") == 1 and m.split(".")[1] not in
     {"report", "plotting", "__main__", "cli"}
     and not (ROOT / m.split(".")[1]).is_dir()),
    ("solvers", lambda m: m.split(".")[1] in {"forward", "inverse", "optim"}),
    ("paper", lambda m: m.split(".")[1] == "paper"),
    ("uncertainty", lambda m: m.split(".")[1] == "uncertainty"),
    ("records", lambda m: m.split(".")[1] == "records"),
    ("io", lambda m: m.split(".")[1] == "io"),
    ("placement", lambda m: m.split(".")[1] == "placement"),
    ("studies", lambda m: m.split(".")[1] == "studies"),
    ("report", lambda m: m.split(".")[1] in {"report", "plotting"}),
    ("cli", lambda m: m.split(".")[1] in {"cli", "__main__"}),
)


def module_name(path: pathlib.Path) -> str:
    rel = path.relative_to(ROOT.parent).with_suffix("")
    parts = list(rel.parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


MODULES = {module_name(p): p for p in ROOT.rglob("*.py")}


def resolve(name: str) -> str | None:
    """The jifem module that ``name`` refers to (a module, or a package's ``__init__``)."""
    while name and name not in MODULES:
        name = name.rpartition(".")[0]
    return name or None


def imports_of(module: str) -> set[str]:
    path = MODULES[module]
    tree = ast.parse(path.read_text(), filename=str(path))
    package = module if path.name == "__init__.py" else module.rpartition(".")[0]
    found = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                base = ".".join(package.split(".")[: len(package.split(".")) - node.level + 1]
                                + ([base] if base else []))
            # "from jifem import paper" imports the submodule jifem.paper
            names = [f"{base}.{a.name}" if f"{base}.{a.name}" in MODULES else base
                     for a in node.names]
        else:
            continue
        for n in names:
            if n == "jifem" or n.startswith("jifem."):
                target = resolve(n)
                if target and target != module:
                    found.add(target)
    return found


GRAPH = {m: imports_of(m) for m in MODULES}


def layer(module: str) -> int:
    if module == "jifem":
        return len(LAYERS) - 2  # the top-level package re-exports every layer but the CLI's
    for i, (_, test) in enumerate(LAYERS):
        if test(module):
            return i
    raise AssertionError(f"module {module} is in no layer: add it to LAYERS")


def test_every_module_is_in_a_layer():
    for m in MODULES:
        layer(m)


def test_no_library_module_imports_the_command_line():
    offenders = {m: sorted(t for t in deps if t.startswith("jifem.cli"))
                 for m, deps in GRAPH.items() if layer(m) < len(LAYERS) - 1}
    assert not {m: t for m, t in offenders.items() if t}


def test_no_module_imports_a_higher_layer():
    bad = []
    for m, deps in GRAPH.items():
        for t in deps:
            if t == "jifem":
                continue  # e.g. ``from jifem import __version__``
            if layer(t) > layer(m):
                bad.append(f"{m} ({LAYERS[layer(m)][0]}) imports {t} ({LAYERS[layer(t)][0]})")
    assert not bad, "\n".join(sorted(bad))


def test_no_import_circles():
    # Tarjan's strongly connected components over the module graph (package roots excluded: they
    # only re-export, and Python imports a package before its modules anyway).
    graph = {m: {t for t in deps if not MODULES[t].name == "__init__.py"}
             for m, deps in GRAPH.items() if MODULES[m].name != "__init__.py"}
    index, low, stack, on, cycles, counter = {}, {}, [], set(), [], [0]

    def visit(v):
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on.add(v)
        for w in graph.get(v, ()):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                cycles.append(sorted(comp))

    for v in graph:
        if v not in index:
            visit(v)
    assert not cycles, f"import circles: {cycles}"


def test_the_graph_is_read():
    # The test can fail: the graph sees the imports it should (guards against a parser that
    # silently finds nothing).
    assert "jifem.forward.solve" in GRAPH["jifem.forward.recovery"]
    assert "jifem.cli" in GRAPH["jifem.__main__"]
    assert layer("jifem.cli.place") == len(LAYERS) - 1


def test_top_level_re_exports_modules_and_the_core_data_types_only():
    """The curated surface (jifem/__init__): modules and subpackages, plus the data types every
    layer passes around and their constructors, from the core modules that define them."""
    import inspect
    import types

    core_types = {"jifem.frame", "jifem.materials", "jifem.sections", "jifem.sensors"}
    # The names jifem/__init__.py exports (imported on first use, jifem._lazy; vars(jifem) would
    # also hold every submodule imported since, e.g. jifem.cli once a test ran the command line).
    names = list(jifem.__all__)
    assert names, "jifem/__init__.py re-exports nothing?"
    for name in names:
        value = getattr(jifem, name)
        if isinstance(value, types.ModuleType):
            assert value.__name__.startswith("jifem."), name
            assert layer(value.__name__) < len(LAYERS) - 2, f"jifem.{name} is above the library"
            continue
        assert inspect.getmodule(value).__name__ in core_types, f"jifem.{name} is not a core type"


def test_subpackages_export_only_their_own_names():
    """A subpackage re-exports what its own modules define (jifem.forward no longer hands out the
    paper's structures; jifem.studies not the Monte-Carlo machinery)."""
    import inspect
    import types

    for pkg in ("forward", "inverse", "eig", "optim", "paper", "uncertainty", "io", "placement",
                "studies"):
        mod = getattr(jifem, pkg)
        exported = {n: getattr(mod, n) for n in getattr(mod, "__all__", ())}  # lazy ones too
        for name, value in {**vars(mod), **exported}.items():
            if name.startswith("_") or isinstance(value, types.ModuleType) or isinstance(
                    value, (int, float, str, tuple, dict, types.MappingProxyType)):
                continue
            owner = inspect.getmodule(value)
            assert owner is not None and owner.__name__.startswith(mod.__name__ + "."), (
                f"jifem.{pkg}.{name} comes from {owner and owner.__name__}")


def test_no_document_or_docstring_cites_a_file_users_do_not_have():
    """Citations point to the project's own docs/reference.md, never to the team's SPEC."""
    import re

    repo = ROOT.parent
    paths = [repo / "README.md", *(repo / d for d in ("jifem", "docs", "notebooks", "examples",
                                                        "benchmarks", "tests"))]
    cited = []
    for base in paths:
        files = [base] if base.is_file() else [p for p in base.rglob("*") if p.suffix in
                                               {".py", ".md", ".ipynb", ".toml"}]
        for f in files:
            if f.name == "test_architecture.py":
                continue
            for i, line in enumerate(f.read_text(errors="replace").splitlines(), 1):
                if re.search(r"\bSPEC\b", line):
                    cited.append(f"{f.relative_to(repo)}:{i}")
    assert not cited, cited
