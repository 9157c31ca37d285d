"""The quasi-static transition model: the robot as a statically stable walker, in tensor math.

:class:`QuasiStaticModel` answers the same questions as
:class:`envs.transitions.measured_model.PostureTransitionModel` (for a pair of postures ``src -> dst``:
the body-frame motion of one step and whether the robot ends stuck) from the robot's geometry
alone, with batched tensor math on any device: no PyBullet, nothing measured, nothing cached.
It is an *idealised* second model beside physics (QDSEGA was first applied to static walkers),
fast enough to run the paper's full protocol on one machine; it is never physics.

Model semantics
---------------
Feet. A leg's foot is the centre of its capsule's end cap, ``leg_length - leg_radius`` from
the hip along the leg (the point that stands on flat ground, as in
:meth:`RobotConfig.standing_height`). Its planar position in the body frame (x forward, y left)
comes from :func:`envs.robot.joint_targets`, the angles the physics robot commands: lift
(splay ``lift_down_deg`` / ``lift_up_deg`` from vertical, outward) then swing about the hip's
vertical axis::

    foot = hip + Rz(swing) . Rx(lift) . (0, 0, -(leg_length - leg_radius))      (x, y kept)

    reach r = (leg_length - leg_radius) sin(lift_down_deg) = 0.118 m (defaults)
    front / back: x = hip_x(row) +/- r sin(swing_deg),  y = +/-(body_width / 2 + r cos(swing_deg))

A leg is *down* when its lift bit is 0.

Motion. The *stance* legs of a step are those down in both ``src`` and ``dst``: their feet
stay where they are on the ground while the hips swing, and the body moves so that they
stay fixed::

    old body frame (= world, the robot at the origin)      new body frame
       stance foot i at P_i (src posture)                    at Q_i (dst posture)

    Q'_i  = P_i + displacement_scale * (Q_i - P_i)          (the part of the swing that is not slip)
    delta = argmin over rigid (R, t) of  sum_i |R Q'_i + t - P_i|^2     (2-D Kabsch / Procrustes)

so a stance foot that swings from front to back by ``2 r sin(swing_deg)`` carries the body
forward by ``displacement_scale`` times that. ``delta = (t_x, t_y, angle(R))``: metres
forward and to the left in the body frame of the robot at ``src`` and the counter-clockwise
yaw change (radians), the frame of :mod:`envs.frames` and of the physics model. With fewer
than two stance legs the fit is not determined and the body does not move (``delta = 0``).
Legs that lift or land during the step do not move the body.

``displacement_scale`` is the one free parameter: in physics the feet slip, and the canonical
forward gait covers 0.544 m in 100 steps where the geometry alone (scale 1) gives 1.232 m.
Its default is calibrated on physics by ``recipes/calibrate_quasi_static.py`` on the forward gait
and the 3-phase wave together (see :class:`QuasiStaticConfig`).

What this model cannot walk: gaits that push with *landing* legs (up in ``src``, down in ``dst``,
touching down while they swing back). The fastest gait found, :func:`envs.gaits.fastest_cycle`
(3 legs down per posture, every push a landing stroke), walks 1.485 m in 100 physics steps and
0.010 m here. So the quasi-static model's gains in the ``fastest-gait`` unit stay below 40: its own
fastest straight gait of the search is the 3-phase wave, about 27 units (docs/robot.md).

Support. The destination is statically stable when at least 3 legs are down in ``dst`` and
the centre of mass lies inside the convex hull of their feet (the support polygon) by more than
``support_margin``. The centre of mass is the body centre: the robot's leg links carry their
mass at the hip joints (``LeggedRobot`` gives every link its inertial frame at the joint) and
the hips are symmetric, so it does not move with the posture. Otherwise the body is not
carried by the legs and rests on its belly:

- ``belly_contact = not supported`` (depends on ``dst`` only);
- ``fallen = False`` always [ours]: a statically stable walker has no tilt and no dynamics,
  so nothing here can topple past ``RobotConfig.fall_tilt_deg``; a low body with six legs a
  side lands on its belly instead, which is what ``belly_contact`` says. (Reporting an
  unsupported posture as fallen would also *terminate* episodes, a different task from the
  physics one, where such a step is penalised but the episode goes on.)
- ``stuck = envs.task.is_stuck(belly_contact, fallen)``, the physics model's definition,
  which here is ``not supported``.

The motion rule does not depend on the support: a stuck step still moves the body by its
stance feet [ours], so motion and support are two independent rules (and the stuck penalty,
not a frozen body, is what the learner sees). Physics agrees: on 1,817 measured pairs the
physics-stuck steps moved *more* (mean |dx| 6.9 mm against 3.7 mm), and freezing the stuck
steps here lowered the per-pair dx correlation with physics from 0.50 to 0.45.
``support_margin`` stays 0: margins of 1-3 cm changed the stuck agreement on those pairs by at
most 2 points (0.90 at 0 m), no reason for a second tuned number.

Interface. As :class:`~envs.transitions.measured_model.PostureTransitionModel`: ``model(src, dst)``,
``model.table(population)``, ``config`` (the :class:`RobotConfig`), ``hits`` / ``misses`` /
``hit_rate``, ``stats()``, ``prefetch``, ``flush``, ``reload``, ``start``, ``close`` and the
context manager; ``kind = "quasi-static"`` says which model made a result. ``hits`` counts
the pairs computed; ``misses`` is always 0 (no pair is ever measured in physics), so
``pairs_measured`` of a QDSEGA generation on this model is 0.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
import time
from dataclasses import dataclass

import numpy as np
import torch
from tensordict import TensorDict

from ..util.fpmath import atan2, cos_sin, sqrt
from ..posture import NUM_GENE_VALUES, NUM_LEGS, lift_bits, validate_genes
from ..robot import RobotConfig, joint_targets
from ..task import is_stuck
from .protocol import ComputedModel

__all__ = ["QuasiStaticConfig", "QuasiStaticModel", "foot_positions", "rigid_fit_2d", "support_distance",
           "stance_motion", "pairwise_stance_motion"]

_SUPPORT_TOLERANCE_M = 1e-9
"""Float rounding: a centre of mass exactly on a support-polygon edge (symmetric postures) must not
count as inside by 1e-17 m."""


@dataclass(frozen=True)
class QuasiStaticConfig:
    """The free parameters of the quasi-static model (see the module's "Model semantics")."""

    displacement_scale: float = 0.4145
    """Fraction of a stance foot's geometric swing displacement that moves the body (the rest is
    foot slip), in (0, 1]. The default is what ``python recipes/calibrate_quasi_static.py`` printed
    for ``RobotConfig()``, fitted (relative least squares) on two gaits of 100 steps: the canonical
    forward gait (physics 0.5436 m, here 0.5105 m, -6.1 %) and the 3-phase wave ``wave3`` (physics
    0.9635 m, here 1.0159 m, +5.4 %); one factor cannot fit both, as slip depends on how many legs
    stand. The turning gaits turn +102.4 / -102.4 deg (physics +103.9 / -104.6). The fastest gait,
    which pushes with landing legs, moves 0.010 m here (physics 1.485 m). Fitted on the forward gait
    alone (``--fit forward``) the factor is 0.4414. Recalibrate after changing the robot."""
    support_margin: float = 0.0
    """How far (m) the centre of mass must lie inside the support polygon for a posture to stand,
    >= 0 (0: anywhere strictly inside)."""

    def validate(self) -> "QuasiStaticConfig":
        s = self.displacement_scale
        if isinstance(s, bool) or not isinstance(s, (int, float)) or not math.isfinite(s) or not 0.0 < s <= 1.0:
            raise ValueError(f"QuasiStaticConfig.displacement_scale must be a number in (0, 1], got {s!r}")
        m = self.support_margin
        if isinstance(m, bool) or not isinstance(m, (int, float)) or not math.isfinite(m) or m < 0.0:
            raise ValueError(f"QuasiStaticConfig.support_margin must be a finite number >= 0 (m), got {m!r}")
        return self

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)


# =============================================================================== pure functions
def foot_positions(config: RobotConfig) -> torch.Tensor:
    """Planar foot positions in the body frame for every leg and gene: ``[12, 4, 2]`` float64 (m).

    ``out[leg, gene] = (x, y)``, from :func:`envs.robot.joint_targets` (the physics robot's joint
    angles, so the sign conventions are the robot's)::

        foot = hip + Rz(swing) . Rx(lift) . (0, 0, -(leg_length - leg_radius))
    """
    foot_len = config.leg_length - config.leg_radius
    out = torch.empty((NUM_LEGS, NUM_GENE_VALUES, 2), dtype=torch.float64)
    for gene in range(NUM_GENE_VALUES):
        angles = torch.from_numpy(joint_targets(np.full(NUM_LEGS, gene), config))  # [12, 2] (swing, lift)
        (cos_swing, sin_swing), (_, sin_lift) = cos_sin(angles[:, 0]), cos_sin(angles[:, 1])
        # Rx(lift) (0, 0, -L) = (0, L sin lift, -L cos lift); then Rz(swing) in the plane
        ly = foot_len * sin_lift
        out[:, gene, 0] = -sin_swing * ly
        out[:, gene, 1] = cos_swing * ly
    for leg in range(NUM_LEGS):
        out[leg, :, 0] += config.hip_x(leg // 2)
        out[leg, :, 1] += (0.5 if leg % 2 == 0 else -0.5) * config.body_width
    return out


def rigid_fit_2d(source: torch.Tensor, target: torch.Tensor, weight: torch.Tensor) -> torch.Tensor:
    """Least-squares planar rigid transform taking ``source`` points onto ``target`` (2-D Kabsch).

    ``source``, ``target``: ``[..., k, 2]``; ``weight``: ``[..., k]`` (bool or float >= 0), all
    broadcastable. Returns ``[..., 3]`` = ``(t_x, t_y, theta)`` minimising
    ``sum_i w_i |R(theta) source_i + t - target_i|^2``; zeros where fewer than two points have
    weight (the fit is not determined)::

        source (centred) --rotate theta--> matches target (centred); t = mean(target) - R mean(source)
    """
    source, target = torch.broadcast_tensors(source, target)
    w = weight.to(source.dtype).expand(source.shape[:-1])
    wx = w.unsqueeze(-1)
    (sx, sy), (tx, ty) = source.unbind(-1), target.unbind(-1)
    dot = ordered_sum(w * (sx * tx + sy * ty), -1)
    cross = ordered_sum(w * (sx * ty - sy * tx), -1)
    return _fit_from_moments(ordered_sum(w, -1), ordered_sum(wx * source, -2), ordered_sum(wx * target, -2), dot,
                             cross, (weight.expand(source.shape[:-1]) > 0).sum(-1))


def ordered_sum(t: torch.Tensor, dim: int) -> torch.Tensor:
    """``t.sum(dim)`` added strictly in index order: ``torch.sum``'s order follows the CPU's
    vector width, so its last bit would depend on the machine (README, Reproducibility)."""
    parts = t.unbind(dim)
    total = parts[0]
    for part in parts[1:]:
        total = total + part
    return total


def _fit_from_moments(total, source_sum, target_sum, dot, cross, count) -> torch.Tensor:
    """:func:`rigid_fit_2d` from the weighted moments of the points: ``total = sum w``,
    ``*_sum = sum w p`` ``[..., 2]``, ``dot = sum w s.t``, ``cross = sum w s x t``, ``count`` the
    points with weight. Centring subtracts ``(sum w s) o (sum w t) / total`` from dot and cross."""
    safe = total.clamp_min(torch.finfo(total.dtype).tiny)
    sx, sy = source_sum.unbind(-1)
    tx, ty = target_sum.unbind(-1)
    theta = atan2(cross - (sx * ty - sy * tx) / safe, dot - (sx * tx + sy * ty) / safe)
    c, s = cos_sin(theta)
    out = torch.stack(((tx - (c * sx - s * sy)) / safe, (ty - (s * sx + c * sy)) / safe, theta), dim=-1)
    return torch.where((count >= 2).unsqueeze(-1), out, torch.zeros_like(out))


def support_distance(feet: torch.Tensor, down: torch.Tensor) -> torch.Tensor:
    """Signed distance (m) of the origin inside the convex hull of the down feet: ``[...]``.

    ``feet``: ``[..., k, 2]``, ``down``: ``[..., k]`` bool. Positive inside (the distance to the
    nearest hull edge), <= 0 outside or on the boundary, ``-inf`` with fewer than 3 down feet.
    It is the minimum of the support function ``h(u) = max_i feet_i . u`` over the unit normals of
    every line through two down feet (the hull's edges are among them)::

          u ^      h(u) = how far the polygon reaches in direction u;
            |      the origin is inside by d  <=>  h(u) >= d for every u
        ----+----  (only the hull edges' normals can attain the minimum)
    """
    k = feet.shape[-2]
    i, j = torch.triu_indices(k, k, 1, device=feet.device)
    edge = feet[..., j, :] - feet[..., i, :]  # [..., pairs, 2]
    ex, ey = edge.unbind(-1)
    length = sqrt(ex * ex + ey * ey).unsqueeze(-1)
    normal = torch.stack((ey, -ex), dim=-1) / length.clamp_min(1e-12)
    normal = torch.cat((normal, -normal), dim=-2)  # both orientations: [..., 2 pairs, 2]
    nx, ny = normal.unsqueeze(-2).unbind(-1)  # [..., 2 pairs, 1]
    fx, fy = feet.unsqueeze(-3).unbind(-1)  # [..., 1, k]
    reach = nx * fx + ny * fy  # [..., 2 pairs, k]: normal . foot, no matrix product (its order is the BLAS's)
    reach = reach.masked_fill(~down.unsqueeze(-2), -math.inf).amax(-1)  # h(u)
    usable = down[..., i] & down[..., j] & (length.squeeze(-1) > 1e-12)
    usable = torch.cat((usable, usable), dim=-1)
    distance = reach.masked_fill(~usable, math.inf).amin(-1)
    return torch.where(down.sum(-1) >= 3, distance, torch.full_like(distance, -math.inf))


def stance_motion(src_feet: torch.Tensor, src_down: torch.Tensor, dst_feet: torch.Tensor, dst_down: torch.Tensor,
                  *, displacement_scale: float) -> torch.Tensor:
    """Body-frame motion ``[..., 3]`` of a step whose stance feet stay on the ground.

    ``*_feet``: ``[..., 12, 2]`` body-frame foot positions before / after; ``*_down``: ``[..., 12]``
    bool; all broadcastable. The stance legs are down in both; each stance foot's displacement
    relative to the body is scaled by ``displacement_scale`` (slip), then the new body pose is the
    rigid fit that maps the feet in the new body frame onto where they stood (module docstring)::

        P (feet, old frame)   Q' = P + s (Q - P) (feet, new frame)   ->   delta = fit(Q' -> P)
    """
    stance = src_down & dst_down
    moved = src_feet + displacement_scale * (dst_feet - src_feet)
    return rigid_fit_2d(moved, src_feet, stance)


def _leg_moment(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    """``a @ b^T`` for ``[..., n, 12]`` operands, summed over the legs in order: ``[..., n, n]``."""
    out = a[..., :, None, 0] * b[..., None, :, 0]
    for k in range(1, a.shape[-1]):
        out = out + a[..., :, None, k] * b[..., None, :, k]
    return out


def pairwise_stance_motion(feet: torch.Tensor, down: torch.Tensor, *, displacement_scale: float) -> torch.Tensor:
    """:func:`stance_motion` for every ordered pair of a population: ``[..., n, 12, 2]`` feet and
    ``[..., n, 12]`` down -> ``[..., n, n, 3]``, entry ``[..., i, j]`` the step ``i -> j``.

    The same fit from the same moments, each a product summed over the legs (the stance weight of
    leg k in pair (i, j) is ``d_ik d_jk``), so no ``[n, n, 12, 2]`` tensor is built::

        sum_k d_ik d_jk f(P_ik) g(Q_jk)  =  (D * f(P)) (D * g(Q))^T        [..., n, n]

    summed leg by leg in order (:func:`_leg_moment`), not by a matrix product, whose order of
    additions is the BLAS library's and the CPU's.
    """
    s = displacement_scale
    d = down.to(feet.dtype)  # [..., n, 12]
    dp = d.unsqueeze(-1) * feet  # D * P (and D * Q: the same population)
    px, py = dp.unbind(-1)
    mm = _leg_moment  # sum over legs of a_ik b_jk, in leg order
    total = mm(d, d)
    p_sum = torch.stack((mm(px, d), mm(py, d)), dim=-1)  # sum w P (row i's feet)
    q_sum = torch.stack((mm(d, px), mm(d, py)), dim=-1)  # sum w Q (column j's feet)
    moved_sum = (1 - s) * p_sum + s * q_sum  # Q' = (1 - s) P + s Q
    p_sq = px * feet[..., 0] + py * feet[..., 1]  # d |P|^2
    dot = (1 - s) * mm(p_sq, d) + s * (mm(px, px) + mm(py, py))  # sum w Q'.P
    cross = s * (mm(py, px) - mm(px, py))  # sum w Q' x P (P x P = 0)
    return _fit_from_moments(total, moved_sum, p_sum, dot, cross, total.round())  # total counts the stance legs


# =============================================================================== the model
class QuasiStaticModel(ComputedModel):
    """Posture transitions of a statically stable walker, ``(src, dst) -> (delta, stuck, fallen,
    belly_contact)``, computed from the robot's geometry (see the module's "Model semantics").

    Args:
        robot_config: the robot (default ``RobotConfig()``): hip positions, body width, leg length
            and radius, splay and swing angles.
        quasi_static: the model's own parameters (default ``QuasiStaticConfig()``, calibrated).
        device: where the tensor math runs (default: on the input's device); results are returned
            on the input's device, as the physics model does.
    """

    kind = "quasi-static"

    def __init__(self, robot_config: RobotConfig | None = None, *, quasi_static: QuasiStaticConfig | None = None,
                 device: torch.device | str | None = None):
        self.config = robot_config if robot_config is not None else RobotConfig()
        if not isinstance(self.config, RobotConfig):
            raise TypeError(f"robot_config must be a RobotConfig, got {type(self.config).__name__}")
        self.config.validate()
        if self.config.leg_radius < 0 or self.config.leg_radius >= self.config.leg_length:
            raise ValueError(f"RobotConfig.leg_radius must be in [0, leg_length = {self.config.leg_length}), "
                             f"got {self.config.leg_radius}")
        for name in ("lift_down_deg", "lift_up_deg"):
            if not 0.0 <= getattr(self.config, name) < 90.0:
                raise ValueError(f"RobotConfig.{name} must be in [0, 90) deg for a standing robot, "
                                 f"got {getattr(self.config, name)}")
        self.quasi_static = quasi_static if quasi_static is not None else QuasiStaticConfig()
        if not isinstance(self.quasi_static, QuasiStaticConfig):
            raise TypeError(f"quasi_static must be a QuasiStaticConfig, got {type(self.quasi_static).__name__}")
        self.quasi_static.validate()
        self.device = None if device is None else torch.device(device)
        blob = json.dumps({"model": self.kind, "robot_config": self.config.to_dict(),
                           "quasi_static": self.quasi_static.to_dict()}, sort_keys=True).encode()
        self.digest = hashlib.sha256(blob).hexdigest()[:16]
        """Hash of the robot and the model's parameters (names the model in results)."""
        self._feet = foot_positions(self.config)  # [12, 4, 2] float64, moved to the compute device on use
        self.hits = 0
        self.misses = 0
        self.compute_seconds = 0.0
        self._closed = False

    # ------------------------------------------------------------ public API
    def __call__(self, src: torch.Tensor, dst: torch.Tensor) -> TensorDict:
        """Transitions for pairs ``src[i] -> dst[i]``; ``src``, ``dst`` int gene tensors ``[..., 12]``
        of the same shape. Returns a TensorDict with the batch size ``src.shape[:-1]`` on ``src``'s
        device: ``delta`` float32 ``[..., 3]``, ``stuck``, ``fallen``, ``belly_contact`` bool."""
        self._check_open()
        src = validate_genes(src, what="src")
        dst = validate_genes(dst, what="dst")
        out_device = src.device
        if src.shape != dst.shape:
            raise ValueError(
                f"src and dst must have the same shape [N, {NUM_LEGS}], got {tuple(src.shape)} and {tuple(dst.shape)}"
            )
        t0 = time.perf_counter()
        device = self.device if self.device is not None else src.device
        src_feet, src_down = self._legs(src, device)
        dst_feet, dst_down = self._legs(dst, device)
        delta = stance_motion(src_feet, src_down, dst_feet, dst_down,
                              displacement_scale=self.quasi_static.displacement_scale)
        belly = ~self._supported(dst_feet, dst_down)
        out = self._result(delta, belly, tuple(src.shape[:-1]), out_device)
        self.compute_seconds += time.perf_counter() - t0
        self.hits += src[..., 0].numel()
        return out

    def table(self, population: torch.Tensor) -> TensorDict:
        """All pairs of a population ``[..., n, 12]``: TensorDict ``[..., n, n]``, entry ``[..., i, j]``
        is the step from individual ``i`` (row, src) to individual ``j`` (column, dst); one
        vectorised computation."""
        self._check_open()
        genes = validate_genes(population, what="population")
        out_device = genes.device
        if genes.ndim < 2:
            raise ValueError(f"population must have shape [..., n, {NUM_LEGS}], got shape {tuple(genes.shape)}")
        t0 = time.perf_counter()
        feet, down = self._legs(genes, self.device if self.device is not None else genes.device)  # [..., n, 12(, 2)]
        delta = pairwise_stance_motion(feet, down, displacement_scale=self.quasi_static.displacement_scale)
        n = genes.shape[-2]
        belly = (~self._supported(feet, down)).unsqueeze(-2).expand(*genes.shape[:-2], n, n).contiguous()  # by dst
        out = self._result(delta, belly, tuple(genes.shape[:-1]) + (n,), out_device)
        self.compute_seconds += time.perf_counter() - t0
        self.hits += n * n * int(np.prod(genes.shape[:-2], dtype=np.int64))
        return out

    def prefetch(self, src: torch.Tensor, dst: torch.Tensor) -> int:
        """Nothing to measure: checks the inputs and returns 0 (the pairs measured)."""
        self._check_open()
        src = validate_genes(src, what="src")
        dst = validate_genes(dst, what="dst")
        if src.shape != dst.shape:
            raise ValueError(
                f"src and dst must have the same shape [N, {NUM_LEGS}], got {tuple(src.shape)} and {tuple(dst.shape)}"
            )
        return 0

    def stats(self) -> dict:
        return {
            "kind": self.kind,
            "digest": self.digest,
            "hits": self.hits,
            "misses": self.misses,
            "hit_rate": self.hit_rate,
            "measure_seconds": 0.0,
            "compute_seconds": self.compute_seconds,
            "computed_pairs_per_s": self.hits / self.compute_seconds if self.compute_seconds > 0 else 0.0,
            "quasi_static": self.quasi_static.to_dict(),
        }

    def close(self) -> None:
        """Mark the model closed (later calls raise, as the physics model's do). Idempotent."""
        self._closed = True

    def __enter__(self) -> "QuasiStaticModel":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def __repr__(self) -> str:
        return (f"QuasiStaticModel(digest={self.digest}, displacement_scale={self.quasi_static.displacement_scale}, "
                f"support_margin={self.quasi_static.support_margin}, device={self.device})")

    # ------------------------------------------------------------ internals
    def _check_open(self) -> None:
        if self._closed:
            raise RuntimeError("QuasiStaticModel is closed")

    def _legs(self, genes: torch.Tensor, device: torch.device) -> tuple[torch.Tensor, torch.Tensor]:
        """``[..., 12]`` genes -> (feet ``[..., 12, 2]`` float64, down ``[..., 12]`` bool) on ``device``."""
        genes = genes.to(device)
        table = self._feet.to(device)
        feet = table[torch.arange(NUM_LEGS, device=device), genes]  # [..., 12, 2]
        return feet, lift_bits(genes) == 0

    def _supported(self, feet: torch.Tensor, down: torch.Tensor) -> torch.Tensor:
        return support_distance(feet, down) > self.quasi_static.support_margin + _SUPPORT_TOLERANCE_M

    @staticmethod
    def _result(delta: torch.Tensor, belly: torch.Tensor, batch: tuple, device: torch.device) -> TensorDict:
        fallen = torch.zeros_like(belly)
        return TensorDict(
            {"delta": delta.to(torch.float32), "stuck": is_stuck(belly, fallen), "fallen": fallen,
             "belly_contact": belly},
            batch_size=batch,
        ).to(device)
