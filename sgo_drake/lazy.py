"""Packages whose public names load from their modules on first use (PEP 562).

``sgo_drake`` itself (so that ``import sgo_drake`` loads no pydrake) and the optional
subpackages the CLI's parser touches (``studies``, ``visualization``, ``identification``:
their parsers import the package, and the code behind the names loads numpy, a fifth of
``sgo-drake --help`` when loaded eagerly).
"""

from __future__ import annotations

import importlib
import sys


def lazy_names(package: str, exports: dict, renamed: dict | None = None):
    """``(__getattr__, __dir__)`` for ``package``: ``exports`` maps each public name to the
    module that defines it (``renamed``: name -> its name there, where they differ). A name
    is bound on the package at its first use, so later lookups skip the hook."""
    renamed = renamed or {}

    def __getattr__(name):  # noqa: N807 - the module-level hook's name
        module = exports.get(name)
        if module is None:
            raise AttributeError(f"module {package!r} has no attribute {name!r}")
        value = getattr(importlib.import_module(module), renamed.get(name, name))
        setattr(sys.modules[package], name, value)
        return value

    def __dir__():  # noqa: N807
        return sorted(set(vars(sys.modules[package])) | set(exports))

    return __getattr__, __dir__
