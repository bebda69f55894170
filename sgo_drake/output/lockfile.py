"""The lock file of an output folder (see :mod:`sgo_drake.output.reservation`).

:func:`acquire_lock` creates ``<parent>/.<name>.lock`` (``O_CREAT | O_EXCL``, holding pid,
host and start time, ``flock``-ed while held). A lock whose pid no longer runs (same host)
is stale and taken over; one whose owner may run gives :class:`OutputLockedError`.
"""

from __future__ import annotations

import contextlib
import datetime
import errno
import json
import math
import os
import secrets
import socket
import sys
import time
from pathlib import Path

from sgo_drake.output.errors import OutputLockedError

try:
    import fcntl
except ImportError:  # not POSIX: the pid check alone decides whether a lock is held
    fcntl = None

#: The host name written into lock files (a pid is only checked on its own host).
HOST = socket.gethostname()
#: An unreadable (empty) lock file younger than this is taken to be being created.
_UNREADABLE_LOCK_GRACE_S = 30.0


def pid_alive(pid: int) -> bool:
    """Whether process ``pid`` exists on this host (``os.kill(pid, 0)``)."""
    if pid <= 0:
        return False
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # exists, belongs to another user
        return True
    except (OverflowError, ValueError, OSError):
        return False
    return True


def proc_start_ticks(pid: int):
    """The start time of ``pid`` in clock ticks since boot (Linux ``/proc``), or None.

    Recorded in the lock file so that a pid reused by an unrelated process is recognised.
    """
    try:
        with open(f"/proc/{int(pid)}/stat", "rb") as fh:
            stat_line = fh.read().decode("ascii", "replace")
        return stat_line[stat_line.rindex(")") + 2:].split()[19]
    except (OSError, ValueError, IndexError):
        return None


def _owner_alive(pid: int, proc_start=None) -> bool:
    """``pid`` runs on this host and, where its start time was recorded, is the same
    process (not a later one that got the same pid)."""
    if not pid_alive(pid):
        return False
    if proc_start is not None:
        now = proc_start_ticks(pid)
        if now is not None and now != str(proc_start):
            return False
    return True


def _flock(fd: int, blocking: bool) -> bool:
    """An exclusive ``flock`` on ``fd``; False if another open file holds it. Without
    ``fcntl`` (or where the file system refuses it) the pid check alone decides."""
    if fcntl is None:
        return True
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | (0 if blocking else fcntl.LOCK_NB))
    except BlockingIOError:
        return False
    except OSError as err:
        if err.errno in (errno.EAGAIN, errno.EACCES):
            return False
        return True  # flock unsupported here (some network file systems)
    return True


def same_file(fd: int, path: Path) -> bool:
    try:
        a, b = os.fstat(fd), os.stat(path)
    except OSError:
        return False
    return (a.st_dev, a.st_ino) == (b.st_dev, b.st_ino)


def read_lock(fd: int):
    """The lock file's record (a dict) or None if it is empty or unreadable."""
    try:
        raw = os.pread(fd, 65536, 0)
        info = json.loads(raw.decode("utf-8"))
    except (OSError, ValueError, UnicodeDecodeError):
        return None
    if not isinstance(info, dict) or not isinstance(info.get("pid"), int):
        return None
    return info


def _write_lock(fd: int, data: bytes) -> None:
    os.ftruncate(fd, 0)
    os.pwrite(fd, data, 0)
    os.fsync(fd)


def locked_error(out, info, lock: Path, same_process: bool = False) -> OutputLockedError:
    if info is None:
        return OutputLockedError(
            f"output folder {out} is being written by another sgo-drake run (lock file "
            f"{lock} is being created); wait for it or choose another --out")
    pid, host, started = info.get("pid"), info.get("host"), info.get("started", "?")
    if same_process:
        return OutputLockedError(
            f"output folder {out} is being written by another run in this process (pid "
            f"{pid}, started {started}); wait for it or choose another --out",
            pid, host, started)
    who = f"pid {pid}" + ("" if host in (None, HOST) else f" on host {host}")
    return OutputLockedError(
        f"output folder {out} is being written by another sgo-drake run ({who}, started "
        f"{started}); wait for it or choose another --out", pid, host, started)


def _stale_reason(info, fd: int):
    """Why the lock whose ``flock`` we obtained is stale, or None if its owner may run."""
    if info is None:
        try:
            age = time.time() - os.fstat(fd).st_mtime
        except OSError:
            age = math.inf
        if age > _UNREADABLE_LOCK_GRACE_S:
            return f"an unreadable lock file, {age:.0f} s old"
        return None
    if info.get("host") != HOST:
        return None  # another host's pid cannot be checked from here
    pid = info["pid"]
    if not pid_alive(pid):
        return f"pid {pid}, started {info.get('started', '?')}, is no longer running"
    if not _owner_alive(pid, info.get("proc_start")):
        return f"pid {pid} now belongs to another process"
    return None


def acquire_lock(lock: Path, out):
    """Create ``lock`` (``O_CREAT | O_EXCL``) with this process's record, or take over a
    stale one. Returns ``(fd, record, notes)``; the fd stays open (and ``flock``-ed) until
    the reservation is released. Raises :class:`OutputLockedError`."""
    token = secrets.token_hex(8)
    record = {"pid": os.getpid(), "host": HOST,
              "started": datetime.datetime.now().astimezone().isoformat(timespec="seconds"),
              "proc_start": proc_start_ticks(os.getpid()), "token": token,
              "out": os.fspath(out), "argv": list(sys.argv)}
    data = (json.dumps(record) + "\n").encode("utf-8")
    extra = getattr(os, "O_CLOEXEC", 0) | getattr(os, "O_BINARY", 0)
    notes = []
    for _ in range(100):
        try:
            fd = os.open(lock, os.O_RDWR | extra | os.O_CREAT | os.O_EXCL, 0o666)
        except FileExistsError:
            pass
        else:
            try:
                _flock(fd, blocking=True)  # a reader may hold it for a moment
                if not same_file(fd, lock) or os.fstat(fd).st_size:
                    raise locked_error(out, None, lock)  # taken over meanwhile
                _write_lock(fd, data)
            except BaseException:
                if same_file(fd, lock) and not os.fstat(fd).st_size:
                    with contextlib.suppress(OSError):
                        os.unlink(lock)
                os.close(fd)
                raise
            return fd, record, notes
        try:
            fd = os.open(lock, os.O_RDWR | extra)
            writable = True
        except FileNotFoundError:
            continue  # released meanwhile: try to create it again
        except PermissionError:  # another user's lock: read it, replace it if stale
            try:
                fd = os.open(lock, os.O_RDONLY | extra)
            except FileNotFoundError:
                continue
            writable = False
        try:
            if not _flock(fd, blocking=False):
                info = read_lock(fd)
                raise locked_error(out, info, lock, same_process=info is not None and
                                    info.get("pid") == os.getpid())
            if not same_file(fd, lock):
                os.close(fd)
                continue  # released (and maybe re-created) meanwhile
            info = read_lock(fd)
            reason = _stale_reason(info, fd)
            if reason is None:
                raise locked_error(out, info, lock)
            note = f"took over the stale lock {lock.name} ({reason})"
            if writable:
                _write_lock(fd, data)
                return fd, record, notes + [note]
            try:  # holding its flock, so no other run takes it over meanwhile
                os.unlink(lock)
            except OSError as err:
                raise OutputLockedError(
                    f"output folder {out} has a stale lock {lock} ({reason}) that cannot "
                    f"be removed ({err.strerror or err}): remove it or choose another "
                    "--out") from None
            notes.append(note)
            os.close(fd)
        except BaseException:
            with contextlib.suppress(OSError):
                os.close(fd)
            raise
    raise locked_error(out, None, lock)
