"""The fragments, one module per study; importing this package registers them all."""

from . import (  # noqa: F401
    correction, findings, fixed_target, ga_studies, heading, learned, moving_target, peers, posture_optimum, robot, speed,
)
