"""A progress line on stderr for long simulations, driven by ``Simulator.set_monitor``.

Quiet by default when stderr is not a terminal (a log file, a notebook, a worker process);
``progress=True`` asks for it anyway. Nothing is printed for a run that ends within
``delay_s`` of wall time, so short runs stay silent.
"""

from __future__ import annotations

import sys
import time


def wants_progress(progress, stream=None) -> bool:
    """``progress`` None means: only when ``stream`` (default stderr) is a terminal."""
    if progress is None:
        stream = sys.stderr if stream is None else stream
        isatty = getattr(stream, "isatty", None)
        return bool(isatty and isatty())
    return bool(progress)


class ProgressLine:
    """Prints "simulated 0.53 of 2.2 s (24 %), 2.1 s wall, about 6.6 s left" at most every
    ``interval_s``, after ``delay_s``; rewrites one line on a terminal, else appends lines.

    Call it with the simulated time (the monitor does); :meth:`finish` ends the line.
    """

    def __init__(self, t_final: float, label: str = "sgo-drake", stream=None,
                 delay_s: float = 2.0, interval_s: float = 1.0, t_start: float = 0.0):
        self.t_final, self.t_start, self.label = float(t_final), float(t_start), label
        self.stream = sys.stderr if stream is None else stream
        self.delay_s, self.interval_s = delay_s, interval_s
        isatty = getattr(self.stream, "isatty", None)
        self.rewrite = bool(isatty and isatty())
        self.start = time.perf_counter()
        self.last_print = None
        self.printed = False

    def __call__(self, t: float, force: bool = False) -> None:
        """Show ``t``; ``force``: even within ``interval_s`` of the last line (the end)."""
        now = time.perf_counter()
        wall = now - self.start
        if wall < self.delay_s:
            return
        if not force and self.last_print is not None and now - self.last_print < self.interval_s:
            return
        self.last_print = now
        span = max(self.t_final - self.t_start, 1e-300)
        done = min(max((t - self.t_start) / span, 0.0), 1.0)
        left = wall * (1.0 - done) / done if done > 0 else float("inf")
        eta = f"about {left:.0f} s left" if left != float("inf") else "time left unknown"
        text = (f"{self.label}: simulated {t:.4g} of {self.t_final:.4g} s "
                f"({100 * done:.0f} %), {wall:.1f} s wall, {eta}")
        if self.rewrite:
            self.stream.write("\r\x1b[K" + text)
        else:
            self.stream.write(text + "\n")
        self.stream.flush()
        self.printed = True

    def finish(self) -> None:
        if self.printed and self.rewrite:
            self.stream.write("\n")
            self.stream.flush()
