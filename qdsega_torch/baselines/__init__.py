"""Other learners on the same task, to compare QDSEGA with.

- ``ppo``: TorchRL PPO pieces for ``recipes/torchrl_ppo.py`` (task features, a per-leg
  categorical actor, the rollout state an exact resume needs).

May import: ``qdsega_torch.evaluation`` (the same measures), ``envs``, TorchRL and torch. Never
the run plumbing (``tests/test_layering.py``).
"""
