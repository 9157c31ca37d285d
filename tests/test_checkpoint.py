"""Checkpoints: a round trip, and every damaged or foreign file refused with the file's name."""

import json
import os

import pytest
import torch

from qdsega_torch.runs import checkpoint as ck
from qdsega_torch.runs.checkpoint import CheckpointError, fingerprint, load_checkpoint, save_checkpoint

CONFIG = {"population": 6, "generations": 3, "qdsega": {"ga": {"k_sim": 4}}}
FP = fingerprint(CONFIG)


def state():
    g = torch.Generator().manual_seed(5)
    return {"q_table": torch.randn(2, 6, 6, generator=g), "history": [{"gain": [1.5, 2.0]}],
            "generators": [g.get_state()], "generation": 2}


@pytest.fixture
def saved(tmp_path):
    path = tmp_path / "checkpoint.pt"
    save_checkpoint(path, state(), config_fingerprint=FP)
    return path


def split(path):
    head, _, payload = path.read_bytes().partition(b"\n")
    return json.loads(head), payload


def test_round_trip_returns_the_saved_state(saved):
    back = load_checkpoint(saved, config_fingerprint=FP)
    want = state()
    assert torch.equal(back["q_table"], want["q_table"]) and torch.equal(back["generators"][0], want["generators"][0])
    assert back["history"] == want["history"] and back["generation"] == 2
    # ``None`` skips the config check (for tools that only read a checkpoint)
    assert load_checkpoint(saved, config_fingerprint=None)["generation"] == 2


def test_fingerprint_is_order_independent_and_sees_every_value():
    reordered = {"qdsega": {"ga": {"k_sim": 4}}, "generations": 3, "population": 6}
    assert fingerprint(reordered) == FP
    assert fingerprint({**CONFIG, "qdsega": {"ga": {"k_sim": 5}}}) != FP


def test_one_flipped_payload_byte_is_refused_by_the_checksum(saved):
    # same size, so only the sha256 can tell (the size check alone would pass it)
    header, payload = split(saved)
    raw = bytearray(saved.read_bytes())
    at = len(raw) - len(payload) // 2  # a byte inside the payload
    raw[at] ^= 0x01
    saved.write_bytes(bytes(raw))
    assert len(split(saved)[1]) == header["size"]
    with pytest.raises(CheckpointError) as exc:
        load_checkpoint(saved, config_fingerprint=FP)
    assert str(saved) in str(exc.value) and "checksum mismatch" in str(exc.value)


def test_truncated_checkpoint_is_refused(saved):
    blob = saved.read_bytes()
    saved.write_bytes(blob[:-10])
    with pytest.raises(CheckpointError, match="truncated or corrupt") as exc:
        load_checkpoint(saved, config_fingerprint=FP)
    assert str(saved) in str(exc.value)


@pytest.mark.parametrize("content", [b"", b"PK\x03\x04 a torch.save zip, no header", b"{not json}\n payload",
                                     b'{"format": "other", "version": 1}\npayload', b"[1, 2]\npayload"])
def test_a_file_without_our_header_is_refused(tmp_path, content):
    path = tmp_path / "checkpoint.pt"
    path.write_bytes(content)
    with pytest.raises(CheckpointError, match="not a qdsega-torch checkpoint") as exc:
        load_checkpoint(path, config_fingerprint=FP)
    assert str(path) in str(exc.value)


def test_other_version_is_refused(saved):
    header, payload = split(saved)
    saved.write_bytes(json.dumps({**header, "version": ck.VERSION + 1}).encode() + b"\n" + payload)
    with pytest.raises(CheckpointError, match=f"version {ck.VERSION + 1}, this qdsega-torch reads {ck.VERSION}"):
        load_checkpoint(saved, config_fingerprint=FP)


def test_other_config_is_refused_naming_both_fingerprints(saved):
    other = fingerprint({**CONFIG, "generations": 4})
    with pytest.raises(CheckpointError, match="another config") as exc:
        load_checkpoint(saved, config_fingerprint=other)
    assert FP in str(exc.value) and other in str(exc.value) and str(saved) in str(exc.value)


def test_missing_file_is_a_checkpoint_error(tmp_path):
    with pytest.raises(CheckpointError, match="cannot read checkpoint"):
        load_checkpoint(tmp_path / "none.pt", config_fingerprint=FP)


def test_failed_write_keeps_the_old_checkpoint_and_leaves_no_temp_file(saved, monkeypatch):
    before = saved.read_bytes()

    def disk_full(fd):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(ck.os, "fsync", disk_full)  # fails after the new bytes were written to the temp file
    with pytest.raises(OSError, match="No space"):
        save_checkpoint(saved, {**state(), "generation": 3}, config_fingerprint=FP)
    monkeypatch.undo()
    assert saved.read_bytes() == before
    assert load_checkpoint(saved, config_fingerprint=FP)["generation"] == 2
    assert sorted(os.listdir(saved.parent)) == ["checkpoint.pt"]


def test_interrupted_write_keeps_the_old_checkpoint(saved, monkeypatch):
    # a Ctrl-C (KeyboardInterrupt, not an Exception) during the rename: still no temp file, old file intact
    before = saved.read_bytes()

    def interrupted(src, dst):
        raise KeyboardInterrupt

    monkeypatch.setattr(ck.os, "replace", interrupted)
    with pytest.raises(KeyboardInterrupt):
        save_checkpoint(saved, {**state(), "generation": 3}, config_fingerprint=FP)
    monkeypatch.undo()
    assert saved.read_bytes() == before and sorted(os.listdir(saved.parent)) == ["checkpoint.pt"]


def test_successful_write_replaces_the_file_and_leaves_no_temp_file(saved):
    save_checkpoint(saved, {**state(), "generation": 3}, config_fingerprint=FP)
    assert load_checkpoint(saved, config_fingerprint=FP)["generation"] == 3
    assert sorted(os.listdir(saved.parent)) == ["checkpoint.pt"]
