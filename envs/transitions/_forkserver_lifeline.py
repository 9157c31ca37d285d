"""Preloaded by the measurement pool's forkserver (first, before the heavy modules): ends the
forkserver when the run that started it is gone (see :mod:`envs.transitions.lifeline`). Importing it
anywhere else does nothing."""

from .lifeline import arm_forkserver

ARMED = arm_forkserver()
