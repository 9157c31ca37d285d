"""Planar poses (x, y, yaw) and their composition, batched over leading dims.

A posture step's motion is stored as a *body-frame* delta (dx forward, dy left,
dyaw counter-clockwise) measured from the robot's pose before the step, so the
same measured motion applies wherever the robot stands and however it faces.

Cosines and sines come from :func:`envs.util.fpmath.cos_sin` (the same bits on every CPU, and in
the C Q-learning kernel), not ``torch.cos``/``torch.sin`` (whose last bit depends on the CPU).
"""

from __future__ import annotations

import math

import torch

from .util.fpmath import cos_sin


def wrap_angle(angle: torch.Tensor) -> torch.Tensor:
    """Wrap radians to [-pi, pi)."""
    return torch.remainder(angle + math.pi, 2 * math.pi) - math.pi


def compose(pose: torch.Tensor, delta: torch.Tensor) -> torch.Tensor:
    """World pose ``[..., 3]`` moved by a body-frame ``delta`` ``[..., 3]`` -> new world pose."""
    x, y, yaw = pose.unbind(-1)
    dx, dy, dyaw = delta.unbind(-1)
    c, s = cos_sin(yaw)
    return torch.stack((x + c * dx - s * dy, y + s * dx + c * dy, wrap_angle(yaw + dyaw)), dim=-1)


def relative(pose_from: torch.Tensor, pose_to: torch.Tensor) -> torch.Tensor:
    """The body-frame delta that takes ``pose_from`` to ``pose_to`` (inverse of :func:`compose`)."""
    x0, y0, yaw0 = pose_from.unbind(-1)
    x1, y1, yaw1 = pose_to.unbind(-1)
    c, s = cos_sin(yaw0)
    dx, dy = x1 - x0, y1 - y0
    return torch.stack((c * dx + s * dy, -s * dx + c * dy, wrap_angle(yaw1 - yaw0)), dim=-1)


def point_ahead(pose: torch.Tensor, offset: float) -> torch.Tensor:
    """The point ``offset`` metres ahead of the body centre (the head), ``[..., 2]``."""
    x, y, yaw = pose.unbind(-1)
    c, s = cos_sin(yaw)
    return torch.stack((x + offset * c, y + offset * s), dim=-1)
