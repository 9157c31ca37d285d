"""The robot as a Gymnasium environment: ``gymnasium.make("qdsega/LeggedRobot-v0", ...)``.

Importing this module registers ``qdsega/LeggedRobot-v0`` (Gymnasium 1.x has no plugin entry
points, so a package registers on import, as ``ale_py`` does)::

    import gymnasium as gym
    import envs.gym  # noqa: F401  (registers qdsega/LeggedRobot-v0)

    env = gym.make("qdsega/LeggedRobot-v0", target="moving", reward="adjusted")

or, without the import, ``gym.make("envs.gym:qdsega/LeggedRobot-v0", ...)`` (Gymnasium imports the
module named before the colon). Needs the ``gym`` extra: ``pip install -e ".[gym]"``.

:class:`LeggedRobotGymEnv` is a thin adapter over one of the TorchRL envs, so the task is the one
every other part of the project uses: targets, rewards and episode ends come from the wrapped env's
step (:func:`envs.base.task_outcome`, hence :func:`envs.task.task_step`), and this module only
converts tensors to the spaces below. Nothing of the task is computed here.
"""

from __future__ import annotations

from typing import Any

try:
    import gymnasium
    from gymnasium import spaces
except ImportError as error:  # the optional extra is missing: say which one
    raise ImportError('envs.gym needs gymnasium: pip install -e ".[gym]" (the gym extra)') from error
import numpy as np
import torch

from .util.checks import check_choice
from .posture import NUM_GENE_VALUES, NUM_LEGS

ENV_ID = "qdsega/LeggedRobot-v0"
"""The id :func:`gymnasium.make` knows once this module is imported."""

MODELS = ("physics", "quasi-static")
"""The backends of :class:`LeggedRobotGymEnv` (its ``model=``):

- ``"physics"`` (default): :class:`envs.LeggedRobotEnv`, the robot in full PyBullet physics (the
  ground truth; here "physics" is the simulation itself, not the recipes' ``--model physics``, which
  names the physics-*measured* transition model);
- ``"quasi-static"``: :class:`envs.PostureModelEnv` of one robot on :class:`envs.QuasiStaticModel`,
  the idealised statically stable walker in tensor math (no PyBullet): for quick experiments and
  smoke tests, never a result about the physical robot (``info["model"]`` says which made a step).
"""

OBSERVATION_KEYS = (
    "posture", "pose", "target_position", "target_distance", "target_bearing", "target_side", "stuck",
    "step_index",
)
"""The keys of the ``Dict`` observation: the TorchRL envs' observation keys (``spaces.Dict`` sorts them)."""

RESET_OPTIONS = ("target_side", "start_posture", "start_yaw")
"""What ``reset(options=...)`` accepts: the moving target's side (+1 left, -1 right; default drawn
from the seeded generator), the start posture (12 genes in 0..3; physics only: the quasi-static env
starts from its ``start_posture`` option) and the start yaw (rad)."""


def observation_space(max_steps: int) -> spaces.Dict:
    """The ``Dict`` observation space (units as in :class:`envs.LeggedRobotEnv`).

    Positions and distances are unbounded, as in the TorchRL specs: the env cannot promise a bound
    on where physics takes the robot, so the space says so (``check_env`` warns about the infinite
    bounds, nothing else). ``pose`` yaw is wrapped to [-pi, pi]; ``target_side`` is +1 or -1.
    """
    inf = np.float32(np.inf)
    pi = np.float32(np.pi)
    return spaces.Dict({
        "posture": spaces.MultiDiscrete([NUM_GENE_VALUES] * NUM_LEGS, dtype=np.int64),
        "pose": spaces.Box(np.array([-inf, -inf, -pi]), np.array([inf, inf, pi]), dtype=np.float32),
        "target_position": spaces.Box(-inf, inf, shape=(2,), dtype=np.float32),
        "target_distance": spaces.Box(0.0, inf, shape=(1,), dtype=np.float32),
        "target_bearing": spaces.Box(-180.0, 180.0, shape=(1,), dtype=np.float32),
        "target_side": spaces.Box(-1, 1, shape=(1,), dtype=np.int64),
        "stuck": spaces.MultiBinary(1),
        "step_index": spaces.Box(0, max_steps, shape=(1,), dtype=np.int64),
    })


class LeggedRobotGymEnv(gymnasium.Env):
    """The 12-legged robot's task as a :class:`gymnasium.Env` (registered as ``qdsega/LeggedRobot-v0``).

    Args:
        model: the backend, one of :data:`MODELS` (default ``"physics"``, full PyBullet).
        render_mode: ``None`` or ``"rgb_array"`` (physics only: an ``HxWx3`` uint8 frame).
        **env_options: the wrapped env's options, as in :class:`envs.LeggedRobotEnv`: ``target``
            (``"fixed"`` default, ``"moving"``), ``reward`` (``"progress"`` default, ``"adjusted"``),
            ``max_steps`` (100), ``start_posture``, ``robot_config``, ``task_config``, ``task``.
            No ``seed``: an episode is seeded by ``reset(seed=...)``, the Gymnasium way.

    Spaces: actions ``MultiDiscrete([4] * 12)`` (one gene per leg, :mod:`envs.posture`); observations
    a ``Dict`` of :data:`OBSERVATION_KEYS` (:func:`observation_space`); for a flat ``Box`` wrap it in
    ``gymnasium.wrappers.FlattenObservation`` (the posture one-hot). ``terminated``: target reached
    or fallen; ``truncated``: ``max_steps`` steps taken (the env's own limit, so the registration
    adds no ``TimeLimit``). ``info``: ``{"model": <backend>}``.

    Seeding: the only random draw of an episode is the moving target's side, drawn from the wrapped
    env's ``torch.Generator``. ``reset(seed=s)`` seeds it with ``s`` exactly as
    ``LeggedRobotEnv(seed=s)`` does, so the same seed and actions give the TorchRL env's episode;
    ``reset()`` continues the stream; the first unseeded reset seeds it from ``self.np_random``
    (fresh entropy, Gymnasium's convention), so unseeded copies of the env differ.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 10}

    def __init__(self, model: str = "physics", render_mode: str | None = None, **env_options: Any):
        check_choice("model", model, MODELS)
        if "seed" in env_options:
            raise ValueError("LeggedRobotGymEnv takes no seed option: seed an episode with reset(seed=...)")
        if render_mode not in (None, "rgb_array"):
            raise ValueError(f"render_mode must be None or 'rgb_array', got {render_mode!r}")
        if render_mode is not None and model != "physics":
            raise ValueError(f"render_mode {render_mode!r} needs model='physics' (the {model} model has no scene)")
        self.model = model
        self.render_mode = render_mode
        if model == "physics":
            from .physics_env import LeggedRobotEnv

            self.metadata = {**type(self).metadata}
            self._env = LeggedRobotEnv(**env_options, render_mode=render_mode)
        else:
            from .model_env import PostureModelEnv
            from .transitions.quasi_static import QuasiStaticModel

            self.metadata = {**type(self).metadata, "render_modes": []}
            robot_config = env_options.pop("robot_config", None)
            self._env = PostureModelEnv(1, model=QuasiStaticModel(robot_config), **env_options)
        self._batch = tuple(self._env.batch_size)  # () physics, (1,) quasi-static
        self._obs = None  # the wrapped env's last observation (a TensorDict)
        self._seeded = False
        self.task = self._env.task
        self.action_space = spaces.MultiDiscrete([NUM_GENE_VALUES] * NUM_LEGS, dtype=np.int64)
        self.observation_space = observation_space(self._env.options.max_steps)

    @property
    def torchrl_env(self):
        """The wrapped TorchRL env (its ``task``, ``options``, ``robot`` or ``model``)."""
        return self._env

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        if seed is not None:
            self._env.set_seed(int(seed))
            self._seeded = True
        elif not self._seeded:
            self._env.set_seed(int(self.np_random.integers(2**62)))
            self._seeded = True
        td = self._env.reset(self._reset_tensordict(options or {}))
        self._obs = td.exclude("terminated", "truncated", "done")
        return self._observation(self._obs), {"model": self.model}

    def step(self, action):
        if self._obs is None:
            raise RuntimeError("call reset() before step()")
        genes = torch.tensor(np.array(action, dtype=np.int64)).reshape(*self._batch, NUM_LEGS)  # a copy
        td = self._env.step(self._obs.clone(False).set("action", genes))["next"]
        self._obs = td.exclude("reward", "terminated", "truncated", "done")
        reward = float(td["reward"].reshape(()))
        terminated, truncated = bool(td["terminated"].reshape(())), bool(td["truncated"].reshape(()))
        return self._observation(self._obs), reward, terminated, truncated, {"model": self.model}

    def render(self):
        if self.render_mode == "rgb_array":
            return self._env.render()
        return None

    def close(self):
        env = getattr(self, "_env", None)
        if env is not None and not env.is_closed:
            env.close()
        super().close()

    # ------------------------------------------------------------------ conversions
    def _reset_tensordict(self, options: dict[str, Any]):
        """The wrapped env's reset input from ``reset(options=...)`` (its checks raise on bad values)."""
        from tensordict import TensorDict

        unknown = sorted(set(options) - set(RESET_OPTIONS))
        if unknown:
            raise ValueError(f"unknown reset option(s) {', '.join(map(repr, unknown))}; "
                             f"valid options: {', '.join(RESET_OPTIONS)}")
        entries = {}
        if "target_side" in options:
            entries["target_side"] = torch.tensor(int(options["target_side"]), dtype=torch.int64)
        if "start_yaw" in options:
            entries["start_yaw"] = torch.tensor(float(options["start_yaw"]), dtype=torch.float64)
        if "start_posture" in options:
            if self.model != "physics":
                raise ValueError("reset option start_posture needs model='physics'; the quasi-static env "
                                 "starts from its start_posture option")
            entries["start_posture"] = torch.as_tensor(np.asarray(options["start_posture"]), dtype=torch.int64)
        if not entries:
            return None
        scalar_shape = self._batch + ((1,) if self._batch else ())  # model env: [B, 1]
        for key in ("target_side", "start_yaw"):
            if key in entries:
                entries[key] = entries[key].reshape(scalar_shape)
        return TensorDict(entries, batch_size=self._batch)

    def _observation(self, td) -> dict[str, np.ndarray]:
        """The ``Dict`` observation of the wrapped env's observation (new arrays every call)."""
        obs = {}
        for key, space in self.observation_space.spaces.items():
            value = td[key].detach().cpu().numpy().reshape(space.shape)
            obs[key] = value.astype(space.dtype, copy=True)
        return obs


gymnasium.register(id=ENV_ID, entry_point=f"{__name__}:LeggedRobotGymEnv")

__all__ = ["ENV_ID", "MODELS", "OBSERVATION_KEYS", "RESET_OPTIONS", "LeggedRobotGymEnv", "observation_space"]
