"""``PostureModelEnv``: B robots stepped by composing posture transitions measured in PyBullet.

Each step looks up the body-frame motion of (current posture -> commanded posture) in a
:class:`~envs.transitions.measured_model.PostureTransitionModel` (measuring it in physics on first use) and
composes it onto the robot's pose: tensor math, no physics on the hot path. Keys, specs, targets
and rewards are those of :class:`~envs.physics_env.LeggedRobotEnv` (both call
:func:`envs.base.task_outcome`, hence :func:`envs.task.task_step`).

The env is stateless in the TorchRL sense: a step reads the robot's posture, pose, step index,
target side and distance from the input tensordict, so partial resets and ``set_state`` work.
"""

from __future__ import annotations

from typing import Sequence

import torch
from tensordict import TensorDictBase
from torchrl.envs import EnvBase

from .base import (
    as_tensordict, build_specs, check_action, check_target_side, initial_observation, make_options, make_task,
    seeded_generator, start_yaw, task_outcome,
)
from .robot import RobotConfig
from .task import Task, TaskConfig, TaskHolder, sample_target_side
from .transitions.protocol import TransitionModel


class PostureModelEnv(EnvBase, TaskHolder):
    """``batch_size=[B]`` robots on the posture-transition model; CPU or CUDA (``device=``).

    Args:
        batch_size: B, the number of robots (an int or a 1-element sequence).
        model: the transition model (:class:`envs.transitions.TransitionModel`: measured or
            quasi-static); default: a new :class:`PostureTransitionModel` for ``robot_config``.
        target, reward, task_config, task, max_steps, start_posture, seed: as in ``LeggedRobotEnv``.

    ``reset`` takes an optional ``"target_side"`` ``[B, 1]`` (+1 / -1) and ``"start_yaw"`` ``[B, 1]``
    (rad) like the physics env.
    The start pose is the origin facing +x (the physics env starts from its settled pose, within
    about a millimetre of it).
    """

    batch_locked = True

    def __init__(
        self,
        batch_size: int | Sequence[int] = 1,
        *,
        model: TransitionModel | None = None,
        target: str | None = None,
        reward: str | None = None,
        max_steps: int = 100,
        start_posture=None,
        robot_config: RobotConfig | None = None,
        task_config: TaskConfig | None = None,
        task: Task | None = None,
        seed: int | None = None,
        device: torch.device | str | None = None,
        workers: int | None = None,
        cache_dir=None,
    ):
        batch = torch.Size([batch_size] if isinstance(batch_size, int) else list(batch_size))
        if len(batch) != 1 or batch[0] < 1:
            raise ValueError(f"batch_size must be a positive int B (robots), got {batch_size!r}")
        self.options = make_options(max_steps, start_posture)
        if model is not None and robot_config is not None and model.config != robot_config:
            raise ValueError("robot_config differs from the model's robot_config; pass one of them")
        if model is None:
            from .transitions.measured_model import PostureTransitionModel

            model = PostureTransitionModel(robot_config, workers=workers, cache_dir=cache_dir)
        self.model = model
        self.robot_config = model.config
        self.robot_config.validate()
        self.task = make_task(task, target, reward, task_config, self.robot_config)
        super().__init__(device=device or "cpu", batch_size=batch)
        self._start = torch.tensor(self.options.start_posture, dtype=torch.int64, device=self.device)
        build_specs(self)
        self.set_seed(0 if seed is None else seed)

    def _set_seed(self, seed: int | None) -> None:
        self.rng = seeded_generator(seed)

    def _fresh_state(self, side: torch.Tensor | None = None, yaw: torch.Tensor | float = 0.0) -> dict[str, torch.Tensor]:
        (b,) = self.batch_size
        if side is not None:
            side = check_target_side(side.reshape(b).to(self.device))
        elif self.task.moving:
            side = sample_target_side((b,), self.rng).to(self.device)
        else:
            side = torch.ones(b, dtype=torch.int64, device=self.device)
        pose = torch.zeros(b, 3, dtype=torch.float32, device=self.device)
        pose[:, 2] = torch.as_tensor(yaw, dtype=torch.float32, device=self.device).reshape(-1)
        posture = self._start.expand(b, -1).clone()
        return initial_observation(pose, posture, side, task=self.task)

    def _reset(self, tensordict: TensorDictBase | None = None, **kwargs) -> TensorDictBase:
        side = None
        if tensordict is not None and "target_side" in tensordict.keys() and "_reset" not in tensordict.keys():
            side = tensordict["target_side"]  # a chosen side per robot (evaluation)
        fresh = self._fresh_state(side, start_yaw(tensordict, self.batch_size))
        fresh.pop("_distance")
        if tensordict is not None and "_reset" in tensordict.keys() and all(
            k in tensordict.keys() for k in fresh
        ):
            # partial reset: keep the rows that are not reset
            mask = tensordict["_reset"].reshape(-1)
            for key, value in fresh.items():
                old = tensordict[key].to(value.dtype)
                fresh[key] = torch.where(mask.view(-1, *([1] * (value.ndim - 1))), value, old)
        return as_tensordict(fresh, self.batch_size, self.device)

    def _step(self, tensordict: TensorDictBase) -> TensorDictBase:
        action = check_action(tensordict["action"], self.batch_size)
        src = tensordict["posture"]
        motion = self.model(src, action)
        pose = tensordict["pose"].to(torch.float64)
        side = tensordict["target_side"].reshape(-1)
        step_index = tensordict["step_index"].reshape(-1)
        # the previous distance, recomputed at full precision from the previous pose
        prev_target = self.task.target_at(step_index, side)
        prev_distance, _ = self.task.observe(pose, prev_target.to(pose))
        out = task_outcome(
            pose, action, prev_distance, step_index, side,
            motion["belly_contact"].to(self.device), motion["fallen"].to(self.device),
            delta=motion["delta"].to(self.device, torch.float64),
            options=self.options, task=self.task,
        )
        out.pop("_distance")
        return as_tensordict(out, self.batch_size, self.device)
