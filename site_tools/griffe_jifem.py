"""A griffe extension for jifem's docstrings (mkdocs.yml, mkdocstrings' python handler).

- ``Args:`` entries that name several parameters at once (``lower, upper: bounds, (n_dims,)``)
  become one entry per parameter with the same description (google style has one name an entry).
- Sphinx roles (``:func:`solve```, ``:class:`~jifem.frame.Frame```, ``:mod:`` ...) are resolved
  against the package as Python resolves the name in the docstring's module: a target that the
  site renders becomes a cross-reference (which autorefs checks), one that exists but is private
  stays code, and one that names nothing is a warning, so that ``mkdocs build --strict`` fails.
"""

from __future__ import annotations

import ast
import re

import griffe

logger = griffe.get_logger("griffe_jifem")

_ROLE = re.compile(r":(?:func|class|mod|meth|attr|data|obj|exc):`(~?)([\w.]+)(\(\))?`")
_SECTION = re.compile(r"^(\s*)(Args|Arguments|Parameters|Attributes|Keyword Args):\s*$")
_MULTI = re.compile(r"^(\s+)(\w+(?:,\s*\w+)+)(\s*(?:\([^)]*\))?:.*)$")


def _indent(line: str) -> int:
    return len(line) - len(line.lstrip())


def split_entries(text: str) -> str:
    """One ``Args:``/``Attributes:`` entry per name: ``a, b: what`` -> ``a: what`` and
    ``b: what``, each with the entry's continuation lines."""
    lines = text.splitlines()
    out, i, section = [], 0, None  # section: the indent of the open section's header
    while i < len(lines):
        line = lines[i]
        header = _SECTION.match(line)
        if header:
            section = len(header.group(1))
            out.append(line)
            i += 1
            continue
        if section is not None and line.strip() and _indent(line) <= section:
            section = None
        m = _MULTI.match(line) if section is not None else None
        if not m:
            out.append(line)
            i += 1
            continue
        indent, block = len(m.group(1)), [m.group(3)]
        i += 1
        while i < len(lines) and lines[i].strip() and _indent(lines[i]) > indent:
            block.append(lines[i])
            i += 1
        for name in re.split(r",\s*", m.group(2)):
            out.append(m.group(1) + name + block[0])
            out.extend(block[1:])
    return "\n".join(out)


def _lookup(collection, path: str):
    try:
        return collection.get_member(path)
    except (KeyError, ValueError, AttributeError, griffe.AliasResolutionError,
            griffe.CyclicAliasError):
        pass
    # a name a package exports lazily: its ``_EXPORTS`` dict, {"name": "module:attribute"}
    package, _, name = path.rpartition(".")
    try:
        exports = ast.literal_eval(str(collection.get_member(package + "._EXPORTS").value))
    except (KeyError, ValueError, AttributeError, SyntaxError):
        return None
    if name not in exports:
        return None
    module, _, attribute = exports[name].partition(":")
    return _lookup(collection, module + ("." + attribute if attribute else ""))


def _resolve(obj, target: str, collection):
    """The object that ``target`` names in ``obj``'s docstring (its class, module, then the
    package's absolute names), or None."""
    head, _, rest = target.partition(".")
    if head in EXTERNAL_ROOTS:
        return _EXTERNAL
    scope = obj
    while scope is not None:
        if scope.is_module or scope.is_class:
            path = None
            if head in scope.members:
                member = scope.members[head]
                path = member.target_path if member.is_alias else member.path
            elif head in getattr(scope, "imports", {}):
                path = scope.imports[head]
            if path is not None and not (path == "jifem" or path.startswith("jifem.")):
                return _EXTERNAL  # another package's name (jax.tree_util.Partial, warnings.warn)
            if path is not None:
                found = _lookup(collection, path + ("." + rest if rest else ""))
                if found is not None:
                    return found
        scope = scope.parent
    return _lookup(collection, target)


#: Other packages that docstrings name by their full path (not checked here).
EXTERNAL_ROOTS = frozenset({"jax", "jnp", "np", "numpy", "optax", "scipy", "matplotlib",
                            "warnings", "math", "typing", "collections", "functools", "argparse"})
#: What :func:`_resolve` returns for a name imported from another package.
_EXTERNAL = object()


def _final(found):
    try:
        return found.final_target if found.is_alias else found
    except (griffe.AliasResolutionError, griffe.CyclicAliasError):
        return None


def _rendered(found) -> bool:
    """Whether the site shows ``found``: each name on its path public (in its module's
    ``__all__``, no leading underscore), outside the command line's modules, documented."""
    o = found
    while o is not None:
        if o.name.startswith("_") and not o.name.startswith("__"):
            return False
        if o.is_module and o.path.startswith("jifem.cli"):
            return False
        if not o.is_module and o.parent is not None and o.parent.is_module:
            exported = o.parent.exports
            if exported is None or o.name not in {str(e) for e in exported}:
                return False
        o = o.parent
    return found.is_module or found.is_class or found.docstring is not None


class JifemDocstrings(griffe.Extension):
    """Split multi-name entries and resolve Sphinx roles, on every object of the package."""

    def on_package(self, *, pkg, loader, **kwargs) -> None:
        collection = loader.modules_collection
        for obj in _walk(pkg):
            if obj.docstring is None:
                continue

            def fix(m, obj=obj):
                short, target, call = m.groups()
                shown = (target.rsplit(".", 1)[-1] if short else target) + (call or "")
                found = _resolve(obj, target, collection)
                if found is _EXTERNAL:
                    return f"`{shown}`"
                final = _final(found) if found is not None else None
                if final is None:
                    logger.warning("%s: the docstring's %s names nothing in the package",
                                   obj.path, m.group(0))
                    return f"`{shown}`"
                return f"[`{shown}`][{final.path}]" if _rendered(final) else f"`{shown}`"

            obj.docstring.value = _ROLE.sub(fix, split_entries(obj.docstring.value))


def _walk(obj):
    yield obj
    for member in list(obj.members.values()):
        if not member.is_alias:
            yield from _walk(member)
