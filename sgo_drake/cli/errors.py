"""Exit codes and the one-line error messages of the ``sgo-drake`` command line (see
:mod:`sgo_drake.cli`): :class:`CommandFailed`, :func:`one_line` and :func:`failure`, which
maps an exception of a command to its exit code and message."""

from __future__ import annotations

import os
import sys

#: Environment variable that turns on ``--debug`` (any value but "", 0, false, no, off).
DEBUG_ENV = "SGO_DRAKE_DEBUG"

#: Longest error line [characters]; longer messages are cut with "...".
MESSAGE_LIMIT = 500

#: Exit codes.
EXIT_FAILED, EXIT_USAGE, EXIT_INTERRUPTED = 1, 2, 130


class CommandFailed(Exception):
    """Ends a command with ``code`` and a one-line message (``main`` prints it)."""

    def __init__(self, message: str, code: int = EXIT_FAILED):
        super().__init__(message)
        self.code = code


def one_line(text: str, limit: int = MESSAGE_LIMIT) -> str:
    """``text`` on one line (runs of whitespace, newlines included, become one space), cut
    to ``limit`` characters with "..."."""
    text = " ".join(str(text).split())
    return text if len(text) <= limit else text[:limit - 3] + "..."


def debug_from_env() -> bool:
    return os.environ.get(DEBUG_ENV, "").strip().lower() not in ("", "0", "false", "no", "off")


def instance_of(err, module: str, name: str) -> bool:
    """``isinstance(err, module.name)`` if that module is loaded (never imports it: the
    error may come from importing it)."""
    cls = getattr(sys.modules.get(module), name, None)
    return isinstance(cls, type) and isinstance(err, cls)


def _os_text(err: OSError) -> str:
    if err.strerror:
        name = f": {err.filename}" if err.filename is not None else ""
        return f"{err.strerror}{name}"
    return str(err)


def failure(err: BaseException, stage: str) -> tuple:
    """(exit code, message after ``sgo-drake <command>: ``) of an exception of a command.

    ``stage`` is where the command was: ``input`` (reading options, parameters and files,
    checking the output location), ``run`` (building, simulating, analysing) or ``write``
    (writing the output). Bad input exits 2 wherever it is found; an OSError exits 2 while
    reading the input and 1 once the run has started (a full disk, a folder removed
    meanwhile: the run failed, not the input); a TypeError or KeyError is bad input while
    reading it and an internal error later.
    """
    if isinstance(err, CommandFailed):
        return err.code, f"error: {err}"
    if instance_of(err, "sgo_drake.analysis.simulate", "SimulationError") or \
            instance_of(err, "sgo_drake.analysis.watchdog", "WatchdogStop"):
        return EXIT_FAILED, f"error: {err} (no output written)"
    if instance_of(err, "sgo_drake.drawing", "GraphvizMissingError"):
        return EXIT_USAGE, f"error: {err}"
    if isinstance(err, OSError):
        if stage == "input":
            return EXIT_USAGE, f"error: {_os_text(err)}"
        return EXIT_FAILED, f"error: {_os_text(err)} (no output written)"
    if isinstance(err, ValueError) or instance_of(err, "yaml", "YAMLError"):
        return EXIT_USAGE, f"error: {err}"
    if isinstance(err, (TypeError, KeyError)) and stage == "input":
        return EXIT_USAGE, f"error: {err}"
    return EXIT_FAILED, (f"error: internal error: {type(err).__name__}: {err} (run with "
                         "--debug for the traceback)")
