"""The fragments, one module per study; importing this package registers them all."""

from . import correction, findings, fixed_target, ga_studies, learned, moving_target, posture_optimum, robot, speed  # noqa: F401
