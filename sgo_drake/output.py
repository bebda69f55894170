"""Output files and folders: atomic, umask-following, and one JSON convention.

Atomicity. A run's folder (:func:`atomic_output_dir`) or a single file
(:func:`atomic_write_bytes`, :func:`atomic_write_text`) appears completely or not at all:
everything is written under a hidden temporary name beside the target and renamed into
place. A non-empty folder or an existing file is refused unless ``force``.

One writer per folder. :func:`reserve_output` (and :func:`check_output_dir`, which holds
its reservation for the process until :func:`atomic_output_dir` of the same folder ends)
creates the lock file ``<parent>/.<name>.lock`` (``O_CREAT | O_EXCL``, holding pid, host and
start time, ``flock``-ed while held) before the run starts: a second run on the same
folder gets :class:`OutputLockedError` before it simulates. A lock whose pid no longer runs
(same host) is stale and taken over. Temporary names carry the writer's pid
(``.<name>.tmp-<pid>-<hex>``, ``.<name>.old-<pid>-<hex>``), so the next reservation of the
folder removes those a killed run left (and reports those it cannot attribute).

Dangerous targets. A folder that is, or contains, the filesystem root, the current
working folder or the home folder, or is a mount point (also through a symbolic link)
is never replaced, ``force`` or not (ValueError). :func:`signals_as_exceptions` turns
SIGTERM/SIGHUP into :class:`Interrupted` (exit status 128 + signum) so the cleanup runs.

Permissions. Created folders get ``0o777 & ~umask`` (0755 under the usual umask 022) and
files ``0o666 & ~umask`` (0644), like ``mkdir`` and ``open(..., "w")``; ``tempfile``'s
``mkdtemp``/``mkstemp`` (always 0700/0600) are not used. The umask is never read or
changed: the temporary names are created with ``os.mkdir(name, 0o777)`` and
``os.open(name, O_CREAT | O_EXCL, 0o666)`` and the kernel applies the process umask (or a
default ACL of the parent folder, as for any other file). This is thread-safe, unlike the
``os.umask(0); os.umask(old)`` dance, which changes the mask for every thread meanwhile.
A replaced file gets the new file's mode, not the old one's.

JSON. Every JSON file of the package (``metrics.json``, ``comparison.json``,
``summary.json``, ``margins.json``) follows one rule, applied by :func:`json_value` and
:func:`dumps_json`: finite numbers are JSON numbers; ``+inf`` and ``-inf`` are the strings
``"inf"`` and ``"-inf"`` (e.g. a gain margin without a phase crossover); ``null`` is an
undefined or missing value (nan, None: e.g. a crossover frequency that does not exist);
numpy scalars and arrays become numbers and lists. :func:`from_json_value` reads a number
back (``"inf"`` -> inf, ``null`` -> nan).
"""

from __future__ import annotations

import atexit
import contextlib
import datetime
import errno
import json
import logging
import math
import os
import re
import secrets
import shutil
import signal
import socket
import sys
import threading
import time
from pathlib import Path

try:
    import fcntl
except ImportError:  # not POSIX: the pid check alone decides whether a lock is held
    fcntl = None

log = logging.getLogger(__name__)

#: The ``encoding`` note that JSON files carry (see the module docstring).
JSON_ENCODING = "numbers; inf/-inf as the strings \"inf\"/\"-inf\"; null = undefined or missing"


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


# ----------------------------------------------------------------------------------------
# Reserving an output folder: a lock file beside it, stale temporaries, dangerous targets

#: The host name written into lock files (a pid is only checked on its own host).
_HOST = socket.gethostname()
#: An unreadable (empty) lock file younger than this is taken to be being created.
_UNREADABLE_LOCK_GRACE_S = 30.0

_REGISTRY_LOCK = threading.RLock()
#: Reservations this process holds, by resolved output folder.
_HELD: dict = {}


def _pid_alive(pid: int) -> bool:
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


def _proc_start(pid: int):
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
    if not _pid_alive(pid):
        return False
    if proc_start is not None:
        now = _proc_start(pid)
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


def _same_file(fd: int, path: Path) -> bool:
    try:
        a, b = os.fstat(fd), os.stat(path)
    except OSError:
        return False
    return (a.st_dev, a.st_ino) == (b.st_dev, b.st_ino)


def _read_lock(fd: int):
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


def _locked_error(out, info, lock: Path, same_process: bool = False) -> OutputLockedError:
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
    who = f"pid {pid}" + ("" if host in (None, _HOST) else f" on host {host}")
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
    if info.get("host") != _HOST:
        return None  # another host's pid cannot be checked from here
    pid = info["pid"]
    if not _pid_alive(pid):
        return f"pid {pid}, started {info.get('started', '?')}, is no longer running"
    if not _owner_alive(pid, info.get("proc_start")):
        return f"pid {pid} now belongs to another process"
    return None


def _acquire_lock(lock: Path, out):
    """Create ``lock`` (``O_CREAT | O_EXCL``) with this process's record, or take over a
    stale one. Returns ``(fd, record, notes)``; the fd stays open (and ``flock``-ed) until
    the reservation is released. Raises :class:`OutputLockedError`."""
    token = secrets.token_hex(8)
    record = {"pid": os.getpid(), "host": _HOST,
              "started": datetime.datetime.now().astimezone().isoformat(timespec="seconds"),
              "proc_start": _proc_start(os.getpid()), "token": token,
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
                if not _same_file(fd, lock) or os.fstat(fd).st_size:
                    raise _locked_error(out, None, lock)  # taken over meanwhile
                _write_lock(fd, data)
            except BaseException:
                if _same_file(fd, lock) and not os.fstat(fd).st_size:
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
                info = _read_lock(fd)
                raise _locked_error(out, info, lock, same_process=info is not None and
                                    info.get("pid") == os.getpid())
            if not _same_file(fd, lock):
                os.close(fd)
                continue  # released (and maybe re-created) meanwhile
            info = _read_lock(fd)
            reason = _stale_reason(info, fd)
            if reason is None:
                raise _locked_error(out, info, lock)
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
    raise _locked_error(out, None, lock)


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
    ticks = _proc_start(pid)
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
        if _pid_alive(pid) and not _started_after(pid, path):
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


def _dangerous_reason(target: Path):
    """Why replacing the folder ``target`` (resolved) would destroy something it must not,
    or None."""
    if target == Path(target.anchor):
        return "it is the filesystem root"
    places = []
    with contextlib.suppress(OSError):
        places.append(("the current working folder", Path.cwd().resolve()))
    with contextlib.suppress(KeyError, RuntimeError, OSError):
        places.append(("your home folder", Path.home().resolve()))
    for what, place in places:
        if target == place:
            return f"it is {what}"
        if target in place.parents:
            return f"it contains {what} {place}"
    if target.is_dir() and os.path.ismount(target):
        return "it is a mount point"
    inner = next((m for m in _mount_points() if target in m.parents), None)
    if inner is not None:  # removing the old folder would descend into that file system
        return f"it contains the mount point {inner}"
    return None


def _mount_points() -> list:
    """The mount points of this process (Linux ``/proc/self/mountinfo``; [] elsewhere)."""
    try:
        with open("/proc/self/mountinfo", encoding="utf-8", errors="replace") as fh:
            lines = fh.read().splitlines()
    except OSError:
        return []
    points = []
    for line in lines:
        fields = line.split()
        if len(fields) > 4:
            points.append(Path(re.sub(r"\\([0-7]{3})", lambda m: chr(int(m.group(1), 8)),
                                      fields[4])))
    return points


def _resolve_target(out_dir, force: bool) -> Path:
    """Check ``out_dir`` as an output folder (see :func:`check_output_dir`); return it
    resolved (symbolic links followed)."""
    out = Path(out_dir)
    try:
        target = out.resolve()
    except RuntimeError as err:  # a symbolic link loop
        raise ValueError(f"--out {out} cannot be resolved: {err}") from None
    via = "" if target == Path(os.path.abspath(out)) else f" (it resolves to {target})"
    reason = _dangerous_reason(target)
    if reason is not None:
        raise ValueError(f"--out {out} is refused{via}: {reason}; replacing it would "
                         "delete it, so --force does not allow it: choose another --out")
    if target.exists() and not target.is_dir():
        raise OutputExistsError(f"output path {out} exists and is not a folder{via}")
    if target.is_dir() and not force and any(target.iterdir()):
        raise OutputExistsError(
            f"output folder {out} exists and is not empty: choose another --out or pass "
            "--force to replace it")
    return target


def _make_parents(parent: Path) -> list:
    """Create ``parent`` and its missing ancestors (umask modes); return those created,
    deepest last. Errors say which path is in the way."""
    missing = []
    p = parent
    while not p.exists():
        if p.is_symlink():
            raise NotADirectoryError(f"cannot create the output folder's parent {parent}: "
                                     f"{p} is a broken symbolic link")
        missing.append(p)
        p = p.parent
    if not p.is_dir():
        raise NotADirectoryError(f"cannot create the output folder's parent {parent}: "
                                 f"{p} is not a folder")
    created = []
    for d in reversed(missing):
        try:
            os.mkdir(d, 0o777)
        except FileExistsError:
            continue
        except PermissionError:
            _remove_created(created)
            raise PermissionError(f"cannot create {d}: permission denied; choose another "
                                  "--out") from None
        created.append(d)
    return created


def _remove_created(created: list) -> None:
    for d in reversed(created):
        with contextlib.suppress(OSError):
            os.rmdir(d)  # only if still empty


class OutputReservation:
    """This process's claim on one output folder, from before the run until its files are
    in place: the lock file ``<parent>/.<name>.lock`` (pid, host, start time), created
    with ``O_CREAT | O_EXCL`` and ``flock``-ed while held.

    Made by :func:`reserve_output` (a context manager) or :func:`check_output_dir` (held
    for the process). ``out`` is the resolved folder, ``notes`` what the reservation did
    on the way (a stale lock taken over, stale temporaries removed or left);
    :meth:`note_line` is them as one line for a command line to print.
    """

    def __init__(self, out: Path, requested, force: bool, lock: Path, fd: int, record: dict,
                 notes: list, created: list, pending: bool):
        self.out, self.requested, self.force = out, Path(requested), force
        self.lock, self._fd, self._token = lock, fd, record["token"]
        self.pid, self.started = record["pid"], record["started"]
        self.notes, self._created = list(notes), list(created)
        self.pending = pending  # taken by check_output_dir, not yet used by a writer
        self.written = False
        self._active_dir = False

    @property
    def released(self) -> bool:
        return self._fd is None

    def note_line(self) -> str:
        """The notes as one line ("" if there are none)."""
        return "; ".join(self.notes)

    @contextlib.contextmanager
    def atomic_dir(self):
        """Yield a new hidden folder ``.<name>.tmp-<pid>-<hex>`` beside the output folder;
        when the body returns, it replaces the folder (the old one is removed). If the body
        raises, the temporary folder is removed and the output folder is left as it was.
        The lock stays held until the reservation is released."""
        if self.released or os.getpid() != self.pid:
            raise RuntimeError(f"the reservation of {self.out} is no longer held")
        if self._active_dir:
            raise RuntimeError(f"a temporary folder for {self.out} is already open")
        out = self.out
        self._active_dir = True
        try:
            tmp = _make_temp(out.parent, f".{out.name}.tmp-{os.getpid()}-", directory=True)
            try:
                yield tmp
                if out.is_dir() and not self.force and any(out.iterdir()):
                    raise OutputExistsError(  # someone else filled it meanwhile
                        f"output folder {self.requested} was filled while this run was "
                        "writing: choose another --out or pass --force to replace it")
                old = None
                if out.exists() or out.is_symlink():
                    old = out.parent / f".{out.name}.old-{os.getpid()}-{secrets.token_hex(4)}"
                    os.replace(out, old)
                try:
                    os.replace(tmp, out)
                except BaseException:
                    if old is not None:
                        os.replace(old, out)
                    raise
                self.written = True
                if old is not None:
                    shutil.rmtree(old, ignore_errors=True)
            except BaseException:
                shutil.rmtree(tmp, ignore_errors=True)
                raise
        finally:
            self._active_dir = False

    def release(self) -> None:
        """Remove the lock file (once; only in the process that took it). Parent folders
        the reservation created are removed again if nothing was written."""
        with _REGISTRY_LOCK:
            if self._fd is None or os.getpid() != self.pid:
                return
            fd, self._fd = self._fd, None
            if _HELD.get(self.out) is self:
                del _HELD[self.out]
        try:
            info = _read_lock(fd)
            ours = info is None or info.get("token") == self._token
            if ours and _same_file(fd, self.lock):
                with contextlib.suppress(OSError):
                    os.unlink(self.lock)
        finally:
            os.close(fd)
        if not self.written:
            _remove_created(self._created)

    def __repr__(self):
        state = "released" if self.released else ("pending" if self.pending else "held")
        return f"<OutputReservation {self.out} ({state})>"


def _reserve(target: Path, requested, force: bool, pending: bool) -> OutputReservation:
    """Take the lock of ``target`` (resolved); the caller holds ``_REGISTRY_LOCK``."""
    created = _make_parents(target.parent)
    lock = target.parent / f".{target.name}.lock"
    try:
        fd, record, notes = _acquire_lock(lock, requested)
    except PermissionError:
        _remove_created(created)
        raise PermissionError(f"cannot write in {target.parent} (permission denied): "
                              "choose another --out") from None
    except BaseException:
        _remove_created(created)
        raise
    reservation = OutputReservation(target, requested, force, lock, fd, record, notes,
                                    created, pending)
    _HELD[target] = reservation
    try:
        removed, left = clean_stale_temporaries(target.parent, target.name)
    except BaseException:
        reservation.release()
        raise
    if removed:
        reservation.notes.append(f"removed {len(removed)} stale temporar"
                                 f"{'y' if len(removed) == 1 else 'ies'} of killed runs "
                                 f"in {target.parent}: {', '.join(removed)}")
    if left:
        reservation.notes.append(f"left {len(left)} temporar"
                                 f"{'y' if len(left) == 1 else 'ies'} in {target.parent} "
                                 f"that may not be stale: {', '.join(left)}")
    for note in reservation.notes:
        log.info("%s: %s", target, note)
    return reservation


def _same_process_error(out, reservation) -> OutputLockedError:
    return _locked_error(out, {"pid": reservation.pid, "host": _HOST,
                               "started": reservation.started}, reservation.lock,
                         same_process=True)


@contextlib.contextmanager
def reserve_output(out_dir, force: bool = False):
    """Reserve the output folder ``out_dir`` for one run; yield an
    :class:`OutputReservation`. Take it BEFORE simulating and keep it until the files are
    in place::

        with reserve_output(out, force) as reservation:   # refuses here, before any work
            result = simulate(...)
            with reservation.atomic_dir() as tmp:          # replaces out on success
                write(tmp)
        # lock released; reservation.note_line() says what was cleaned

    Refuses (before anything is created): a dangerous target (ValueError: the filesystem
    root, the current working folder, the home folder, a folder holding either, a mount
    point, also through a symbolic link), a path that exists and is not a folder, a
    non-empty folder without ``force`` (:class:`OutputExistsError`), a folder another run
    is writing (:class:`OutputLockedError`, also for a second reservation in this
    process). A lock whose owner is dead (same host) is taken over, and stale temporaries
    of killed runs are removed (both reported in ``notes``). A reservation taken by
    :func:`check_output_dir` in this process is reused (and released at the end).
    """
    target = _resolve_target(out_dir, force)
    with _REGISTRY_LOCK:
        reservation = _HELD.get(target)
        if reservation is not None and reservation.pending and not reservation.released:
            reservation.pending = False
            reservation.force = force
        elif reservation is not None and not reservation.released:
            raise _same_process_error(out_dir, reservation)
        else:
            reservation = _reserve(target, out_dir, force, pending=False)
    try:
        yield reservation
    finally:
        reservation.release()


def check_output_dir(out_dir, force: bool = False) -> Path:
    """Refuse an unusable ``out_dir`` (see :func:`reserve_output`) and reserve it for this
    process; call before any simulation. Returns ``Path(out_dir)``.

    The reservation (the lock file) is held until a later :func:`atomic_output_dir` or
    :func:`reserve_output` of the same folder in this process ends, or
    :func:`release_reservations` is called, or the process exits. So a command that calls
    ``check_output_dir`` before simulating and ``atomic_output_dir`` after refuses a second
    concurrent run on the same folder before that one simulates. Calling it again for a
    folder this process has reserved so is a no-op; for a folder reserved by a running
    :func:`reserve_output` block it raises :class:`OutputLockedError`.
    """
    out = Path(out_dir)
    target = _resolve_target(out, force)
    with _REGISTRY_LOCK:
        reservation = _HELD.get(target)
        if reservation is not None and not reservation.released:
            if not reservation.pending:
                raise _same_process_error(out, reservation)
            reservation.force = force
            return out
        _reserve(target, out, force, pending=True)
    return out


def output_reservation(out_dir):
    """The reservation this process holds for ``out_dir`` (e.g. taken by
    :func:`check_output_dir`, for its ``note_line()``), or None."""
    try:
        target = Path(out_dir).resolve()
    except RuntimeError:
        return None
    with _REGISTRY_LOCK:
        reservation = _HELD.get(target)
    return None if reservation is None or reservation.released else reservation


def release_reservations() -> list:
    """Release the reservations :func:`check_output_dir` took in this process and no
    writer has used yet (e.g. after the run failed); return their folders. A command line
    calls this when a command ends; it also runs at process exit."""
    with _REGISTRY_LOCK:
        pending = [r for r in _HELD.values() if r.pending and r.pid == os.getpid()]
    for r in pending:
        r.release()
    return [r.out for r in pending]


def _release_all_at_exit() -> None:
    with _REGISTRY_LOCK:
        held = [r for r in _HELD.values() if r.pid == os.getpid()]
    for r in held:
        with contextlib.suppress(Exception):
            r.release()


def _forget_in_child() -> None:
    # A forked child must neither use nor release its parent's locks, nor keep their
    # flock alive after the parent is gone: close its copies of the lock files.
    global _REGISTRY_LOCK
    _REGISTRY_LOCK = threading.RLock()
    for reservation in _HELD.values():
        if reservation._fd is not None:
            with contextlib.suppress(OSError):
                os.close(reservation._fd)
            reservation._fd = None
    _HELD.clear()


atexit.register(_release_all_at_exit)
if hasattr(os, "register_at_fork"):
    os.register_at_fork(after_in_child=_forget_in_child)


@contextlib.contextmanager
def atomic_output_dir(out_dir, force: bool = False):
    """Yield a temporary folder beside ``out_dir``; on success it replaces ``out_dir``.

    If the body raises (or the process dies), ``out_dir`` is left as it was and the
    temporary folder is removed (or, after a kill, left hidden as
    ``.<name>.tmp-<pid>-*``, which the next run on ``out_dir`` removes). Holds the
    folder's reservation (:func:`reserve_output`) meanwhile: the one
    :func:`check_output_dir` took in this process, else a new one.
    """
    with reserve_output(out_dir, force) as reservation, reservation.atomic_dir() as tmp:
        yield tmp


def _make_temp(parent: Path, prefix: str, directory: bool):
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


def check_output_file(path, force: bool = False) -> Path:
    """Refuse an existing ``path`` unless ``force`` (never a folder); call before any work."""
    out = Path(path)
    if out.is_dir():
        raise OutputExistsError(f"output path {out} is a folder: give a file name to --out")
    if (out.exists() or out.is_symlink()) and not force:
        raise OutputExistsError(f"output file {out} exists: choose another --out or pass "
                                "--force to replace it")
    return out


def atomic_write_bytes(path, data: bytes, force: bool = False) -> Path:
    """Write ``data`` to ``path`` atomically (a hidden temporary file renamed into place).

    The file gets mode ``0o666 & ~umask``. An existing ``path`` is refused
    (:class:`OutputExistsError`) unless ``force``; without ``force`` the final rename
    does not replace a file that appeared meanwhile (a hard link, where the file system has
    them). On any error the temporary file is removed and ``path`` is left as it was.
    """
    out = check_output_file(path, force)
    out.parent.mkdir(parents=True, exist_ok=True)
    removed, _ = clean_stale_temporaries(out.parent, out.name)  # of killed writers
    if removed:
        log.info("%s: removed stale temporaries of killed writes: %s", out, ", ".join(removed))
    fd, tmp = _make_temp(out.parent, f".{out.name}.tmp-{os.getpid()}-", directory=False)
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
        if force:
            os.replace(tmp, out)
        else:
            try:
                os.link(tmp, out)  # fails if out exists: no race with another writer
            except FileExistsError:
                raise OutputExistsError(f"output file {out} exists: choose another --out "
                                        "or pass --force to replace it") from None
            except OSError:  # no hard links here (some network or FAT file systems)
                check_output_file(out)
                os.replace(tmp, out)
            else:
                tmp.unlink()
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    return out


def atomic_write_text(path, text: str, force: bool = False, encoding: str = "utf-8") -> Path:
    """:func:`atomic_write_bytes` of ``text`` encoded with ``encoding``."""
    return atomic_write_bytes(path, text.encode(encoding), force)


# ----------------------------------------------------------------------------------------
# JSON


def json_value(v):
    """``v`` in the package's JSON convention (see the module docstring), recursively.

    Finite floats stay numbers, ``inf``/``-inf`` become ``"inf"``/``"-inf"``, nan becomes
    None (``null``); numpy scalars and arrays become Python numbers and lists; dicts, lists
    and tuples are converted element by element; paths become strings.
    """
    if v is None or isinstance(v, (bool, str)):
        return v
    if isinstance(v, float):
        if math.isnan(v):
            return None
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        return float(v)
    if isinstance(v, int):
        return int(v)
    if isinstance(v, dict):
        return {k: json_value(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [json_value(x) for x in v]
    if hasattr(v, "dtype") and hasattr(v, "tolist"):  # numpy scalar or array
        return json_value(v.tolist())
    if isinstance(v, os.PathLike):
        return os.fspath(v)
    return v  # anything else: json.dumps decides (and raises for unknown types)


def dumps_json(obj, indent: int | None = 2, **kwargs) -> str:
    """``json.dumps`` of :func:`json_value` of ``obj`` (strict: a stray nan would raise)."""
    return json.dumps(json_value(obj), indent=indent, allow_nan=False, **kwargs)


def from_json_value(v):
    """A number read back from the convention: ``"inf"``/``"-inf"`` -> +-inf, None -> nan."""
    if v is None:
        return math.nan
    if v == "inf":
        return math.inf
    if v == "-inf":
        return -math.inf
    return v
