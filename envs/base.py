"""What the physics env and the model env share: options, specs, and the task step.

Both envs expose the same keys and specs, and both call :func:`task_outcome` for the step, which
calls :func:`envs.task.task_step` (the one implementation of the task step, shared with
QDSEGA's Q-learning), so targets, rewards and episode ends have one implementation.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from tensordict import TensorDict, TensorDictBase
from torchrl.data import Bounded, Categorical, Composite, MultiCategorical, Unbounded
from torchrl.envs import EnvBase

from .posture import NUM_GENE_VALUES, NUM_LEGS, validate_genes
from .robot import RobotConfig
from .task import Task, TaskConfig, is_stuck, task_step


@dataclass(frozen=True)
class EnvOptions:
    """Episode options common to :class:`LeggedRobotEnv` and :class:`PostureModelEnv` (validated on
    creation); the task itself is the env's :class:`envs.task.Task`."""

    max_steps: int = 100
    start_posture: tuple[int, ...] = (0,) * NUM_LEGS

    def validate(self) -> None:
        if not isinstance(self.max_steps, int) or isinstance(self.max_steps, bool) or self.max_steps <= 0:
            raise ValueError(f"max_steps must be a positive int, got {self.max_steps!r}")
        validate_genes(torch.as_tensor(self.start_posture), what="start_posture")


def make_options(max_steps, start_posture) -> EnvOptions:
    if start_posture is None:
        start_posture = (0,) * NUM_LEGS
    posture = validate_genes(torch.as_tensor(start_posture), what="start_posture")
    options = EnvOptions(max_steps, tuple(int(g) for g in posture.reshape(-1).tolist()))
    options.validate()
    return options


def make_task(
    task: Task | None, target: str | None, reward: str | None, task_config: TaskConfig | None, robot: RobotConfig,
) -> Task:
    """The env's :class:`envs.task.Task`: ``task`` as given, or one built from the keyword options
    (``target`` default ``"fixed"``, ``reward`` default ``"progress"``, ``task_config`` default
    :func:`envs.task.default_task` of the target) and the robot's head offset. A given ``task`` must
    be the only task option and have the robot's head offset."""
    if task is None:
        return Task.for_robot(robot, target="fixed" if target is None else target,
                              reward="progress" if reward is None else reward, config=task_config)
    if not isinstance(task, Task):
        raise ValueError(f"task must be an envs.task.Task, got {type(task).__name__}")
    given = [name for name, value in (("target", target), ("reward", reward), ("task_config", task_config))
             if value is not None]
    if given:
        raise ValueError(f"pass either task or {', '.join(given)}, not both (task already holds them)")
    if task.head_offset_m != robot.head_offset:
        raise ValueError(f"task.head_offset_m is {task.head_offset_m} m but the robot's head_offset is "
                         f"{robot.head_offset} m")
    return task


def build_specs(env: EnvBase) -> None:
    """Set the specs of a robot env with batch size ``env.batch_size``."""
    b = env.batch_size
    genes = MultiCategorical(nvec=[NUM_GENE_VALUES] * NUM_LEGS, shape=(*b, NUM_LEGS), dtype=torch.int64)
    env.action_spec = genes.clone()
    env.observation_spec = Composite(
        posture=genes.clone(),
        pose=Unbounded(shape=(*b, 3), dtype=torch.float32),
        target_position=Unbounded(shape=(*b, 2), dtype=torch.float32),
        target_distance=Unbounded(shape=(*b, 1), dtype=torch.float32),
        target_bearing=Bounded(low=-180.0, high=180.0, shape=(*b, 1), dtype=torch.float32),
        target_side=Bounded(low=-1, high=1, shape=(*b, 1), dtype=torch.int64),
        stuck=Categorical(2, shape=(*b, 1), dtype=torch.bool),
        step_index=Bounded(low=0, high=env.options.max_steps, shape=(*b, 1), dtype=torch.int64),
        shape=b,
    )
    env.reward_spec = Unbounded(shape=(*b, 1), dtype=torch.float32)
    env.done_spec = Composite(
        done=Categorical(2, shape=(*b, 1), dtype=torch.bool),
        terminated=Categorical(2, shape=(*b, 1), dtype=torch.bool),
        truncated=Categorical(2, shape=(*b, 1), dtype=torch.bool),
        shape=b,
    )


def check_action(action: torch.Tensor, batch_size: torch.Size) -> torch.Tensor:
    """Validate an action tensor of genes; raise a ValueError naming the shape or the leg."""
    expected = (*batch_size, NUM_LEGS)
    if tuple(action.shape) != expected:
        raise ValueError(f"action must have shape {expected} (one gene in 0..3 per leg), got {tuple(action.shape)}")
    return validate_genes(action, what="action")


def check_target_side(side: torch.Tensor) -> torch.Tensor:
    """A reset's chosen ``target_side`` (+1 left, -1 right, any shape) as int64, or a ValueError."""
    if not bool(((side == 1) | (side == -1)).all()):
        raise ValueError(f"target_side must be +1 (left) or -1 (right), got {side.tolist()}")
    return side.to(torch.int64)


def start_yaw(tensordict, batch_size: tuple) -> float | torch.Tensor:
    """A reset's optional ``"start_yaw"`` (rad, finite): a float for an unbatched env, ``[B]`` float64
    for a batch; 0 when the reset tensordict has none."""
    if tensordict is None or "start_yaw" not in tensordict.keys():
        return 0.0 if not batch_size else torch.zeros(tuple(batch_size), dtype=torch.float64)
    yaw = tensordict["start_yaw"].detach().cpu().to(torch.float64)
    if not bool(torch.isfinite(yaw).all()):
        raise ValueError(f"start_yaw must be finite (rad), got {yaw.tolist()}")
    if not batch_size:
        return float(yaw.reshape(()))
    return yaw.reshape(tuple(batch_size))


def seeded_generator(seed: int | None) -> torch.Generator:
    """The CPU generator an env draws its target sides from (``seed`` None: seed 0)."""
    return torch.Generator().manual_seed(int(seed) if seed is not None else 0)


def _entries(
    pose: torch.Tensor, posture: torch.Tensor, step: torch.Tensor, side: torch.Tensor, stuck: torch.Tensor,
    target_xy: torch.Tensor, distance: torch.Tensor, bearing: torch.Tensor,
) -> dict[str, torch.Tensor]:
    """The observation entries of a robot at ``pose`` after ``step`` steps (the target where it is then).

    ``"_distance"`` is at full precision (the next step's reward needs it); it is popped before an
    env returns.
    """
    return {
        "posture": posture,
        "pose": pose.to(torch.float32),
        "target_position": target_xy.to(torch.float32),
        "target_distance": distance.unsqueeze(-1).to(torch.float32),
        "target_bearing": bearing.unsqueeze(-1).to(torch.float32),
        "target_side": side.unsqueeze(-1),
        "stuck": stuck.unsqueeze(-1),
        "step_index": step.unsqueeze(-1),
        "_distance": distance,
    }


def initial_observation(
    pose: torch.Tensor, posture: torch.Tensor, side: torch.Tensor, *, task: Task,
) -> dict[str, torch.Tensor]:
    """Observation entries at step 0 (the target as it is at the start)."""
    step = torch.zeros(side.shape, dtype=torch.int64, device=pose.device)
    not_stuck = torch.zeros(side.shape, dtype=torch.bool, device=pose.device)
    target_xy = task.target_at(step, side).to(pose)
    distance, bearing = task.observe(pose, target_xy)
    return _entries(pose, posture, step, side, not_stuck, target_xy, distance, bearing)


def task_outcome(
    pose: torch.Tensor, posture: torch.Tensor, prev_distance: torch.Tensor, step_index: torch.Tensor,
    side: torch.Tensor, belly_contact: torch.Tensor, fallen: torch.Tensor, *, delta: torch.Tensor | None = None,
    options: EnvOptions, task: Task,
) -> dict[str, torch.Tensor]:
    """Everything an env step returns (batched, ``[...]`` inputs), by :func:`envs.task.task_step`.

    ``pose`` is the pose before the step when ``delta`` (its body-frame motion, the model env) is
    given, else the pose after it (the physics env). ``step_index`` counts the steps taken before
    this one, so the target is observed where it is after this step (``step_index + 1``).
    """
    step = step_index + 1
    stuck = is_stuck(belly_contact, fallen)
    target_xy = task.target_at(step, side).to(pose)
    outcome = task_step(pose, target_xy, prev_distance, stuck, fallen, delta=delta, task=task)
    terminated = outcome.terminated
    truncated = (step >= options.max_steps) & ~terminated
    out = _entries(outcome.pose, posture, step, side, stuck, target_xy, outcome.distance, outcome.bearing)
    out.update(
        reward=outcome.reward.unsqueeze(-1).to(torch.float32),
        terminated=terminated.unsqueeze(-1),
        truncated=truncated.unsqueeze(-1),
        done=(terminated | truncated).unsqueeze(-1),
    )
    return out


def as_tensordict(entries: dict[str, torch.Tensor], batch_size, device) -> TensorDictBase:
    return TensorDict(entries, batch_size=batch_size, device=device)
