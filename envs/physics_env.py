"""``LeggedRobotEnv``: the 12-legged robot in full PyBullet physics as a TorchRL ``EnvBase``."""

from __future__ import annotations

import torch
from tensordict import TensorDictBase
from torchrl.envs import EnvBase

from .base import (
    as_tensordict, build_specs, check_action, check_target_side, initial_observation, make_options, make_task,
    seeded_generator, start_yaw, task_outcome,
)
from .robot import LeggedRobot, RobotConfig
from .task import Task, TaskConfig, TaskHolder, sample_target_side


class LeggedRobotEnv(EnvBase, TaskHolder):
    """One robot in its own PyBullet client (headless ``DIRECT`` unless ``gui=True``).

    One step commands the posture in ``"action"`` (12 genes in 0..3, see :mod:`envs.posture`) to
    all legs and simulates until the robot is at rest or ``RobotConfig.substeps`` ran out.

    Keys: action ``"action"``; observations ``"posture"``, ``"pose"`` (x, y, yaw of the body
    centre), ``"target_position"``, ``"target_distance"`` (paper units), ``"target_bearing"``
    (degrees, + = left), ``"target_side"`` (+1 left / -1 right for the moving target),
    ``"stuck"``, ``"step_index"``; ``"reward"``; ``"done"``, ``"terminated"`` (target reached or
    fallen), ``"truncated"`` (``max_steps``).

    ``reset`` draws the moving target's side from the env's generator (``seed``), unless the
    reset tensordict holds a ``"target_side"`` (+1 / -1), and takes an optional
    ``"start_posture"`` and ``"start_yaw"`` (rad: the robot starts at the origin turned by this
    much from facing +x, the target's side of the world; default 0).

    The task: ``target`` (``"fixed"``, the default, or ``"moving"``), ``reward`` (``"progress"``,
    the default, or ``"adjusted"``) and ``task_config`` (default :func:`envs.task.default_task` of the
    target), or all three as one ``task=`` :class:`envs.task.Task` (with the robot's head offset);
    either way the env holds it as ``env.task``.

    Example::

        env = LeggedRobotEnv(target="moving", reward="adjusted", seed=0)
        rollout = env.rollout(100, policy)
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 10}
    batch_locked = True

    def __init__(
        self,
        *,
        target: str | None = None,
        reward: str | None = None,
        max_steps: int = 100,
        start_posture=None,
        robot_config: RobotConfig | None = None,
        task_config: TaskConfig | None = None,
        task: Task | None = None,
        seed: int | None = None,
        device: torch.device | str | None = None,
        gui: bool = False,
        render_mode: str | None = None,
        heading_frame: str = "world",
    ):
        self.options = make_options(max_steps, start_posture)
        self.robot_config = robot_config or RobotConfig()
        self.robot_config.validate()
        self.task = make_task(task, target, reward, task_config, self.robot_config)
        if render_mode not in (None, "rgb_array"):
            raise ValueError(f"render_mode must be None or 'rgb_array', got {render_mode!r}")
        super().__init__(device=device or "cpu", batch_size=torch.Size([]))
        self.render_mode = render_mode
        self.robot = LeggedRobot(self.robot_config, gui=gui, heading_frame=heading_frame)
        self.heading_frame = heading_frame
        self._start = torch.tensor(self.options.start_posture, dtype=torch.int64)
        build_specs(self)
        self._state: dict[str, torch.Tensor] = {}
        self.set_seed(0 if seed is None else seed)

    # ------------------------------------------------------------------ TorchRL hooks
    def _set_seed(self, seed: int | None) -> None:
        self.rng = seeded_generator(seed)

    def _pose_tensor(self) -> torch.Tensor:
        return torch.tensor(self.robot.pose(), dtype=torch.float64)

    def _reset(self, tensordict: TensorDictBase | None = None, **kwargs) -> TensorDictBase:
        start = self._start
        if tensordict is not None and "start_posture" in tensordict.keys():
            start = check_action(tensordict["start_posture"].cpu(), torch.Size([]))
        self.robot.reset(start.tolist(), pose=(0.0, 0.0, start_yaw(tensordict, ())))
        if tensordict is not None and "target_side" in tensordict.keys():  # a chosen side (evaluation)
            side = check_target_side(tensordict["target_side"].reshape(()).cpu())
        elif self.task.moving:
            side = sample_target_side((), self.rng)
        else:
            side = torch.tensor(1)
        pose = self._pose_tensor()
        obs = initial_observation(pose, start.clone(), side, task=self.task)
        self._state = {"distance": obs.pop("_distance"), "side": side, "step": torch.tensor(0)}
        return as_tensordict(obs, (), self.device)

    def _step(self, tensordict: TensorDictBase) -> TensorDictBase:
        action = check_action(tensordict["action"].cpu(), self.batch_size)
        info = self.robot.step_posture(action.tolist())
        pose = torch.tensor(info.pose_after, dtype=torch.float64)
        out = task_outcome(
            pose, action, self._state["distance"], self._state["step"], self._state["side"],
            torch.tensor(info.belly_contact), torch.tensor(info.fallen),
            options=self.options, task=self.task,
        )
        self._state["distance"] = out.pop("_distance")
        self._state["step"] = self._state["step"] + 1
        return as_tensordict(out, (), self.device)

    # ------------------------------------------------------------------ extras
    def render(self, width: int = 320, height: int = 240):
        """An ``HxWx3`` uint8 frame (TinyRenderer; works headless)."""
        return self.robot.render(width, height)

    def close(self, *, raise_if_closed: bool = True) -> None:
        robot = getattr(self, "robot", None)
        if robot is not None:
            robot.close()
        super().close(raise_if_closed=raise_if_closed)


__all__ = ["LeggedRobotEnv"]
