"""Other learners on the same task, to compare QDSEGA with.

- ``ppo``: TorchRL PPO pieces for ``recipes/torchrl_ppo.py`` (task features, a per-leg
  categorical actor, the rollout state an exact resume needs).
- ``ppo_training``: the envs, one seed's training loop and the greedy evaluation (the checkpoint
  files and options are ``qdsega_torch.runs.ppo_run``'s).

May import: ``qdsega_torch.evaluation`` (the same measures), ``envs``, TorchRL and torch. Never
the run plumbing (``tests/test_layering.py``).
"""
