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

JSON. Every JSON file of the package follows one rule (``json_values.py`` states it):
inf as ``"inf"``, nan as ``null``.
"""

from __future__ import annotations

from sgo_drake.output.errors import OutputExistsError, OutputLockedError
from sgo_drake.output.files import atomic_write_bytes, atomic_write_text, check_output_file
from sgo_drake.output.json_values import JSON_ENCODING, dumps_json, from_json_value, json_value
from sgo_drake.output.lockfile import HOST
from sgo_drake.output.reservation import (OutputReservation, atomic_output_dir,
                                          check_output_dir, output_reservation,
                                          release_reservations, reserve_output)
from sgo_drake.output.signals import Interrupted, signals_as_exceptions
from sgo_drake.output.temporaries import clean_stale_temporaries

#: The host name written into lock files (:data:`sgo_drake.output.lockfile.HOST`), under the
#: name it had before the module became a package (tests/test_output_safety.py reads it).
_HOST = HOST

__all__ = ["JSON_ENCODING", "Interrupted", "OutputExistsError", "OutputLockedError",
           "OutputReservation", "atomic_output_dir", "atomic_write_bytes", "atomic_write_text",
           "check_output_dir", "check_output_file", "clean_stale_temporaries", "dumps_json",
           "from_json_value", "json_value", "output_reservation", "release_reservations",
           "reserve_output", "signals_as_exceptions"]
