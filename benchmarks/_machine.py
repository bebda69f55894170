"""Machine description and Markdown tables shared by the benchmark scripts."""

from __future__ import annotations

import datetime
import importlib.metadata
import os
import platform


def cpu_model() -> str:
    try:
        with open("/proc/cpuinfo") as fh:
            for line in fh:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return "unknown"


def nproc() -> int:
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:
        return os.cpu_count() or 0


def load_average() -> str:
    try:
        return " / ".join(f"{v:.2f}" for v in os.getloadavg())
    except OSError:
        return "n/a"


def machine_lines() -> list:
    def version(name):
        try:
            return importlib.metadata.version(name)
        except importlib.metadata.PackageNotFoundError:
            return "n/a"

    return [
        f"- date: {datetime.datetime.now().astimezone().isoformat(timespec='seconds')}",
        f"- platform.processor(): {platform.processor()!r} (machine {platform.machine()}, "
        f"{platform.platform()})",
        f"- nproc: {nproc()}",
        f"- CPU model (/proc/cpuinfo): {cpu_model()}",
        f"- load average (1/5/15 min) at start: {load_average()}",
        f"- python {platform.python_version()}, drake {version('drake')}, "
        f"numpy {version('numpy')}, scipy {version('scipy')}",
    ]


def table(header, rows) -> str:
    lines = ["| " + " | ".join(header) + " |",
             "|" + "|".join("---" for _ in header) + "|"]
    for row in rows:
        lines.append("| " + " | ".join(str(c) for c in row) + " |")
    return "\n".join(lines)
