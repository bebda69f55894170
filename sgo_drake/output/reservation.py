"""One writer per output folder, and the folder written atomically.

:func:`reserve_output` (and :func:`check_output_dir`, which holds its reservation for the
process until :func:`atomic_output_dir` of the same folder ends) takes the folder's lock
file (:mod:`sgo_drake.output.lockfile`) before the run starts: a second run on the same
folder gets :class:`OutputLockedError` before it simulates. The reservation removes the
stale temporaries of killed runs (:mod:`sgo_drake.output.temporaries`) and refuses the
targets of :mod:`sgo_drake.output.targets`. :meth:`OutputReservation.atomic_dir` writes
everything under a hidden temporary name beside the folder and renames it into place.
"""

from __future__ import annotations

import atexit
import contextlib
import logging
import os
import secrets
import shutil
import threading
from pathlib import Path

from sgo_drake.output.errors import OutputExistsError, OutputLockedError
from sgo_drake.output.lockfile import HOST, acquire_lock, locked_error, read_lock, same_file
from sgo_drake.output.targets import make_parents, remove_created, resolve_target
from sgo_drake.output.temporaries import clean_stale_temporaries, make_temp

log = logging.getLogger("sgo_drake.output")  # the package's logger, as before the split


# ----------------------------------------------------------------------------------------
# Reserving an output folder: a lock file beside it, stale temporaries, dangerous targets

_REGISTRY_LOCK = threading.RLock()
#: Reservations this process holds, by resolved output folder.
_HELD: dict = {}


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
            tmp = make_temp(out.parent, f".{out.name}.tmp-{os.getpid()}-", directory=True)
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
            info = read_lock(fd)
            ours = info is None or info.get("token") == self._token
            if ours and same_file(fd, self.lock):
                with contextlib.suppress(OSError):
                    os.unlink(self.lock)
        finally:
            os.close(fd)
        if not self.written:
            remove_created(self._created)

    def __repr__(self):
        state = "released" if self.released else ("pending" if self.pending else "held")
        return f"<OutputReservation {self.out} ({state})>"


def _reserve(target: Path, requested, force: bool, pending: bool) -> OutputReservation:
    """Take the lock of ``target`` (resolved); the caller holds ``_REGISTRY_LOCK``."""
    created = make_parents(target.parent)
    lock = target.parent / f".{target.name}.lock"
    try:
        fd, record, notes = acquire_lock(lock, requested)
    except PermissionError:
        remove_created(created)
        raise PermissionError(f"cannot write in {target.parent} (permission denied): "
                              "choose another --out") from None
    except BaseException:
        remove_created(created)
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
    return locked_error(out, {"pid": reservation.pid, "host": HOST,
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
    target = resolve_target(out_dir, force)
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
    target = resolve_target(out, force)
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
