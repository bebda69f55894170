"""Atomic output folders: a run's files appear completely or not at all."""

from __future__ import annotations

import contextlib
import os
import shutil
import tempfile
from pathlib import Path


class OutputExistsError(FileExistsError):
    """The output folder exists and is not empty (and overwriting was not asked for)."""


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
    tmp = Path(tempfile.mkdtemp(prefix=f".{out.name}.tmp-", dir=out.parent))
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
