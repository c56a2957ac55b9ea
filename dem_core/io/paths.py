"""Folders a command writes to: checked before anything is written."""

from __future__ import annotations

import os
from pathlib import Path

from dem_core.errors import InputError


def check_output_folder(out_dir, what: str = "--out", create: bool = False) -> Path:
    """:class:`InputError` unless ``out_dir`` is (or can be made) a folder to write in;
    with ``create``, make it."""
    if str(out_dir).strip() == "":
        raise InputError(f"{what}: empty folder name; give the folder to write the results to")
    out_dir = Path(out_dir)
    if out_dir.exists() and not out_dir.is_dir():
        raise InputError(f"{out_dir}: exists and is not a folder; give {what} a folder")
    probe = out_dir
    while not probe.exists():
        probe = probe.parent
    if not probe.is_dir() or not os.access(probe, os.W_OK | os.X_OK):
        raise InputError(f"{out_dir}: cannot be written ({probe} is not a writable folder); "
                         f"choose another {what}")
    for name in ("results.h5", "checkpoint.h5"):
        f = out_dir / name
        if f.exists() and not f.is_file():
            raise InputError(f"{f}: exists and is not a file; remove it or choose another {what}")
    if create:
        try:
            out_dir.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise InputError(f"{out_dir}: cannot be made ({exc.strerror or exc}); choose another "
                             f"{what}") from None
    return out_dir


