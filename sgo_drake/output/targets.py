"""Output folders that are refused, and the parents an output folder needs.

A folder that is, or contains, the filesystem root, the current working folder or the home
folder, or is a mount point (also through a symbolic link) is never replaced, ``force`` or
not (ValueError); nor is a path that is not a folder, or a non-empty folder without
``force``. Missing parent folders are created (umask modes) and removed again if the run
writes nothing.
"""

from __future__ import annotations

import contextlib
import os
import re
from pathlib import Path

from sgo_drake.output.errors import OutputExistsError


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


def resolve_target(out_dir, force: bool) -> Path:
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


def make_parents(parent: Path) -> list:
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
            remove_created(created)
            raise PermissionError(f"cannot create {d}: permission denied; choose another "
                                  "--out") from None
        created.append(d)
    return created


def remove_created(created: list) -> None:
    for d in reversed(created):
        with contextlib.suppress(OSError):
            os.rmdir(d)  # only if still empty
