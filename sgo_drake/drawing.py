"""Draw a scenario's built closed loop with Graphviz (``sgo-drake draw``).

:func:`draw_diagram` renders Drake's ``GetGraphvizString`` of the diagram with ``dot``, in
the format the output file's extension names (:data:`FORMATS`), and writes it atomically
with a umask-following mode (:func:`sgo_drake.output.atomic_write_bytes`).
"""

from __future__ import annotations

import shutil
import subprocess
from pathlib import Path

from sgo_drake.output import atomic_write_bytes, check_output_file

#: Output file extensions and the ``dot -T`` format each one selects.
FORMATS = {".svg": "svg", ".png": "png", ".pdf": "pdf"}


class GraphvizMissingError(RuntimeError):
    """Graphviz's ``dot`` is not on PATH."""


GRAPHVIZ_HINT = ("Graphviz's `dot` program was not found on PATH: install Graphviz "
                 "(`apt-get install graphviz`, `brew install graphviz`, or your package "
                 "manager) and retry")


def output_format(out_file) -> str:
    """The ``dot -T`` format for ``out_file``'s extension; ValueError naming ``--out``."""
    suffix = Path(out_file).suffix
    fmt = FORMATS.get(suffix.lower())
    if fmt is None:
        allowed = ", ".join(FORMATS)
        what = f"extension {suffix!r}" if suffix else "no extension"
        raise ValueError(f"--out = {str(out_file)!r} is invalid: {what}; allowed extensions "
                         f"are {allowed}")
    return fmt


def check_max_depth(max_depth) -> int:
    if isinstance(max_depth, bool) or not isinstance(max_depth, int) or max_depth < 0:
        raise ValueError(f"--max-depth = {max_depth} is invalid: allowed range is [0, inf)")
    return max_depth


def render_dot(text: str, fmt: str) -> bytes:
    """``dot -T<fmt>`` of the Graphviz ``text``; GraphvizMissingError without ``dot``."""
    dot = shutil.which("dot")
    if dot is None:
        raise GraphvizMissingError(GRAPHVIZ_HINT)
    proc = subprocess.run([dot, f"-T{fmt}"], input=text.encode(), capture_output=True,
                          check=False)
    if proc.returncode != 0 or not proc.stdout:
        detail = proc.stderr.decode(errors="replace").strip() or f"exit {proc.returncode}"
        raise RuntimeError(f"dot -T{fmt} failed: {detail}")
    return proc.stdout


def draw_diagram(config, out_file, max_depth: int = 1, force: bool = False) -> Path:
    """Render the built closed loop of ``config`` to ``out_file`` (SVG, PNG or PDF).

    The format follows the extension (:data:`FORMATS`). Raises ValueError (another
    extension, ``max_depth < 0``), :class:`~sgo_drake.output.OutputExistsError` (the file
    exists and not ``force``) and :class:`GraphvizMissingError`, all before the diagram is
    built; RuntimeError if ``dot`` fails. Nothing is written on any error.
    """
    from sgo_drake.scenarios import build

    fmt = output_format(out_file)
    max_depth = check_max_depth(max_depth)
    check_output_file(out_file, force)
    if shutil.which("dot") is None:
        raise GraphvizMissingError(GRAPHVIZ_HINT)
    closed_loop = build(config)
    text = closed_loop.diagram.GetGraphvizString(max_depth=max_depth)
    return atomic_write_bytes(out_file, render_dot(text, fmt), force)
