"""Execute every notebook in notebooks/ top to bottom, and check each is stored clean.

The kernel is ``python3`` from a kernelspec installed into a temporary directory by
``ipykernel.kernelspec.install``, which writes ``sys.executable`` into its argv; with
``JUPYTER_PATH`` pointing there (searched before the system and environment paths), the
notebooks run on the interpreter that runs pytest, whatever other ``python3`` kernels exist.
"""

from __future__ import annotations

import json
import os
import sys
from pathlib import Path

import pytest

nbformat = pytest.importorskip("nbformat")
nbclient = pytest.importorskip("nbclient")
kernelspec = pytest.importorskip("ipykernel.kernelspec")

NOTEBOOK_DIR = Path(__file__).resolve().parents[1] / "notebooks"
NOTEBOOKS = sorted(NOTEBOOK_DIR.glob("*.ipynb"))
CELL_TIMEOUT_S = 120

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def kernel_env(tmp_path_factory):
    """JUPYTER_PATH with a python3 kernelspec that runs ``sys.executable``."""
    prefix = tmp_path_factory.mktemp("jupyter_prefix")
    kernelspec.install(kernel_name="python3", prefix=str(prefix))
    spec_dir = prefix / "share" / "jupyter"
    spec = json.loads((spec_dir / "kernels" / "python3" / "kernel.json").read_text())
    assert spec["argv"][0] == sys.executable, spec["argv"]
    old = os.environ.get("JUPYTER_PATH")
    os.environ["JUPYTER_PATH"] = str(spec_dir) + (os.pathsep + old if old else "")
    try:
        from jupyter_client.kernelspec import KernelSpecManager

        resolved = KernelSpecManager().get_kernel_spec("python3")
        assert resolved.argv[0] == sys.executable, resolved.argv
        yield spec_dir
    finally:
        if old is None:
            os.environ.pop("JUPYTER_PATH", None)
        else:
            os.environ["JUPYTER_PATH"] = old


def test_there_are_notebooks():
    assert len(NOTEBOOKS) >= 5, NOTEBOOKS


@pytest.mark.parametrize("path", NOTEBOOKS, ids=[p.name for p in NOTEBOOKS])
def test_notebook_is_stored_without_outputs(path):
    nb = nbformat.read(path, as_version=4)
    nbformat.validate(nb)
    for i, cell in enumerate(nb.cells):
        if cell.cell_type != "code":
            continue
        assert cell.get("execution_count") is None, f"{path.name} cell {i}: execution_count"
        assert cell.get("outputs") == [], f"{path.name} cell {i}: has outputs"


@pytest.mark.parametrize("path", NOTEBOOKS, ids=[p.name for p in NOTEBOOKS])
def test_notebook_runs(path, kernel_env, tmp_path):
    nb = nbformat.read(path, as_version=4)
    # the first cell reports the kernel's interpreter, so a wrong kernel fails loudly
    probe = nbformat.v4.new_code_cell("import sys; print(sys.executable)")
    nb.cells.insert(0, probe)
    client = nbclient.NotebookClient(nb, kernel_name="python3", timeout=CELL_TIMEOUT_S,
                                     allow_errors=False,
                                     resources={"metadata": {"path": str(tmp_path)}})
    client.execute()  # raises CellExecutionError on the first failing cell
    printed = "".join(o.get("text", "") for o in nb.cells[0].outputs
                      if o.get("output_type") == "stream")
    assert Path(printed.strip()).resolve() == Path(sys.executable).resolve(), printed
    errors = [o for c in nb.cells if c.cell_type == "code" for o in c.outputs
              if o.get("output_type") == "error"]
    assert not errors, errors
    # figures render as PNGs (sgo_drake.plotting selects Agg, which Jupyter does not display)
    images = [o for c in nb.cells if c.cell_type == "code" for o in c.outputs
              if "image/png" in o.get("data", {})]
    assert images, f"{path.name} displayed no figure"
    # nothing was written next to the notebooks
    assert sorted(p.name for p in NOTEBOOK_DIR.iterdir()) == sorted(
        p.name for p in NOTEBOOKS), list(NOTEBOOK_DIR.iterdir())
