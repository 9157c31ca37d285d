"""The target-aware QDSEGA state [ours, beyond the paper]: Q-table rows ``sector * n + posture``.

The sector definition and its boundaries, the C kernel against the torch reference on the
extended table, a greedy controller that turns toward the target on a hand-made table, learning
on a toy table, fitness over ``S * n`` states, restructuring in every sector, the QDSEGA driver
(validation, shapes, to_dict / from_dict, checkpoints) and the policy on the model and in physics.
"""

import pytest
import torch

from envs import LeggedRobotEnv, PostureModelEnv, QuasiStaticModel, forward_cycle, turn_left_cycle, turn_right_cycle
from envs.task import CALIBRATIONS, SECTOR_LABELS, Task, TaskConfig, bearing_classes, default_task, target_sector
from qdsega_torch.evaluation.measures import rollout_physics
from qdsega_torch.ga.fitness import FitnessConfig, qdsega_fitness
from qdsega_torch.ga.generation import GAConfig, ga_step, restructure_q_table
from qdsega_torch.evaluation.policy import qtable_policy
from qdsega_torch.qdsega import QDSEGA, QDSEGAConfig
from qdsega_torch.learning.qlearning import QLearningConfig, fast_backend_available, greedy_trial, learn, table_sectors

TASK = default_task("moving")
UNIT = TASK.unit_m
HEAD = 0.15
needs_fast = pytest.mark.skipif(not fast_backend_available(), reason="no working C compiler")


# --------------------------------------------------------------------------- the sectors
def test_sector_boundaries_are_the_reward_bins():
    bearings = torch.tensor([180.0, 45.01, 45.0, 15.01, 15.0, 0.0, -15.0, -15.01, -45.0, -45.01, -180.0])
    assert target_sector(bearings, TASK, sectors=1).tolist() == [0] * 11
    assert target_sector(bearings, TASK, sectors=3).tolist() == [0, 0, 0, 0, 1, 1, 1, 2, 2, 2, 2]
    assert target_sector(bearings, TASK, sectors=5).tolist() == [0, 0, 1, 1, 2, 2, 2, 3, 3, 4, 4]
    # 3 sectors are exactly the Tables 1-2 classes, in SECTOR_LABELS order
    assert SECTOR_LABELS[3] == ("left", "ahead", "right")
    assert torch.equal(target_sector(bearings, TASK, sectors=3), bearing_classes(bearings, TASK).int().argmax(-1))
    # the thresholds are TaskConfig's
    narrow = TaskConfig(ahead_bin_deg=5.0, side_bin_deg=10.0)
    assert target_sector(torch.tensor([7.0, 12.0]), narrow, sectors=5).tolist() == [1, 0]
    with pytest.raises(ValueError, match="sectors must be one of 1, 3, 5"):
        target_sector(bearings, TASK, sectors=4)


# --------------------------------------------------------------------------- Q-learning
def random_tables(B, n, seed=0):
    g = torch.Generator().manual_seed(seed)
    delta = torch.empty(B, n, n, 3)
    delta[..., 0] = (torch.randn(B, n, n, generator=g) * 0.4 + 0.3) * UNIT
    delta[..., 1] = torch.randn(B, n, n, generator=g) * 0.2 * UNIT
    delta[..., 2] = torch.randn(B, n, n, generator=g) * 0.15  # turns enough to visit every sector
    stuck = torch.rand(B, n, n, generator=g) < 0.05
    fallen = torch.rand(B, n, n, generator=g) < 0.01
    return delta, stuck, fallen, torch.randint(0, n, (B,), generator=g)


@needs_fast
@pytest.mark.parametrize("sectors,target,reward", [(3, "moving", "adjusted"), (5, "moving", "adjusted"),
                                                   (3, "fixed", "progress"), (5, "moving", "progress")])
def test_kernel_equals_reference_on_the_extended_table(sectors, target, reward):
    B, n = 3, 6
    tables = random_tables(B, n, seed=1)
    cfg = QLearningConfig(trials=20, steps=30, temperature_decay=0.25, block_trials=8)
    q0 = torch.randn(B, sectors * n, n, generator=torch.Generator().manual_seed(5)) * 10
    out = {}
    for backend in ("fast", "reference"):
        out[backend] = learn(q0.clone(), *tables, config=cfg, task=Task(target=target, reward=reward, config=TASK,
                             head_offset_m=HEAD), backend=backend,
                             generators=[torch.Generator().manual_seed(100 + b) for b in range(B)])
    fast, ref = out["fast"], out["reference"]
    assert fast.action_counts.shape == (B, sectors * n, n)
    assert torch.equal(fast.action_counts, ref.action_counts)
    assert torch.equal(fast.bearing_counts, ref.bearing_counts)
    assert torch.equal(fast.trial_steps, ref.trial_steps)
    assert torch.equal(fast.q_table, ref.q_table) and torch.equal(fast.trial_return, ref.trial_return)
    # more than one sector was visited, so the rows really are indexed by sector
    visits = fast.state_visits.reshape(B, sectors, n).sum((0, 2))
    assert int((visits > 0).sum()) >= 2


@needs_fast
def test_kernel_sectors_use_taskconfig_bins():
    """Other bin edges move the sector boundaries in both backends alike (no literals in C)."""
    B, n, S = 2, 5, 5
    tables = random_tables(B, n, seed=3)
    cfg = QLearningConfig(trials=10, steps=30, temperature_decay=0.25, block_trials=4)
    visits = {}
    for task in (TASK, TaskConfig(ahead_bin_deg=5.0, side_bin_deg=20.0)):
        out = {}
        for backend in ("fast", "reference"):
            out[backend] = learn(torch.zeros(B, S * n, n), *tables, config=cfg, task=Task(target="moving", reward="progress", config=task, head_offset_m=HEAD),
                                 backend=backend,
                                 generators=[torch.Generator().manual_seed(b) for b in range(B)])
        assert torch.equal(out["fast"].action_counts, out["reference"].action_counts)
        visits[task.ahead_bin_deg] = out["fast"].state_visits.reshape(B, S, n).sum((0, 2))
    # narrower bins: fewer steps in the ahead sector, more in the far sectors
    assert visits[5.0][2] < visits[15.0][2] and visits[5.0][[0, 4]].sum() > visits[15.0][[0, 4]].sum()


def test_table_shape_is_checked():
    tables = random_tables(1, 4)
    with pytest.raises(ValueError, match=r"S\*n rows for n = 4 actions and S in 1, 3, 5"):
        learn(torch.zeros(1, 8, 4), *tables, config=QLearningConfig(trials=1, steps=2),
              task=Task(config=TASK, head_offset_m=HEAD), generators=[torch.Generator()], backend="reference")
    assert table_sectors(torch.zeros(2, 15, 5)) == 3 and table_sectors(torch.zeros(5, 5)) == 1


# Three postures whose step depends only on the posture taken: 0 turns left, 1 walks, 2 turns right.
# On the "arc" moving target (0.25 units/step), which their 0.15 rad turns can follow to the end.
TURN_LEFT, WALK, TURN_RIGHT = 0, 1, 2
ARC = TaskConfig.for_moving_path("arc", target_distance_m=CALIBRATIONS["canonical-80"])
"""The toy world below is drawn at the canonical-80 calibration: its head offset is 14 units."""


def toy_tables(B=1):
    n = 3
    delta = torch.zeros(B, n, n, 3)
    delta[..., 0] = torch.tensor([0.15, 0.5, 0.15]) * ARC.unit_m
    delta[..., 2] = torch.tensor([0.15, 0.0, -0.15])
    never = torch.zeros(B, n, n, dtype=torch.bool)
    return delta, never, never.clone(), torch.full((B,), WALK)


def greedy(q, side, B=1):
    return greedy_trial(q, *toy_tables(B), steps=100, task=Task(target="moving", reward="adjusted", config=ARC,
                        head_offset_m=HEAD), side=side)


def test_greedy_controller_turns_toward_the_target_on_a_hand_made_table():
    """Sector rows of a hand-made [3*3, 3] table: left -> turn left, ahead -> walk, right -> turn
    right. The greedy trial picks the row of the bearing observed before each step."""
    n = 3
    q = torch.zeros(1, 3 * n, n)
    for sector, action in enumerate((TURN_LEFT, WALK, TURN_RIGHT)):
        q[0, sector * n : (sector + 1) * n, action] = 1.0
    for side in (1, -1):
        res = greedy(q, side)
        taken = res.steps_taken.item()
        sectors, actions = res.sectors[0, :taken], res.actions[0, :taken]
        assert torch.equal(sectors, target_sector(res.bearings[0, :taken], ARC, sectors=3))
        assert torch.equal(actions, torch.tensor([TURN_LEFT, WALK, TURN_RIGHT])[sectors])
        turn, other = (TURN_LEFT, TURN_RIGHT) if side == 1 else (TURN_RIGHT, TURN_LEFT)
        turns = actions[actions != WALK]
        assert turns[0] == turn and (turns == turn).sum() > (turns == other).sum()  # (it overshoots near the end)
        assert res.poses[0, taken, 2].item() * side > 0.3  # it turned after the target
        assert res.bearing_shares[0, 1] > 0.8 and res.gain.item() > 35
    # the posture-only controller that walks straight loses the target
    straight = torch.zeros(1, n, n)
    straight[0, :, WALK] = 1.0
    assert greedy(straight, 1).bearing_shares[0, 1] < 0.5


@needs_fast
def test_learning_with_the_target_in_the_state_follows_both_sides():
    """On the toy table the paper's posture-only state cannot know where the target went; the
    target-aware one learns to follow it to either side (1000 trials, 4 experiments)."""
    B = 4
    results = {}
    for sectors in (1, 3):
        q = torch.zeros(B, sectors * 3, 3)
        learn(q, *toy_tables(B), config=QLearningConfig(trials=1000),
              task=Task(target="moving", reward="adjusted", config=ARC, head_offset_m=HEAD), generators=[torch.Generator().manual_seed(b) for b in range(B)])
        results[sectors] = [greedy(q, side, B) for side in (1, -1)]
    for res in results[3]:
        assert (res.bearing_shares[:, 1] > 0.75).all() and (res.gain > 35).all()
    for res in results[1]:
        assert (res.bearing_shares[:, 1] < 0.5).all()


# --------------------------------------------------------------------------- fitness and the GA
def test_fitness_ranks_over_all_sector_rows():
    """N_s = S * n: the w_1 / w_Ns weights go to the best and worst Q~ over all S*n rows."""
    q = torch.tensor([[1.0, -10.0], [2.0, 0.0],     # sector 0 (posture 0, 1)
                      [7.0, 3.0], [-20.0, 4.0],     # sector 1
                      [0.0, 5.0], [3.0, -1.0]])     # sector 2
    usage = torch.tensor([0.25, 0.75])
    got = qdsega_fitness(q, usage, FitnessConfig())
    expected = torch.tensor([0.6 * 7.0 + 0.4 * -2.0 + 200 * 0.25, 0.6 * 5.0 + 0.4 * -1.0 + 200 * 0.75])
    torch.testing.assert_close(got, expected)
    assert FitnessConfig().weights(6).tolist() == pytest.approx([0.6, 0, 0, 0, 0, 0.4])


def test_restructuring_keeps_the_right_rows_in_every_sector():
    S, n = 3, 4
    k, s, a = torch.meshgrid(torch.arange(S), torch.arange(n), torch.arange(n), indexing="ij")
    old = (100 * (k + 1) + 10 * s + a).reshape(S * n, n).float()  # value encodes (sector, state, action)
    survivors = torch.tensor([2, -1, 0, 3])  # new individual i is old survivors[i]; 1 is new
    new = restructure_q_table(old, survivors)
    assert new.shape == (S * n, n)
    for sec in range(S):
        for i, si in enumerate(survivors.tolist()):
            for j, sj in enumerate(survivors.tolist()):
                want = 0.0 if min(si, sj) < 0 else 100 * (sec + 1) + 10 * si + sj
                assert new[sec * n + i, j].item() == want
    # batched over experiments, and resizing to m != n
    batched = restructure_q_table(torch.stack([old, -old]), torch.tensor([[3, 0], [1, -1]]))
    assert batched.shape == (2, S * 2, 2)
    assert batched[0, 2 * 2 + 1, 0].item() == 100 * 3 + 10 * 0 + 3  # sector 2, new row 1 = old 0, col old 3
    assert batched[1, 1 * 2 + 0, 0].item() == -(100 * 2 + 10 * 1 + 1)
    assert (batched[1, :, 1] == 0).all()
    assert restructure_q_table(old, survivors, fresh=True).abs().sum() == 0


def test_ga_step_carries_the_extended_table():
    g = torch.Generator().manual_seed(0)
    pop = torch.randint(0, 4, (6, 12), generator=g)
    q = torch.randn(5 * 6, 6, generator=g)
    out = ga_step(pop, q, torch.full((6,), 1 / 6), GAConfig(population_size=6), generator=g)
    assert out.q_table.shape == (5 * 6, 6)
    assert out.fitness.shape == (6,)
    alive = (out.parent_index >= 0).nonzero().flatten().tolist()
    assert alive  # the elites at least
    for i in alive:
        for j in alive:
            for sec in range(5):
                assert out.q_table[sec * 6 + i, j] == q[sec * 6 + out.parent_index[i], out.parent_index[j]]


# --------------------------------------------------------------------------- the QDSEGA driver
def small(**kw):
    return QDSEGAConfig(ga=GAConfig(population_size=5), qlearning=QLearningConfig(trials=20, steps=15),
                        generations=2, target="moving", reward="adjusted", **kw)


@pytest.mark.parametrize("kwargs,pattern", [
    ({"state": "target"}, r"unknown QDSEGAConfig.state 'target'; valid choices: posture, posture\+target"),
    ({"state": "posture+target", "sectors": 4}, r"QDSEGAConfig.sectors must be one of 3, 5, got 4"),
    ({"sectors": True}, r"QDSEGAConfig.sectors"),
])
def test_config_validation(kwargs, pattern):
    with pytest.raises(ValueError, match=pattern):
        small(**kwargs).validate()


def test_recipe_options_reach_the_config_and_errors_name_the_option():
    from types import SimpleNamespace

    from qdsega_torch.runs.options import qdsega_config

    values = {"population": 5, "trials": 10, "generations": 1}
    args = SimpleNamespace(k_sim=4, pc=0.5, pm=0.2, state="posture+target", sectors=5)
    cfg = qdsega_config(args, values, crossover="neighboring", target="moving", reward="adjusted")
    assert (cfg.state, cfg.sectors) == ("posture+target", 5)
    legacy = SimpleNamespace(k_sim=4, pc=0.5, pm=0.2)  # a recipe without the options: the paper's state
    legacy_cfg = qdsega_config(legacy, values, crossover="uniform", target="moving", reward="adjusted")
    assert legacy_cfg.state == "posture" and "state" not in legacy_cfg.to_dict()  # recorded as before the option
    with pytest.raises(ValueError, match=r"^unknown --state 'target'; valid choices: posture, posture\+target$"):
        qdsega_config(SimpleNamespace(**{**vars(args), "state": "target"}), values, crossover="uniform",
                      target="moving", reward="adjusted")
    with pytest.raises(ValueError, match=r"^--sectors must be one of 3, 5, got 4$"):
        qdsega_config(SimpleNamespace(**{**vars(args), "sectors": 4}), values, crossover="uniform",
                      target="moving", reward="adjusted")


def test_config_round_trip_and_default_is_the_papers():
    assert QDSEGAConfig().state == "posture" and QDSEGAConfig().num_sectors == 1
    cfg = small(state="posture+target", sectors=5)
    back = QDSEGAConfig.from_dict(cfg.to_dict())
    assert back == cfg and back.num_sectors == 5
    assert QDSEGAConfig.from_dict({}).state == "posture"  # configs saved before the option
    # the paper's config reads as before the option (same checkpoint fingerprints)
    assert "state" not in QDSEGAConfig().to_dict() and "sectors" not in QDSEGAConfig().to_dict()
    assert QDSEGAConfig.from_dict(QDSEGAConfig().to_dict()) == QDSEGAConfig()
    assert QDSEGAConfig.from_dict(small(sectors=5).to_dict()) == small(sectors=5)


def test_driver_learns_and_restructures_the_extended_table_and_checkpoints_it():
    model = QuasiStaticModel()
    run = QDSEGA(small(state="posture+target"), model, experiments=2, seed=0)
    assert run.q_table.shape == (2, 3 * 5, 5)
    record = run.step(evolve=True)
    assert record.q_values.shape == (2, 15, 5) and run.q_table.shape == (2, 15, 5)
    assert (record.q_values != 0).any()
    state = run.state_dict()
    again = QDSEGA(small(state="posture+target"), model, experiments=2, seed=0)
    again.load_state_dict(state)
    assert torch.equal(again.q_table, run.q_table)
    posture_only = QDSEGA(small(), model, experiments=2, seed=0)
    with pytest.raises(ValueError, match=r"Q-table of shape \(2, 15, 5\), this run needs \(2, 5, 5\)"):
        posture_only.load_state_dict(state)


# --------------------------------------------------------------------------- the policy
def follower_table():
    """A hand-made [3*n, n] table over the canonical gaits' 8 distinct postures: in the left sector
    the next posture of the turn-left gait, ahead the forward gait's, right the turn-right gait's."""
    cycles = [turn_left_cycle().tolist(), forward_cycle().tolist(), turn_right_cycle().tolist()]
    population = []
    for cycle in cycles:
        population += [p for p in cycle if p not in population]
    n = len(population)

    def phase(posture, cycle):
        for c in (cycle, cycles[1], cycles[0], cycles[2]):  # its phase in this gait, else in another
            if posture in c:
                return c.index(posture)

    q = torch.zeros(3 * n, n)
    for sector, cycle in enumerate(cycles):
        for s, posture in enumerate(population):
            q[sector * n + s, population.index(cycle[(phase(posture, cycle) + 1) % 4])] = 1.0
    return torch.tensor(population), q


def assert_actions_follow_the_observed_sector(td, population, q):
    n = population.shape[0]
    state = (td["posture"].unsqueeze(-2) == population).all(-1).int().argmax(-1)
    sector = target_sector(td["target_bearing"].squeeze(-1).double(), TASK, sectors=3)
    expected = population[q[sector * n + state].argmax(-1)]
    assert torch.equal(td["action"], expected)
    return sector


def test_policy_reads_the_target_bearing_on_the_model():
    population, q = follower_table()
    policy = qtable_policy(population, q)
    assert policy.in_keys == ["posture", "target_bearing"]
    assert qtable_policy(population, q[: population.shape[0]]).in_keys == ["posture"]
    env = PostureModelEnv(2, model=QuasiStaticModel(), target="moving", reward="adjusted",
                          start_posture=population[4].tolist())
    from tensordict import TensorDict

    reset = env.reset(TensorDict({"target_side": torch.tensor([[1], [-1]])}, [2]))
    td = env.rollout(100, policy, auto_reset=False, tensordict=reset, break_when_any_done=False)
    sector = assert_actions_follow_the_observed_sector(td, population, q)
    yaw = td["next", "pose"][..., 2]
    assert (sector[0] == 0).any() and (sector[1] == 2).any()
    assert yaw[0].max() > 0.2 and yaw[1].min() < -0.2  # turned after the target, each to its side
    with pytest.raises(ValueError, match=r"q_table \[S\*n, n\] with S in 1, 3, 5"):
        qtable_policy(population, q[:10])


@pytest.mark.slow
def test_policy_reads_the_sector_in_physics():
    """60 physics steps per side (~6 s): every action is the row of the observed sector's, and the
    robot turns to the side the target went."""
    population, q = follower_table()
    env = LeggedRobotEnv(target="moving", reward="adjusted", max_steps=60)
    for side in (1, -1):
        td = rollout_physics(env, qtable_policy(population, q, task=env.task_config), population[4], side)
        sector = assert_actions_follow_the_observed_sector(td, population, q)
        assert (sector == (0 if side == 1 else 2)).any()
        assert td["next", "pose"][-1, 2].item() * side > 0.1
