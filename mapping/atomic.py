"""Atomic file writes: write a temporary file beside the target, then rename it over.

A crash mid-write never leaves a half-written file under the real name, and the file
gets the permissions a plain ``open(path, "wb")`` would give it: the process umask for
a new file, the old mode for a replaced one.

A temporary file is named ``.NAME.HOST.PID.RANDOM.tmp``. One left behind by a killed
writer is removed by a later write to the same name once it is stale: its writer
(``PID`` on this host) is gone, or it is older than :data:`STALE_AGE_S`. A live
writer's temporary file, from a parallel job, is left alone.
"""

from __future__ import annotations

import contextlib
import os
import re
import socket
import stat
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import BinaryIO

STALE_AGE_S = 24 * 3600.0
"""Age after which a leftover temporary file is stale whoever wrote it, seconds."""


def _umask() -> int:
    """The process umask, read without changing it where the OS allows."""
    with contextlib.suppress(OSError, ValueError), open("/proc/self/status", "rb") as f:
        for line in f:
            if line.startswith(b"Umask:"):
                return int(line.split()[1], 8)
    mask = os.umask(0o022)  # elsewhere: set and restore (not atomic across threads)
    os.umask(mask)
    return mask


def _host() -> str:
    return "".join(c if c.isalnum() or c == "-" else "_" for c in socket.gethostname())[:64]


def _pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True  # exists, owned by someone else
    return True


def _remove_stale_temporaries(path: Path, now: float) -> int:
    """Remove stale ``.NAME.*.tmp`` files left beside ``path``; returns how many."""
    removed = 0
    host = _host()
    prefix = f".{path.name}."
    try:
        entries = list(os.scandir(path.parent))
    except OSError:
        return 0
    for entry in entries:
        name = entry.name
        if not (name.startswith(prefix) and name.endswith(".tmp")):
            continue
        parts = name[len(prefix) : -len(".tmp")].split(".")
        try:
            st = entry.stat(follow_symlinks=False)
        except OSError:
            continue
        if not stat.S_ISREG(st.st_mode):
            continue
        stale = now - st.st_mtime > STALE_AGE_S
        if not stale and len(parts) == 3 and parts[0] == host and parts[1].isdigit():
            stale = not _pid_alive(int(parts[1]))
        if stale:
            with contextlib.suppress(OSError):
                os.unlink(entry.path)
                removed += 1
    return removed


def atomic_write(path: str | Path, write: Callable[[BinaryIO], None]) -> Path:
    """Call ``write(fileobj)`` on a temporary file in ``path``'s folder, then rename it.

    Returns:
        The final path.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    try:
        mode = stat.S_IMODE(os.stat(path).st_mode)
    except FileNotFoundError:
        mode = 0o666 & ~_umask()
    _remove_stale_temporaries(path, time.time())
    fd, tmp = tempfile.mkstemp(
        prefix=f".{path.name}.{_host()}.{os.getpid()}.", suffix=".tmp", dir=path.parent
    )
    try:
        os.fchmod(fd, mode)
        with os.fdopen(fd, "wb") as f:
            write(f)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise
    return path


_PLAIN_NAME = re.compile(r"[A-Za-z0-9_][A-Za-z0-9_.+ -]{0,127}")


def check_file_name(name: str, field: str) -> str:
    """``name`` if it is a plain file name: letters, digits, ``_ . + -`` and spaces, at
    most 128 characters, not starting with a dot, no ``..``, no path separators.

    Names read from files (a scenario's ``name``, a run's driver) become output file
    names; this keeps them from naming a path.

    Raises:
        ValueError: naming ``field`` and the value.
    """
    if not isinstance(name, str) or not _PLAIN_NAME.fullmatch(name) or ".." in name:
        shown = repr(name) if len(repr(name)) <= 80 else repr(name)[:77] + "..."
        raise ValueError(
            f"{field} must be a plain file name (letters, digits, '_', '.', '+', '-', "
            f"spaces; no path), got {shown}"
        )
    return name


def output_path(folder: str | Path, name: str, field: str = "name") -> Path:
    """``folder / name`` for a ``name`` that comes from a file: checked by
    :func:`check_file_name`, and the result must resolve inside ``folder``."""
    check_file_name(name, field)
    folder = Path(folder)
    path = folder / name
    if not path.resolve().is_relative_to(folder.resolve()):
        raise ValueError(f"{field} {name!r} leads outside {folder}")
    return path


def atomic_write_bytes(path: str | Path, data: bytes) -> Path:
    """Write ``data`` to ``path`` atomically."""
    return atomic_write(path, lambda f: f.write(data))
