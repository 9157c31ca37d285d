"""Posture-transition models: what one step from posture ``src`` to posture ``dst`` does to the robot.

Every model answers ``model(src, dst)`` with the body-frame motion, the stuck, fallen and belly
flags, and the tables ``[n, n]`` of a population (the :class:`TransitionModel` protocol, in
``protocol``), so ``PostureModelEnv`` and Q-learning take any:

- ``measured_model``: ``PostureTransitionModel``, every transition measured once in PyBullet,
  with ``measurement`` (the measuring, in-process or in worker processes) and ``store`` (the
  memory and on-disk cache).
- ``quasi_static``: ``QuasiStaticModel``, the robot as a statically stable walker, tensor math.
- ``learned``: ``LearnedTransitionModel``, an ensemble of small networks fitted to measured pairs
  (a labelled fast model), with ``learned_training`` (the split by posture, the fit, the held-out
  error table) and the shipped weights in ``weights/``; ``active``: which pairs active measurement
  measures next (the visited and the most uncertain ones) and a ``PairSource`` that measures them.
- ``models``: a model by name (``physics``, ``quasi-static``, ``learned``).
- ``fidelity``: a model's error against full physics (rollouts of posture sequences);
  ``fidelity_report``: both models over the gaits and given walks; ``fidelity_trade_off``: speed vs
  fidelity of RobotConfig variants; ``quasi_static_calibration``: the quasi-static factor fitted.

May import: the rest of ``envs`` (robot, posture, frames, task, fpmath), numpy, torch. Never
``qdsega_torch`` or the recipes (``tests/test_layering.py``).
"""

from .protocol import TransitionModel

__all__ = ["TransitionModel"]
