"""QDSEGA's tabular Q-learning on posture-transition tables, batched over experiments.

- ``qlearning``: the configuration, ``learn`` (one generation's trials), ``greedy_trial`` and the
  backend choice.
- ``qlearning_reference``: the plain-torch definition of a trial; ``qlearning_fast``: the same
  trial in the C kernel (``_kernels/``, compiled at first use), bit for bit.
- ``qlearning_inputs``: the random numbers and target tables both backends read.

May import: ``envs`` (the task step, ``envs.util.fpmath``) and torch. Never the GA, evaluation,
statistics or the run plumbing (``tests/test_layering.py``).
"""
