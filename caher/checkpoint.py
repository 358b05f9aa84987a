"""Atomic, checksummed, pickle-free checkpoints: ``torch.save`` of tensors and plain containers, loaded with
``torch.load(weights_only=True)``.

``save(path, state)`` writes ``path`` so that a kill or a power cut at any moment leaves a loadable file:

1. the bytes go to ``<name>.tmp``, then ``flush`` and ``os.fsync`` (data on disk before the rename);
2. the current file becomes ``<name>.prev`` (with its checksum sidecar), the temporary file is renamed
   to ``<name>`` (``os.replace`` is atomic on POSIX) and the directory is fsynced, so that the renames
   survive a crash too (fsync(2): "Calling fsync() does not necessarily ensure that the entry in the
   directory containing the file has also reached disk. For that an explicit fsync() on a file
   descriptor for the directory is also needed");
3. the sha256 of the bytes goes to the sidecar ``<name>.sha256`` (written the same way).

``load(path)`` checks the sidecar (a file without one, written before sidecars existed or cut off between
steps 2 and 3, is trusted if it loads) and falls back to ``<name>.prev`` with a warning when the latest
file is truncated, corrupt, missing or refused by ``weights_only`` (a pickle payload is never run).
A full disk fails the write with one clear error; the files already there are left as they were.
"""

from __future__ import annotations

import errno
import hashlib
import io
import logging
import os
from pathlib import Path

import torch

from .identity import CHECKSUM_SUFFIX, prev_file

log = logging.getLogger("caher")

CHUNK = 1 << 20


class CheckpointError(RuntimeError):
    pass


def prev_path(path: str | Path) -> Path:
    """``<name>.prev``, the file kept before the latest (caher.identity.prev_file)."""
    return prev_file(path)


def sidecar(path: str | Path) -> Path:
    path = Path(path)
    return path.with_name(path.name + CHECKSUM_SUFFIX)


def _write_bytes(f, data: bytes) -> None:
    """Write ``data`` to the open file ``f`` in chunks (a seam for tests: a full disk raises midway)."""
    view = memoryview(data)
    for i in range(0, len(view), CHUNK):
        f.write(view[i:i + CHUNK])


def _fsync_dir(d: Path) -> None:
    try:
        fd = os.open(d, os.O_RDONLY)
    except OSError:  # a file system without directory fds: the renames are still atomic
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def _write_durable(dst: Path, data: bytes) -> None:
    """``data`` into ``dst.tmp``, flushed and fsynced; removes the temporary file on any error."""
    try:
        with open(dst, "wb") as f:
            _write_bytes(f, data)
            f.flush()
            os.fsync(f.fileno())
    except BaseException:
        dst.unlink(missing_ok=True)
        raise


def _write_error(path: Path, what: str, e: OSError) -> CheckpointError:
    if e.errno == errno.ENOSPC:
        why = "the disk is full"
        fix = "free space on that disk (or move the run dir) and resume the run"
    elif e.errno == errno.EDQUOT:
        why = "the disk quota is exceeded"
        fix = "free space in your quota and resume the run"
    else:
        why = e.strerror or type(e).__name__
        fix = "check that the run dir is writable and resume the run"
    return CheckpointError(f"cannot write {what} {path}: {why}; the previous {what} there is intact: {fix}")


def save(path: str | Path, state: dict, what: str = "checkpoint") -> None:
    """Write ``state`` to ``path`` atomically, keep the previous file as ``<name>.prev``, then write the
    checksum sidecar. Raises :class:`CheckpointError` (one line) if the disk is full or not writable."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    buf = io.BytesIO()
    torch.save(state, buf)
    data = buf.getvalue()
    digest = hashlib.sha256(data).hexdigest()
    tmp = path.with_name(path.name + ".tmp")
    try:
        _write_durable(tmp, data)
    except OSError as e:
        raise _write_error(path, what, e) from None
    prev, side = prev_path(path), sidecar(path)
    if path.exists():
        # The sidecar first: a crash between the two renames leaves the latest file without a sidecar
        # (trusted if it loads), never a sidecar that belongs to another file.
        if side.exists():
            os.replace(side, sidecar(prev))
        else:
            sidecar(prev).unlink(missing_ok=True)
        os.replace(path, prev)
    else:
        side.unlink(missing_ok=True)
    os.replace(tmp, path)
    _fsync_dir(path.parent)
    side_tmp = side.with_name(side.name + ".tmp")
    try:
        _write_durable(side_tmp, f"{digest}  {path.name}\n".encode())
    except OSError as e:  # the checkpoint itself is in place and complete (fsynced before the rename)
        raise _write_error(side, "checksum of the " + what, e) from None
    os.replace(side_tmp, side)
    _fsync_dir(path.parent)


class _Bad(Exception):
    pass


def _first_line(e: BaseException) -> str:
    s = str(e).strip()
    return s.splitlines()[0] if s else type(e).__name__


def _load_one(path: Path) -> dict:
    if not path.is_file():
        raise _Bad("missing")
    side = sidecar(path)
    try:
        data = path.read_bytes()
        want = side.read_text().split()[:1] if side.is_file() else None
    except OSError as e:
        raise _Bad(_first_line(e)) from None
    if want is not None:
        if not want or hashlib.sha256(data).hexdigest() != want[0]:
            raise _Bad(f"checksum mismatch with {side.name}: truncated or corrupt")
    try:
        # weights_only=True: tensors and plain containers only; any other pickled object (whose
        # __reduce__ could run code) is refused by torch's restricted unpickler before it is built.
        return torch.load(io.BytesIO(data), map_location="cpu", weights_only=True)
    except Exception as e:  # truncated zip, wrong format, unsafe pickle...
        raise _Bad(_first_line(e)) from None


def load(path: str | Path, what: str = "checkpoint") -> dict:
    """The state saved at ``path``, or at ``<name>.prev`` (with a warning) if the latest is unusable."""
    path = Path(path)
    prev = prev_path(path)
    if not path.is_file() and not prev.is_file():
        raise CheckpointError(f"no {what} at {path}: pass the run dir of a run that finished at least one epoch")
    try:
        return _load_one(path)
    except _Bad as e:
        latest = str(e)
    if prev.is_file():
        try:
            state = _load_one(prev)
        except _Bad as e:
            raise CheckpointError(f"{what} {path} ({latest}) and {prev.name} ({e}) are corrupt or not caher files: "
                                  "delete them or point to another run dir") from None
        log.warning("%s %s is unusable (%s); using the previous one, %s (one checkpoint interval older)",
                    what, path, latest, prev.name)
        return state
    raise CheckpointError(f"{what} {path} is corrupt or not a caher file ({latest}): delete it or point to another run dir")
