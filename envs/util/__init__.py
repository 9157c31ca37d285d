"""Generic helpers of the envs and the algorithm: CPU-independent math (:mod:`.fpmath`), atomic file writes
(:mod:`.atomic_write`) and option checks (:mod:`.checks`). Nothing here knows the robot or the task."""
