"""Statistics of the results and their figures, on ``scipy.stats`` with every random draw seeded.

- ``resampling``: bootstrap intervals, permutation tests, first generation above a gain.
- ``fig2``: the paper's Fig. 2 statistics (mean gain per generation, the methods compared).
- ``tables``: the paper's Tables 1-2 statistics (Left / Ahead / Right shares, max gain).
- ``plots``: the Fig. 2 plot (matplotlib).
- ``moving_target_tables``: the moving-target job's Tables 1-3 as markdown.
- ``ga_ablation``: the GA ablation's per-variant summaries and table.
- ``task_sensitivity``: the task-sensitivity grid (D0 x unit), its per-cell summaries and table.

May import: ``qdsega_torch.paper``, ``envs.task`` (the bearing labels, the grid's tasks), numpy, scipy,
matplotlib. Never the GA, Q-learning, the run plumbing, nor the evaluation and its studies, which import
the statistics (``tests/test_layering.py``).
"""
