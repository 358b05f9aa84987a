"""Checkpoints: atomic writes, the previous file kept, checksums, full disk, pickle payloads refused."""

import errno
import logging
import os

import pytest
import torch

from caher import checkpoint
from caher.checkpoint import CheckpointError

pytestmark = pytest.mark.fast  # make test-fast


def state(i: int) -> dict:
    return {"format": "caher-ckpt-v1", "epoch": i, "w": torch.full((64, 64), float(i)), "rng": [i, (1, 2)]}


def epoch_of(path) -> int:
    return checkpoint.load(path)["epoch"]


def test_save_keeps_previous_and_a_checksum_and_no_temporary_files(tmp_path):
    p = tmp_path / "checkpoint.pt"
    checkpoint.save(p, state(1))
    assert epoch_of(p) == 1 and not checkpoint.prev_path(p).exists()
    checkpoint.save(p, state(2))
    checkpoint.save(p, state(3))
    assert epoch_of(p) == 3
    assert checkpoint.load(checkpoint.prev_path(p))["epoch"] == 2
    assert checkpoint.sidecar(p).read_text().split()[0] == __import__("hashlib").sha256(p.read_bytes()).hexdigest()
    assert sorted(x.name for x in tmp_path.iterdir()) == ["checkpoint.pt", "checkpoint.pt.prev", "checkpoint.pt.prev.sha256",
                                                          "checkpoint.pt.sha256"]


@pytest.mark.parametrize("damage", ["truncate", "flip_byte", "garbage", "delete"])
def test_damaged_latest_falls_back_to_previous_with_a_warning(tmp_path, caplog, damage):
    p = tmp_path / "checkpoint.pt"
    checkpoint.save(p, state(1))
    checkpoint.save(p, state(2))
    data = p.read_bytes()
    if damage == "truncate":
        p.write_bytes(data[: len(data) // 2])
    elif damage == "flip_byte":  # same length, still a valid zip maybe: only the checksum sees it
        i = len(data) // 2
        p.write_bytes(data[:i] + bytes([data[i] ^ 0xFF]) + data[i + 1:])
    elif damage == "garbage":
        p.write_bytes(b"not a checkpoint")
    else:
        p.unlink()
    with caplog.at_level(logging.WARNING, logger="caher"):
        assert epoch_of(p) == 1
    assert any("using the previous one" in r.getMessage() for r in caplog.records)


def test_truncated_without_previous_gives_the_one_line_error(tmp_path):
    p = tmp_path / "checkpoint.pt"
    checkpoint.save(p, state(1))
    p.write_bytes(p.read_bytes()[:100])
    with pytest.raises(CheckpointError) as e:
        checkpoint.load(p)
    msg = str(e.value)
    assert "corrupt" in msg and "\n" not in msg and str(p) in msg


def test_both_damaged_is_one_line_naming_both(tmp_path):
    p = tmp_path / "checkpoint.pt"
    checkpoint.save(p, state(1))
    checkpoint.save(p, state(2))
    for f in (p, checkpoint.prev_path(p)):
        f.write_bytes(f.read_bytes()[:50])
    with pytest.raises(CheckpointError, match="checkpoint.pt.prev") as e:
        checkpoint.load(p)
    assert "\n" not in str(e.value)


def test_legacy_file_without_sidecar_still_loads(tmp_path):
    p = tmp_path / "checkpoint.pt"
    torch.save(state(7), p)  # as written before checksums existed
    assert epoch_of(p) == 7


def test_full_disk_fails_clearly_and_leaves_the_old_checkpoint_intact(tmp_path, monkeypatch):
    p = tmp_path / "checkpoint.pt"
    checkpoint.save(p, state(1))
    checkpoint.save(p, state(2))
    before = {f.name: f.read_bytes() for f in tmp_path.iterdir()}
    real = checkpoint._write_bytes

    def full_disk(f, data):
        real(f, data[: len(data) // 2])  # half of it reaches the file, then the disk is full
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

    monkeypatch.setattr(checkpoint, "_write_bytes", full_disk)
    with pytest.raises(CheckpointError) as e:
        checkpoint.save(p, state(3))
    msg = str(e.value)
    assert "disk is full" in msg and "intact" in msg and "\n" not in msg
    after = {f.name: f.read_bytes() for f in tmp_path.iterdir()}
    assert after == before  # no temporary file left, nothing rotated
    monkeypatch.undo()
    assert epoch_of(p) == 2


@pytest.mark.parametrize("crash_at", range(4))  # save renames four times
def test_a_kill_at_any_step_of_save_leaves_a_loadable_checkpoint(tmp_path, monkeypatch, crash_at):
    p = tmp_path / "checkpoint.pt"
    checkpoint.save(p, state(1))
    checkpoint.save(p, state(2))
    calls = {"n": 0}
    real = os.replace

    class Killed(BaseException):
        pass

    def replace(a, b):
        if calls["n"] == crash_at:
            raise Killed
        calls["n"] += 1
        return real(a, b)

    monkeypatch.setattr(checkpoint.os, "replace", replace)
    with pytest.raises(Killed):
        checkpoint.save(p, state(3))
    monkeypatch.undo()
    assert epoch_of(p) in (2, 3)


def test_data_is_fsynced_before_the_rename_and_the_directory_after(tmp_path, monkeypatch):
    p = tmp_path / "checkpoint.pt"
    checkpoint.save(p, state(1))
    events = []
    real_fsync, real_replace = os.fsync, os.replace

    def fsync(fd):
        events.append(("fsync", os.path.basename(os.readlink(f"/proc/self/fd/{fd}"))))
        return real_fsync(fd)

    def replace(a, b):
        events.append(("replace", os.path.basename(a)))
        return real_replace(a, b)

    monkeypatch.setattr(checkpoint.os, "fsync", fsync)
    monkeypatch.setattr(checkpoint.os, "replace", replace)
    checkpoint.save(p, state(2))
    i = events.index(("replace", "checkpoint.pt.tmp"))
    assert ("fsync", "checkpoint.pt.tmp") in events[:i]  # the bytes are on disk before the rename
    k = events.index(("fsync", "checkpoint.pt.sha256.tmp"))
    assert ("fsync", tmp_path.name) in events[i + 1:k]  # the rename is on disk before the checksum is written
    j = events.index(("replace", "checkpoint.pt.sha256.tmp"))
    assert i < k < j and ("fsync", tmp_path.name) in events[j + 1:]


class Payload:
    """Pickles to "call Path.touch(marker)" when unpickled: what a crafted checkpoint could run."""

    def __init__(self, marker):
        self.marker = marker

    def __reduce__(self):
        import pathlib

        return pathlib.Path.touch, (pathlib.Path(self.marker),)


def test_pickle_payload_is_refused_without_running_it(tmp_path):
    marker = tmp_path / "pwned"
    evil = tmp_path / "evil.pt"
    torch.save({"format": "caher-ckpt-v1", "x": Payload(str(marker))}, evil)
    # the payload is live: an unrestricted load runs it
    torch.load(evil, weights_only=False)
    assert marker.exists()
    marker.unlink()
    with pytest.raises(CheckpointError, match="corrupt or not a caher file"):
        checkpoint.load(evil)
    assert not marker.exists()
    # a crafted latest file beside a good previous one: refused, the previous one used, nothing run
    p = tmp_path / "checkpoint.pt"
    checkpoint.save(p, state(1))
    checkpoint.save(p, state(2))
    p.write_bytes(evil.read_bytes())
    checkpoint.sidecar(p).unlink()  # as if the attacker removed the checksum too
    assert epoch_of(p) == 1
    assert not marker.exists()
