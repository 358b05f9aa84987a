"""A run dir belongs to one process at a time.

:func:`claim` takes an exclusive ``flock`` on the run dir itself (a descriptor of the folder, so that no
lock file is left in it) and holds it until the process ends (the kernel drops it then, however the
process ends: flock(2)), so a second ``caher-train`` started on the same run dir, fresh or resumed, is
refused before it writes anything there. What a run dir holds (its files' names): :mod:`caher.identity`.
"""

from __future__ import annotations

import os
from pathlib import Path

try:
    import fcntl
except ImportError:  # not on Windows: no lock there
    fcntl = None

_held: dict[str, int] = {}  # run dir -> the descriptor that holds its lock, for the life of the process


class RunDirBusy(ValueError):
    """Another process holds the run dir (a ``ValueError``: caher-train prints it as one line, exit 2)."""


def claim(run_dir: str | Path) -> None:
    """Hold ``run_dir`` for this process, or raise :class:`RunDirBusy` naming the holder and the fix."""
    d = Path(run_dir)
    d.mkdir(parents=True, exist_ok=True)
    key = str(d.resolve())
    if key in _held or fcntl is None:
        return
    fd = os.open(d, os.O_RDONLY)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        os.close(fd)
        raise RunDirBusy(f"run dir {d} is in use by another caher-train: wait for it to end, "
                         "or give this run another run_dir=") from None
    _held[key] = fd


def release(run_dir: str | Path) -> None:
    """Give the run dir up before the process ends (tests; the process's end does it otherwise)."""
    fd = _held.pop(str(Path(run_dir).resolve()), None)
    if fd is not None:
        os.close(fd)
