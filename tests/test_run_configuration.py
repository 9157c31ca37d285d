"""One way to run a configuration: ``train_configuration`` trains to the last generation with a
checkpoint each, a run stopped and resumed from its progress ends where an uninterrupted one does,
and ``RunContext`` closes what it owns and turns a stop into the resume line and exit 130."""

from __future__ import annotations

import copy

import pytest
import torch

from envs.transitions.quasi_static import QuasiStaticModel
from qdsega_torch.ga.generation import GAConfig
from qdsega_torch.learning.qlearning import QLearningConfig
from qdsega_torch.qdsega import QDSEGA, QDSEGAConfig
from qdsega_torch.runs.configuration import RunContext, train_configuration
from qdsega_torch.runs.recipe_run import Interrupted

CONFIG = QDSEGAConfig(ga=GAConfig(population_size=5), qlearning=QLearningConfig(trials=20, steps=15), generations=3)


class Owned:
    def __init__(self):
        self.closed = 0

    def close(self):
        self.closed += 1


def _context(tmp_path, saves: list, **kw) -> RunContext:
    return RunContext(script="recipes/fixed_target.py", out=tmp_path, checkpoint=tmp_path / "checkpoint.pt",
                      save=lambda: saves.append(1), total=3, **kw)


def test_a_configuration_trains_to_its_last_generation_with_a_checkpoint_each(tmp_path):
    saves, progress = [], {"history": [], "qdsega": None}
    with _context(tmp_path, saves) as run:
        model = run.own(QuasiStaticModel())
        trained = train_configuration(CONFIG, model, name="proposed", experiments=2, seed=3, progress=progress,
                                      writer_dir=tmp_path / "tb", run=run)
    assert trained is model and len(saves) == 3 and [h["generation"] for h in progress["history"]] == [1, 2, 3]
    direct = QDSEGA(CONFIG, QuasiStaticModel(), experiments=2, seed=3)
    for g in range(3):
        direct.step(evolve=g + 1 < 3)
    torch.testing.assert_close(progress["qdsega"]["q_table"], direct.state_dict()["q_table"])
    assert torch.equal(progress["qdsega"]["population"], direct.state_dict()["population"])


def test_a_run_stopped_after_a_generation_resumes_to_the_same_end(tmp_path):
    whole = {"history": [], "qdsega": None}
    with _context(tmp_path / "a", []) as run:
        train_configuration(CONFIG, QuasiStaticModel(), name="m", experiments=2, seed=1, progress=whole,
                            writer_dir=tmp_path / "a" / "tb", run=run)
    saved: list[dict] = []
    part = {"history": [], "qdsega": None}

    def save():
        saved.append(copy.deepcopy(part))
        raise Interrupted("SIGTERM")  # as handle_signals does at the first checkpoint after a signal

    with pytest.raises(SystemExit) as stop:
        with RunContext(script="x.py", out=tmp_path / "b", checkpoint=tmp_path / "b" / "checkpoint.pt", save=save,
                        total=3) as run:
            train_configuration(CONFIG, QuasiStaticModel(), name="m", experiments=2, seed=1, progress=part,
                                writer_dir=tmp_path / "b" / "tb", run=run)
    assert stop.value.code == 130 and len(saved) == 1 and saved[0]["qdsega"]["generation"] == 1
    resumed = saved[0]
    with _context(tmp_path / "b", []) as run:
        train_configuration(CONFIG, QuasiStaticModel(), name="m", experiments=2, seed=1, progress=resumed,
                            writer_dir=tmp_path / "b" / "tb", run=run)
    assert resumed["history"] == whole["history"]
    assert torch.equal(resumed["qdsega"]["q_table"], whole["qdsega"]["q_table"])


def test_a_stop_closes_what_the_run_owns_and_prints_the_resume_line(tmp_path, capsys):
    owned = [Owned(), Owned()]
    with pytest.raises(SystemExit) as stop:
        with _context(tmp_path, []) as run:
            for o in owned:
                run.own(o)
            raise Interrupted("SIGINT")
    err = capsys.readouterr().err
    assert stop.value.code == 130 and [o.closed for o in owned] == [1, 1]
    assert f"SIGINT: stopped; the last checkpoint is {tmp_path / 'checkpoint.pt'}" in err
    assert f"--resume {tmp_path}" in err and "recipes/fixed_target.py" in err


def test_an_error_is_not_swallowed_and_still_closes(tmp_path):
    owned = Owned()
    with pytest.raises(ZeroDivisionError):
        with _context(tmp_path, []) as run:
            run.own(owned)
            1 / 0
    assert owned.closed == 1


def test_a_bad_backend_names_the_choices(tmp_path):
    with pytest.raises(ValueError, match="--backend 'slurm' is unknown; choose one of local, ray"):
        _context(tmp_path, [], backend="slurm")


def test_active_measurement_is_refused_on_ray(tmp_path):
    from qdsega_torch.runs.configuration import ActiveTraining

    run = _context(tmp_path, [], backend="ray")  # not entered: nothing starts Ray
    with pytest.raises(ValueError, match="use --backend local with --active"):
        train_configuration(CONFIG, QuasiStaticModel(), name="m", experiments=1, seed=0, progress={}, run=run,
                            writer_dir=tmp_path, active=ActiveTraining(config=None, truth=None))
