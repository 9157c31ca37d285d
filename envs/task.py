"""The task: where the target is, what the robot observes of it, and the reward.

One implementation serves both the physics env (:class:`envs.LeggedRobotEnv`) and the
model env (:class:`envs.PostureModelEnv`), and QDSEGA's tensor Q-learning: every function
here is batched tensor math over leading dims.

Distances are in *paper units*: one unit is ``D0 / 40`` (unless ``TaskConfig.unit_length_m`` sets
it), so the fixed target starts 40 units ahead of the robot's head, the paper's "maximum gain of
the problem ... during the allotted time". Two calibrations of ``D0`` are named
(:data:`CALIBRATIONS`, :meth:`TaskConfig.for_calibration`; ``recipes/calibrate_target.py`` measures
both): ``fastest-gait``, the default, where 40 units are what the fastest gait found
(:func:`envs.gaits.fastest_cycle`) walks in 100 steps of full physics, and ``canonical-80``,
where the canonical forward gait closes D0 in 80 of 100 steps. Both targets use ``fastest-gait``
(:func:`default_task`); the moving target's path was chosen in that unit by what the reference
controllers score on it in full physics (docs/algorithm.md, "The moving target").

Bearing ``L_z`` (degrees) is the direction of the target seen from the robot's head:
0 straight ahead, positive to the robot's left (counter-clockwise), negative to its right.
"""

from __future__ import annotations

import enum
import math
import operator
from dataclasses import dataclass
from typing import NamedTuple

import torch

from .util.checks import check_choice
from .util.fpmath import atan2, cos_sin, sqrt
from .frames import compose, point_ahead


class RewardKind(enum.IntEnum):
    """The rewards by number, as the C kernel knows them (``enum ql_reward`` in
    ``qdsega_torch/learning/_kernels/qlearning.c``; a test checks that both agree)."""

    PROGRESS = 0
    """The paper's reward "without adjustment" (:func:`progress_reward`)."""
    ADJUSTED = 1
    """The paper's modified reward, eqs. (1)-(6) (:func:`adjusted_reward`)."""


TARGETS = ("fixed", "moving")
REWARDS = tuple(kind.name.lower() for kind in RewardKind)  # ("progress", "adjusted")
BEARING_LABELS = ("left", "ahead", "right")
"""Bearing classes of :func:`bearing_classes` (the paper's Tables 1-2 "Target position")."""


CALIBRATIONS = {"fastest-gait": 1.4851, "canonical-80": 0.435}
"""The named calibrations of the target distance D0 (m; the unit is D0 / 40), each measured by
``recipes/calibrate_target.py --calibration NAME``:

- ``fastest-gait`` (the default): 40 units = the head's progress of
  :func:`envs.gaits.fastest_cycle` in 100 steps of full physics from all-down-front, the paper's
  "maximum gain of the problem ... during the allotted time" (unit 37.13 mm);
- ``canonical-80``: the canonical forward gait closes D0 in 80 of 100 steps (unit 10.875 mm), the
  calibration of the runs under ``docs/results/canonical-80/``.
"""


@dataclass(frozen=True)
class TaskConfig:
    """Target and reward settings (paper units unless noted)."""

    target_distance_m: float = CALIBRATIONS["fastest-gait"]
    """D0: initial distance from the robot's head to the target (m); 40 paper units. Calibrated
    (``fastest-gait``, :data:`CALIBRATIONS`): the fastest gait found, :func:`envs.gaits.fastest_cycle`,
    brings the head this much closer to a target straight ahead in 100 steps of full physics."""
    unit_length_m: float | None = None
    """One paper unit (m), the unit of distances, gains and the reward's ``g``. ``None`` (default):
    ``target_distance_m / 40``, so the target starts 40 units away. Set it to keep a unit while moving
    the target (the task-sensitivity study, ``recipes/task_sensitivity.py``) [ours]."""
    # ---- the moving target [ours]: docs/algorithm.md, "The moving target and the reference controllers"
    moving_path: str = "sweep"
    """``sweep`` (default): along the circle of radius D0 about the head's start, ``sweep_deg`` to
    its side, then it stays there. ``arc``: along the circle of
    radius head offset + D0 about the robot's start, without end. See :func:`target_position`."""
    sweep_deg: float = 60.0
    """``sweep`` path: the angle (deg, about the head's start) the target travels before it stops. Chosen
    with ``target_speed`` and ``hold_steps`` from a grid by the reference controllers' scores in full
    physics (``qdsega_torch.evaluation.target_paths``, docs/algorithm.md section 0): 60 deg is the one
    candidate where a robot that stands still sees the target beyond +/-45 deg (eq. 6's -100) for at
    least a quarter of the steps; the earlier 45 deg parked it on the bin's edge, where standing still
    cost nothing."""
    hold_steps: int = 5
    """Moving target: steps it stays at its start before it moves (the ``arc`` path: 20)."""
    target_speed: float = 0.5
    """Moving target: speed along its path (paper units per step; the fastest gait walks 0.40)."""

    # ---- reward and episode end: every threshold and coefficient of the paper's eqs. (1)-(6).
    # (One block: the Q-learning kernel receives each of these fields by name.)
    reach_radius: float = 1.0
    """The episode terminates when the head is this close to the target (paper units) [ours]."""
    stuck_penalty: float = -100.0
    """Eq. (6): the reward when stuck, and (adjusted reward) when the target is outside the side
    bins, ``|L_z| > side_bin_deg``."""
    ahead_bin_deg: float = 15.0
    """Eq. (5): the target is *ahead* when ``-15 <= L_z <= 15`` (degrees); also the Left / Ahead /
    Right split of Tables 1-2 (:func:`bearing_classes`)."""
    side_bin_deg: float = 45.0
    """Eqs. (1)-(4): the side bins are ``-45 <= L_z < -15`` and ``15 < L_z <= 45`` (degrees)."""
    ahead_coef: float = 100.0
    """Eq. (5): ``r = 100 g`` with the target ahead (``g = d(t-1) - d(t)``, paper units)."""
    side_approach_coef: float = 50.0
    """Eqs. (1), (3): ``r = 50 g`` in a side bin when approaching (``g >= 0``)."""
    side_recede_coef: float = 200.0
    """Eqs. (2), (4): ``r = 200 g`` in a side bin when receding (``g < 0``)."""
    progress_coef: float = 100.0
    """The reward "without adjustment": ``r = 100 g`` at every bearing (the coefficient of
    eq. (5) used everywhere)."""

    @property
    def unit_m(self) -> float:
        """One paper unit in metres: ``unit_length_m``, or ``target_distance_m / 40`` when it is ``None``."""
        return self.target_distance_m / 40.0 if self.unit_length_m is None else self.unit_length_m

    @property
    def calibration(self) -> str:
        """The name in :data:`CALIBRATIONS` whose ``D0`` and unit this task has, else ``"custom"``:
        what every result records beside the task."""
        for name, d0 in CALIBRATIONS.items():
            if self.target_distance_m == d0 and self.unit_length_m in (None, d0 / 40.0):
                return name
        return "custom"

    @classmethod
    def for_calibration(cls, name: str, **overrides) -> "TaskConfig":
        """The task at the named calibration's ``D0`` (:data:`CALIBRATIONS`), then ``overrides``::

            TaskConfig.for_calibration("canonical-80")   # D0 = 0.435 m, unit 10.875 mm
        """
        check_choice("calibration", name, tuple(CALIBRATIONS))
        return cls(**{"target_distance_m": CALIBRATIONS[name], **overrides})

    @classmethod
    def for_moving_path(cls, path: str, **overrides) -> "TaskConfig":
        """The task with the moving target on ``path`` at that path's documented hold and speed
        (``sweep``: 5 steps, 0.5 units/step; ``arc``: 20 steps, 0.25 units/step) in the default
        calibration (``fastest-gait``), then ``overrides``."""
        check_choice("moving_path", path, MOVING_PATHS)
        return cls(**{"moving_path": path, **PATH_DEFAULTS[path],
                      **overrides})

    def validate(self) -> None:
        if not self.target_distance_m > 0:
            raise ValueError(f"TaskConfig.target_distance_m must be > 0, got {self.target_distance_m}")
        if self.unit_length_m is not None and not (math.isfinite(self.unit_length_m) and self.unit_length_m > 0):
            raise ValueError(f"TaskConfig.unit_length_m must be None or a finite number > 0 (m), "
                             f"got {self.unit_length_m}")
        if self.hold_steps < 0:
            raise ValueError(f"TaskConfig.hold_steps must be >= 0, got {self.hold_steps}")
        if self.target_speed < 0:
            raise ValueError(f"TaskConfig.target_speed must be >= 0, got {self.target_speed}")
        if self.moving_path not in MOVING_PATHS:
            raise ValueError(
                f"TaskConfig.moving_path must be one of {', '.join(MOVING_PATHS)}, got {self.moving_path!r}"
            )
        if not 0 <= self.sweep_deg <= 180:
            raise ValueError(f"TaskConfig.sweep_deg must be in [0, 180], got {self.sweep_deg}")
        if self.reach_radius < 0:
            raise ValueError(f"TaskConfig.reach_radius must be >= 0, got {self.reach_radius}")
        if not 0 <= self.ahead_bin_deg <= self.side_bin_deg <= 180:
            raise ValueError(
                "TaskConfig.ahead_bin_deg and side_bin_deg must satisfy 0 <= ahead_bin_deg <= side_bin_deg <= 180, "
                f"got {self.ahead_bin_deg} and {self.side_bin_deg}"
            )
        for name in ("stuck_penalty", "ahead_coef", "side_approach_coef", "side_recede_coef", "progress_coef"):
            if not math.isfinite(getattr(self, name)):
                raise ValueError(f"TaskConfig.{name} must be a finite number, got {getattr(self, name)}")


def default_task(target: str) -> "TaskConfig":
    """The task an env or runner gets when none is given: ``TaskConfig()`` (``fastest-gait``) for the
    fixed target and the moving target alike (the ``fastest-gait`` calibration; the moving target's path,
    speed and sweep were chosen in that unit, docs/algorithm.md, "The moving target")."""
    check_choice("target", target, TARGETS)
    return TaskConfig()


@dataclass(frozen=True, kw_only=True)
class Task:
    """The whole task as one value: the target kind, the reward, the :class:`TaskConfig` and the
    robot's head offset, validated once here. The envs, :func:`task_step` and QDSEGA's Q-learning
    (``learn``, ``greedy_trial``, both backends) take it as it is::

        Task(target="moving", reward="adjusted", head_offset_m=RobotConfig().head_offset)
        Task.for_robot(robot_config, target="fixed", reward="progress", config=TaskConfig())
    """

    target: str = "fixed"
    """Where the target goes: ``"fixed"`` or ``"moving"`` (:data:`TARGETS`, :func:`target_position`)."""
    reward: str = "progress"
    """The reward: ``"progress"`` or ``"adjusted"`` (:data:`REWARDS`, :class:`RewardKind`)."""
    head_offset_m: float
    """How far the robot's head (where the target is observed from) is ahead of its body centre (m):
    ``RobotConfig.head_offset``."""
    config: TaskConfig | None = None
    """Distances, path and reward coefficients; ``None`` (the constructor's default) stands for
    :func:`default_task` of ``target``, so the field always holds a :class:`TaskConfig`."""

    def __post_init__(self) -> None:
        check_choice("target", self.target, TARGETS)
        check_choice("reward", self.reward, REWARDS)
        head = self.head_offset_m
        if isinstance(head, bool) or not isinstance(head, (int, float)) or not math.isfinite(head):
            raise ValueError(f"Task.head_offset_m must be a finite number (m), got {head!r}")
        object.__setattr__(self, "head_offset_m", float(head))
        config = default_task(self.target) if self.config is None else self.config
        if not isinstance(config, TaskConfig):
            raise ValueError(f"Task.config must be a TaskConfig or None, got {type(config).__name__}")
        config.validate()
        object.__setattr__(self, "config", config)

    @classmethod
    def for_robot(cls, robot, *, target: str = "fixed", reward: str = "progress",
                  config: TaskConfig | None = None) -> "Task":
        """The task of ``robot`` (a :class:`envs.robot.RobotConfig`: its ``head_offset``)."""
        return cls(target=target, reward=reward, config=config, head_offset_m=robot.head_offset)

    @property
    def moving(self) -> bool:
        """Whether the target moves (and so draws a side per episode)."""
        return self.target == "moving"

    @property
    def reward_kind(self) -> "RewardKind":
        """The reward as the C kernel's number."""
        return RewardKind[self.reward.upper()]

    def target_at(self, step: torch.Tensor, side: torch.Tensor) -> torch.Tensor:
        """``[..., 2]``: where the target is after ``step`` steps on ``side`` (:func:`target_position`)."""
        return _target_position(step, side, self.head_offset_m, self.config, self.target)

    def observe(self, pose: torch.Tensor, target_xy: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Distance (paper units) and bearing (degrees) of ``target_xy`` from ``pose`` (:func:`observe_target`)."""
        return observe_target(pose, target_xy, self.head_offset_m, self.config)


class TaskHolder:
    """``task_config`` and ``head_offset_m`` read from ``self.task`` (a :class:`Task`): the envs and
    ``QDSEGA`` hold their task so."""

    task: Task

    @property
    def task_config(self) -> TaskConfig:
        """The task's :class:`envs.task.TaskConfig` (``self.task.config``)."""
        return self.task.config

    @property
    def head_offset_m(self) -> float:
        """The robot's head offset (m), as the task holds it."""
        return self.task.head_offset_m


# ---------------------------------------------------------------- target
MOVING_PATHS = ("sweep", "arc")
"""Paths of the moving target (``TaskConfig.moving_path``); ``sweep`` is the default."""
PATH_DEFAULTS = {"sweep": {"hold_steps": 5, "target_speed": 0.5}, "arc": {"hold_steps": 20, "target_speed": 0.25}}
"""Each path's documented hold (steps) and speed (units/step), for :meth:`TaskConfig.for_moving_path`."""


def target_position(
    step: torch.Tensor, side: torch.Tensor, head_offset_m: float, config: TaskConfig, *, kind: str
) -> torch.Tensor:
    """World position ``[..., 2]`` (m) of the target at ``step`` (int, ``[...]``): a function of
    ``(step, side)`` and the config alone, so Q-learning tabulates it once per call.

    The robot starts at the origin O facing +x, its head H ``head_offset_m`` ahead. ``fixed``:
    the target stays at T, ``D0`` ahead of the head. ``moving``: it starts at T, waits
    ``hold_steps``, then moves at ``target_speed`` to the robot's left (``side`` = +1) or right
    (``side`` = -1) along ``config.moving_path``:

    ``sweep`` (default): the circle of radius D0 about H, for ``sweep_deg`` degrees, then it stays.
    A robot that stands still keeps its distance to it (max gain 0) and sees its bearing grow by
    ``target_speed / 40`` rad a step, out of the 15 deg "Ahead" bin after ``10.5 / target_speed``
    steps; to keep it ahead a robot has to turn, and to gain it has to walk::

                       * <- stops at +sweep_deg (side +1)
                     .'
        O----H      T         |HT| = D0: the target circles the head's start
                     '.
                       * <- stops at -sweep_deg (side -1)

    ``arc``: the circle of radius ``head_offset_m + D0`` about O,
    without end; at its 0.25 units/step a robot that stands still sees it Ahead most steps::

              side +1  .-'''-.
                     /        \\      the target slides along the arc
                 O  o          T     (radius |OT| = head offset + D0)
                     \\        /
              side -1  '-...-'
    """
    check_choice("target", kind, TARGETS)
    return _target_position(step, side, head_offset_m, config, kind)


def _target_position(step: torch.Tensor, side: torch.Tensor, head_offset_m: float, config: TaskConfig,
                     kind: str) -> torch.Tensor:
    """:func:`target_position` of a ``kind`` already checked (a :class:`Task`'s)."""
    step = step.to(torch.get_default_dtype())
    d0 = config.target_distance_m
    if kind == "fixed":
        return torch.stack((torch.full_like(step, head_offset_m + d0), torch.zeros_like(step)), dim=-1)
    moved = (step - config.hold_steps).clamp_min(0.0) * (config.target_speed * config.unit_m)  # path length, m
    if config.moving_path == "sweep":
        centre, radius = head_offset_m, d0
        angle = (moved / radius).clamp_max(math.radians(config.sweep_deg))
    else:
        centre, radius = 0.0, head_offset_m + d0
        angle = moved / radius
    angle = side.to(step.dtype) * angle
    c, s = cos_sin(angle)
    return torch.stack((centre + radius * c, radius * s), dim=-1)


def sample_target_side(shape: tuple[int, ...], generator: torch.Generator | None, device=None) -> torch.Tensor:
    """+1 (left) or -1 (right), uniformly, int64."""
    draw = torch.randint(0, 2, shape, generator=generator, device=device)
    return draw * 2 - 1


TARGET_SIDES = ("per-trial", "per-experiment")
"""How the moving target's side is chosen (``QDSEGAConfig.target_side``, ``--target-side``) [ours]:
``per-trial``: drawn at random for every training trial (:func:`sample_target_side`), the
evaluation episodes alternating left / right; ``per-experiment``: experiment ``b`` has one side,
:func:`experiment_side`, in every training trial and every evaluation and correction episode."""


def experiment_side(experiment: int) -> int:
    """The moving target's side of experiment ``experiment`` under ``target_side="per-experiment"``:
    +1 (left) for an even experiment index, -1 (right) for an odd one, so half of the experiments
    go each way, balanced in every batch ``0..B-1`` of even size."""
    try:
        index = operator.index(experiment)
    except TypeError:
        index = -1
    if isinstance(experiment, bool) or index < 0:
        raise ValueError(f"experiment must be an int >= 0, got {experiment!r}")
    return 1 if index % 2 == 0 else -1


def observe_target(
    pose: torch.Tensor, target_xy: torch.Tensor, head_offset_m: float, config: TaskConfig
) -> tuple[torch.Tensor, torch.Tensor]:
    """Distance from the head (paper units) and bearing ``L_z`` (degrees), each ``[...]``."""
    head = point_ahead(pose, head_offset_m)
    to_target = target_xy - head
    tx, ty = to_target.unbind(-1)
    distance = sqrt(tx * tx + ty * ty) / config.unit_m  # correctly rounded, as C's sqrt: the kernel's bits
    world_angle = atan2(ty, tx)
    bearing = torch.remainder(world_angle - pose[..., 2] + math.pi, 2 * math.pi) - math.pi
    return distance, torch.rad2deg(bearing)


# ---------------------------------------------------------------- reward
def progress_reward(
    prev_distance: torch.Tensor, distance: torch.Tensor, bearing_deg: torch.Tensor, stuck: torch.Tensor,
    config: TaskConfig = TaskConfig(),
) -> torch.Tensor:
    """The paper's reward "without adjustment": ``progress_coef (d(t-1) - d(t))`` (100 g) at every
    bearing, the stuck penalty when stuck."""
    gain = prev_distance - distance
    return torch.where(stuck, torch.full_like(gain, config.stuck_penalty), config.progress_coef * gain)


def adjusted_reward(
    prev_distance: torch.Tensor, distance: torch.Tensor, bearing_deg: torch.Tensor, stuck: torch.Tensor,
    config: TaskConfig = TaskConfig(),
) -> torch.Tensor:
    """The paper's modified reward, equations (1)-(6), at their exact boundary inequalities::

        -45 <= L_z < -15  or  15 < L_z <= 45:  50 g if g >= 0,  200 g if g < 0    (1)-(4)
        -15 <= L_z <= 15:                     100 g                               (5)
        L_z < -45  or  45 < L_z  or stuck:     -100                               (6)

    with ``g = d(t-1) - d(t)`` in paper units; every number is a :class:`TaskConfig` field
    (``ahead_bin_deg``, ``side_bin_deg``, ``side_approach_coef``, ``side_recede_coef``,
    ``ahead_coef``, ``stuck_penalty``).
    """
    gain = prev_distance - distance
    inner, outer = config.ahead_bin_deg, config.side_bin_deg
    side = ((bearing_deg >= -outer) & (bearing_deg < -inner)) | ((bearing_deg > inner) & (bearing_deg <= outer))
    ahead = (bearing_deg >= -inner) & (bearing_deg <= inner)
    side_reward = torch.where(gain >= 0, config.side_approach_coef * gain, config.side_recede_coef * gain)
    penalty = torch.full_like(gain, config.stuck_penalty)
    reward = torch.where(ahead, config.ahead_coef * gain, torch.where(side, side_reward, penalty))
    return torch.where(stuck, penalty, reward)


REWARD_FUNCTIONS = {"progress": progress_reward, "adjusted": adjusted_reward}


def reward_function(name: str):
    """The reward function called ``name`` (``progress`` or ``adjusted``)."""
    return REWARD_FUNCTIONS[check_choice("reward", name, REWARDS)]


# ---------------------------------------------------------------- episode end
def is_stuck(belly_contact: torch.Tensor, fallen: torch.Tensor) -> torch.Tensor:
    """Stuck (our definition; the paper does not give one): after the step the body itself touches
    the ground (the legs no longer carry it) or the robot has fallen (tilt past
    ``RobotConfig.fall_tilt_deg``). A step that merely does not move the robot is *not* stuck: it
    earns ``100 * 0 = 0``, so it is already worse than any step that approaches the target."""
    return belly_contact | fallen


def is_terminated(distance: torch.Tensor, fallen: torch.Tensor, config: TaskConfig) -> torch.Tensor:
    """Target reached (head within ``reach_radius``) or robot fallen."""
    return (distance <= config.reach_radius) | fallen


def bearing_classes(bearing_deg: torch.Tensor, config: TaskConfig = TaskConfig()) -> torch.Tensor:
    """``[..., 3]`` bool one-hot of (left, ahead, right) (:data:`BEARING_LABELS`): ``L_z > 15``,
    ``-15 <= L_z <= 15``, ``L_z < -15`` (``config.ahead_bin_deg``), the paper's Tables 1-2."""
    left = bearing_deg > config.ahead_bin_deg
    right = bearing_deg < -config.ahead_bin_deg
    return torch.stack((left, ~left & ~right, right), dim=-1)


# ---------------------------------------------------------------- target sectors
SECTOR_LABELS = {
    1: ("any",),
    3: BEARING_LABELS,
    5: ("far-left", "left", "ahead", "right", "far-right"),
}
"""The names of the target sectors of :func:`target_sector`, by number of sectors."""
SECTOR_COUNTS = tuple(SECTOR_LABELS)  # (1, 3, 5)


def target_sector(bearing_deg: torch.Tensor, config: TaskConfig = TaskConfig(), *, sectors: int) -> torch.Tensor:
    """``[...]`` int64: the sector of the target's bearing ``L_z`` (degrees), from the reward's own
    bins (``config.ahead_bin_deg``, ``config.side_bin_deg``) at their exact boundary inequalities.

    The target-aware QDSEGA state [ours] is ``(sector, posture)``; this is the one definition of
    the sector (the C kernel classifies with the same thresholds from the same struct fields)::

        sectors = 1:  0 always (the paper's posture-only state)
        sectors = 3:  0 left   L_z > 15      1 ahead  -15 <= L_z <= 15    2 right  L_z < -15
        sectors = 5:  0 far-left  L_z > 45       1 left   15 < L_z <= 45
                      2 ahead     -15 <= L_z <= 15
                      3 right     -45 <= L_z < -15    4 far-right  L_z < -45

    ``sectors = 3`` is :func:`bearing_classes` as an index; ``sectors = 5`` splits its left and
    right at the side bins' outer edge, where eq. (6)'s penalty starts.
    """
    if sectors not in SECTOR_COUNTS:
        raise ValueError(f"sectors must be one of {', '.join(map(str, SECTOR_COUNTS))}, got {sectors!r}")
    inner, outer = config.ahead_bin_deg, config.side_bin_deg
    if sectors == 1:
        return torch.zeros(bearing_deg.shape, dtype=torch.int64, device=bearing_deg.device)
    ahead = (bearing_deg >= -inner) & (bearing_deg <= inner)
    left = bearing_deg > 0
    if sectors == 3:
        side = torch.where(left, 0, 2)
        return torch.where(ahead, 1, side).to(torch.int64)
    beyond = (bearing_deg > outer) | (bearing_deg < -outer)
    side = torch.where(left, torch.where(beyond, 0, 1), torch.where(beyond, 4, 3))
    return torch.where(ahead, 2, side).to(torch.int64)


# ---------------------------------------------------------------- the task step
class StepOutcome(NamedTuple):
    """What :func:`task_step` returns; ``[...]`` is the batch shape of its inputs."""

    pose: torch.Tensor
    """``[..., 3]`` (pose's dtype): world pose (x, y [m], yaw [rad]) after the step."""
    distance: torch.Tensor
    """``[...]`` (pose's dtype): head-target distance after the step (paper units)."""
    bearing: torch.Tensor
    """``[...]`` (pose's dtype): bearing ``L_z`` of the target after the step (degrees)."""
    reward: torch.Tensor
    """``[...]`` (pose's dtype): the step's reward."""
    terminated: torch.Tensor
    """``[...]`` bool: target reached or robot fallen."""


def task_step(
    pose: torch.Tensor, target_xy: torch.Tensor, prev_distance: torch.Tensor, stuck: torch.Tensor,
    fallen: torch.Tensor, *, delta: torch.Tensor | None = None, task: Task,
) -> StepOutcome:
    """One task step, batched over ``[...]``: move, observe the target, reward, termination.

    The one implementation of the step: the envs (:func:`envs.base.task_outcome`), QDSEGA's
    reference Q-learner and its greedy trial call it; the C kernel mirrors it operation by
    operation::

        pose (before) --compose(., delta)--> pose' --observe(target_xy)--> d', L_z
        reward(d_prev, d', L_z, stuck),  terminated(d', fallen)

    Args:
        pose: ``[..., 3]``: the pose *before* the step when ``delta`` is given (it is composed
            with it, :func:`envs.frames.compose`), else the pose *after* the step (as physics
            measured it).
        target_xy: ``[..., 2]`` where the target is after the step (:meth:`Task.target_at`).
        prev_distance: ``[...]`` head-target distance before the step (paper units).
        stuck, fallen: ``[...]`` bool: the step got stuck (:func:`is_stuck`) / the robot fell.
        delta: ``[..., 3]`` body-frame motion of the step (dx, dy [m], dyaw [rad]), or ``None``.
        task: the :class:`Task` (its reward, config and head offset; validated when it was made).
    """
    config = task.config
    new_pose = pose if delta is None else compose(pose, delta)
    distance, bearing = task.observe(new_pose, target_xy)
    return StepOutcome(
        pose=new_pose,
        distance=distance,
        bearing=bearing,
        reward=REWARD_FUNCTIONS[task.reward](prev_distance, distance, bearing, stuck, config),
        terminated=is_terminated(distance, fallen, config),
    )
