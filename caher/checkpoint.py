"""Atomic, pickle-free checkpoints: ``torch.save`` of tensors and plain containers, loaded with
``torch.load(weights_only=True)``."""

from __future__ import annotations

import os
from pathlib import Path

import torch


class CheckpointError(RuntimeError):
    pass


def save(path: str | Path, state: dict) -> None:
    """Write ``state`` to ``path`` via a temporary file and an atomic rename."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    torch.save(state, tmp)
    os.replace(tmp, path)


def load(path: str | Path, what: str = "checkpoint") -> dict:
    path = Path(path)
    if not path.is_file():
        raise CheckpointError(f"no {what} at {path}: pass the run dir of a run that finished at least one epoch")
    try:
        return torch.load(path, map_location="cpu", weights_only=True)
    except Exception as e:  # truncated zip, wrong format, unsafe pickle...
        first = str(e).strip().splitlines()[0] if str(e).strip() else type(e).__name__
        raise CheckpointError(f"{what} {path} is corrupt or not a caher file ({first}): delete it or point to another run dir") from None
