"""The ``sgo-drake`` command line.

Exit codes: 0 success; 1 the run failed (the simulation diverged, stalled or ran past its
budget, writing the output failed, or an internal error); 2 bad usage or input (options,
parameters, parameter files, an output location that cannot be written); 130 interrupted
(Ctrl-C). Every failure is one line on stderr, ``sgo-drake <command>: error: ...``, saying
what to do; nothing is written for a failed run. ``--debug`` (before the command) or
``SGO_DRAKE_DEBUG=1`` also prints the traceback.

The code is split by concern: :mod:`~sgo_drake.cli.errors` (exit codes, one-line
messages), :mod:`~sgo_drake.cli.parser` (``make_parser``), :mod:`~sgo_drake.cli.commands`
(simulate, compare, linearize, reproduce, draw); ``main`` is here. Heavy modules are
imported inside the functions, so ``sgo-drake --help`` starts fast.
"""

from __future__ import annotations

import sys

from sgo_drake.cli.commands import json_safe
from sgo_drake.cli.errors import (DEBUG_ENV, EXIT_FAILED, EXIT_INTERRUPTED,
                                  EXIT_USAGE, MESSAGE_LIMIT, CommandFailed, debug_from_env,
                                  failure, instance_of, one_line)
from sgo_drake.cli.parser import DISTURBANCES, make_parser

__all__ = ["main", "make_parser", "CommandFailed", "DISTURBANCES", "DEBUG_ENV",
           "MESSAGE_LIMIT", "EXIT_FAILED", "EXIT_USAGE", "EXIT_INTERRUPTED"]

#: The package's JSON convention of the commands' outputs (tests/test_output.py checks it).
_json_safe = json_safe

#: The commands (named in an interrupt's line even before the arguments are parsed).
_COMMANDS = ("simulate", "compare", "linearize", "reproduce", "draw", "animate", "identify",
             "study")


def main(argv=None) -> int:
    """Run the command line ``argv``; return the exit code (see the module docstring).

    Every exception of a command becomes one line on stderr and an exit code
    (:func:`sgo_drake.cli.errors.failure`); KeyboardInterrupt (Ctrl-C) exits 130,
    SIGTERM/SIGHUP 128 + signum (``sgo_drake.output.Interrupted``), usage errors 2
    (argparse's SystemExit).
    """
    # no matplotlib.use(): the figures are drawn without pyplot (sgo_drake.plotting)
    command, args, debug = None, None, debug_from_env()
    words = sys.argv[1:] if argv is None else list(argv)
    command = next((w for w in words if isinstance(w, str) and w in _COMMANDS), None)
    try:
        parser = make_parser()
        args = parser.parse_args(argv)
        command, debug = args.command, debug or args.debug
        args.stage = "input"
        with _signals_as_exceptions(), _warnings_as_lines(command):
            return args.func(args)
    except KeyboardInterrupt:
        return _report(command, debug, EXIT_INTERRUPTED, "interrupted (no output written)")
    except SystemExit as err:
        if not instance_of(err, "sgo_drake.output", "Interrupted"):
            raise  # argparse: --help, --version, a usage error (already one line)
        return _report(command, debug, err.code, f"{err} (no output written)")
    except Exception as err:
        code, message = failure(err, getattr(args, "stage", "input"))
        return _report(command, debug, code, message)
    except BaseException as err:  # the watchdog's WatchdogStop, if it ever escaped
        if not instance_of(err, "sgo_drake.analysis.watchdog", "WatchdogStop"):
            raise
        code, message = failure(err, "run")
        return _report(command, debug, code, message)
    finally:
        _release_reservations()


def _report(command, debug: bool, code: int, message: str) -> int:
    """Print ``message`` as the one error line (after the traceback with ``debug``)."""
    if debug:
        import traceback

        traceback.print_exc()
    prefix = f"sgo-drake {command}" if command else "sgo-drake"
    print(one_line(f"{prefix}: {message}"), file=sys.stderr, flush=True)
    return code


def _warnings_as_lines(command):
    """Within the command, a warning (e.g. the compiled backend's fallback to the Python
    diagram) is one line on stderr; ``catch_warnings`` restores the caller's handler."""
    import contextlib
    import warnings

    @contextlib.contextmanager
    def scope():
        with warnings.catch_warnings():
            def show(message, category, filename, lineno, file=None, line=None):
                print(one_line(f"sgo-drake {command}: warning: {message}"),
                      file=sys.stderr, flush=True)
            warnings.showwarning = show
            yield

    return scope()


def _signals_as_exceptions():
    """``sgo_drake.output.signals_as_exceptions()`` (SIGTERM/SIGHUP raise, so the
    temporary output is removed), or a no-op where it does not exist."""
    import contextlib

    from sgo_drake import output

    handler = getattr(output, "signals_as_exceptions", None)
    return handler() if handler is not None else contextlib.nullcontext()


def _release_reservations() -> None:
    """Release the output folders a command reserved and did not use (a failed run)."""
    release = getattr(sys.modules.get("sgo_drake.output"), "release_reservations", None)
    if release is not None:
        try:
            release()
        except Exception:  # noqa: BLE001 - never mask the command's own exit code
            pass
