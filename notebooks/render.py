"""Execute the notebooks and store executed copies, with their outputs, in executed/.

The notebooks in this folder are stored clean (no outputs), so that their diffs are their
sources. A visitor browsing the repository reads the copies in ``executed/`` (same file
names), which this script writes::

    python notebooks/render.py                  # every notebook
    python notebooks/render.py 06_write_your_own_controller.ipynb
    python notebooks/render.py --check          # only check the copies are in sync

Each notebook runs top to bottom with nbclient, on a ``python3`` kernel of the interpreter
running this script (a kernelspec installed into a temporary directory that
``JUPYTER_PATH`` points to), in a temporary working directory. The copy keeps the source's
cells, ids and notebook metadata, plus the outputs and execution counts; volatile metadata
(execution timings and dates) is dropped, so re-rendering unchanged code gives a small
diff (the PNGs are deterministic; only printed wall times move). Files are written
atomically. ``tests/test_notebooks.py`` imports this module: it executes each notebook the
same way and checks that every copy's code matches its source and that a fresh run shows
the same number of images per cell.

Needs nbclient, nbformat and ipykernel (``pip install ".[test]"``); the diagram drawings need
Graphviz's ``dot`` (without it a notebook prints a note instead, and the SVG count of a
fresh run is not compared).
"""

from __future__ import annotations

import argparse
import contextlib
import copy
import os
import sys
import tempfile
import time
from pathlib import Path

import nbclient
import nbformat

NOTEBOOK_DIR = Path(__file__).resolve().parent
EXECUTED_DIR = NOTEBOOK_DIR / "executed"
KERNEL_NAME = "python3"
CELL_TIMEOUT_S = 120
#: Output MIME types that count as a picture.
IMAGE_TYPES = ("image/png", "image/svg+xml")
#: Cell metadata keys that change on every run (nbclient timings, classic-notebook timings).
VOLATILE_CELL_METADATA = ("execution", "ExecuteTime")


def source_notebooks() -> list:
    """The source notebooks (``notebooks/*.ipynb``, not the executed copies), sorted."""
    return sorted(NOTEBOOK_DIR.glob("*.ipynb"))


def executed_path(source) -> Path:
    """Where the executed copy of ``source`` is stored."""
    return EXECUTED_DIR / Path(source).name


@contextlib.contextmanager
def kernel_on_this_interpreter():
    """A ``python3`` kernelspec running ``sys.executable``, found first via JUPYTER_PATH.

    ``ipykernel.kernelspec.install`` writes ``sys.executable`` into the spec's argv; the
    temporary ``JUPYTER_PATH`` entry is searched before the system and environment paths,
    so the notebooks run on this interpreter whatever other ``python3`` kernels exist.
    ``MPLBACKEND`` is unset meanwhile, so kernels start with Jupyter's own (inline)
    matplotlib backend even where the caller's environment selects Agg. Yields the
    ``share/jupyter`` directory holding the spec.
    """
    from ipykernel import kernelspec

    with tempfile.TemporaryDirectory(prefix="sgo-jupyter-") as prefix:
        kernelspec.install(kernel_name=KERNEL_NAME, prefix=prefix)
        spec_dir = Path(prefix) / "share" / "jupyter"
        saved = {name: os.environ.get(name) for name in ("JUPYTER_PATH", "MPLBACKEND")}
        old = saved["JUPYTER_PATH"]
        os.environ["JUPYTER_PATH"] = str(spec_dir) + (os.pathsep + old if old else "")
        os.environ.pop("MPLBACKEND", None)
        try:
            yield spec_dir
        finally:
            for name, value in saved.items():
                if value is None:
                    os.environ.pop(name, None)
                else:
                    os.environ[name] = value


def execute(nb, cwd, timeout: int = CELL_TIMEOUT_S, allow_errors: bool = False):
    """Run ``nb`` (in place) in a fresh kernel with working directory ``cwd``; return it.

    Raises ``nbclient.exceptions.CellExecutionError`` on the first failing cell unless
    ``allow_errors``. Needs a ``python3`` kernelspec (see :func:`kernel_on_this_interpreter`).
    """
    client = nbclient.NotebookClient(nb, kernel_name=KERNEL_NAME, timeout=timeout,
                                     allow_errors=allow_errors, record_timing=False,
                                     resources={"metadata": {"path": str(cwd)}})
    client.execute()
    return nb


def merge_streams(outputs) -> list:
    """``outputs`` with each run of consecutive same-name stream outputs merged into one.

    How a cell's printing is split into messages depends on timing (the kernel flushes
    stdout when it can), not on what was printed; merged, the same text gives the same
    output list.
    """
    merged = []
    for out in outputs:
        last = merged[-1] if merged else None
        if (out.get("output_type") == "stream" and last is not None
                and last.get("output_type") == "stream" and last.get("name") == out.get("name")):
            last["text"] = last["text"] + out["text"]
        else:
            merged.append(out)
    return merged


def strip_volatile(nb, source_metadata: dict | None = None):
    """Drop run-dependent detail from ``nb`` (in place); return it.

    Removes per-cell timing metadata, merges split stream outputs (:func:`merge_streams`)
    and, given the source notebook's metadata, restores it in place of what the kernel
    reported (``language_info`` with the interpreter's patch version, the kernelspec's
    display name), so copies do not churn between runs and machines.
    """
    for cell in nb.cells:
        for key in VOLATILE_CELL_METADATA:
            cell.metadata.pop(key, None)
        if cell.cell_type == "code":
            cell.outputs = merge_streams(cell.outputs)
    if source_metadata is not None:
        nb.metadata = copy.deepcopy(source_metadata)
    return nb


def code_sources(nb) -> list:
    """The sources of the code cells, in order."""
    return [cell.source for cell in nb.cells if cell.cell_type == "code"]


def image_counts(nb, types=IMAGE_TYPES) -> list:
    """Per code cell, the number of outputs carrying one of the MIME ``types``."""
    return [sum(1 for out in cell.get("outputs", [])
                if any(t in out.get("data", {}) for t in types))
            for cell in nb.cells if cell.cell_type == "code"]


def errors(nb) -> list:
    """The error outputs of ``nb``."""
    return [out for cell in nb.cells if cell.cell_type == "code"
            for out in cell.get("outputs", []) if out.get("output_type") == "error"]


def render(source, cwd) -> nbformat.NotebookNode:
    """The executed, stripped copy of the notebook at ``source`` (run in ``cwd``)."""
    nb = nbformat.read(source, as_version=4)
    metadata = copy.deepcopy(nb.metadata)
    execute(nb, cwd)
    strip_volatile(nb, metadata)
    nbformat.validate(nb)
    return nb


def write_atomic(nb, dest) -> None:
    """Write ``nb`` to ``dest`` via a temporary file in the same folder and a rename."""
    dest = Path(dest)
    dest.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{dest.name}.tmp-", dir=dest.parent)
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as fh:
            nbformat.write(nb, fh)
        os.chmod(tmp, 0o644)
        os.replace(tmp, dest)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def out_of_sync(source) -> str | None:
    """Why the executed copy of ``source`` is stale or missing; None if it is in sync."""
    dest = executed_path(source)
    if not dest.exists():
        return f"{dest.relative_to(NOTEBOOK_DIR)} is missing"
    src, done = nbformat.read(source, as_version=4), nbformat.read(dest, as_version=4)
    if code_sources(src) != code_sources(done):
        return f"{dest.relative_to(NOTEBOOK_DIR)}: its code differs from {Path(source).name}"
    if not any(image_counts(done)):
        return f"{dest.relative_to(NOTEBOOK_DIR)} shows no image"
    return None


def _resolve(names) -> list:
    if not names:
        return source_notebooks()
    paths = []
    for name in names:
        path = Path(name).resolve()
        if not path.exists():
            path = NOTEBOOK_DIR / Path(name).name
        if path.suffix != ".ipynb" or not path.exists() or path.parent != NOTEBOOK_DIR:
            raise SystemExit(f"render.py: {name!r} is not a notebook in {NOTEBOOK_DIR}")
        paths.append(path)
    return paths


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("notebooks", nargs="*",
                        help="notebook files or names (default: every notebook)")
    parser.add_argument("--check", action="store_true",
                        help="do not execute; exit 1 if a copy is missing or out of sync")
    args = parser.parse_args(argv)
    paths = _resolve(args.notebooks)
    if args.check:
        problems = [p for p in map(out_of_sync, paths) if p]
        for problem in problems:
            print(f"render.py: {problem}", file=sys.stderr)
        return 1 if problems else 0
    with kernel_on_this_interpreter(), tempfile.TemporaryDirectory(prefix="sgo-nb-") as cwd:
        for path in paths:
            start = time.perf_counter()
            nb = render(path, cwd)
            write_atomic(nb, executed_path(path))
            counts = image_counts(nb)
            print(f"{executed_path(path).relative_to(NOTEBOOK_DIR.parent)}: "
                  f"{sum(counts)} image(s), {time.perf_counter() - start:.1f} s", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
