"""Searches over the robot's gaits and the task's calibration, measured in physics: the fastest wave gaits
(:mod:`.gait_search`), the turning gaits (:mod:`.turning_search`), the fixed target's D0
(:mod:`.target_calibration`). Run by ``recipes/gait_search.py`` and ``recipes/calibrate_target.py``."""
