"""The reference controllers do what their names say, on the model env and in physics."""

import pytest
import torch
from tensordict import TensorDict

from envs import LeggedRobotEnv, PostureModelEnv, PostureTransitionModel
from envs.gaits import (
    GAITS, fastest_cycle, forward_cycle, spin_left_cycle, spin_right_cycle, turn_left_cycle, turn_right_cycle, wave_cycle,
)
from qdsega_torch.evaluation.references import (
    ORACLE_GAITS, REFERENCES, STRAIGHT_GAIT, OracleActor, evaluate_references, reference_policy,
)

ZERO = torch.zeros(12, dtype=torch.int64)


@pytest.fixture(scope="module")
def model():
    m = PostureTransitionModel(workers=1)
    yield m
    m.close()


def model_env(model, batch, steps, **kw):
    return PostureModelEnv(batch, model=model, target="moving", reward="adjusted", max_steps=steps, **kw)


def rollout(env, policy, sides):
    reset = env.reset(TensorDict({"target_side": torch.tensor(sides).reshape(-1, 1)}, [len(sides)]))
    return env.rollout(env.options.max_steps, policy, auto_reset=False, tensordict=reset, break_when_any_done=False)


def test_stationary_never_changes_posture(model):
    td = rollout(model_env(model, 2, 8), reference_policy("stationary"), [1, -1])
    assert (td["action"] == ZERO).all() and (td["next", "posture"] == ZERO).all()
    # it does not walk away: the model only composes the 0 -> 0 pair's settle residue (~0.3 mm a step)
    assert td["next", "pose"][..., :2].abs().max() < 0.005


def test_straight_plays_the_fastest_gait_whatever_the_target(model):
    td = rollout(model_env(model, 2, 8), reference_policy("straight"), [1, -1])
    expected = fastest_cycle()[torch.arange(8) % 4]
    assert (td["action"] == expected.expand(2, 8, 12)).all()


def test_random_is_uniform_genes_and_seeded():
    td = TensorDict({"posture": torch.zeros(64, 12, dtype=torch.int64)}, [64])
    draw = lambda seed: reference_policy("random", seed=seed)(td.clone())["action"]  # noqa: E731
    a, b, c = draw(3), draw(3), draw(4)
    assert torch.equal(a, b) and not torch.equal(a, c)
    assert a.dtype == torch.int64 and set(a.unique().tolist()) == {0, 1, 2, 3}
    policy = reference_policy("random", seed=3)
    first, second = policy(td.clone())["action"], policy(td.clone())["action"]
    assert not torch.equal(first, second)  # a new draw each step


def oracle_td(bearing, step, posture):
    return TensorDict({"target_bearing": torch.tensor([[float(bearing)]]), "step_index": torch.tensor([[step]]),
                       "posture": posture.reshape(1, 12)}, [1])


def test_the_oracle_and_the_straight_walker_use_the_named_fastest_gaits():
    assert ORACLE_GAITS == ("spin_left", "fastest", "spin_right") and STRAIGHT_GAIT == "fastest"
    oracle = reference_policy("oracle").module
    assert torch.equal(oracle.cycles, torch.stack((spin_left_cycle(), fastest_cycle(), spin_right_cycle())))
    assert torch.equal(reference_policy("straight").module.cycle, fastest_cycle())
    # the spins are fast straight waves with one side stepping backwards (the swing bit inverted)
    left = torch.tensor([leg % 2 == 0 for leg in range(12)]).to(torch.int64).expand(4, 12)
    wave = lambda cycle: wave_cycle(phases=4, phase_map=(3, 2, 0), leg_cycle=cycle)  # noqa: E731
    assert torch.equal(spin_left_cycle() ^ wave((1, 2, 3, 2)), left)
    assert torch.equal(spin_right_cycle() ^ wave((1, 2, 2, 2)), 1 - left)
    with pytest.raises(ValueError, match="one length"):
        OracleActor(gaits=("spin_left", "wave3", "spin_right"))
    with pytest.raises(ValueError, match="gaits must be 3 names"):
        OracleActor(gaits=("spin_left", "nope", "spin_right"))
    assert set(ORACLE_GAITS) <= set(GAITS)


def test_oracle_picks_the_gait_by_bearing_at_a_cycle_start_and_keeps_it():
    # the canonical gaits, whose postures the assertions below name
    policy = reference_policy("oracle", oracle_gaits=("turn_left", "forward", "turn_right"))  # turns past 7.5 deg
    act = lambda bearing, step, posture=ZERO: policy(oracle_td(bearing, step, posture))["action"][0]  # noqa: E731
    assert torch.equal(act(30.0, 0), turn_left_cycle()[0])
    assert torch.equal(act(-30.0, 4), turn_right_cycle()[0])
    assert torch.equal(act(5.0, 8), forward_cycle()[0])
    assert torch.equal(act(7.6, 0), turn_left_cycle()[0]) and torch.equal(act(7.5, 0), forward_cycle()[0])
    # mid-cycle the gait of the current posture goes on, whatever the bearing says now
    assert torch.equal(act(-30.0, 1, turn_left_cycle()[0]), turn_left_cycle()[1])
    assert torch.equal(act(30.0, 3, forward_cycle()[2]), forward_cycle()[3])
    # a posture of no gait (a start posture) mid-cycle: chosen by the bearing
    assert torch.equal(act(-30.0, 2, ZERO), turn_right_cycle()[2])
    with pytest.raises(ValueError, match="turn_deg"):
        OracleActor(turn_deg=-1.0)


def test_oracle_turns_toward_a_target_on_its_left_and_on_its_right(model):
    td = rollout(model_env(model, 2, 48), reference_policy("oracle"), [1, -1])
    yaw = td["next", "pose"][:, -1, 2]
    assert yaw[0] > 0.2 and yaw[1] < -0.2  # radians: counter-clockwise toward the left target
    final_bearing = td["next", "target_bearing"][:, -1, 0].abs()
    assert (final_bearing <= 15.0).all()


def test_unknown_reference_names_the_choices():
    with pytest.raises(ValueError, match="stationary, straight, random, oracle"):
        reference_policy("lazy")


def test_evaluate_references_on_the_model_has_a_learned_controllers_structure(model):
    factory = lambda b, start: model_env(model, b, 40, start_posture=start.tolist())  # noqa: E731
    out = evaluate_references(physics_env=None, model_env_factory=factory, episodes=2, hold_steps=5,
                              names=("stationary", "oracle"))
    assert list(out) == ["stationary", "oracle"]
    for summary in out.values():
        m = summary["model"]
        assert {"left", "ahead", "right", "max_gain", "max_gain_std", "episodes"} <= set(m)
        assert m["left"] + m["ahead"] + m["right"] == pytest.approx(100.0, abs=0.05) and m["episodes"] == 2
    assert out["stationary"]["model"]["max_gain"] == pytest.approx(0.0, abs=0.05)  # the target circles its head
    assert out["oracle"]["model"]["ahead"] > out["stationary"]["model"]["ahead"]
    assert REFERENCES == ("stationary", "straight", "random", "oracle")


@pytest.mark.slow
def test_in_physics_the_oracle_keeps_the_target_ahead_far_more_than_standing_still(model):
    env = LeggedRobotEnv(target="moving", reward="adjusted")
    factory = lambda b, start: model_env(model, b, 100, start_posture=start.tolist())  # noqa: E731
    out = evaluate_references(physics_env=env, model_env_factory=factory, episodes=2,
                              hold_steps=env.task_config.hold_steps, names=("stationary", "oracle"))
    env.close()
    stationary, oracle = out["stationary"], out["oracle"]
    # measured on this path: 88.4 % vs 21.6 % Ahead, max gain 12.75 vs 0 (docs/algorithm.md section 0)
    assert oracle["ahead"] >= stationary["ahead"] + 40.0
    assert oracle["max_gain"] >= stationary["max_gain"] + 8.0
