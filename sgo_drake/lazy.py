"""Packages whose public names load from their modules on first use (PEP 562).

For the optional subpackages the CLI's parser touches (``visualization``,
``identification``): their parsers import the package, and the code behind the names
loads numpy, which is a fifth of ``sgo-drake --help`` when loaded eagerly.
"""

from __future__ import annotations

import importlib
import sys


def lazy_names(package: str, sources: dict):
    """``(__getattr__, __dir__)`` for ``package``; ``sources`` maps each submodule (its
    name under ``package``) to the public names it defines."""
    where = {name: module for module, names in sources.items() for name in names}

    def __getattr__(name):  # noqa: N807 - the module-level hook's name
        module = where.get(name)
        if module is None:
            raise AttributeError(f"module {package!r} has no attribute {name!r}")
        return getattr(importlib.import_module(f"{package}.{module}"), name)

    def __dir__():  # noqa: N807
        return sorted(set(vars(sys.modules[package])) | set(where))

    return __getattr__, __dir__
