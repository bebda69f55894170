"""Signals: SIGTERM and SIGHUP as :class:`Interrupted` (exit status 128 + signum), so the
cleanup (temporary output, locks, workers) runs instead of the process dying mid-write."""

from __future__ import annotations

import contextlib
import signal
import threading


# ----------------------------------------------------------------------------------------
# Signals: a clean stop instead of a kill


class Interrupted(SystemExit):
    """A run stopped by SIGTERM or SIGHUP after cleaning up (nothing written).

    A :class:`SystemExit` whose ``code`` is ``128 + signum`` (143 for SIGTERM, 129 for
    SIGHUP, the shell's status for a process killed by that signal), so ``except
    Exception`` does not swallow it and, uncaught, it ends the interpreter with that
    status and no traceback. SIGINT raises :class:`KeyboardInterrupt` instead (130).
    """

    def __init__(self, signum: int):
        self.signum = int(signum)
        super().__init__(128 + self.signum)

    @property
    def signal_name(self) -> str:
        try:
            return signal.Signals(self.signum).name
        except ValueError:
            return f"signal {self.signum}"

    def __str__(self):
        return f"interrupted by {self.signal_name}"

    def __reduce__(self):
        return type(self), (self.signum,)


@contextlib.contextmanager
def signals_as_exceptions():
    """While the body runs, turn SIGTERM and SIGHUP into :class:`Interrupted` and SIGINT
    into :class:`KeyboardInterrupt`, raised in the main thread, so ``finally`` blocks and
    context managers clean up (stop worker processes, remove temporary output, release
    locks) instead of the process dying mid-write.

    Only the first such signal raises: later ones are ignored until the context exits, so
    the cleanup itself is not interrupted. A handler is installed only where the current
    one is the default (``SIG_DFL``; Python's ``default_int_handler`` for SIGINT): an
    ignored signal stays ignored, a handler of the application's stays in charge. Every
    handler is restored on exit. Outside the main thread (where Python cannot set
    handlers) this does nothing.
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    state = {"signum": None}

    def handler(signum, frame):
        if state["signum"] is not None:
            return  # already stopping: let the cleanup finish
        state["signum"] = signum
        if signum == signal.SIGINT:
            raise KeyboardInterrupt
        raise Interrupted(signum)

    previous = {}
    try:
        for name in ("SIGTERM", "SIGHUP", "SIGINT"):
            signum = getattr(signal, name, None)
            if signum is None:
                continue
            current = signal.getsignal(signum)
            default = signal.default_int_handler if name == "SIGINT" else signal.SIG_DFL
            if current is default:
                previous[signum] = current
                signal.signal(signum, handler)
        yield
    finally:
        for signum, handler_before in previous.items():
            signal.signal(signum, handler_before)
