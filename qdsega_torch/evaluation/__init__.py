"""Learned and reference controllers, and the measures they are judged by.

- ``policy``: a population and its Q-table as a TorchRL ``TensorDictModule`` (``qtable_policy``).
- ``references``: the stationary, straight, random and oracle controllers.
- ``measures``: the paper's Tables 1-2 measures (Left / Ahead / Right shares, max gain) and the
  episodes that produce them, in physics and on a model; Fig. 2's physics replay.
- ``moving_target``: a trained configuration and the reference controllers on the moving target.
- ``fidelity``: the fidelity report with random walks over a random GA population.

May import: the algorithm below it (``qdsega.start_individual``, ``ga.operators.random_population``), ``envs``, TensorDict / TorchRL
and torch. Never the statistics or the run plumbing (``tests/test_layering.py``).
"""
