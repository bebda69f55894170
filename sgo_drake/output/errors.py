"""The errors of :mod:`sgo_drake.output`: an output that exists, an output folder another
run is writing."""

from __future__ import annotations


class OutputExistsError(FileExistsError):
    """The output folder exists and is not empty, or the output file exists (and
    overwriting was not asked for)."""


class OutputLockedError(FileExistsError):
    """Another run (another process, or another reservation in this one) is writing the
    same output folder. ``pid``, ``host`` and ``started`` describe it where known."""

    def __init__(self, message: str, pid=None, host=None, started=None):
        super().__init__(message)
        self.pid, self.host, self.started = pid, host, started

    def __str__(self):
        return self.args[0]
