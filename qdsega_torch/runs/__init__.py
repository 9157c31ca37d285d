"""Run plumbing for the recipes: options and presets (``options.py``, ``run_args.py``, ``ppo_run.py``),
output folders, signals and resume (``recipe_run.py``), atomic checkpoints (``checkpoint.py``), the
training loop with its logging (``training_loop.py``, ``tensorboard.py``) and Ray (``distributed.py``).

It may import everything below it (the algorithm, evaluation, statistics, baselines, ``envs``); nothing
in ``qdsega_torch`` outside this package imports it.
"""
