"""Package namespaces whose names are imported on first use (PEP 562), so that importing one light
module of a package (``jifem.placement.presets``, ``jifem.paper.constants``) or the command line's
parser does not import JAX and every solver first."""

from __future__ import annotations

import importlib
import sys

__all__ = ["lazy_exports"]


def lazy_exports(package: str, exports: dict[str, str]):
    """``(__getattr__, __dir__)`` of a package that re-exports ``exports`` lazily.

    Args:
      package: the package's ``__name__``.
      exports: public name -> ``"module"`` (the name is that module) or ``"module:attr"`` (an
        attribute of it). A name is imported on its first use and then bound in the package.
    """

    def __getattr__(name: str):
        target = exports.get(name)
        if target is None:
            raise AttributeError(f"module {package!r} has no attribute {name!r}")
        module, _, attr = target.partition(":")
        value = importlib.import_module(module)
        if attr:
            value = getattr(value, attr)
        setattr(sys.modules[package], name, value)
        return value

    def __dir__():
        return sorted(set(vars(sys.modules[package])) | set(exports))

    return __getattr__, __dir__
