"""The flat public API: every name in ``sgo_drake.__all__`` resolves, ``import sgo_drake``
imports neither pydrake nor matplotlib, and ``sgo-drake --version`` reports the versions."""

from __future__ import annotations

import subprocess
import sys

import sgo_drake


def test_every_public_name_resolves_to_the_object_of_its_module():
    import importlib

    for name in sgo_drake.__all__:
        value = getattr(sgo_drake, name)
        if name == "__version__":
            continue
        module = importlib.import_module(sgo_drake._EXPORTS[name])
        assert value is getattr(module, sgo_drake._RENAMED.get(name, name)), name


def test_an_unknown_name_is_an_attribute_error():
    import pytest

    with pytest.raises(AttributeError, match="no attribute 'nope'"):
        sgo_drake.nope  # noqa: B018


def test_importing_the_package_is_light():
    code = ("import sys, sgo_drake; heavy = [m for m in ('pydrake', 'matplotlib', 'scipy') "
            "if m in sys.modules]; print(heavy)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True).stdout.strip()
    assert out == "[]"


def test_the_package_is_typed():
    from importlib import resources

    assert resources.files("sgo_drake").joinpath("py.typed").is_file()


def test_version_flag_names_the_package_drake_and_python():
    from importlib import metadata

    out = subprocess.run([sys.executable, "-m", "sgo_drake.cli", "--version"],
                         capture_output=True, text=True, check=True).stdout.strip()
    assert out == (f"sgo-drake {sgo_drake.__version__} (drake {metadata.version('drake')}, "
                   f"Python {sys.version.split()[0]})")


def test_importing_every_submodule_leaves_the_public_functions_in_place():
    """A submodule import binds its name on the package: none may share a public name."""
    import importlib
    import pkgutil

    for info in pkgutil.walk_packages(sgo_drake.__path__, "sgo_drake."):
        importlib.import_module(info.name)
    assert callable(sgo_drake.reproduce) and callable(sgo_drake.simulate)
    for name in sgo_drake._EXPORTS:
        assert not hasattr(getattr(sgo_drake, name), "__path__"), name  # not a module
        assert type(getattr(sgo_drake, name)).__name__ != "module", name


def test_the_catalog_lists_the_registered_controllers_and_the_backends():
    """The CLI builds its parser from sgo_drake.catalog without pydrake: its names must be
    the registries' own."""
    from sgo_drake.catalog import BACKENDS, CONTROLLER_NAMES
    from sgo_drake.diagrams.compiled import BACKENDS as COMPILED_BACKENDS
    from sgo_drake.scenarios import controllers_for

    assert sorted(CONTROLLER_NAMES) == controllers_for("mission")
    assert BACKENDS == COMPILED_BACKENDS == ("compiled", "python")


def test_the_cli_parser_is_built_without_pydrake_scipy_matplotlib_or_numpy():
    """numpy too (a fifth of ``--help`` when the study, animate and identify parsers loaded
    their packages' code): the subpackages load their names on first use."""
    import subprocess
    import sys

    code = ("import sys; from sgo_drake.cli import make_parser; make_parser(); "
            "print(sorted(m for m in sys.modules if m.split('.')[0] in "
            "('pydrake', 'scipy', 'matplotlib', 'numpy')))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True).stdout
    assert out.strip() == "[]"
