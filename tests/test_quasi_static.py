"""QuasiStaticModel: its conventions (feet, stance motion, support), shapes, devices, errors, and
QDSEGA / PostureModelEnv running on it. No physics: every test here is fast."""

import inspect
import math

import pytest
import torch
from torchrl.envs.utils import check_env_specs

import envs.transitions.quasi_static as qs_module
from envs import PostureModelEnv, QuasiStaticConfig, QuasiStaticModel, forward_cycle, gait_sequence
from envs.frames import compose
from envs.posture import DOWN_BACK, DOWN_FRONT, UP_BACK, UP_FRONT
from envs.transitions.quasi_static import (
    foot_positions, pairwise_stance_motion, rigid_fit_2d, stance_motion, support_distance,
)
from envs.robot import RobotConfig
from envs.transitions.measured_model import PostureTransitionModel

CFG = RobotConfig()
REACH = (CFG.leg_length - CFG.leg_radius) * math.sin(math.radians(CFG.lift_down_deg))
STRIDE = 2 * REACH * math.sin(math.radians(CFG.swing_deg))  # front -> back, relative to the body
DEVICES = ["cpu"] + (["cuda"] if torch.cuda.is_available() else [])


def posture(*genes) -> torch.Tensor:
    return torch.tensor(genes, dtype=torch.int64)


def all_legs(gene: int) -> torch.Tensor:
    return torch.full((12,), gene, dtype=torch.int64)


def walk(model, sequence: torch.Tensor) -> tuple[torch.Tensor, float]:
    """Compose the model's deltas from the all-zero start; returns (final pose, unwrapped yaw in deg)."""
    src = torch.cat([torch.zeros(1, 12, dtype=torch.int64), sequence[:-1]])
    deltas = model(src, sequence)["delta"].double()
    pose = torch.zeros(3, dtype=torch.float64)
    for d in deltas:
        pose = compose(pose, d)
    return pose, math.degrees(float(deltas[:, 2].sum()))


# --------------------------------------------------------------------------- geometry and conventions


def test_feet_follow_the_robots_joint_conventions():
    feet = foot_positions(CFG)
    assert feet.shape == (12, 4, 2) and feet.dtype == torch.float64
    s, c = math.sin(math.radians(CFG.swing_deg)), math.cos(math.radians(CFG.swing_deg))
    for leg in range(12):
        side = 1.0 if leg % 2 == 0 else -1.0  # left legs at +y
        hip_x, hip_y = CFG.hip_x(leg // 2), side * CFG.body_width / 2
        assert feet[leg, DOWN_FRONT].tolist() == pytest.approx([hip_x + REACH * s, hip_y + side * REACH * c])
        assert feet[leg, DOWN_BACK].tolist() == pytest.approx([hip_x - REACH * s, hip_y + side * REACH * c])
        # lifted legs splay further out (lift_up_deg > lift_down_deg) and keep their swing
        assert abs(feet[leg, UP_FRONT, 1]) > abs(feet[leg, DOWN_FRONT, 1])
        assert feet[leg, UP_BACK, 0] < hip_x < feet[leg, UP_FRONT, 0]


def test_pure_stance_swing_moves_the_body_straight_forward_by_the_foot_displacement():
    scale = 0.5
    model = QuasiStaticModel(quasi_static=QuasiStaticConfig(displacement_scale=scale))
    out = model(all_legs(DOWN_FRONT)[None], all_legs(DOWN_BACK)[None])
    assert out["delta"][0].tolist() == pytest.approx([scale * STRIDE, 0.0, 0.0], abs=1e-7)
    assert not out["stuck"][0]
    # the same with only half the legs on the ground (the other half stay up): same feet displacement
    a = gait_sequence("forward", 2)  # (A down-front, B up-back) -> (A down-back, B up-front)
    delta = model(a[:1], a[1:2])["delta"][0]
    assert delta.tolist() == pytest.approx([scale * STRIDE, 0.0, 0.0], abs=1e-7)
    # swinging back to the front walks backwards
    assert model(a[1:2], a[:1])["delta"][0, 0].item() == pytest.approx(-scale * STRIDE, abs=1e-7)
    # legs that lift or land do not move the body: (A down-back, B up-front) -> (A up-back, B down-front)
    b = forward_cycle()
    assert model(b[1:2], b[2:3])["delta"].abs().max().item() == 0.0


def test_fewer_than_two_stance_legs_do_not_move_the_body():
    model = QuasiStaticModel()
    src = all_legs(UP_FRONT)
    src[0] = DOWN_FRONT
    dst = all_legs(UP_BACK)
    dst[0] = DOWN_BACK  # one stance leg that swings: not enough to fix the body's motion
    assert model(src[None], dst[None])["delta"].abs().max().item() == 0.0
    src[3], dst[3] = DOWN_FRONT, DOWN_BACK  # two: now it moves
    assert model(src[None], dst[None])["delta"][0, 0].item() > 0


def test_gaits_walk_forward_and_turn_the_right_way():
    model = QuasiStaticModel()
    scale = model.quasi_static.displacement_scale
    pose, yaw = walk(model, gait_sequence("forward", 100))
    # 50 of the 100 steps are stance swings (front -> back); the other 50 lift and land
    assert pose.tolist() == pytest.approx([50 * scale * STRIDE, 0.0, 0.0], abs=1e-6)  # float32 deltas
    left_pose, left = walk(model, gait_sequence("turn_left", 100))
    right_pose, right = walk(model, gait_sequence("turn_right", 100))
    assert left > 45 and right < -45  # counter-clockwise / clockwise
    assert left == pytest.approx(-right, rel=1e-3)  # mirror images (the first step differs by the start)
    assert abs(left_pose[1].item()) < 0.02 and abs(right_pose[1].item()) < 0.02  # on the spot
    turn = gait_sequence("turn_left", 2)
    turned = model(turn[:1], turn[1:2])["delta"][0]
    assert turned[2] > 0 and abs(turned[0]) < 1e-6  # one turning stance step: pure rotation


def test_rigid_fit_recovers_a_known_transform_and_ignores_unweighted_points():
    gen = torch.Generator().manual_seed(0)
    points = torch.randn(5, 2, generator=gen, dtype=torch.float64)
    theta, t = 0.3, torch.tensor([0.1, -0.2], dtype=torch.float64)
    rot = torch.tensor([[math.cos(theta), -math.sin(theta)], [math.sin(theta), math.cos(theta)]], dtype=torch.float64)
    target = points @ rot.T + t
    target[4] += 10.0  # an outlier with weight 0
    weight = torch.tensor([True, True, True, True, False])
    assert rigid_fit_2d(points, target, weight).tolist() == pytest.approx([0.1, -0.2, 0.3], abs=1e-12)
    one = torch.tensor([True, False, False, False, False])
    assert rigid_fit_2d(points, target, one).abs().max().item() == 0.0  # one point: undetermined, no motion


def test_pairwise_motion_equals_the_broadcast_fit():
    model = QuasiStaticModel()
    pop = torch.randint(0, 4, (3, 7, 12), generator=torch.Generator().manual_seed(1))
    feet, down = model._legs(pop, pop.device)
    fast = pairwise_stance_motion(feet, down, displacement_scale=0.37)
    ref = stance_motion(feet.unsqueeze(-3), down.unsqueeze(-2), feet.unsqueeze(-4), down.unsqueeze(-3),
                        displacement_scale=0.37)
    assert fast.shape == (3, 7, 7, 3)
    assert torch.allclose(fast, ref, atol=1e-12)
    assert ref.abs().max() > 0.001  # not trivially zero


# --------------------------------------------------------------------------- support


def test_unsupported_postures_are_stuck_and_supported_ones_are_not():
    model = QuasiStaticModel()
    down = all_legs(DOWN_FRONT)
    left_only = torch.where(torch.arange(12) % 2 == 0, DOWN_FRONT, UP_FRONT)
    front_only = torch.where(torch.arange(12) < 4, DOWN_FRONT, UP_FRONT)  # rows 0, 1: CoM behind them
    two_down = all_legs(UP_FRONT)
    two_down[[0, 11]] = DOWN_FRONT
    tripod = all_legs(UP_FRONT)
    tripod[[0, 1, 10, 11]] = DOWN_FRONT  # the four corners
    pops = torch.stack([down, forward_cycle()[0], left_only, front_only, two_down, all_legs(UP_BACK), tripod])
    out = model(torch.zeros_like(pops), pops)
    assert out["stuck"].tolist() == [False, False, True, True, True, True, False]
    assert torch.equal(out["belly_contact"], out["stuck"])
    assert not out["fallen"].any()  # a statically stable walker never falls (module docstring)


def test_support_distance_is_the_distance_to_the_nearest_edge():
    feet = foot_positions(CFG)
    ar = torch.arange(12)
    all_front = feet[ar, torch.zeros(12, dtype=torch.int64)]
    d = support_distance(all_front, torch.ones(12, dtype=torch.bool)).item()
    side = CFG.body_width / 2 + REACH * math.cos(math.radians(CFG.swing_deg))  # long edges at y = +/- side
    front = CFG.hip_x(0) + REACH * math.sin(math.radians(CFG.swing_deg))
    assert d == pytest.approx(min(side, front))
    # CoM exactly on an edge (front-left, front-right, back-left: the diagonal passes the centre) -> not inside
    diag = torch.zeros(12, dtype=torch.bool)
    diag[[0, 1, 10]] = True
    assert support_distance(all_front, diag).item() <= 1e-9
    assert support_distance(all_front, torch.zeros(12, dtype=torch.bool)).item() == -math.inf
    # a margin larger than the distance makes the same posture unstable
    wide = QuasiStaticModel(quasi_static=QuasiStaticConfig(support_margin=d + 0.01))
    assert wide(all_legs(0)[None], all_legs(0)[None])["stuck"].item()


# --------------------------------------------------------------------------- interface


@pytest.mark.parametrize("device", DEVICES)
def test_table_shapes_dtypes_and_agreement_with_pairs(device):
    model = QuasiStaticModel()
    pop = torch.randint(0, 4, (2, 6, 12), generator=torch.Generator().manual_seed(2)).to(device)
    table = model.table(pop)
    assert table.batch_size == (2, 6, 6) and table.device.type == device
    assert table["delta"].shape == (2, 6, 6, 3) and table["delta"].dtype == torch.float32
    for key in ("stuck", "fallen", "belly_contact"):
        assert table[key].shape == (2, 6, 6) and table[key].dtype == torch.bool
    single = model.table(pop[1])
    assert single.batch_size == (6, 6)
    assert torch.equal(single["stuck"], table["stuck"][1])
    src = pop[1].repeat_interleave(6, 0)
    dst = pop[1].repeat(6, 1)
    pairs = model(src, dst)
    assert torch.allclose(pairs["delta"].reshape(6, 6, 3), single["delta"], atol=1e-7)
    assert torch.equal(pairs["stuck"].reshape(6, 6), single["stuck"])
    # stuck depends on the destination (column) only
    assert torch.equal(single["stuck"], single["stuck"][:1].expand(6, 6))
    assert torch.isfinite(table["delta"]).all() and table["delta"][..., :2].abs().max() < 0.05


def test_code_is_device_agnostic():
    source = inspect.getsource(qs_module)
    assert '"cpu"' not in source and "'cpu'" not in source and ".cuda(" not in source
    model = QuasiStaticModel(device="cpu")  # an explicit compute device: results go back to the input's
    assert model.table(torch.zeros(3, 12, dtype=torch.int64))["delta"].device == torch.zeros(1).device


def test_counters_stats_kind_and_lifecycle():
    model = QuasiStaticModel()
    assert model.kind == "quasi-static" and PostureTransitionModel.kind == "physics"
    pop = torch.randint(0, 4, (2, 5, 12), generator=torch.Generator().manual_seed(3))
    model.table(pop)
    model(pop[0], pop[1])
    assert model.hits == 2 * 25 + 5 and model.misses == 0 and model.hit_rate == 1.0
    assert model.prefetch(pop[0], pop[1]) == 0 and model.flush() == 0 and model.reload() == 0
    stats = model.stats()
    assert stats["kind"] == "quasi-static" and stats["misses"] == 0 and stats["measure_seconds"] == 0.0
    assert stats["quasi_static"] == QuasiStaticConfig().to_dict()
    other = QuasiStaticModel(quasi_static=QuasiStaticConfig(displacement_scale=0.3))
    assert other.digest != model.digest and QuasiStaticModel().digest == model.digest
    with QuasiStaticModel() as m:
        m.start()
    with pytest.raises(RuntimeError, match="closed"):
        m.table(pop)
    m.close()  # idempotent


def test_bad_configs_and_inputs_raise_clear_errors():
    for bad in (0.0, -0.1, 1.5, float("nan"), True, "0.4"):
        with pytest.raises(ValueError, match="displacement_scale"):
            QuasiStaticConfig(displacement_scale=bad).validate()
    for bad in (-0.01, float("inf")):
        with pytest.raises(ValueError, match="support_margin"):
            QuasiStaticModel(quasi_static=QuasiStaticConfig(support_margin=bad))
    with pytest.raises(TypeError, match="robot_config"):
        QuasiStaticModel("default")
    with pytest.raises(TypeError, match="quasi_static"):
        QuasiStaticModel(quasi_static={"displacement_scale": 0.4})
    with pytest.raises(ValueError, match="lift_down_deg"):
        QuasiStaticModel(RobotConfig(lift_down_deg=95.0))
    with pytest.raises(ValueError, match="leg_radius"):
        QuasiStaticModel(RobotConfig(leg_radius=0.2))
    model = QuasiStaticModel()
    pop = torch.zeros(4, 12, dtype=torch.int64)
    with pytest.raises(ValueError, match="shape"):
        model(pop[:, :11], pop[:, :11])
    with pytest.raises(ValueError, match="same shape"):
        model(pop[:3], pop[:2])
    bad = pop.clone()
    bad[1, 7] = 4
    with pytest.raises(ValueError, match="leg 7"):
        model.table(bad)
    with pytest.raises(ValueError, match="population"):
        model.table(pop[0])


# --------------------------------------------------------------------------- users: QDSEGA, PostureModelEnv


def test_qdsega_runs_on_the_quasi_static_model():
    from qdsega_torch.ga.generation import GAConfig
    from qdsega_torch.qdsega import QDSEGA, QDSEGAConfig
    from qdsega_torch.learning.qlearning import QLearningConfig

    model = QuasiStaticModel()
    cfg = QDSEGAConfig(ga=GAConfig(population_size=8), qlearning=QLearningConfig(trials=300), generations=2)
    q = QDSEGA(cfg, model, experiments=2, seed=0)
    pop = q.population.clone()
    pop[0, 0] = 0
    pop[0, 1:5] = forward_cycle()  # experiment 0 holds the forward gait: it must walk at its speed
    q.population = pop
    first = q.step(evolve=True)
    second = q.step(evolve=False)
    assert first.pairs_measured == 0 and first.pairs_looked_up == 2 * 8 * 8
    # the forward gait walks 0.51 m in 100 steps on this model, 13.7 units of the fastest-gait calibration
    assert first.gain[0].item() > 12.0
    assert torch.isfinite(second.gain).all() and q.generation == 2
    again = QDSEGA(cfg, QuasiStaticModel(), experiments=2, seed=0)
    again.population = pop.clone()
    assert torch.equal(again.step(evolve=True).gain, first.gain)  # deterministic


def test_model_env_runs_on_the_quasi_static_model():
    model = QuasiStaticModel()
    env = PostureModelEnv(3, model=model, target="moving", reward="adjusted", max_steps=5)
    check_env_specs(env)
    env = PostureModelEnv(2, model=model, max_steps=8)
    cycle = forward_cycle()

    def gait(td):
        td["action"] = cycle[td["step_index"].reshape(-1) % 4]
        return td

    td = env.rollout(8, gait)
    pose, _ = walk(model, gait_sequence("forward", 8))
    assert torch.allclose(td["next", "pose"][0, -1].double(), pose, atol=1e-6)
    assert td["next", "pose"][0, -1, 0] > 0.01  # it walked
    assert not td["next", "stuck"].any()
    # an all-up posture lands the robot on its belly: stuck, penalised
    td = env.reset()
    td["action"] = torch.full((2, 12), UP_FRONT, dtype=torch.int64)
    out = env.step(td)
    assert out["next", "stuck"].all()
    assert (out["next", "reward"] == env.task_config.stuck_penalty).all()


# --------------------------------------------------------------------------- calibration


@pytest.mark.slow
def test_default_displacement_scale_is_what_the_calibration_prints():
    """``recipes/calibrate_quasi_static.py`` (300 physics steps): the config default is its output, and at
    it the quasi-static forward gait covers the physics distance and both turns go the physics way."""
    from envs.transitions import quasi_static_calibration as recipe

    result = recipe.calibrate(100)
    # the default is the fit rounded to DIGITS; the fit's last bits depend on the CPU (PyBullet's
    # and torch's arithmetic), so it is compared within the rounding, not by its rounded value
    default = QuasiStaticConfig().displacement_scale
    assert abs(result["fitted_displacement_scale"] - default) <= 0.5 * 10.0 ** -recipe.DIGITS + 1e-12
    assert result["displacement_scale"] == round(result["fitted_displacement_scale"], recipe.DIGITS)
    d = result["distance_m"]
    assert result["fit"] == ["forward", "wave3"]
    # one factor, two gaits: the relative errors straddle zero and balance (least squares), each within 7 %
    assert d["forward"]["error_pct"] < 0 < d["wave3"]["error_pct"] and max(abs(d[g]["error_pct"]) for g in
                                                                          ("forward", "wave3")) < 7
    assert d["forward"]["error_pct"] / 100 * (1 + d["forward"]["error_pct"] / 100) + d["wave3"]["error_pct"] / 100 * (
        1 + d["wave3"]["error_pct"] / 100) == pytest.approx(0, abs=2e-3)
    # what the model cannot walk: the fastest gait pushes with landing legs
    assert d["fastest"]["physics"] > 1.4 and d["fastest"]["quasi_static"] < 0.05
    heading = result["heading_deg"]
    assert heading["turn_left"]["physics"] > 45 and heading["turn_left"]["quasi_static"] > 45
    assert heading["turn_right"]["physics"] < -45 and heading["turn_right"]["quasi_static"] < -45
