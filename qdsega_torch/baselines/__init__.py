"""Other learners on the same task, to compare QDSEGA with.

- ``ppo``: TorchRL PPO pieces for ``recipes/torchrl_ppo.py`` (task features, a per-leg
  categorical actor, the rollout state an exact resume needs).
- ``ppo_training``: the envs, one seed's training loop and the greedy evaluation (the checkpoint
  files and options are ``qdsega_torch.runs.ppo_run``'s).
- ``peers``: Stable-Baselines3's PPO on the Gymnasium env and an EvoTorch GA over open-loop posture
  cycles, each on a budget of full-physics steps, scored by one gain (``recipes/peers.py``; needs
  the ``gym`` extra and ``evotorch``).

May import: ``qdsega_torch.evaluation`` (the same measures), ``envs``, TorchRL and torch (and, ``peers``, gymnasium, SB3 and EvoTorch). Never
the run plumbing (``tests/test_layering.py``).
"""
