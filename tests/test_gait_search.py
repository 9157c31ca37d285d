"""envs.searches.gait_search and recipes/gait_search.py: the wave-gait family, the measures, fastest_cycle()
against the canonical gait (quasi-static model, full physics, physics-measured transitions), the
recipe end to end (slow)."""

import json

import pytest
from recipe_helpers import run_in_process, run_recipe
import torch

from envs.transitions.fidelity import model_rollout
from envs.searches.gait_search import (
    canonical_cycle, compact, cycle_sequence, measure_cycle, model_cycle, model_cycles, periodic_part, rank_key,
    trajectory_metrics, wave_family,
)
from envs.gaits import GAITS, fastest_cycle, forward_cycle, gait_sequence, wave_cycle
from envs.posture import posture_index
from envs.transitions.quasi_static import QuasiStaticModel

WAVE3 = dict(phases=3, phase_map=(1, 1, 0), leg_cycle=(0, 1, 2))


def test_wave_cycle_is_the_documented_formula():
    cycle = wave_cycle(**WAVE3)
    assert cycle.shape == (3, 12) and cycle.dtype == torch.int64
    for t in range(3):
        for leg in range(12):
            assert int(cycle[t, leg]) == (t + leg // 2 + leg % 2) % 3  # the 3-phase wave, phase row + side
    # the canonical forward gait is a 4-phase wave; a function phase map equals its (a, b, c) form
    assert torch.equal(wave_cycle(phases=4, phase_map=(2, 2, 0), leg_cycle=(0, 1, 3, 2)), forward_cycle())
    assert torch.equal(wave_cycle(phases=3, phase_map=lambda r, s: 2 * r + s + 1, leg_cycle=(0, 1, 2)),
                       wave_cycle(phases=3, phase_map=(2, 1, 1), leg_cycle=(0, 1, 2)))
    # the offset c only rotates the cycle
    assert torch.equal(wave_cycle(phases=3, phase_map=(1, 1, 1), leg_cycle=(0, 1, 2)), cycle.roll(-1, dims=0))


@pytest.mark.parametrize("kwargs,match", [
    (dict(phases=0, phase_map=(1, 0, 0), leg_cycle=()), "phases"),
    (dict(phases=3, phase_map=(1, 0, 0), leg_cycle=(0, 1)), "leg_cycle must have phases = 3"),
    (dict(phases=2, phase_map=(1, 0, 0), leg_cycle=(0, 4)), "0..3"),
    (dict(phases=2, phase_map=(1, 0), leg_cycle=(0, 1)), "phase_map"),
])
def test_wave_cycle_errors_name_the_option(kwargs, match):
    with pytest.raises(ValueError, match=match):
        wave_cycle(**kwargs)


def test_canonical_cycle_up_to_rotation_and_repetition():
    cycle = wave_cycle(**WAVE3)
    rep = canonical_cycle(cycle)
    for r in range(3):
        assert torch.equal(canonical_cycle(cycle.roll(r, dims=0)), rep)
    assert posture_index(rep)[0] == posture_index(cycle).min()
    assert torch.equal(canonical_cycle(torch.cat([cycle, cycle])), rep)  # [A B C A B C] -> [A B C]
    assert canonical_cycle(cycle[:1].expand(4, 12)).shape == (1, 12)


def test_wave_family_is_distinct_and_complete():
    family = wave_family(phases=(2, 3))
    keys = [tuple(posture_index(g["cycle"]).tolist()) for g in family]
    assert len(keys) == len(set(keys)) == 204  # 24 (k = 2) + 180 (k = 3)
    for g in family:
        c = g["cycle"]
        assert c.dtype == torch.int64 and c.shape[1] == 12 and 2 <= c.shape[0] <= g["phases"]
        assert int(c.min()) >= 0 and int(c.max()) <= 3
        assert torch.equal(canonical_cycle(c), c)
        assert torch.equal(canonical_cycle(wave_cycle(phases=g["phases"], phase_map=g["phase_map"],
                                                      leg_cycle=g["leg_cycle"])), c)
    wave3 = tuple(posture_index(canonical_cycle(wave_cycle(**WAVE3))).tolist())
    assert wave3 in set(keys)
    k4 = {tuple(posture_index(g["cycle"]).tolist()) for g in wave_family(phases=(4,))}
    assert tuple(posture_index(canonical_cycle(forward_cycle())).tolist()) in k4
    assert tuple(posture_index(canonical_cycle(fastest_cycle())).tolist()) in k4
    with pytest.raises(ValueError, match="phases must be ints in 2..6"):
        wave_family(phases=(1,))


def test_model_cycles_equals_model_rollout_of_the_sequence():
    qs = QuasiStaticModel()
    cycles = [forward_cycle(), wave_cycle(**WAVE3), wave_cycle(phases=2, phase_map=(1, 0, 0), leg_cycle=(0, 1))]
    batched = model_cycles(cycles, qs, steps=37)
    for cycle, got in zip(cycles, batched):
        seq = cycle_sequence(cycle, 37)
        out = model_rollout(qs, seq, torch.zeros(12, dtype=torch.int64), (0.0, 0.0, 0.0))
        want = trajectory_metrics(out["poses"], out["stuck"])
        assert got == pytest.approx(want, abs=1e-12)
        assert model_cycle(cycle, qs, 37) == pytest.approx(want, abs=1e-12)


def test_trajectory_metrics_and_rank_key():
    poses = [(0.0, 0.0, 0.0), (0.3, 0.4, 0.1), (-0.6, 0.8, 0.2)]
    m = trajectory_metrics(poses, [False, True])
    assert m["distance_m"] == pytest.approx(1.0) and m["forward_m"] == pytest.approx(-0.6)
    assert m["lateral_m"] == pytest.approx(0.8) and m["stuck_steps"] == 1
    assert m["yaw_deg"] == pytest.approx(11.459, abs=1e-3)
    fast_back = dict(distance_m=1.4, forward_m=-1.4, yaw_deg=0.0, stuck_steps=0)
    slow = dict(distance_m=0.5, forward_m=0.5, yaw_deg=0.0, stuck_steps=0)
    turning = dict(distance_m=1.0, forward_m=1.0, yaw_deg=40.0, stuck_steps=0)
    ranked = sorted([fast_back, turning, slow], key=lambda x: rank_key(x, max_yaw_deg=15))
    assert ranked == [slow, fast_back, turning]  # forward first; a turning gait after every straight one


def test_periodic_part():
    assert periodic_part([7, 1, 2, 3, 1, 2, 3, 1]) == (1, 3)
    assert periodic_part([4, 4, 4]) == (0, 1)
    assert periodic_part([0, 5, 6, 5]) == (1, 2)
    assert periodic_part([0, 1, 2]) == (3, 0)


def test_fastest_is_a_named_gait():
    assert GAITS["fastest"] is fastest_cycle
    cycle = fastest_cycle()
    assert cycle.shape == (4, 12) and cycle.dtype == torch.int64
    assert torch.equal(gait_sequence("fastest", 9), cycle[torch.arange(9) % 4])
    assert compact(cycle) == "233132132331/132331321323/321323313213/313213233132"


def test_quasi_static_model_cannot_see_the_fastest_gaits_push():
    """The quasi-static model moves the body by its stance legs (down before and after a step); the
    fastest gait pushes with landing legs only, so the model calls it still (docs/robot.md, "The
    fastest gaits"), while it does see the 3-phase wave, the fastest stance-stroke gait, beat the
    canonical gait. A change to the model that lets landing legs push fails the first assertion."""
    qs = QuasiStaticModel()
    fastest, forward, wave3 = model_cycles([fastest_cycle(), forward_cycle(), wave_cycle(**WAVE3)], qs)
    assert fastest["distance_m"] < 0.05 and fastest["stuck_steps"] == 0
    assert wave3["forward_m"] > 1.5 * forward["forward_m"] > 0.5


@pytest.mark.slow
def test_fastest_cycle_beats_the_canonical_gait_in_physics():
    fastest, forward = measure_cycle(fastest_cycle()), measure_cycle(forward_cycle())
    assert forward["forward_m"] == pytest.approx(0.544, abs=0.01)
    assert fastest["forward_m"] >= 0.948  # the 3-phase wave, phase row + side
    assert fastest["forward_m"] > 2.5 * forward["forward_m"]
    assert abs(fastest["yaw_deg"]) < 5 and fastest["stuck_steps"] == 0


@pytest.mark.slow
def test_fastest_cycle_beats_the_canonical_gait_on_measured_transitions(tmp_path):
    from envs.transitions.measured_model import PostureTransitionModel

    with PostureTransitionModel(cache_dir=tmp_path, private_cache=True) as model:
        fastest, forward = model_cycles([fastest_cycle(), forward_cycle()], model)
        assert model.misses == 10  # 5 distinct pairs each, measured
    assert fastest["forward_m"] > 2 * forward["forward_m"] > 1.0
    assert abs(fastest["yaw_deg"]) < 5 and fastest["stuck_steps"] == 0


def test_recipe_rejects_bad_options(tmp_path):
    for option, message in ((["--screen", "exact"], "--screen must be one of physics, quasi-static"),
                            (["--qdsega-target-m", "0"], "--qdsega-target-m must be > 0")):
        proc = run_in_process("gait_search.py", "--out", tmp_path / "x", *option)
        assert proc.returncode != 0 and message in proc.stderr


@pytest.mark.slow
def test_recipe_end_to_end_smallest(tmp_path):
    out = tmp_path / "run"
    proc = run_recipe("gait_search.py", "--out", out, "--phases", "2", "--measure", "2", "--qdsega-model",
                      "quasi-static", "--qdsega-population", "8", "--qdsega-trials", "50", "--qdsega-generations", "1",
                      "--qdsega-experiments", "1", "--cache-dir", tmp_path / "cache")
    saved = json.loads((out / "results.json").read_text())
    gaits = saved["search"]["gaits"]
    assert saved["search"]["family_size"] == 24 and len(gaits) == 5  # 2 searched + forward, wave3, fastest
    names = [g.get("alias", g["name"]) for g in gaits]
    assert names[0] == "fastest_cycle" and "forward" in names and "wave3" in names
    forwards = [g["physics"]["forward_m"] for g in gaits]
    assert forwards == sorted(forwards, reverse=True)  # all straight here: ranked by physics forward distance
    for g in gaits:
        assert {"physics", "physics_model", "quasi_static"} <= set(g)
        assert len(g["cycle"][0]) == 12
    e = saved["qdsega"]["experiments"][0]
    assert e["replay"]["distance_m"] > 0 and f"{e['model_gain_units']} units" in proc.stdout  # saved = printed
    assert saved["qdsega"]["task"]["unit_m"] == pytest.approx(0.435 / 40)
    printed = proc.stdout
    assert "fastest_cycle" in printed and "233132132331/" in printed and "QDSEGA 0" in printed
