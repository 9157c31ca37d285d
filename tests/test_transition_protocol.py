"""Every transition model satisfies envs.transitions.TransitionModel: what PostureModelEnv, QDSEGA,
the fidelity tools and the recipes call on a model."""

import pytest
import torch
from tensordict import TensorDict

import envs
from envs.robot import RobotConfig
from envs.transitions import TransitionModel
from envs.transitions.learned import LearnedTransitionModel
from envs.transitions.measured_model import PostureTransitionModel
from envs.transitions.models import TRANSITION_MODELS
from envs.transitions.quasi_static import QuasiStaticModel

MEMBERS = ("kind", "config", "digest", "hits", "misses", "measure_seconds", "hit_rate", "__call__", "table",
           "prefetch", "flush", "reload", "start", "stats", "close", "__enter__", "__exit__")


def test_the_protocol_is_exported_and_names_what_the_users_call():
    assert envs.TransitionModel is TransitionModel
    assert set(MEMBERS) <= set(dir(TransitionModel)) | set(TransitionModel.__annotations__)

    class NoTable:
        kind, config, digest, hits, misses, measure_seconds, hit_rate = "x", RobotConfig(), "d", 0, 0, 0.0, 0.0

        def __call__(self, src, dst): ...

    assert not isinstance(NoTable(), TransitionModel)


@pytest.mark.parametrize("make", [QuasiStaticModel, lambda: PostureTransitionModel(private_cache=True),
                                  LearnedTransitionModel.default],
                         ids=["quasi-static", "physics", "learned"])
def test_every_model_satisfies_the_protocol(make):
    with make() as model:
        assert isinstance(model, TransitionModel)
        assert model.kind in TRANSITION_MODELS
        assert isinstance(model.config, RobotConfig) and isinstance(model.digest, str)
        population = torch.tensor([[0] * 12, [1] * 12])
        table = model.table(population)
        assert isinstance(table, TensorDict) and tuple(table.batch_size) == (2, 2)
        assert table["delta"].dtype == torch.float32 and table["delta"].shape == (2, 2, 3)
        for key in ("stuck", "fallen", "belly_contact"):
            assert table[key].dtype == torch.bool and table[key].shape == (2, 2)
        step = model(population[:1], population[1:])
        assert tuple(step.batch_size) == (1,)
        torch.testing.assert_close(step["delta"][0], table["delta"][0, 1])
        assert model.prefetch(population[:1], population[1:]) == 0  # cached or computed already
        assert isinstance(model.hits, int) and isinstance(model.misses, int) and model.hits + model.misses >= 5
        assert 0.0 <= model.hit_rate <= 1.0 and model.measure_seconds >= 0.0
        assert model.flush() == 0 and model.reload() == 0  # no cache_dir
        assert isinstance(model.stats(), dict)


def test_the_registry_builds_each_name_and_its_corrected_kind():
    from envs.transitions.corrected import CorrectedModel
    from envs.transitions.models import make_transition_model

    for kind in ("quasi-static", "learned"):  # physics: the protocol test above builds it
        with make_transition_model(kind) as model:
            assert model.kind == kind
        corrected = make_transition_model(f"{kind}+corrected", experiments=3, weight=0.5)
        assert isinstance(corrected, CorrectedModel) and corrected.kind == f"{kind}+corrected"
        assert len(corrected.observations) == 3 and corrected.weight == 0.5
        again = make_transition_model(corrected.kind, experiments=3)  # a model's kind names what built it
        assert type(again.base) is type(corrected.base)
    with pytest.raises(ValueError, match="pass experiments="):
        make_transition_model("learned+corrected")
    with pytest.raises(ValueError, match="--model 'exact' is unknown; choose one of physics, quasi-static, learned"):
        make_transition_model("exact+corrected", experiments=1)


def test_a_registered_model_is_built_by_name_and_names_cannot_clash(monkeypatch):
    from envs.transitions import models

    monkeypatch.setattr(models, "TRANSITION_MODELS", dict(models.TRANSITION_MODELS))
    built = []

    def build(config, *, cache_dir, workers):
        built.append((config, cache_dir, workers))
        return QuasiStaticModel(config)

    models.register_transition_model("mine", build, summary="a test's")
    models.make_transition_model("mine", cache_dir="c", workers=2)
    assert built == [(None, "c", 2)] and models.check_model_kind("mine") == "mine"
    with pytest.raises(ValueError, match="registered already"):
        models.register_transition_model("physics", build, summary="again")
    with pytest.raises(ValueError, match="not ending in '\\+corrected'"):
        models.register_transition_model("x+corrected", build, summary="no")
