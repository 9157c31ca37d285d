"""Learned and reference controllers, and the measures they are judged by.

- ``policy``: a population and its Q-table as a TorchRL ``TensorDictModule`` (``qtable_policy``).
- ``references``: the stationary, straight, random and oracle controllers, and the posture-only optimum
  (the best fixed gait composition per target side, ``posture_only_optimum``).
- ``measures``: the paper's Tables 1-2 measures (Left / Ahead / Right shares, max gain) and the
  episodes that produce them, in physics and on a model; Fig. 2's physics replay.
- ``moving_target``: a trained configuration and the reference controllers on the moving target.
- ``fidelity``: the fidelity report with random walks over a random GA population.
- ``on_policy_report``: both transition models against physics on the steps learned controllers
  (a small QDSEGA on each model) and the oracle take, by what precedes the step.
- ``target_paths``: the moving target's path chosen by what the reference controllers score on it, and
  issue 26's path criteria (``path_criteria``, ``posture_optimum_report``).
- ``ga_diagnostics``: why the GA does not climb, four measurements (its intervals from
  ``stats.resampling``, a leaf module).
- ``far_target``: QDSEGA with the target out of reach, its controllers replayed in physics.

May import: the algorithm below it (``qdsega``, ``learning``, ``ga``), ``envs``, TensorDict / TorchRL
and torch. Never the run plumbing, nor the statistics beyond ``stats.resampling`` (``tests/test_layering.py``).
"""
