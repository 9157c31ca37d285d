"""Measuring a cache again finds exactly the pairs that differ from what this code measures."""

import numpy as np
import pytest

from envs.posture import NUM_POSTURES
from envs.robot import RobotConfig
from envs.transitions.measurement import TransitionMeasurer
from envs.transitions.remeasure import remeasure, stored_pairs
from envs.transitions.store import SHARD_RECORD, encode_shard

CONFIG = RobotConfig(settle_substeps=20)  # a short settle: a few milliseconds a group


def _write_cache(root, keys, *, nudge_row=None):
    measurer = TransitionMeasurer(CONFIG, workers=1)
    got = measurer.measure(np.sort(keys))
    measurer.close()
    rec = np.empty(len(got.keys), dtype=SHARD_RECORD)
    rec["src"], rec["dst"] = got.keys // NUM_POSTURES, got.keys % NUM_POSTURES
    rec["delta"], rec["flags"], rec["substeps"] = got.delta, got.flags, got.substeps
    if nudge_row is not None:
        rec["delta"][nudge_row, 0] += 1e-9
    folder = root / CONFIG.digest()
    folder.mkdir(parents=True)
    half = len(rec) // 2  # two shards, the second repeating one pair of the first
    (folder / "pairs-1-a-000001.shard").write_bytes(encode_shard(rec[:half + 1], CONFIG.digest()))
    (folder / "pairs-1-b-000002.shard").write_bytes(encode_shard(rec[half:], CONFIG.digest()))
    return rec


KEYS = np.array([s * NUM_POSTURES + d for s in (5, 777, 123456) for d in (0, 99, 4242)], dtype=np.int64)


def test_a_faithful_cache_has_no_pair_that_differs(tmp_path):
    _write_cache(tmp_path, KEYS)
    assert len(stored_pairs(tmp_path, CONFIG)) == len(KEYS)  # the repeated pair counted once
    report = remeasure(tmp_path, CONFIG, seed=1)
    assert (report["groups"], report["pairs"], report["pairs_differ"], report["differing"]) == (3, 9, 0, [])


def test_a_changed_value_is_found_and_named(tmp_path):
    rec = _write_cache(tmp_path, KEYS, nudge_row=4)
    report = remeasure(tmp_path, CONFIG)
    assert report["pairs_differ"] == 1 and report["differing"][0]["src"] == int(rec["src"][4])
    assert report["max_abs_delta_diff"] == pytest.approx(1e-9, rel=1e-3)
    assert remeasure(tmp_path, CONFIG, limit=1, seed=0)["groups"] == 1


def test_bad_input_is_refused(tmp_path):
    with pytest.raises(FileNotFoundError, match="no .shard files"):
        remeasure(tmp_path, CONFIG)
    with pytest.raises(ValueError, match="limit must be"):
        remeasure(tmp_path, CONFIG, limit=0)
