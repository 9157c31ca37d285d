"""The moving target's default path is the one issue 26's criteria choose (docs/algorithm.md section 0):
the committed candidate scores choose it, its posture-only optimum search passes every criterion, and a
robot that stands still on it is penalized by eq. (6)."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import torch

from envs.robot import RobotConfig
from envs.task import TaskConfig, adjusted_reward, observe_target, target_position
from qdsega_torch.evaluation.target_paths import MIN_IDLE_BEYOND, choose_path, feasible, path_criteria

ROOT = Path(__file__).resolve().parents[1]
PATH_KEYS = ("hold_steps", "target_speed", "sweep_deg")


def _committed(name: str) -> dict:
    return json.loads((ROOT / "docs/results" / name).read_text())


def test_the_committed_candidate_scores_choose_the_default_path():
    scores = _committed("moving_target_paths.json")
    chosen = choose_path(scores["rows"])
    default = TaskConfig()
    assert tuple(chosen[k] for k in PATH_KEYS) == tuple(getattr(default, k) for k in PATH_KEYS)
    assert all(row["feasible"] == feasible(row) for row in scores["rows"])  # the flags are today's criteria
    # a row scored before the stationary share beyond 45 deg was recorded cannot be chosen
    old = {**chosen, "physics": {**chosen["physics"], "stationary": {
        k: v for k, v in chosen["physics"]["stationary"].items() if k != "beyond_side_bin"}}}
    assert not feasible(old)


def test_the_posture_only_optimum_was_searched_on_the_default_path_and_every_criterion_passes():
    optimum = _committed("posture_optimum.json")
    default = TaskConfig()
    assert {k: optimum["task"][k] for k in PATH_KEYS} == {k: getattr(default, k) for k in PATH_KEYS}
    criteria = path_criteria(optimum["row"])
    assert criteria["all"] is True, {k: v for k, v in criteria.items() if k != "all" and not v["pass"]}
    earlier = path_criteria(_committed("posture_optimum-sweep45.json")["row"])
    assert earlier["all"] is False and earlier["stationary_beyond_side_bin"]["pass"] is False


def _idle_penalties(task: TaskConfig, side: int) -> tuple[int, int]:
    """A robot that stands still at the start pose (no settle): the steps after the hold whose eq. (1)-(6)
    reward is eq. (6)'s -100, and the steps counted."""
    head = RobotConfig().head_offset
    pose = torch.zeros(3, dtype=torch.float64)
    steps = torch.arange(100 + 1)
    targets = target_position(steps, torch.full_like(steps, side), head, task, kind="moving")
    distance, bearing = observe_target(pose.expand(len(steps), 3), targets.to(torch.float64), head, task)
    reward = adjusted_reward(distance[:-1], distance[1:], bearing[1:], torch.zeros(100, dtype=torch.bool), task)
    after = reward[task.hold_steps:]
    return int((after == task.stuck_penalty).sum()), int(after.numel())


def test_a_robot_that_stands_still_on_the_default_path_gets_eq6s_penalty():
    for side in (1, -1):
        penalized, counted = _idle_penalties(TaskConfig(), side)
        assert penalized >= MIN_IDLE_BEYOND / 100 * counted, (side, penalized, counted)
        # the earlier path parked the target at the bin's edge: standing still was nearly free
        earlier, _ = _idle_penalties(dataclasses.replace(TaskConfig(), sweep_deg=45.0), side)
        assert earlier < penalized / 4
