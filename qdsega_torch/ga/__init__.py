"""The genetic algorithm on posture populations: pure, batched tensor functions.

- ``operators``: similarity, crossover (uniform / neighboring), mutation, parent selection,
  deduplication, random populations.
- ``fitness``: the fitness of each individual from its Q-table row and column and its usage.
- ``generation``: one GA generation (``GAConfig``, ``ga_step``) and the Q-table restructuring.

May import: ``envs`` (the posture encoding) and torch. Never Q-learning, evaluation, statistics
or the run plumbing (``tests/test_layering.py``).
"""
