"""The 12-legged robot in PyBullet: geometry, physics settings and one posture step.

The body is a box with 6 legs a side. Each leg has two position-controlled
revolute joints: a *swing* joint about the body's vertical axis (front/back)
and a *lift* joint about the body's long axis (down/up). Legs are splayed
outward: "down" is ``lift_down_deg`` from vertical, "up" ``lift_up_deg``.

Top view (x forward, y left)::

        leg 0  o---+-------------+---o  leg 1      k = 0 (front)
        leg 2  o---|             |---o  leg 3
         ...       |    body     |       ...
        leg 10 o---+-------------+---o  leg 11     k = 5 (back)

Every physical parameter lives in :class:`RobotConfig`; its :meth:`RobotConfig.digest`
keys the transition cache, so a different setting is a different model.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
from collections import OrderedDict
from dataclasses import dataclass

import numpy as np

from .posture import LEGS_PER_SIDE, NUM_LEGS

try:  # pybullet is a hard dependency, imported lazily so that `import envs` stays cheap.
    import pybullet as _p
    from pybullet_utils import bullet_client as _bullet_client
except ImportError as exc:  # pragma: no cover - exercised only on broken installs
    _p = None
    _IMPORT_ERROR = exc


PHYSICS_VERSION = 1
"""Bump when the robot's construction or stepping code changes: it is part of the cache key, so
transitions measured by older code are never reused."""

_CLEAR_OF_GROUND_M = 10.0
"""Where :meth:`LeggedRobot._restore` lifts the body to empty the contact manifolds: far beyond
Bullet's contact breaking threshold (0.02 m), so every point is dropped."""


@dataclass(frozen=True)
class RobotConfig:
    """Geometry, masses, motors and simulation settings of the robot (SI units, degrees for angles).

    The defaults were tuned so that a posture step's outcome depends on the two
    postures and little on older history (see ``docs/robot.md`` and
    ``recipes/fidelity.py``).
    """

    body_length: float = 0.5
    """Body length along x (m)."""
    body_width: float = 0.12
    """Body width along y (m); hips sit on its long sides."""
    body_height: float = 0.04
    """Body thickness (m)."""
    body_mass: float = 1.5
    """Body mass (kg)."""
    leg_length: float = 0.14
    """Hip-to-foot-tip length of a leg (m)."""
    leg_radius: float = 0.01
    """Radius of the leg capsule; its rounded end is the foot (m)."""
    leg_mass: float = 0.05
    """Mass of one leg link (kg)."""
    hip_mass: float = 0.01
    """Mass of the small link between the swing and the lift joint (kg)."""
    leg_spacing: float = 0.08
    """Distance between neighbouring hips along the body (m); rows are centred on the body."""
    swing_deg: float = 6.0
    """Swing angle of "front" (+) and "back" (-) about the vertical axis (deg)."""
    lift_down_deg: float = 65.0
    """Leg angle from vertical, splayed outward, when "down" (deg)."""
    lift_up_deg: float = 85.0
    """Leg angle from vertical when "up" (deg)."""
    motor_force: float = 4.0
    """Maximum motor torque of every joint (N m)."""
    position_gain: float = 0.3
    """PyBullet POSITION_CONTROL positionGain (kp)."""
    velocity_gain: float = 1.0
    """PyBullet POSITION_CONTROL velocityGain (kd)."""
    max_joint_speed: float = 0.0
    """Joint speed limit of the position controller (rad/s); 0 = none. A limit keeps posture changes quasi-static."""
    foot_friction: float = 0.5
    """Lateral friction of the legs (and the ground is 1.0, PyBullet combines by product)."""
    foot_anisotropy: float = 1.0
    """Friction scale across a foot's push direction (1 = isotropic Coulomb friction)."""
    ground_friction: float = 1.0
    """Lateral friction of the ground plane."""
    gravity: float = 9.81
    """Gravity (m/s^2)."""
    time_step: float = 1.0 / 120.0
    """Physics time step (s)."""
    solver_iterations: int = 50
    """Bullet constraint solver iterations per time step."""
    global_cfm: float = 1.5e-2
    """Bullet globalCFM: softens contacts so the load spreads evenly over the feet."""
    substeps: int = 35
    """Maximum physics steps per posture change (one env step)."""
    min_substeps: int = 35
    """Physics steps always simulated before the at-rest test may end a posture change."""
    rest_check_every: int = 10
    """How often (in physics steps) the at-rest test runs after ``min_substeps``."""
    rest_linear_speed: float = 0.004
    """Body speed under which the robot counts as at rest (m/s)."""
    rest_angular_speed: float = 0.02
    """Body angular speed under which the robot counts as at rest (rad/s)."""
    rest_joint_error_deg: float = 1.0
    """All joints within this many degrees of their command for the at-rest test."""
    settle_substeps: int = 240
    """Physics steps of the canonical settle after a reset (s of sim = settle_substeps * time_step)."""
    fall_tilt_deg: float = 60.0
    """Roll or pitch beyond this counts as fallen (terminates an episode)."""

    # --- derived quantities -------------------------------------------------
    def hip_x(self, row: int) -> float:
        """x of the hips of row k in the body frame (k = 0 at the front)."""
        return (0.5 * (LEGS_PER_SIDE - 1) - row) * self.leg_spacing

    @property
    def head_offset(self) -> float:
        """Distance from the body centre to its head (front face centre), m."""
        return 0.5 * self.body_length

    def standing_height(self) -> float:
        """Body-centre height with all feet down on flat ground (m)."""
        foot_centre = self.leg_length - self.leg_radius
        return foot_centre * math.cos(math.radians(self.lift_down_deg)) + self.leg_radius

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)

    def digest(self) -> str:
        """Stable hash of every setting (keys the transition cache)."""
        blob = json.dumps({"physics_version": PHYSICS_VERSION, **self.to_dict()}, sort_keys=True).encode()
        return hashlib.sha256(blob).hexdigest()[:16]

    def validate(self) -> None:
        for name in ("body_length", "body_width", "body_height", "body_mass", "leg_length", "leg_mass",
                     "motor_force", "time_step"):
            if getattr(self, name) <= 0:
                raise ValueError(f"RobotConfig.{name} must be > 0, got {getattr(self, name)}")
        if not 0.3 <= self.body_length <= 1.5:
            raise ValueError(f"RobotConfig.body_length must be in 0.3..1.5 m, got {self.body_length}")
        if self.substeps < 1 or self.min_substeps < 1 or self.min_substeps > self.substeps:
            raise ValueError(
                f"RobotConfig needs 1 <= min_substeps <= substeps, got {self.min_substeps} and {self.substeps}"
            )
        if self.rest_check_every < 1:
            raise ValueError(f"RobotConfig.rest_check_every must be >= 1, got {self.rest_check_every}")


def joint_targets(genes: np.ndarray | list[int], config: RobotConfig) -> np.ndarray:
    """Joint angle targets (rad) for a 12-gene posture: ``[12, 2]`` = (swing, lift) per leg.

    Swing is a rotation about the body's z axis; a left leg swung back rotates
    by +swing (its foot moves to -x), a right leg by -swing. Lift rotates the
    leg outward from vertical about the body's x axis: +angle on the left,
    -angle on the right.
    """
    genes = np.asarray(genes, dtype=np.int64)
    back = (genes & 1).astype(bool)
    up = ((genes >> 1) & 1).astype(bool)
    side_sign = np.where(np.arange(NUM_LEGS) % 2 == 0, 1.0, -1.0)  # left +, right -
    swing = np.where(back, 1.0, -1.0) * math.radians(config.swing_deg) * side_sign
    lift = np.where(up, math.radians(config.lift_up_deg), math.radians(config.lift_down_deg)) * side_sign
    return np.stack([swing, lift], axis=-1)


def _quat_to_yaw(q) -> float:
    x, y, z, w = q
    return math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


@dataclass
class StepInfo:
    """What one posture step did (planar pose in the world frame)."""

    pose_before: tuple[float, float, float]
    pose_after: tuple[float, float, float]
    substeps: int
    belly_contact: bool
    fallen: bool


HEADING_FRAMES = ("world", "body")
"""Where the simulated robot faces between posture steps (:class:`LeggedRobot` ``heading_frame``)."""


def _compose2(pose, delta) -> tuple[float, float, float]:
    """Planar ``pose`` moved by the ``delta`` given in its frame (float64 math, as ``envs.frames.compose``)."""
    x, y, yaw = pose
    dx, dy, dyaw = delta
    c, s = math.cos(yaw), math.sin(yaw)
    return (x + c * dx - s * dy, y + s * dx + c * dy, math.atan2(math.sin(yaw + dyaw), math.cos(yaw + dyaw)))


def _inverse2(pose) -> tuple[float, float, float]:
    x, y, yaw = pose
    c, s = math.cos(yaw), math.sin(yaw)
    return (-(c * x + s * y), s * x - c * y, -yaw)


class LeggedRobot:
    """One robot in its own PyBullet client (``BulletClient``), headless unless ``gui=True``.

    ``heading_frame`` [ours]: PyBullet's contact friction is not rotation invariant (its two friction
    directions per contact are the world's x and y, solved apart: :mod:`envs.transitions.heading`), so the
    same steps walk differently facing 0 and 45 deg, and a straight gait veers toward the nearest world
    axis. ``"world"`` (the default) simulates the robot where it is. ``"body"`` uses the plane's symmetry
    instead: every reset settles facing +x at the origin and after every posture step the simulated body
    is turned back to face +x about its centre (velocities turned with it; joints are relative and stay),
    while :meth:`pose` and :class:`StepInfo` report the pose in the world the robot walks, composed from
    the simulated motion. Every step then happens facing where a measured pair is measured, and the
    robot's world heading no longer changes what its steps do::

        world frame   sim faces 0, 2.1, 4.2, ... deg (a spin)   friction axes turn against the body
        body frame    sim faces 0 -> 2.1 | 0 -> 2.1 | ...        the same friction every step

    The body frame changes no single step measured from a settle (the measured pairs are identical);
    it changes episodes of more than one step, so every result that uses it must name it.
    """

    def __init__(self, config: RobotConfig | None = None, *, gui: bool = False, heading_frame: str = "world"):
        if _p is None:  # pragma: no cover
            raise ImportError("pybullet is required for the physics robot") from _IMPORT_ERROR
        if heading_frame not in HEADING_FRAMES:
            raise ValueError(f"heading_frame must be one of {HEADING_FRAMES}, got {heading_frame!r}")
        self.heading_frame = heading_frame
        self._frame = (0.0, 0.0, 0.0)  # body frame: the world pose of the simulation's origin
        self.config = config or RobotConfig()
        self.config.validate()
        mode = _p.GUI if gui else _p.DIRECT
        self.client = _bullet_client.BulletClient(connection_mode=mode)
        self._build_world()
        self._genes = np.zeros(NUM_LEGS, dtype=np.int64)
        self._pristine = self.client.saveState()  # the world before any contact: what reset restores
        self._settled: OrderedDict[bytes, tuple[int, tuple[float, float, float]]] = OrderedDict()

    # ------------------------------------------------------------------ world
    def _build_world(self) -> None:
        c, cfg = self.client, self.config
        c.resetSimulation()
        c.setGravity(0, 0, -cfg.gravity)
        c.setPhysicsEngineParameter(
            fixedTimeStep=cfg.time_step,
            numSolverIterations=cfg.solver_iterations,
            numSubSteps=0,
            globalCFM=cfg.global_cfm,
            deterministicOverlappingPairs=1,
        )
        plane_shape = c.createCollisionShape(_p.GEOM_PLANE)
        self.plane = c.createMultiBody(0, plane_shape)
        c.changeDynamics(self.plane, -1, lateralFriction=cfg.ground_friction)
        self.body = self._build_robot()

    def _build_robot(self) -> int:
        c, cfg = self.client, self.config
        half = [cfg.body_length / 2, cfg.body_width / 2, cfg.body_height / 2]
        body_col = c.createCollisionShape(_p.GEOM_BOX, halfExtents=half)
        body_vis = c.createVisualShape(_p.GEOM_BOX, halfExtents=half, rgbaColor=[0.2, 0.4, 0.8, 1])
        capsule_len = max(cfg.leg_length - 2 * cfg.leg_radius, 1e-3)  # cylinder part; the caps add 2 r
        leg_col = c.createCollisionShape(
            _p.GEOM_CAPSULE, radius=cfg.leg_radius, height=capsule_len,
            collisionFramePosition=[0, 0, -cfg.leg_length / 2],
        )
        leg_vis = c.createVisualShape(
            _p.GEOM_CAPSULE, radius=cfg.leg_radius, length=capsule_len,
            visualFramePosition=[0, 0, -cfg.leg_length / 2], rgbaColor=[0.9, 0.5, 0.1, 1],
        )
        masses, cols, viss, positions, orns, parents, jtypes, axes = [], [], [], [], [], [], [], []
        for leg in range(NUM_LEGS):
            row, side = leg // 2, leg % 2
            y = cfg.body_width / 2 * (1 if side == 0 else -1)
            # hip link: swing joint about z at the body's side
            masses.append(cfg.hip_mass); cols.append(-1); viss.append(-1)
            positions.append([cfg.hip_x(row), y, 0.0]); orns.append([0, 0, 0, 1])
            parents.append(0); jtypes.append(_p.JOINT_REVOLUTE); axes.append([0, 0, 1])
            hip_link_index = len(masses)  # 1-based index of the link just added
            # leg link: lift joint about x, hanging along -z at zero angle
            masses.append(cfg.leg_mass); cols.append(leg_col); viss.append(leg_vis)
            positions.append([0, 0, 0]); orns.append([0, 0, 0, 1])
            parents.append(hip_link_index); jtypes.append(_p.JOINT_REVOLUTE); axes.append([1, 0, 0])
        n = len(masses)
        body = c.createMultiBody(
            baseMass=cfg.body_mass,
            baseCollisionShapeIndex=body_col,
            baseVisualShapeIndex=body_vis,
            basePosition=[0, 0, cfg.standing_height() + 0.01],
            linkMasses=masses,
            linkCollisionShapeIndices=cols,
            linkVisualShapeIndices=viss,
            linkPositions=positions,
            linkOrientations=orns,
            linkInertialFramePositions=[[0, 0, 0]] * n,
            linkInertialFrameOrientations=[[0, 0, 0, 1]] * n,
            linkParentIndices=parents,
            linkJointTypes=jtypes,
            linkJointAxis=axes,
        )
        for j in range(n):
            # one property per call: PyBullet silently drops a link's friction when it is combined with damping
            c.changeDynamics(body, j, lateralFriction=cfg.foot_friction)
            if cfg.foot_anisotropy != 1.0 and j % 2 == 1:
                # scale friction across the push direction (the leg link's y and z axes)
                c.changeDynamics(body, j, anisotropicFriction=[1.0, cfg.foot_anisotropy, cfg.foot_anisotropy])
            c.setJointMotorControl2(body, j, _p.VELOCITY_CONTROL, force=0)  # free joints until commanded
        c.changeDynamics(body, -1, lateralFriction=cfg.foot_friction)
        self._joint_ids = list(range(n))  # joint 2l = swing of leg l, 2l+1 = lift
        self._leg_link_ids = [2 * l + 1 for l in range(NUM_LEGS)]
        return body

    # ------------------------------------------------------------------ control
    def _command(self, genes) -> np.ndarray:
        cfg = self.config
        targets = joint_targets(genes, cfg).reshape(-1)
        if cfg.max_joint_speed > 0:  # the array call takes no speed limit
            for j, t in zip(self._joint_ids, targets):
                self.client.setJointMotorControl2(
                    self.body, j, _p.POSITION_CONTROL, targetPosition=float(t), force=cfg.motor_force,
                    positionGain=cfg.position_gain, velocityGain=cfg.velocity_gain, maxVelocity=cfg.max_joint_speed,
                )
            return targets
        self.client.setJointMotorControlArray(
            self.body, self._joint_ids, _p.POSITION_CONTROL,
            targetPositions=targets.tolist(),
            forces=[cfg.motor_force] * len(self._joint_ids),
            positionGains=[cfg.position_gain] * len(self._joint_ids),
            velocityGains=[cfg.velocity_gain] * len(self._joint_ids),
        )
        return targets

    def reset(self, genes, pose: tuple[float, float, float] = (0.0, 0.0, 0.0)) -> None:
        """Canonical, reproducible settle: joints placed at ``genes``, body at ``pose`` (x, y, yaw), then
        ``settle_substeps`` physics steps under position control."""
        c, cfg = self.client, self.config
        x, y, yaw = pose
        if self.heading_frame == "body":  # settle canonically at the origin; the world pose is the frame's
            self._frame = (float(x), float(y), float(yaw))
            x, y, yaw = 0.0, 0.0, 0.0
        targets = joint_targets(genes, cfg).reshape(-1)
        # Restoring the world as it was built (no contact yet), with the last episode's contact points
        # cleared first (see _restore), makes a reset canonical: its outcome depends on (genes, pose)
        # alone, bit-identical to a fresh robot's whatever ran before (tests/test_robot.py).
        self._restore(self._pristine)
        c.resetBasePositionAndOrientation(
            self.body, [x, y, cfg.standing_height() + 0.002], c.getQuaternionFromEuler([0, 0, yaw])
        )
        for j, t in zip(self._joint_ids, targets):
            c.resetJointState(self.body, j, float(t), 0.0)
        self._genes = np.asarray(genes, dtype=np.int64).copy()
        self._command(self._genes)
        for _ in range(cfg.settle_substeps):
            c.stepSimulation()

    def settled_state(self, genes, *, capacity: int = 256) -> tuple[int, tuple[float, float, float]]:
        """``(state id, pose)`` of the canonical settle in ``genes`` at the origin, kept in an LRU of
        ``capacity`` saved states: a source settled once serves every later measurement from it
        (restoring it is bit-identical to settling again). Do not remove the returned state."""
        key = np.asarray(genes, dtype=np.int64).tobytes()
        hit = self._settled.get(key)
        if hit is not None:
            self._settled.move_to_end(key)
            return hit
        self.reset(genes)
        entry = (self.save_state(), self.pose())
        self._settled[key] = entry
        while len(self._settled) > capacity:
            old_state, _ = self._settled.popitem(last=False)[1]
            self.remove_state(old_state)
        return entry

    def clear_settled(self) -> None:
        """Forget the cached settled states (see :meth:`settled_state`)."""
        for state, _ in self._settled.values():
            self.remove_state(state)
        self._settled.clear()

    def step_posture(self, genes) -> StepInfo:
        """Command a new posture and simulate until the robot is at rest (or ``substeps`` ran out)."""
        c, cfg = self.client, self.config
        before = self.pose()
        targets = self._command(genes)
        self._genes = np.asarray(genes, dtype=np.int64).copy()
        n = 0
        while n < cfg.substeps:
            c.stepSimulation()
            n += 1
            if n >= cfg.min_substeps and (n - cfg.min_substeps) % cfg.rest_check_every == 0 and self._at_rest(targets):
                break
        info = StepInfo(before, self.pose(), n, self.belly_contact(), self.fallen())
        if self.heading_frame == "body":
            self._face_forward()
        return info

    def _face_forward(self) -> None:
        """Body frame: turn the simulated body about its centre to face +x (base velocities turned with it)
        and move the frame so that :meth:`pose` is unchanged."""
        c = self.client
        pos, orn = c.getBasePositionAndOrientation(self.body)
        lin, ang = c.getBaseVelocity(self.body)
        sim = self._sim_pose()
        world = _compose2(self._frame, sim)
        yaw = sim[2]
        cy, sy = math.cos(-yaw), math.sin(-yaw)
        _, turned = c.multiplyTransforms([0, 0, 0], c.getQuaternionFromEuler([0, 0, -yaw]), [0, 0, 0], orn)

        def turn(v):
            return [cy * v[0] - sy * v[1], sy * v[0] + cy * v[1], v[2]]

        c.resetBasePositionAndOrientation(self.body, pos, turned)
        c.resetBaseVelocity(self.body, turn(lin), turn(ang))
        self._frame = _compose2(world, _inverse2(self._sim_pose()))

    def _at_rest(self, targets: np.ndarray) -> bool:
        cfg = self.config
        lin, ang = self.client.getBaseVelocity(self.body)
        if math.hypot(*lin) > cfg.rest_linear_speed or math.hypot(*ang) > cfg.rest_angular_speed:
            return False
        states = self.client.getJointStates(self.body, self._joint_ids)
        err = max(abs(s[0] - t) for s, t in zip(states, targets))
        return err <= math.radians(cfg.rest_joint_error_deg)

    # ------------------------------------------------------------------ state
    @property
    def genes(self) -> np.ndarray:
        return self._genes.copy()

    def pose(self) -> tuple[float, float, float]:
        """Planar pose of the body centre: (x, y, yaw) in the world frame (the body frame's world: see the class)."""
        sim = self._sim_pose()
        return sim if self.heading_frame == "world" else _compose2(self._frame, sim)

    def _sim_pose(self) -> tuple[float, float, float]:
        pos, orn = self.client.getBasePositionAndOrientation(self.body)
        return (pos[0], pos[1], _quat_to_yaw(orn))

    def base_height(self) -> float:
        return self.client.getBasePositionAndOrientation(self.body)[0][2]

    def tilt_deg(self) -> tuple[float, float]:
        orn = self.client.getBasePositionAndOrientation(self.body)[1]
        roll, pitch, _ = self.client.getEulerFromQuaternion(orn)
        return math.degrees(roll), math.degrees(pitch)

    def fallen(self) -> bool:
        roll, pitch = self.tilt_deg()
        return max(abs(roll), abs(pitch)) > self.config.fall_tilt_deg

    def belly_contact(self) -> bool:
        """True when the body box itself touches the ground."""
        return len(self.client.getContactPoints(self.body, self.plane, -1, -1)) > 0

    def feet_in_contact(self) -> int:
        pts = self.client.getContactPoints(self.body, self.plane)
        return len({p[3] for p in pts if p[3] >= 0})

    def save_state(self) -> int:
        return self.client.saveState()

    def restore_state(self, state_id: int, genes) -> None:
        """Restore a saved state. Motor commands are not part of a PyBullet state: re-command ``genes``. A
        state is the simulation's: in the body frame the restored robot's world is the simulation's (the
        saved states here are settles at the origin, :meth:`settled_state`)."""
        self._frame = (0.0, 0.0, 0.0)
        self._restore(state_id)
        self._genes = np.asarray(genes, dtype=np.int64).copy()
        self._command(self._genes)

    def _restore(self, state_id: int) -> None:
        """``restoreState`` with no contact point of the present carried into the restored world.

        PyBullet's restoreState writes the contact points the state saved and leaves every other one
        in place: a state saved with none (the pristine world) keeps the last step's points, and a
        stale point (a belly contact, say) pushes the next settle. Seen 2026-12-24: source posture
        745431 settled 4.2 mm and 0.4 deg apart after the step 412649 -> 15659848 in the same worker, so a pool
        measured its 8 pairs differently depending on which worker had run what. Lifting the body
        clear of the ground and running collision detection empties every manifold first, so the
        restored world holds exactly the saved points, as in a fresh robot.
        """
        c = self.client
        c.resetBasePositionAndOrientation(self.body, [0.0, 0.0, _CLEAR_OF_GROUND_M], [0.0, 0.0, 0.0, 1.0])
        c.performCollisionDetection()
        c.restoreState(stateId=state_id)

    def remove_state(self, state_id: int) -> None:
        self.client.removeState(state_id)

    def render(self, width: int = 320, height: int = 240, target_xy: tuple[float, float] | None = None) -> np.ndarray:
        """An HxWx3 uint8 frame from TinyRenderer (works headless), camera following the body."""
        c = self.client
        x, y, yaw = self._sim_pose()  # the camera follows the simulated body (in the body frame it faces +x)
        view = c.computeViewMatrixFromYawPitchRoll(
            cameraTargetPosition=[x, y, 0.05], distance=1.2, yaw=math.degrees(yaw) - 90 + 35,
            pitch=-35, roll=0, upAxisIndex=2,
        )
        proj = c.computeProjectionMatrixFOV(fov=60, aspect=width / height, nearVal=0.05, farVal=10)
        _, _, rgba, _, _ = c.getCameraImage(width, height, view, proj, renderer=_p.ER_TINY_RENDERER)
        return np.asarray(rgba, dtype=np.uint8).reshape(height, width, 4)[..., :3].copy()

    def close(self) -> None:
        try:
            self.client.disconnect()
        except Exception:  # already disconnected
            pass

    def __del__(self):  # pragma: no cover - best effort
        self.close()
