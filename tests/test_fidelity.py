"""envs/transitions/fidelity*.py and qdsega_torch/evaluation/fidelity.py: the error computations (synthetic poses), per-pair agreement,
the report's quasi-static part and its cache handling, and model-vs-physics agreement (slow)."""

import math

import pytest
from recipe_helpers import run_in_process
import torch

from tensordict import TensorDict

from envs.transitions.fidelity import cached_pairs, pair_agreement
from envs.frames import compose
from envs.gaits import gait_sequence
from envs.transitions.quasi_static import QuasiStaticModel
from envs.robot import RobotConfig
from envs.transitions.measured_model import PostureTransitionModel

from envs.transitions.fidelity import HEADING_TARGET_DEG, POSITION_TARGET_PCT, default_denominator, sequence_metrics
from envs.transitions.fidelity_report import (
    CANONICAL_GAITS, SPEED_GAITS, format_report, measure_fidelity, quasi_static_pairs,
)
from envs.transitions.fidelity_trade_off import parse_variants, walking_requirements
from qdsega_torch.evaluation.fidelity import fidelity_report


def compose_all(start, deltas):
    pose = torch.tensor(start, dtype=torch.float64)
    out = [pose]
    for d in torch.tensor(deltas, dtype=torch.float64):
        pose = compose(pose, d)
        out.append(pose)
    return torch.stack(out).numpy()


def test_straight_line_metrics():
    # physics: 10 steps of 0.1 m along x; model: 10 steps of 0.11 m
    phys = compose_all([1.0, 2.0, 0.0], [[0.1, 0.0, 0.0]] * 10)
    model = compose_all([1.0, 2.0, 0.0], [[0.11, 0.0, 0.0]] * 10)
    m = sequence_metrics(phys, model, head_offset=0.25, denominator="centre_distance")
    assert m["steps"] == 10
    assert m["centre_distance_m"] == pytest.approx(1.0)
    assert m["head_path_m"] == pytest.approx(1.0)  # no rotation: the head moves with the centre
    assert m["forward_m"] == pytest.approx(1.0)
    assert m["position_error_m"] == pytest.approx(0.1)
    assert m["position_error_pct"] == pytest.approx(10.0)
    assert m["position_error_pct_of_head_path"] == pytest.approx(10.0)
    assert m["heading_physics_deg"] == pytest.approx(0.0, abs=1e-9)
    assert m["heading_error_deg"] == pytest.approx(0.0, abs=1e-9)
    assert m["step_delta_rmse"]["dx_m"] == pytest.approx(0.01)
    assert m["step_delta_rmse"]["dy_m"] == pytest.approx(0.0, abs=1e-12)


def test_turn_on_the_spot_unwraps_and_uses_head_path():
    # physics turns 400 deg on the spot in 40 steps of 10 deg; the model turns 9.5 deg a step
    # and drifts 1 cm sideways in total
    step = math.radians(10.0)
    phys = compose_all([0.0, 0.0, 3.0], [[0.0, 0.0, step]] * 40)  # starts near +pi: crosses the wrap
    model = compose_all([0.0, 0.0, 3.0], [[0.0, 0.0, math.radians(9.5)]] * 40)
    model[-1, :2] += [0.01, 0.0]
    r = 0.25
    m = sequence_metrics(phys, model, head_offset=r, denominator="head_path")
    assert m["centre_distance_m"] == pytest.approx(0.0, abs=1e-9)
    assert m["heading_physics_deg"] == pytest.approx(400.0)
    assert m["heading_model_deg"] == pytest.approx(380.0)
    assert m["heading_error_deg"] == pytest.approx(20.0)
    chord = 2 * r * math.sin(step / 2)  # the head moves along a circle of radius r
    assert m["head_path_m"] == pytest.approx(40 * chord)
    assert m["position_error_m"] == pytest.approx(0.01)
    assert m["position_error_pct"] == pytest.approx(100 * 0.01 / (40 * chord))
    assert m["position_error_pct_of_centre_distance"] == math.inf  # why turning needs the head path
    assert m["step_delta_rmse"]["dyaw_deg"] == pytest.approx(0.5, abs=0.05)
    assert not m["targets_met"]  # 20 deg heading error


def test_targets_and_validation():
    phys = compose_all([0, 0, 0], [[0.1, 0.0, 0.01]] * 10)
    model = compose_all([0, 0, 0], [[0.1, 0.0, 0.01]] * 10)
    m = sequence_metrics(phys, model, head_offset=0.25)
    assert m["position_error_m"] == pytest.approx(0.0, abs=1e-12) and m["targets_met"]
    # a heading error just over the target fails it
    over = compose_all([0, 0, 0], [[0.1, 0.0, 0.01 + math.radians(HEADING_TARGET_DEG + 0.5) / 10]] * 10)
    assert not sequence_metrics(phys, over, head_offset=0.25)["targets_met"]
    with pytest.raises(ValueError):
        sequence_metrics(phys, model, head_offset=0.25, denominator="bogus")
    with pytest.raises(ValueError):
        sequence_metrics(phys, model[:-1], head_offset=0.25)
    assert default_denominator("forward") == "centre_distance"
    assert default_denominator("turn_left") == default_denominator("random_walk_3") == "head_path"


def test_parse_variants_and_walking_requirements():
    variants = dict(parse_variants("default; substeps=30; global_cfm=8e-3,solver_iterations=30"))
    assert variants["default"] == RobotConfig()
    assert variants["substeps=30"].substeps == variants["substeps=30"].min_substeps == 30
    assert variants["global_cfm=8e-3,solver_iterations=30"].solver_iterations == 30
    assert variants["global_cfm=8e-3,solver_iterations=30"].digest() != RobotConfig().digest()
    with pytest.raises(ValueError):
        parse_variants("nonsense=3")
    base = {"forward_m": 0.6, "heading_physics_deg": 2.0, "belly_steps_physics": 0}
    gaits = {"forward": base, "turn_left": {**base, "heading_physics_deg": 100.0},
             "turn_right": {**base, "heading_physics_deg": -95.0}}
    assert walking_requirements(gaits, RobotConfig())["all"]
    gaits["turn_right"] = {**base, "heading_physics_deg": -80.0}
    checks = walking_requirements(gaits, RobotConfig())
    assert not checks["all"] and not checks["turn_right_ge_90deg"] and checks["turn_left_ge_90deg"]


@pytest.mark.slow
def test_model_matches_physics_on_canonical_gaits():
    results = measure_fidelity({g: gait_sequence(g, 100) for g in CANONICAL_GAITS}, RobotConfig(), workers=1)
    for g in CANONICAL_GAITS:
        m = results[g]
        assert m["headline_denominator"] == ("centre_distance" if g == "forward" else "head_path")
        assert m["position_error_pct"] <= POSITION_TARGET_PCT, (g, m["position_error_pct"], m["position_error_m"])
        assert m["heading_error_deg"] <= HEADING_TARGET_DEG, (g, m["heading_physics_deg"], m["heading_model_deg"])
    # the gaits do what they are named for (sanity of the fixture, not a fidelity claim)
    assert results["forward"]["forward_m"] > 0.3
    assert results["turn_left"]["heading_physics_deg"] > 45 and results["turn_right"]["heading_physics_deg"] < -45


def pairs(delta, stuck) -> TensorDict:
    delta = torch.as_tensor(delta, dtype=torch.float32)
    return TensorDict({"delta": delta, "stuck": torch.as_tensor(stuck)}, batch_size=delta.shape[:1])


def test_pair_agreement_correlation_slope_and_stuck():
    gen = torch.Generator().manual_seed(0)
    ref = torch.randn(200, 3, generator=gen) * torch.tensor([0.01, 0.002, 0.05])
    stuck = torch.rand(200, generator=gen) < 0.3
    cand_stuck = stuck.clone()
    cand_stuck[:20] = ~cand_stuck[:20]  # 10% disagree
    out = pair_agreement(pairs(ref, stuck), pairs(2.0 * ref, cand_stuck))  # the candidate doubles every motion
    assert out["pairs"] == 200
    for name in ("dx", "dy", "dyaw"):
        assert out["correlation"][name] == pytest.approx(1.0, abs=1e-6)
        assert out["slope"][name] == pytest.approx(0.5, rel=1e-5)
    assert out["stuck_agreement"] == pytest.approx(0.9)
    assert out["stuck_reference"] == pytest.approx(float(stuck.double().mean()))
    assert out["rmse"]["dx_m"] == pytest.approx(float(ref[:, 0].square().mean().sqrt()), rel=1e-5)
    # a constant side has no correlation; an anti-correlated one has -1
    flat = pair_agreement(pairs(ref, stuck), pairs(torch.zeros(200, 3), stuck))
    assert flat["correlation"]["dx"] is None and flat["slope"]["dx"] is None and flat["stuck_agreement"] == 1.0
    assert pair_agreement(pairs(ref, stuck), pairs(-ref, stuck))["correlation"]["dyaw"] == pytest.approx(-1.0, abs=1e-6)
    with pytest.raises(ValueError, match="different pairs"):
        pair_agreement(pairs(ref, stuck), pairs(ref[:10], stuck[:10]))


def test_quasi_static_pairs_on_an_empty_cache_says_so_and_skips(tmp_path):
    out = quasi_static_pairs(QuasiStaticModel(), str(tmp_path))
    assert out["pairs"] == 0 and "no measured pairs" in out["note"] and str(tmp_path) in out["cache_dir"]
    assert quasi_static_pairs(QuasiStaticModel(), None)["pairs"] == 0


def test_quasi_static_pairs_read_the_measured_cache(tmp_path):
    src = torch.zeros(3, 12, dtype=torch.int64)
    dst = gait_sequence("forward", 3)
    with PostureTransitionModel(workers=1, cache_dir=tmp_path, private_cache=True) as measured:
        physics = measured(src, dst)  # 3 pairs measured and stored (one settle)
    with PostureTransitionModel(workers=1, cache_dir=tmp_path, private_cache=True) as reread:
        got_src, got_dst = cached_pairs(reread)
    assert torch.equal(got_src, src) and sorted(map(tuple, got_dst.tolist())) == sorted(map(tuple, dst.tolist()))
    out = quasi_static_pairs(QuasiStaticModel(), str(tmp_path))
    assert out["pairs"] == 3 and 0.0 <= out["stuck_agreement"] <= 1.0
    expected = pair_agreement(physics, QuasiStaticModel()(src, dst))
    assert out["stuck_agreement"] == expected["stuck_agreement"] and out["rmse"] == pytest.approx(expected["rmse"])


def test_options_are_validated_by_name():
    for option in ("--steps", "--workers"):
        proc = run_in_process("fidelity.py", option, "0")
        assert proc.returncode != 0 and option in proc.stderr
    help_text = run_in_process("fidelity.py", "--help").stdout
    assert ".cache/transitions" in "".join(c for c in help_text if not c.isspace() and c != "│")  # the default


@pytest.mark.slow
def test_report_covers_both_models(tmp_path):
    report = fidelity_report(steps=8, walks=1, cache_dir=str(tmp_path))
    qs = report["quasi_static"]
    assert qs["kind"] == "quasi-static" and qs["pairs"]["pairs"] == 0  # the cache was empty before the run
    for g in CANONICAL_GAITS:
        assert report[g]["heading_physics_deg"] == qs[g]["heading_physics_deg"]  # the same physics rollout
        assert qs[g]["heading_model_deg"] != report[g]["heading_model_deg"]
    assert len(qs["random_walks"]["walks"]) == 1
    for g in SPEED_GAITS:  # the speed gaits on both models, without targets
        assert report[g]["headline_denominator"] == "centre_distance" and g not in report["targets"]["applies_to"]
        assert report[g]["centre_distance_m"] == qs[g]["centre_distance_m"]  # the same physics rollout
    assert qs["fastest"]["position_error_m"] > 0.5 * qs["fastest"]["centre_distance_m"]  # the model cannot walk it
    text = format_report(report)
    assert all(f"\n{g} " in text for g in SPEED_GAITS)
    assert "quasi-static model" in text and "per pair: no measured pairs" in text
    again = fidelity_report(steps=8, walks=1, cache_dir=str(tmp_path))
    assert again["quasi_static"]["pairs"]["pairs"] > 0  # now the first run's pairs are in the cache
    assert "correlation dx" in format_report(again)
