"""Paths a user gives, checked before any work starts: one :class:`ConfigError` naming the option and the OS error."""
from __future__ import annotations

import os
import tempfile
from pathlib import Path

from .config import ConfigError


def _reason(err: OSError) -> str:
    return err.strerror or type(err).__name__


def _given(path, option: str, what: str) -> Path:
    if str(path).strip() == "":
        raise ConfigError(f"{option} must name a {what}, got an empty string")
    return Path(path)


def writable_dir(path, option: str) -> Path:
    """``path`` as a folder that exists (created with its parents) and takes new files."""
    path = _given(path, option, "folder")
    try:
        path.mkdir(parents=True, exist_ok=True)
    except FileExistsError:
        raise ConfigError(f"{option} {str(path)!r} cannot be created: it exists and is not a folder") from None
    except OSError as err:
        raise ConfigError(f"{option} {str(path)!r} cannot be created: {_reason(err)}") from None
    try:
        fd, probe = tempfile.mkstemp(dir=path, prefix=".write_test.")
        os.close(fd)
        os.remove(probe)
    except OSError as err:
        raise ConfigError(f"{option} {str(path)!r} cannot be written: {_reason(err)}") from None
    return path


def writable_file(path, option: str) -> Path:
    """``path`` as a file that can be written: not a folder, its folder created; an existing file is left as it is."""
    path = _given(path, option, "file")
    if path.is_dir():
        raise ConfigError(f"{option} {str(path)!r} cannot be written: it is a folder")
    writable_dir(path.parent, f"the folder of {option}")
    existed = path.exists()
    try:
        with open(path, "ab"):
            pass
    except OSError as err:
        raise ConfigError(f"{option} {str(path)!r} cannot be written: {_reason(err)}") from None
    if not existed:
        path.unlink()
    return path


def readable_file(path, option: str) -> Path:
    """``path`` as an existing file this process can read."""
    path = _given(path, option, "file")
    if path.is_dir():
        raise ConfigError(f"{option} {str(path)!r} is a folder, not a file")
    if not path.is_file():
        raise ConfigError(f"{option} {str(path)!r} does not exist")
    if not os.access(path, os.R_OK):
        raise ConfigError(f"{option} {str(path)!r} cannot be read: Permission denied")
    return path
