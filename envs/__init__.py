"""Robot environments: the 12-legged robot in PyBullet (ground truth) and its posture-transition model.

- :class:`LeggedRobotEnv`: full physics, a TorchRL ``EnvBase`` (``batch_size=()``).
- :class:`PostureTransitionModel`: every posture transition measured once in PyBullet, cached.
- :class:`PostureModelEnv`: ``B`` robots stepped by composing measured motions (``batch_size=[B]``).
- :class:`QuasiStaticModel` (:class:`QuasiStaticConfig`): the robot as a statically stable walker, computed
  from its geometry in tensor math: an instant, idealised second model with the transition model's interface.
- :class:`LearnedTransitionModel`: an ensemble of small networks fitted to measured pairs, the package's
  shipped weights for the default robot (a labelled fast model, not physics).
- :func:`make_transition_model`: a transition model by name (``TRANSITION_MODELS``: physics, quasi-static,
  learned);
  :class:`TransitionModel`: the protocol both models satisfy.
- :class:`Task` (:class:`TaskConfig`): the task (target, reward, settings, head offset) as one value.
"""

from .gaits import fastest_cycle, forward_cycle, gait_sequence, turn_left_cycle, turn_right_cycle, wave_cycle
from .posture import bits_to_genes, genes_to_bits, posture_from_index, posture_index, validate_genes
from .robot import LeggedRobot, RobotConfig
from .task import Task, TaskConfig

__all__ = [
    "LeggedRobotEnv", "PostureModelEnv", "PostureTransitionModel", "QuasiStaticModel", "QuasiStaticConfig",
    "LearnedTransitionModel",
    "LeggedRobot", "RobotConfig", "Task", "TaskConfig", "TransitionModel",
    "forward_cycle", "turn_left_cycle", "turn_right_cycle", "gait_sequence", "wave_cycle", "fastest_cycle",
    "genes_to_bits", "bits_to_genes", "posture_index", "posture_from_index", "validate_genes",
    "TRANSITION_MODELS", "make_transition_model",
]


def __getattr__(name):  # lazy: importing envs must not import torchrl or start PyBullet
    if name == "LeggedRobotEnv":
        from .physics_env import LeggedRobotEnv
        return LeggedRobotEnv
    if name == "PostureModelEnv":
        from .model_env import PostureModelEnv
        return PostureModelEnv
    if name == "PostureTransitionModel":
        from .transitions.measured_model import PostureTransitionModel
        return PostureTransitionModel
    if name in ("QuasiStaticModel", "QuasiStaticConfig"):
        from .transitions import quasi_static
        return getattr(quasi_static, name)
    if name == "LearnedTransitionModel":
        from .transitions.learned import LearnedTransitionModel
        return LearnedTransitionModel
    if name == "TransitionModel":
        from .transitions.protocol import TransitionModel
        return TransitionModel
    if name in ("TRANSITION_MODELS", "make_transition_model"):
        from .transitions import models
        return getattr(models, name)
    raise AttributeError(f"module 'envs' has no attribute {name!r}")
