"""Output files and folders: atomic, umask-following, and one JSON convention.

Atomicity. A run's folder (:func:`atomic_output_dir`) or a single file
(:func:`atomic_write_bytes`, :func:`atomic_write_text`) appears completely or not at all:
everything is written under a hidden temporary name beside the target and renamed into
place. A non-empty folder or an existing file is refused unless ``force``.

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

import contextlib
import json
import math
import os
import secrets
import shutil
from pathlib import Path

#: The ``encoding`` note that JSON files carry (see the module docstring).
JSON_ENCODING = "numbers; inf/-inf as the strings \"inf\"/\"-inf\"; null = undefined or missing"


class OutputExistsError(FileExistsError):
    """The output folder exists and is not empty, or the output file exists (and
    overwriting was not asked for)."""


def check_output_dir(out_dir, force: bool = False) -> Path:
    """Refuse a non-empty ``out_dir`` unless ``force``; call before any simulation."""
    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        raise OutputExistsError(f"output path {out} exists and is not a folder")
    if out.is_dir() and any(out.iterdir()) and not force:
        raise OutputExistsError(
            f"output folder {out} exists and is not empty: choose another --out or pass "
            "--force to replace it")
    return out


@contextlib.contextmanager
def atomic_output_dir(out_dir, force: bool = False):
    """Yield a temporary folder beside ``out_dir``; on success it replaces ``out_dir``.

    If the body raises (or the process dies), ``out_dir`` is left as it was and the
    temporary folder is removed (or, after a kill, left hidden as ``.<name>.tmp-*``).
    """
    out = check_output_dir(out_dir, force).resolve()
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = _make_temp(out.parent, f".{out.name}.tmp-", directory=True)
    try:
        yield tmp
        old = None
        if out.exists():
            old = out.parent / f".{out.name}.old-{os.getpid()}"
            os.replace(out, old)
        os.replace(tmp, out)
        if old is not None:
            shutil.rmtree(old, ignore_errors=True)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise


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
    fd, tmp = _make_temp(out.parent, f".{out.name}.tmp-", directory=False)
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
