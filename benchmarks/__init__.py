"""Speed measurements of qdsega-torch, run by ``recipes/benchmark.py`` (one section a module).

- ``env``: the PyBullet env's step rate and ``ParallelEnv(2)`` against one env.
- ``transitions``: posture-transition measurement, naive, with source reuse and two workers.
- ``model_env``: ``PostureModelEnv`` robot-steps/s on cached transitions.
- ``qlearning``: the Q-learning kernel beside the slower baseline kernel (``qlearning_baseline``:
  ``qlearning_baseline.c``, built with the library's kernel loader), so the speed-up is a ratio
  measured in one run.

Each section module has ``run() -> dict``. May import: ``qdsega_torch`` and ``envs``; the library
never imports this package.
"""
