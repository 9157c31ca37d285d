"""envs/transitions/held_out.py: random populations, their measured tables, the held-out report and its
aims; the recipes' options that measure them (fidelity.py --held-out, train_transition_model.py
--random-populations)."""

import json
import sys
from pathlib import Path

import numpy as np
import pytest
import torch

from envs.posture import posture_index
from envs.robot import RobotConfig
from envs.transitions.held_out import (
    HELD_OUT_SEED, MAE_RATIO_AIM, format_held_out, held_out_report, measure_tables, random_populations,
    shared_postures,
)
from envs.transitions.learned_training import MeasuredPairs, pairs_from_model
from envs.transitions.quasi_static import QuasiStaticConfig, QuasiStaticModel
from envs.transitions.store import SHARD_RECORD, encode_shard
from recipe_helpers import run_in_process

TRUTH = QuasiStaticModel(quasi_static=QuasiStaticConfig(displacement_scale=0.62))
"""A synthetic truth standing in for physics (another slip than the default quasi-static model's)."""


class CountingTruth:
    """A ``PostureTransitionModel`` stand-in: ``table`` answers from the synthetic truth; counts flushes."""

    def __init__(self):
        self.flushes = 0

    def table(self, population):
        return TRUTH.table(population)

    def flush(self):
        self.flushes += 1
        return 0


def test_random_populations_are_uniform_seeded_and_checked():
    pops = random_populations(3, 50, seed=7)
    assert pops.shape == (3, 50, 12) and pops.dtype == torch.int64
    assert torch.equal(pops, random_populations(3, 50, seed=7)) and not torch.equal(pops, random_populations(3, 50, seed=8))
    counts = torch.bincount(pops.reshape(-1), minlength=4)
    assert counts.min() > 400  # 1,800 genes, 450 expected per value
    # the same stream as drawing the populations one by one (what the committed held-out cache was measured with)
    g = torch.Generator().manual_seed(7)
    assert torch.equal(pops[1], [torch.randint(0, 4, (50, 12), generator=g) for _ in range(2)][1])
    for bad in (0, -1, 2.5, True):
        with pytest.raises(ValueError, match="count must be an int >= 1"):
            random_populations(bad, 50, seed=0)


def test_measure_tables_gives_every_pair_of_each_population_row_by_row():
    pops = random_populations(2, 5, seed=0)
    truth = CountingTruth()
    pairs = measure_tables(truth, pops)
    assert len(pairs) == 2 * 25 and truth.flushes == 2  # written after each population
    # pair i * n + j of a population is its posture i -> posture j
    assert torch.equal(pairs.src[25 + 1 * 5 + 3], pops[1, 1]) and torch.equal(pairs.dst[25 + 1 * 5 + 3], pops[1, 3])
    expected = pairs_from_model(TRUTH, pairs.src, pairs.dst)
    assert torch.allclose(pairs.delta, expected.delta) and torch.equal(pairs.stuck, expected.stuck)
    with pytest.raises(ValueError, match=r"shape \[count, n, 12\]"):
        measure_tables(truth, pops[0])


def test_the_report_sets_every_model_beside_the_quasi_static_one_and_judges_the_aims():
    test = pairs_from_model(TRUTH, *_pairs(random_populations(2, 12, seed=3)))
    report = held_out_report(test, {"quasi-static": QuasiStaticModel(), "truth": TRUTH})
    qs, exact = report["rows"]["quasi-static"], report["rows"]["truth"]
    assert qs["dx_mae_ratio"] == 1.0 and qs["dyaw_mae_ratio"] == 1.0 and not qs["aims"]["mae_ratio"]
    assert exact["dx_mae_mm"] < 1e-3 and exact["dx_mae_ratio"] <= MAE_RATIO_AIM and exact["aims"]["mae_ratio"]
    assert exact["stuck_accuracy"] == 1.0 and exact["stuck_margin"] == pytest.approx(1.0 - report["stuck_base_rate"])
    text = format_held_out(report)
    assert "| truth |" in text and "truth: MAE met" in text and f"at most {MAE_RATIO_AIM:g}" in text
    with pytest.raises(ValueError, match="must include the reference 'quasi-static'"):
        held_out_report(test, {"truth": TRUTH})


def test_shared_postures_counts_the_test_postures_seen_in_training():
    pops = random_populations(2, 6, seed=4)
    a = pairs_from_model(TRUTH, *_pairs(pops[:1]))
    b = pairs_from_model(TRUTH, *_pairs(pops[1:]))
    assert shared_postures(a, a) == len(set(posture_index(pops[0]).tolist()))
    assert shared_postures(a, b) == len(set(posture_index(pops[0]).tolist()) & set(posture_index(pops[1]).tolist()))


def test_the_recipes_refuse_bad_held_out_options_by_name():
    for argv, words in ((["--held-out", "--gaits"], "choose one of --on-policy, --trade-off, --gaits, --held-out, --history and --heading"),
                        (["--held-out", "--held-out-populations", "0"], "--held-out-populations must be >= 1"),
                        (["--held-out", "--held-out-models", "physics"], "physics model's own measurements"),
                        (["--held-out", "--held-out-models", "nope"], "nope")):
        proc = run_in_process("fidelity.py", *argv)
        assert proc.returncode != 0 and words in proc.stderr, (argv, proc.stderr)
    proc = run_in_process("train_transition_model.py", "--random-populations", "2", "--random-seed", str(HELD_OUT_SEED))
    assert proc.returncode != 0 and "draws the held-out populations" in proc.stderr


def test_training_reports_the_held_out_random_pairs_when_given(tmp_path):
    """train_transition_model.py on a synthetic store, with held-out random pairs in a folder of their own."""
    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "recipes"))
    import train_transition_model

    config = RobotConfig()
    _write_store(tmp_path / "train", pairs_from_model(TRUTH, *_pairs(random_populations(4, 20, seed=5))), config)
    _write_store(tmp_path / "held", pairs_from_model(TRUTH, *_pairs(random_populations(1, 12, seed=HELD_OUT_SEED))),
                 config)
    common = ["--cache-dir", str(tmp_path / "train"), "--epochs", "1", "--hidden", "8", "--members", "1",
              "--no-final", "--json", str(tmp_path / "r.json")]
    results = train_transition_model.main([*common, "--held-out-cache-dir", str(tmp_path / "held")])
    random_test = json.loads((tmp_path / "r.json").read_text())["held_out_random"]
    assert random_test == json.loads(json.dumps(results["held_out_random"]))
    assert random_test["test_pairs"] == 144 and random_test["shared_postures_with_training"] == 0
    assert set(random_test["rows"]) == {"quasi-static", "learned", "training mean"}
    assert random_test["rows"]["quasi-static"]["dx_mae_ratio"] == 1.0
    assert train_transition_model.main([*common, "--held-out-cache-dir", str(tmp_path / "none")])["held_out_random"] is None


def _pairs(pops: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    n = pops.shape[1]
    src = pops.unsqueeze(2).expand(-1, n, n, 12).reshape(-1, 12)
    dst = pops.unsqueeze(1).expand(-1, n, n, 12).reshape(-1, 12)
    return src, dst


def _write_store(folder: Path, pairs: MeasuredPairs, config: RobotConfig) -> None:
    rec = np.zeros(len(pairs), dtype=SHARD_RECORD)
    rec["src"], rec["dst"] = posture_index(pairs.src).numpy(), posture_index(pairs.dst).numpy()
    rec["delta"] = pairs.delta.double().numpy()
    rec["flags"] = pairs.belly.numpy().astype(np.uint8)
    (folder / config.digest()).mkdir(parents=True)
    (folder / config.digest() / "pairs-x.shard").write_bytes(encode_shard(rec, config.digest()))
