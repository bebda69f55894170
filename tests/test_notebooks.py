"""The notebooks: stored clean, executed copies in sync, each runs and shows its figures.

Every notebook in ``notebooks/*.ipynb`` runs top to bottom once, and that one run serves
every check on it: no cell fails, it displays at least one PNG figure, and it displays as
many images per cell as its stored executed copy in ``notebooks/executed/`` (written by
``notebooks/render.py``; SVG diagram drawings are only compared when Graphviz's ``dot`` is
on PATH). A separate, execution-free test checks that each copy's code is its source's, so
that a source changed without re-rendering fails.

The kernel is ``python3`` from a kernelspec installed into a temporary directory by
``ipykernel.kernelspec.install``, which writes ``sys.executable`` into its argv; with
``JUPYTER_PATH`` pointing there (searched before the system and environment paths), the
notebooks run on the interpreter that runs pytest, whatever other ``python3`` kernels exist.
``render.py`` runs them the same way (:func:`render.kernel_on_this_interpreter`).

The backend test runs ``reproduce`` inside a kernel and checks that the library leaves
the kernel's matplotlib backend (inline) alone, so figures still display afterwards.
"""

from __future__ import annotations

import importlib.util
import json
import shutil
import sys
from pathlib import Path

import pytest

nbformat = pytest.importorskip("nbformat")
nbclient = pytest.importorskip("nbclient")
kernelspec = pytest.importorskip("ipykernel.kernelspec")

NOTEBOOK_DIR = Path(__file__).resolve().parents[1] / "notebooks"


def _load_render():
    """``notebooks/render.py`` as a module (without writing bytecode next to it)."""
    spec = importlib.util.spec_from_file_location("sgo_notebooks_render",
                                                  NOTEBOOK_DIR / "render.py")
    module = importlib.util.module_from_spec(spec)
    old, sys.dont_write_bytecode = sys.dont_write_bytecode, True
    try:
        spec.loader.exec_module(module)
    finally:
        sys.dont_write_bytecode = old
    return module


render = _load_render()
NOTEBOOKS = render.source_notebooks()
IDS = [p.name for p in NOTEBOOKS]
HAVE_DOT = shutil.which("dot") is not None

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def kernel_env():
    """JUPYTER_PATH with a python3 kernelspec that runs ``sys.executable``."""
    with render.kernel_on_this_interpreter() as spec_dir:
        spec = json.loads((spec_dir / "kernels" / "python3" / "kernel.json").read_text())
        assert spec["argv"][0] == sys.executable, spec["argv"]
        from jupyter_client.kernelspec import KernelSpecManager

        resolved = KernelSpecManager().get_kernel_spec("python3")
        assert resolved.argv[0] == sys.executable, resolved.argv
        yield spec_dir


def test_there_are_notebooks():
    assert len(NOTEBOOKS) >= 6, NOTEBOOKS
    assert all(p.parent == NOTEBOOK_DIR for p in NOTEBOOKS)  # not the executed copies


@pytest.mark.parametrize("path", NOTEBOOKS, ids=IDS)
def test_notebook_is_stored_without_outputs(path):
    nb = nbformat.read(path, as_version=4)
    nbformat.validate(nb)
    for i, cell in enumerate(nb.cells):
        if cell.cell_type != "code":
            continue
        assert cell.get("execution_count") is None, f"{path.name} cell {i}: execution_count"
        assert cell.get("outputs") == [], f"{path.name} cell {i}: has outputs"


@pytest.mark.parametrize("path", NOTEBOOKS, ids=IDS)
def test_executed_copy_is_in_sync(path):
    """notebooks/executed/<name> has the source's code and shows at least one image."""
    copy_path = render.executed_path(path)
    hint = "run `python notebooks/render.py " + path.name + "`"
    assert copy_path.exists(), f"{copy_path} is missing: {hint}"
    source = nbformat.read(path, as_version=4)
    executed = nbformat.read(copy_path, as_version=4)
    nbformat.validate(executed)
    assert render.code_sources(executed) == render.code_sources(source), \
        f"{copy_path.name}: its code differs from the source notebook's: {hint}"
    assert [c.cell_type for c in executed.cells] == [c.cell_type for c in source.cells], hint
    assert any(render.image_counts(executed, ("image/png",))), f"{copy_path.name}: no figure"
    assert not render.errors(executed), f"{copy_path.name}: has error outputs"
    for cell in executed.cells:  # the volatile metadata is stripped
        assert not set(cell.metadata) & set(render.VOLATILE_CELL_METADATA), cell.metadata


@pytest.mark.parametrize("path", NOTEBOOKS, ids=IDS)
def test_notebook_runs(path, kernel_env, tmp_path):
    before = sorted(p.name for p in NOTEBOOK_DIR.iterdir())
    nb = nbformat.read(path, as_version=4)
    # the first cell reports the kernel's interpreter, so a wrong kernel fails loudly
    probe = nbformat.v4.new_code_cell("import sys; print(sys.executable)")
    nb.cells.insert(0, probe)
    render.execute(nb, tmp_path)  # raises CellExecutionError on the first failing cell
    printed = "".join(o.get("text", "") for o in nb.cells[0].outputs
                      if o.get("output_type") == "stream")
    assert Path(printed.strip()).resolve() == Path(sys.executable).resolve(), printed
    nb.cells.pop(0)
    assert not render.errors(nb), render.errors(nb)
    # figures display inline as PNGs (the library never switches the kernel's backend)
    png = render.image_counts(nb, ("image/png",))
    assert any(png), f"{path.name} displayed no figure"
    # ... and per cell as many as in the stored executed copy (so it shows what they saw)
    copy_path = render.executed_path(path)
    if copy_path.exists():
        stored = nbformat.read(copy_path, as_version=4)
        if render.code_sources(stored) == render.code_sources(nb):
            assert png == render.image_counts(stored, ("image/png",)), \
                f"{path.name}: PNGs per code cell differ from {copy_path.name}"
            if HAVE_DOT:
                assert render.image_counts(nb, ("image/svg+xml",)) == \
                    render.image_counts(stored, ("image/svg+xml",)), \
                    f"{path.name}: diagram drawings per code cell differ from {copy_path.name}"
    # nothing was written next to the notebooks
    assert sorted(p.name for p in NOTEBOOK_DIR.iterdir()) == before


BACKEND_CELLS = [
    """\
import matplotlib
b0 = matplotlib.get_backend()
print("backend before:", b0)""",
    """\
from sgo_drake import reproduce
claims = reproduce(OUT, only=["observer"])
print("backend after:", matplotlib.get_backend())
assert matplotlib.get_backend() == b0, (b0, matplotlib.get_backend())""",
    """\
import matplotlib.pyplot as plt
plt.plot([0.0, 1.0], [0.0, 1.0])
plt.show()""",
]


def test_reproduce_leaves_the_kernel_backend_alone(kernel_env, tmp_path):
    """In a kernel, ``reproduce`` keeps the inline backend and later figures display."""
    out = tmp_path / "reproduce"
    cells = [f"OUT = {str(out)!r}"] + BACKEND_CELLS
    nb = nbformat.v4.new_notebook(cells=[nbformat.v4.new_code_cell(c) for c in cells])
    render.execute(nb, tmp_path, allow_errors=True)
    texts = ["".join(o.get("text", "") for o in c.outputs) for c in nb.cells]
    errors = render.errors(nb)
    assert "inline" in texts[1], texts[1]  # the kernel's default backend
    assert (out / "summary.md").exists(), (texts, errors)
    assert not errors, "\n".join(f"{e['ename']}: {e['evalue']}" for e in errors) + \
        "\n" + "".join(texts)
    assert render.image_counts(nb, ("image/png",))[-1] == 1, \
        f"a pyplot figure after reproduce() did not display: {nb.cells[-1].outputs}"
