"""Temporary names beside an output: created with the umask's modes, removed when stale.

Temporary names carry the writer's pid (``.<name>.tmp-<pid>-<hex>``,
``.<name>.old-<pid>-<hex>``), so the next reservation of the folder (or the next atomic
write of the file) removes those a killed run left (and reports those it cannot attribute).
:func:`make_temp` creates them with ``os.mkdir(name, 0o777)`` and
``os.open(name, O_CREAT | O_EXCL, 0o666)``, so the kernel applies the process umask.
"""

from __future__ import annotations

import os
import re
import secrets
import shutil
from pathlib import Path

from sgo_drake.output.lockfile import pid_alive, proc_start_ticks


def _temp_owner(name: str, entry: str):
    """The pid embedded in a temporary's name ``.NAME.tmp-<pid>-<hex>`` (or
    ``.NAME.old-<pid>[-<hex>]``), None if it has none, False if ``entry`` is not one."""
    for kind in ("tmp", "old"):
        prefix = f".{name}.{kind}-"
        if entry.startswith(prefix):
            match = re.fullmatch(r"(\d+)(?:-[0-9a-f]+)?", entry[len(prefix):])
            if match is None or (kind == "tmp" and "-" not in entry[len(prefix):]):
                return None
            return int(match.group(1))
    return False


def _started_after(pid: int, path: Path) -> bool:
    """Whether process ``pid`` started after ``path`` was last changed (so a reused pid,
    not the temporary's writer). Linux ``/proc`` only; False where unknown."""
    ticks = proc_start_ticks(pid)
    try:
        with open("/proc/stat", "rb") as fh:
            btime = next(int(line.split()[1]) for line in fh if line.startswith(b"btime "))
        started = btime + int(ticks) / os.sysconf("SC_CLK_TCK")
        changed = os.lstat(path).st_mtime
    except (OSError, ValueError, TypeError, StopIteration):
        return False
    return started > changed + 2.0  # btime has 1 s resolution


def clean_stale_temporaries(parent, name: str) -> tuple:
    """Remove the hidden ``.NAME.tmp-<pid>-*`` and ``.NAME.old-<pid>-*`` folders and files
    in ``parent`` that a killed write left (their pid no longer runs on this host, or
    now belongs to a process started after the temporary was last changed).

    Returns ``(removed, left)``: lists of names; ``left`` holds those that cannot be
    attributed (no pid in the name: an older sgo-drake's) or whose pid still runs, each
    with the reason. Called by :func:`reserve_output` while it holds the folder's lock
    (so no other sgo-drake run writes NAME there meanwhile).
    """
    removed, left = [], []
    try:
        entries = sorted(os.listdir(parent))
    except OSError:
        return removed, left
    for entry in entries:
        pid = _temp_owner(name, entry)
        if pid is False:
            continue
        if pid is None:
            left.append(f"{entry} (no pid in its name)")
            continue
        path = Path(parent) / entry
        if pid_alive(pid) and not _started_after(pid, path):
            left.append(f"{entry} (pid {pid} is running)")
            continue
        try:
            if path.is_dir() and not path.is_symlink():
                shutil.rmtree(path)
            else:
                path.unlink()
        except FileNotFoundError:
            continue
        except OSError as err:
            left.append(f"{entry} (could not remove it: {err.strerror or err})")
            continue
        removed.append(entry)
    return removed, left


def make_temp(parent: Path, prefix: str, directory: bool):
    """Create a new uniquely named folder (mode 0o777) or file (0o666) in ``parent``.

    The kernel applies the umask, as for ``mkdir`` and ``open``. Returns the folder's path,
    or ``(fd, path)`` of the file opened for writing.
    """
    flags = os.O_WRONLY | os.O_CREAT | os.O_EXCL | getattr(os, "O_BINARY", 0) | \
        getattr(os, "O_CLOEXEC", 0)
    for _ in range(1000):
        path = Path(parent) / f"{prefix}{secrets.token_hex(4)}"
        try:
            if directory:
                os.mkdir(path, 0o777)
                return path
            return os.open(path, flags, 0o666), path
        except FileExistsError:
            continue
    raise FileExistsError(f"could not create a temporary {'folder' if directory else 'file'} "
                          f"{prefix}* in {parent}")
