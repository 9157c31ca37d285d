"""The learned transition model (envs.transitions.learned, learned_training): the mirror it relies on,
training on a synthetic truth, files and their robot digest, the shipped default, the model env on it.

The synthetic truth is the quasi-static model with another slip (``displacement_scale=0.62``) standing in
for physics: its answers for pairs within random populations play the measured store.
"""

from pathlib import Path

import numpy as np
import pytest
import torch

from envs.robot import RobotConfig
from envs.transitions import TransitionModel
from envs.transitions.learned import (
    MIRROR_LEGS, LearnedTransitionModel, PairEnsemble, default_weights_path, mirror_motion, mirror_pairs, pair_codes,
)
from envs.transitions.learned_training import (
    MeasuredPairs, TrainingConfig, error_table, mean_predictor, pairs_from_model, read_measured_pairs,
    split_by_posture, train_model, with_mirrors,
)
from envs.transitions.quasi_static import QuasiStaticConfig, QuasiStaticModel

SMALL = TrainingConfig(members=3, hidden=64, layers=2, epochs=12, batch_size=256, lr=3e-3, seed=0)
"""A network small enough to train in a few seconds on one core."""


def random_pairs(populations: int, n: int, seed: int) -> tuple[torch.Tensor, torch.Tensor]:
    """Every ordered pair within ``populations`` random populations of ``n`` postures (as a GA's
    tables measure them)."""
    g = torch.Generator().manual_seed(seed)
    pops = torch.randint(0, 4, (populations, n, 12), generator=g)
    src = pops.unsqueeze(2).expand(-1, n, n, 12).reshape(-1, 12)
    dst = pops.unsqueeze(1).expand(-1, n, n, 12).reshape(-1, 12)
    return src, dst


@pytest.fixture(scope="module")
def truth() -> QuasiStaticModel:
    return QuasiStaticModel(quasi_static=QuasiStaticConfig(displacement_scale=0.62))


@pytest.fixture(scope="module")
def data(truth):
    pairs = pairs_from_model(truth, *random_pairs(5, 36, seed=1))
    split = split_by_posture(pairs, held_out=0.2, seed=0)
    return pairs.subset(split.train), pairs.subset(split.test)


@pytest.fixture(scope="module")
def trained(data) -> LearnedTransitionModel:
    torch.set_num_threads(1)
    return train_model(data[0], SMALL)


# ------------------------------------------------------------------------------ the mirror
def test_the_mirror_swaps_each_left_leg_with_its_right_partner():
    assert MIRROR_LEGS == (1, 0, 3, 2, 5, 4, 7, 6, 9, 8, 11, 10)
    src = torch.arange(12).remainder(4).unsqueeze(0)
    msrc, mdst = mirror_pairs(src, src.flip(-1))
    assert msrc.tolist() == [[1, 0, 3, 2, 1, 0, 3, 2, 1, 0, 3, 2]]
    back, _ = mirror_pairs(msrc, mdst)
    assert torch.equal(back, src)  # an involution
    assert mirror_motion(torch.tensor([[0.01, 0.002, 0.1]]))[0].tolist() == pytest.approx([0.01, -0.002, -0.1])


def test_the_quasi_static_model_is_mirror_symmetric():
    """What the mirror augmentation assumes, checked on a model computed from the robot's geometry:
    the mirrored step moves the body by (dx, -dy, -dyaw) with the same flags."""
    model = QuasiStaticModel()
    src, dst = random_pairs(2, 30, seed=3)
    out, mirrored = model(src, dst), model(*mirror_pairs(src, dst))
    assert out["delta"].abs().max() > 1e-3 and out["delta"][:, 1:].abs().max() > 1e-4  # it does move and turn
    torch.testing.assert_close(mirrored["delta"], mirror_motion(out["delta"]), atol=1e-7, rtol=0)
    for key in ("stuck", "fallen", "belly_contact"):
        assert torch.equal(mirrored[key], out[key])


def test_with_mirrors_appends_the_mirror_images(data):
    train = data[0].subset(torch.arange(10))
    both = with_mirrors(train)
    assert len(both) == 20
    assert torch.equal(both.src[10:], train.src[:, list(MIRROR_LEGS)])
    assert torch.equal(both.delta[10:, 0], train.delta[:, 0]) and torch.equal(both.delta[10:, 1:], -train.delta[:, 1:])
    assert torch.equal(both.belly[10:], train.belly)


# ------------------------------------------------------------------------------ data and the split
def test_the_split_holds_out_postures_with_their_mirrors(truth):
    pairs = pairs_from_model(truth, *random_pairs(4, 30, seed=2))
    split = split_by_posture(pairs, held_out=0.2, seed=5)
    assert 0.2 <= split.held_out_postures / split.postures < 0.25
    from envs.posture import posture_index

    train_postures = set(posture_index(pairs.src[split.train]).tolist()) | set(posture_index(pairs.dst[split.train]).tolist())
    test_postures = set(posture_index(pairs.src[split.test]).tolist()) | set(posture_index(pairs.dst[split.test]).tolist())
    assert split.test.numel() > 0 and not train_postures & test_postures
    mirrored = with_mirrors(pairs.subset(split.train))  # the augmentation brings in no held-out posture
    assert not (set(posture_index(mirrored.src).tolist()) | set(posture_index(mirrored.dst).tolist())) & test_postures
    again = split_by_posture(pairs, held_out=0.2, seed=5)
    assert torch.equal(again.test, split.test) and torch.equal(again.train, split.train)
    with pytest.raises(ValueError, match="held_out"):
        split_by_posture(pairs, held_out=1.0)


def test_measured_pairs_are_read_from_a_cache_dir_without_writing(tmp_path):
    from envs.posture import posture_index
    from envs.transitions.store import SHARD_RECORD, encode_shard

    config = RobotConfig()
    folder = tmp_path / config.digest()
    folder.mkdir()
    src, dst = random_pairs(1, 4, seed=0)
    rec = np.zeros(len(src), dtype=SHARD_RECORD)
    rec["src"], rec["dst"] = posture_index(src).numpy(), posture_index(dst).numpy()
    rec["delta"] = np.arange(3 * len(src), dtype=np.float64).reshape(-1, 3) * 1e-3
    rec["flags"] = np.arange(len(src)) % 4
    (folder / "pairs-a.shard").write_bytes(encode_shard(rec, config.digest()))
    (folder / "pairs-b.shard").write_bytes(encode_shard(rec[:5], config.digest()))  # duplicates count once
    before = sorted(p.name for p in folder.iterdir())
    pairs = read_measured_pairs(tmp_path, config)
    assert sorted(p.name for p in folder.iterdir()) == before
    assert len(pairs) == len(src) and torch.equal(pairs.src, src) and torch.equal(pairs.dst, dst)
    assert torch.equal(pairs.delta, torch.from_numpy(rec["delta"].copy()))
    assert pairs.belly.tolist() == [f % 2 == 1 for f in rec["flags"]]
    assert pairs.fallen.tolist() == [f >= 2 for f in rec["flags"]]
    with pytest.raises(ValueError, match="no measured pairs for robot digest"):
        read_measured_pairs(tmp_path / "empty", config)


# ------------------------------------------------------------------------------ training
def test_training_lowers_the_held_out_error_below_the_untrained_models(data, trained):
    train, test = data
    untrained = train_model(train, TrainingConfig(**{**SMALL.to_dict(), "epochs": 0}))
    table = error_table(test, {"learned": trained, "untrained": untrained, "mean": mean_predictor(train)}, train=train)
    rows = table["rows"]
    for key in ("dx_mae_mm", "dy_mae_mm", "dyaw_mae_deg"):
        assert rows["learned"][key] < rows["untrained"][key]
        assert rows["learned"][key] < rows["mean"][key]
    assert rows["learned"]["dx_r2"] > 0.5
    assert rows["learned"]["stuck_accuracy"] >= table["stuck_base_rate"]


def test_the_symmetrized_model_is_exactly_mirror_symmetric(trained):
    src, dst = random_pairs(1, 20, seed=9)
    out, mirrored = trained(src, dst), trained(*mirror_pairs(src, dst))
    torch.testing.assert_close(mirrored["delta"], mirror_motion(out["delta"]), atol=1e-6, rtol=1e-5)
    assert torch.equal(mirrored["stuck"], out["stuck"])


def test_the_model_satisfies_the_protocol_and_its_table_is_its_pairs(trained):
    assert isinstance(trained, TransitionModel) and trained.kind == "learned"
    population = torch.randint(0, 4, (2, 5, 12), generator=torch.Generator().manual_seed(4))
    table = trained.table(population)
    assert tuple(table.batch_size) == (2, 5, 5) and table["delta"].dtype == torch.float32
    step = trained(population[1, 3:4], population[1, 2:3])
    torch.testing.assert_close(step["delta"][0], table["delta"][1, 3, 2], atol=1e-6, rtol=1e-5)
    assert torch.equal(table["stuck"], table["belly_contact"] | table["fallen"])
    assert trained.misses == 0 and trained.hit_rate == 1.0 and trained.prefetch(population[0], population[1]) == 0
    stats = trained.stats()
    assert stats["kind"] == "learned" and stats["robot_digest"] == RobotConfig().digest()
    assert stats["pairs"] > 0 and stats["training"]["hidden"] == SMALL.hidden


def test_population_tables_come_out_the_same_in_cache_sized_passes(monkeypatch):
    """``table()`` runs in passes of ``_CHUNK_PAIRS`` pairs, sized for speed; on the shapes the recipes
    use (B populations of 50) the shipped model gives the same bits as in one pass, so the committed
    learned-model runs repeat. (A matrix product's rounding may depend on its row count, so a pass of a
    few odd rows can differ in the last bit: that is why the shapes are checked, not assumed.)"""
    import envs.transitions.learned as learned

    model = LearnedTransitionModel.default()
    g = torch.Generator().manual_seed(5)
    for batch in (1, 3, 16):
        population = torch.randint(0, 4, (batch, 50, 12), generator=g)
        table = model.table(population)
        with monkeypatch.context() as patch:
            patch.setattr(learned, "_CHUNK_PAIRS", 1 << 20)
            one_pass = model.table(population)
        for key in ("delta", "stuck", "fallen", "belly_contact"):
            assert torch.equal(table[key], one_pass[key]), (batch, key)


def test_uncertainty_is_the_members_spread(trained):
    src, dst = random_pairs(1, 6, seed=2)
    u = trained.uncertainty(src, dst)
    assert u["delta_std"].shape == (36, 3) and bool((u["delta_std"] >= 0).all()) and bool((u["score"] > 0).all())
    single = train_model(pairs_from_model(QuasiStaticModel(), src, dst), TrainingConfig(members=1, hidden=8, epochs=1))
    assert float(single.uncertainty(src, dst)["score"].abs().max()) == 0.0


def test_training_is_seeded(data):
    train = data[0].subset(torch.arange(300))
    config = TrainingConfig(members=2, hidden=16, epochs=2, seed=3)
    a, b = train_model(train, config), train_model(train, config)
    assert a.digest == b.digest
    assert train_model(train, TrainingConfig(**{**config.to_dict(), "seed": 4})).digest != a.digest


def test_the_quasi_static_residual_features_train_too(data):
    train, test = data
    model = train_model(train.subset(torch.arange(2000)), TrainingConfig(**{**SMALL.to_dict(), "epochs": 4,
                                                                          "features": "onehot+qs-residual"}))
    assert model.network.extra == 4
    assert error_table(test, {"m": model})["rows"]["m"]["dx_r2"] > 0.5  # the truth is a rescaled quasi-static model


@pytest.mark.parametrize("field, value, match", [("features", "raw", "features 'raw' is unknown; choose one of onehot"),
                                                 ("loss", "l1", "loss 'l1' is unknown; choose one of huber, mse"),
                                                 ("members", 0, "members must be an int >= 1")])
def test_training_settings_are_checked(field, value, match):
    with pytest.raises(ValueError, match=match):
        TrainingConfig(**{field: value}).validate()


def test_the_network_is_a_linear_layer_on_the_one_hot():
    net = PairEnsemble(members=2, hidden=4, layers=1, generator=torch.Generator().manual_seed(0))
    src, dst = random_pairs(1, 3, seed=0)
    codes = pair_codes(src, dst)
    onehot = torch.nn.functional.one_hot(codes, 192).sum(-2).float()  # [N, 192]
    hidden = torch.relu(onehot @ net.embed + net.bias0)
    expected = torch.baddbmm(net.head_bias, hidden, net.head)
    torch.testing.assert_close(net(codes), expected)


# ------------------------------------------------------------------------------ files
def test_a_saved_model_reloads_to_the_same_predictions(trained, tmp_path):
    path = trained.save(tmp_path / "model.pt")
    loaded = LearnedTransitionModel.load(path)
    src, dst = random_pairs(1, 10, seed=7)
    a, b = trained(src, dst), loaded(src, dst)
    assert torch.equal(a["delta"], b["delta"]) and torch.equal(a["stuck"], b["stuck"])
    assert loaded.digest == trained.digest and loaded.stats()["weights"] == str(path)
    assert loaded.metadata["pairs_sha256"] == trained.metadata["pairs_sha256"]


def test_weights_for_another_robot_digest_are_refused(trained, tmp_path):
    path = trained.save(tmp_path / "model.pt")
    other = RobotConfig(substeps=45, min_substeps=45)
    with pytest.raises(ValueError, match=rf"robot digest '{RobotConfig().digest()}'.*digest is '{other.digest()}'"):
        LearnedTransitionModel.load(path, other)
    with pytest.raises(ValueError, match=rf"no shipped learned transition weights for robot digest '{other.digest()}'"):
        LearnedTransitionModel.default(other)


def test_a_file_that_is_not_a_model_is_refused(tmp_path):
    torch.save({"format": "something else"}, tmp_path / "x.pt")
    with pytest.raises(ValueError, match="not a learned transition model file"):
        LearnedTransitionModel.load(tmp_path / "x.pt")


# ------------------------------------------------------------------------------ the shipped default
def test_the_shipped_default_loads_and_satisfies_the_protocol():
    path = default_weights_path(RobotConfig())
    assert path.exists() and path.stat().st_size < 5_000_000
    with LearnedTransitionModel.default() as model:
        assert isinstance(model, TransitionModel) and model.stats()["pairs"] > 10_000
        assert model.metadata["robot_digest"] == RobotConfig().digest()
        from envs.gaits import gait_sequence

        steps = gait_sequence("fastest", 8)
        forward = model(steps[:-1], steps[1:])["delta"][:, 0].sum()
        assert forward > 0.05  # the fastest gait, which the quasi-static model cannot walk, walks here


def test_make_transition_model_learned_needs_no_cache_and_no_training():
    from envs import make_transition_model

    model = make_transition_model("learned", cache_dir="/nonexistent", workers=7)
    assert model.kind == "learned" and model.config == RobotConfig()
    assert model.table(torch.zeros(1, 3, 12, dtype=torch.int64))["delta"].shape == (1, 3, 3, 3)


def test_the_model_env_runs_on_the_learned_model():
    from torchrl.envs.utils import check_env_specs

    import envs

    env = envs.PostureModelEnv(4, model=LearnedTransitionModel.default(), target="moving", seed=0)
    check_env_specs(env)
    rollout = env.rollout(5)
    assert rollout.batch_size == (4, 5)


# ------------------------------------------------------------------------------ real measured pairs
REAL_CACHE = Path("/work/runs-clone/.cache/transitions")


@pytest.mark.slow
def test_on_measured_pairs_the_learned_model_beats_the_quasi_static_one():
    from envs.transitions.learned_training import read_measured_pairs as read

    folder = REAL_CACHE / RobotConfig().digest()
    if not folder.is_dir():
        pytest.skip(f"no measured pairs in {folder}")
    pairs = read(REAL_CACHE)
    split = split_by_posture(pairs, seed=0)
    train, test = pairs.subset(split.train), pairs.subset(split.test)
    model = train_model(train, TrainingConfig(epochs=8, hidden=128))
    rows = error_table(test, {"learned": model, "quasi-static": QuasiStaticModel()}, train=train)["rows"]
    assert rows["learned"]["dx_mae_mm"] < rows["quasi-static"]["dx_mae_mm"]
    assert rows["learned"]["dyaw_mae_deg"] < rows["quasi-static"]["dyaw_mae_deg"]


def test_measured_pairs_check_their_shapes():
    with pytest.raises(ValueError, match="describe the same"):
        MeasuredPairs(torch.zeros(2, 12, dtype=torch.int64), torch.zeros(2, 12, dtype=torch.int64),
                      torch.zeros(3, 3), torch.zeros(2, dtype=torch.bool), torch.zeros(2, dtype=torch.bool))


# ------------------------------------------------------------------------------ the recipe and the gait table
def test_the_training_recipe_reports_the_held_out_table_and_saves(truth, tmp_path):
    import json
    import sys

    from envs.posture import posture_index
    from envs.transitions.store import SHARD_RECORD, encode_shard

    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "recipes"))
    import train_transition_model

    config = RobotConfig()
    src, dst = random_pairs(4, 24, seed=6)
    out = truth(src, dst)
    rec = np.zeros(len(src), dtype=SHARD_RECORD)
    rec["src"], rec["dst"] = posture_index(src).numpy(), posture_index(dst).numpy()
    rec["delta"] = out["delta"].double().numpy()
    rec["flags"] = out["belly_contact"].numpy().astype(np.uint8)
    (tmp_path / config.digest()).mkdir()
    (tmp_path / config.digest() / "pairs-x.shard").write_bytes(encode_shard(rec, config.digest()))
    results = train_transition_model.main(["--cache-dir", str(tmp_path), "--epochs", "2", "--hidden", "16",
                                           "--members", "2", "--save", str(tmp_path / "m.pt"),
                                           "--json", str(tmp_path / "r.json"),
                                           "--held-out-cache-dir", str(tmp_path / "no-held-out")])
    assert set(results["held_out"]["rows"]) == {"learned", "quasi-static", "training mean"}
    assert results["held_out_random"] is None and results["random_populations"] is None
    assert results["split"]["test_pairs"] > 0 and results["pairs"] == len(src)
    assert json.loads((tmp_path / "r.json").read_text())["final"]["weights"] == str(tmp_path / "m.pt")
    assert LearnedTransitionModel.load(tmp_path / "m.pt").metadata["pairs"] == len(src)


def test_the_gait_table_walks_every_model(trained):
    from envs.transitions.fidelity import format_gait_walks, gait_walks

    table = gait_walks({"quasi-static": QuasiStaticModel(), "learned": trained}, steps=12)
    assert set(table) == {"forward", "wave3", "fastest", "spin_left", "spin_right"}
    assert table["forward"]["quasi-static"]["forward_m"] > 0.02
    assert "| spin_left |" in format_gait_walks(table, 12)


@pytest.mark.slow
def test_physics_is_mirror_symmetric_to_a_fraction_of_a_millimetre():
    """The mirror augmentation's premise in physics itself: 16 measured steps and their mirrors (about
    10 s). Measured: mean |difference| 0.1 mm (dx, dy) and 0.02 deg, against mean motions of 5.5 mm,
    1.6 mm and 1.2 deg; the flags agree on all."""
    from envs.transitions.measured_model import PostureTransitionModel

    g = torch.Generator().manual_seed(0)
    src = torch.randint(0, 4, (1, 12), generator=g).expand(16, 12)  # one source: one settle
    dst = torch.randint(0, 4, (16, 12), generator=g)
    with PostureTransitionModel(private_cache=True) as model:
        out, mirrored = model(src, dst), model(*mirror_pairs(src, dst))
    gap = (out["delta"] - mirror_motion(mirrored["delta"])).abs().mean(0)
    assert float(gap[0]) < 1e-3 and float(gap[1]) < 1e-3 and float(gap[2]) < 0.002  # m, m, rad
    assert torch.equal(out["stuck"], mirrored["stuck"])
