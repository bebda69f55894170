"""Single output files, written atomically: a hidden temporary file beside the target,
renamed into place (mode ``0o666 & ~umask``); an existing file is refused unless ``force``."""

from __future__ import annotations

import logging
import os
from pathlib import Path

from sgo_drake.output.errors import OutputExistsError
from sgo_drake.output.temporaries import clean_stale_temporaries, make_temp

log = logging.getLogger("sgo_drake.output")  # the package's logger, as before the split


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
    fd, tmp = make_temp(out.parent, f".{out.name}.tmp-{os.getpid()}-", directory=False)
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
