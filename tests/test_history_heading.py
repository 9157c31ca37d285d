"""envs/transitions/history.py and heading.py: order-k physics (its two ends are the measured pair and full
physics, bit for bit), the heading it is settled at, and PyBullet's world-heading dependence (a square's
symmetry, not a circle's), with their formatters and recipe options."""

import math

import numpy as np
import pytest
import torch

from envs.gaits import gait_sequence
from envs.robot import LeggedRobot, RobotConfig
from envs.transitions.fidelity import physics_rollout
from envs.transitions.heading import (
    format_heading_walks, format_pair_heading_errors, heading_walks, pair_heading_errors, random_pairs,
)
from envs.transitions.history import format_history_walks, history_walks, order_k_motions
from envs.transitions.measured_model import PostureTransitionModel
from envs.frames import relative


@pytest.fixture(scope="module")
def robot():
    r = LeggedRobot(RobotConfig())
    yield r
    r.close()


def _rollout_motions(robot, seq, start):
    poses = torch.as_tensor(physics_rollout(robot, seq, start)["poses"])
    return relative(poses[:-1], poses[1:]).numpy()


def test_order_covering_the_whole_history_is_full_physics_bit_for_bit(robot):
    seq, start = gait_sequence("wave3", 5), np.zeros(12, dtype=np.int64)
    full = _rollout_motions(robot, seq, start)
    assert np.array_equal(order_k_motions(robot, seq, start, 5), full)
    assert np.array_equal(order_k_motions(robot, seq, start, 50), full)
    # a shorter history is another robot: its last steps differ
    assert not np.array_equal(order_k_motions(robot, seq, start, 1), full)


def test_order_one_is_the_measured_pair(robot):
    seq, start = gait_sequence("fastest", 3), np.zeros(12, dtype=np.int64)
    src = torch.cat([torch.zeros(1, 12, dtype=torch.int64), seq[:-1]])
    with PostureTransitionModel(workers=1, private_cache=True) as measured:
        pairs = measured(src, seq)["delta"].to(torch.float64).numpy()
    motions = order_k_motions(robot, seq, start, 1)
    np.testing.assert_allclose(motions, pairs, rtol=0, atol=1e-6)  # the store keeps float32


def test_headings_settle_each_history_where_it_is_told(robot):
    seq, start = gait_sequence("spin_left", 3), np.zeros(12, dtype=np.int64)
    plain = order_k_motions(robot, seq, start, 1)
    assert np.array_equal(order_k_motions(robot, seq, start, 1, headings=np.zeros(4)), plain)
    # a quarter turn is the world's symmetry: the same motions up to float noise
    np.testing.assert_allclose(order_k_motions(robot, seq, start, 1, headings=np.full(4, math.pi / 2)), plain,
                               atol=2e-4)
    assert np.abs(order_k_motions(robot, seq, start, 1, headings=np.full(4, math.pi / 4)) - plain).max() > 1e-3
    with pytest.raises(ValueError, match="4 finite yaws"):
        order_k_motions(robot, seq, start, 1, headings=np.zeros(3))
    with pytest.raises(ValueError, match="int >= 1"):
        order_k_motions(robot, seq, start, 0)


def test_a_cache_measures_each_history_once(robot):
    seq, start = gait_sequence("forward", 12), np.zeros(12, dtype=np.int64)
    cache = {}
    first = order_k_motions(robot, seq, start, 2, cache=cache)
    # a 4-posture cycle from the start: 1 history from the start, then at most 4 distinct (prev, src, dst)
    assert len(cache) <= 1 + 4 + 1
    assert np.array_equal(order_k_motions(robot, seq, start, 2, cache=cache), first)


def test_history_walks_names_every_order_and_formats_the_gaps(robot):
    table = history_walks(robot, ["wave3"], steps=4, orders=[1, 4], heading_orders=[1])
    row = table["wave3"]
    assert list(row) == ["order 1", "order 4", "order 1 at heading", "full physics"]
    assert row["order 4"] == row["full physics"]  # 4 steps of history is the whole walk
    text = format_history_walks(table, steps=4)
    assert "| wave3 |" in text and "order 1 at heading" in text
    with pytest.raises(ValueError, match="at least one order"):
        history_walks(robot, ["wave3"], steps=4, orders=[], heading_orders=[])


def test_pybullet_friction_has_a_square_symmetry_not_a_circle(robot):
    """The documented finding (docs/robot.md, "Physics is not rotation invariant"): a pair measured facing
    90 deg repeats the pair facing 0 deg, facing 45 deg it does not. If a PyBullet release makes contact
    friction isotropic this fails, and the docs and the models' heading caveat are stale."""
    src, dst = random_pairs(3, seed=0)
    report = pair_heading_errors(robot, src, dst, headings_deg=(0, 45, 90))
    rows = report["rows"]
    assert rows["0"]["dx_mae_mm"] == 0.0
    assert rows["90"]["dx_mae_mm"] < 0.1 and rows["90"]["dyaw_mae_deg"] < 0.05
    assert rows["45"]["dx_mae_mm"] > 10 * rows["90"]["dx_mae_mm"] + 0.5
    assert "| 45 |" in format_pair_heading_errors(report)
    walks = heading_walks(robot, ["fastest"], steps=3, headings_deg=(0, 90))
    assert walks["fastest"]["0"]["forward_m"] == pytest.approx(walks["fastest"]["90"]["forward_m"], abs=1e-4)
    assert "| fastest |" in format_heading_walks(walks, steps=3)


def test_random_pairs_are_seeded_and_checked():
    a, b = random_pairs(5, seed=3)
    assert a.shape == b.shape == (5, 12) and int(a.max()) <= 3 and int(a.min()) >= 0
    assert torch.equal(random_pairs(5, seed=3)[0], a) and not torch.equal(random_pairs(5, seed=4)[0], a)
    with pytest.raises(ValueError, match="count"):
        random_pairs(0, seed=0)


def test_fidelity_recipe_checks_the_history_and_heading_options():
    from recipes.fidelity import Args

    with pytest.raises(ValueError, match="choose one of"):
        Args(history=True, heading=True).validate()
    with pytest.raises(ValueError, match="history-orders"):
        Args(history=True, history_orders="1,x").validate()
    with pytest.raises(ValueError, match="history-heading-orders"):
        Args(history=True, history_heading_orders="0").validate()
    with pytest.raises(ValueError, match="heading-pairs"):
        Args(heading=True, heading_pairs=0).validate()
    args = Args(history=True, history_orders="1,2", history_heading_orders="").validate()
    assert args.orders() == [1, 2] and args.heading_orders() == []


# ------------------------------------------------------------------ the body heading frame
@pytest.fixture(scope="module")
def body_robot():
    r = LeggedRobot(RobotConfig(), heading_frame="body")
    yield r
    r.close()


def test_the_body_frame_walks_the_same_whatever_the_world_heading(robot, body_robot):
    walks = heading_walks(body_robot, ["spin_left"], steps=6, headings_deg=(0, 30, 45))["spin_left"]
    for h in ("30", "45"):  # the same simulation; only the composition into the world rounds differently
        assert walks[h] == pytest.approx(walks["0"], abs=1e-9)
    world = heading_walks(robot, ["spin_left"], steps=6, headings_deg=(0, 45))["spin_left"]
    assert world["0"]["heading_deg"] != pytest.approx(world["45"]["heading_deg"], abs=0.5)


def test_the_body_frame_reports_the_world_pose_and_keeps_the_measured_pairs(robot, body_robot):
    seq, start = gait_sequence("fastest", 4), np.zeros(12, dtype=np.int64)
    # its steps from a settle are the measured pairs, bit for bit (no turn before a step's first substep)
    assert np.array_equal(order_k_motions(body_robot, seq, start, 1), order_k_motions(robot, seq, start, 1))
    yaw = math.radians(30.0)
    body_robot.reset(start, pose=(1.0, 2.0, yaw))
    x, y, facing = body_robot.pose()
    assert (x, y) == pytest.approx((1.0, 2.0), abs=5e-3) and facing == pytest.approx(yaw, abs=math.radians(1.0))
    for genes in seq.numpy():
        info = body_robot.step_posture(genes)
        assert abs(body_robot._sim_pose()[2]) < 1e-6  # the simulation faces +x (up to the quaternion's rounding)
        assert info.pose_after == pytest.approx(body_robot.pose(), abs=1e-12)
    x1, y1, _ = body_robot.pose()
    moved = math.atan2(y1 - y, x1 - x)
    assert math.hypot(x1 - x, y1 - y) > 0.03 and moved == pytest.approx(yaw, abs=math.radians(5.0))


def test_the_heading_frame_is_checked():
    from envs import LeggedRobotEnv

    with pytest.raises(ValueError, match="heading_frame must be one of"):
        LeggedRobot(RobotConfig(), heading_frame="sim")
    with pytest.raises(ValueError, match="heading_frame must be one of"):
        LeggedRobotEnv(heading_frame="x")


def test_the_physics_env_in_the_body_frame_keeps_its_specs():
    from torchrl.envs.utils import check_env_specs

    from envs import LeggedRobotEnv

    env = LeggedRobotEnv(target="moving", reward="adjusted", max_steps=3, heading_frame="body", seed=0)
    try:
        check_env_specs(env, seed=0)
        assert env.heading_frame == "body" and env.robot.heading_frame == "body"
    finally:
        env.close()


def test_oracle_turns_set_each_step_beside_its_pairs(robot):
    from envs import LeggedRobotEnv
    from qdsega_torch.evaluation.heading_turns import format_oracle_turns, oracle_turns
    from qdsega_torch.evaluation.measures import rollout_physics

    env = LeggedRobotEnv(target="moving", reward="adjusted", max_steps=4)
    try:
        def rollout(policy, start, *, target, side, start_yaw_deg):
            assert target == "moving"
            return rollout_physics(env, policy, start, side, start_yaw_deg=start_yaw_deg)

        report = oracle_turns(robot, episodes=2, seed=0, rollout=rollout, models=["pair", "pair at heading"])
    finally:
        env.close()
    assert report["heading_frame"] == "world" and report["models"] == ["pair", "pair at heading"]
    assert [r["steps"] for r in report["episodes"]] == [4, 4] and {r["side"] for r in report["episodes"]} == {1, -1}
    first = report["episodes"][0]
    # a pair facing +x and the same pair facing where the robot faced (the start yaw, a few deg) are measured apart
    assert first["yaw_pair_deg"] != first["yaw_pair_at_heading_deg"]
    assert set(report["forward_ratio"]) == {"pair", "pair at heading"}
    assert "pairs facing where the robot faced" in format_oracle_turns(report)
    with pytest.raises(ValueError, match="models must name"):
        oracle_turns(robot, episodes=1, seed=0, models=["order 9"])
    with pytest.raises(ValueError, match="episodes"):
        oracle_turns(robot, episodes=0, seed=0)


def test_heading_frame_replays_repeat_the_recorded_replay_and_add_the_body_frame():
    from qdsega_torch.evaluation.measures import physics_replays
    from qdsega_torch.evaluation.replay_gap import heading_frame_replays

    g = torch.Generator().manual_seed(0)
    population = torch.randint(0, 4, (1, 3, 12), generator=g)
    population[0, 0] = 0  # the start individual: all down-front
    q_table = torch.rand(1, 3, 3, generator=g, dtype=torch.float64)
    world = physics_replays(population, q_table)
    state = {"configs": {"proposed": {"qdsega": {"population": population, "q_table": q_table}}}}
    results = {"methods": {"proposed": {"final_physics_gain": world["gain"], "final_model_gain": [10.0]}}}
    report = heading_frame_replays(results, state, run="synthetic")
    m = report["methods"]["proposed"]
    assert m["world"] == world and m["experiments"] == 1
    assert m["replay_ratio"]["world"]["per_experiment"] == [pytest.approx(world["gain"][0] / 10.0)]
    assert m["body_minus_world_gain"]["mean"] == pytest.approx(m["body"]["gain"][0] - world["gain"][0], abs=1e-4)
    results["methods"]["proposed"]["final_physics_gain"] = [world["gain"][0] + 1.0]
    with pytest.raises(ValueError, match="differs from the run's"):
        heading_frame_replays(results, state, run="synthetic")
