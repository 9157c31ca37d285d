"""Active measurement [ours]: a run on the learned model measures, in physics, where QDSEGA goes, and refits.

After every ``every``-th generation of a :class:`~qdsega_torch.qdsega.QDSEGA` run on a
:class:`~envs.transitions.learned.LearnedTransitionModel`, :meth:`ActiveMeasurement.after_generation`

1. takes the generation's newly learned greedy controllers' paths on the model (from the start
   individual; both sides for the moving target: :func:`greedy_paths`),
2. selects the pairs they visit and, per experiment, the ``budget`` pairs of its population's
   ``n x n`` table where the ensemble disagrees most, not measured by this run yet
   (:func:`envs.transitions.active.select_pairs`),
3. measures them with its :class:`~envs.transitions.active.PairSource` (physics: the
   ``PostureTransitionModel`` store and its cache directory, the one ``--model physics`` uses), and
4. with ``epochs >= 1`` refits the model (:func:`envs.transitions.learned_training.refit_model`: warm
   start from the current weights) on the pairs just measured plus as many of the run's earlier
   measured pairs (a replay drawn with a generator seeded by (seed, generation), so the earlier
   pairs are not forgotten), and puts the refitted model into the runner (``runner.model``): the
   next generation learns on it.

With ``exact`` the run learns on the model with every measured pair answered by its measurement
(:attr:`ActiveMeasurement.training_model`), and with ``close`` (:meth:`ActiveMeasurement.close`) the final
controllers are learned again and their new paths measured after the last generation, until they take no
unmeasured pair.

One model per configuration: the experiments of a batch share it (their pairs refit it together),
so with active measurement an experiment's result depends on the batch it runs in, unlike a run
on a fixed model.

State: :meth:`ActiveMeasurement.state_dict` holds the refitted weights and metadata (so a resumed
run continues from exactly them: they are not recomputed) and the store keys of the pairs measured;
:meth:`load_state_dict` asks the source for those pairs again (cache hits for physics).
"""

from __future__ import annotations

import json
import time
from dataclasses import asdict, dataclass

import torch

from envs.transitions.active import PairSource, path_pairs, select_pairs
from envs.transitions.learned import LearnedTransitionModel, PairEnsemble
from envs.transitions.learned_training import MeasuredPairs, merge_pairs, pairs_from_model, refit_model
from envs.transitions.overlay import MeasuredOverlay
from envs.posture import NUM_POSTURES, posture_from_index

from .learning.qlearning import GreedyResult

__all__ = ["ActiveConfig", "ActiveMeasurement", "greedy_paths", "DEFAULT_BUDGET", "DEFAULT_EPOCHS"]

DEFAULT_BUDGET = 64
"""[ours] Uncertain pairs per experiment and measuring generation when ``--active-budget`` is not given."""
DEFAULT_EPOCHS = 3
"""[ours] Refit epochs after each measuring generation when ``--active-epochs`` is not given."""


@dataclass(frozen=True)
class ActiveConfig:
    """The schedule and budget of active measurement [ours]."""

    every: int = 0
    """Measure after every ``every``-th generation (``--active-every``); 0: off."""
    budget: int = DEFAULT_BUDGET
    """Most-uncertain unmeasured pairs per experiment and measuring generation, beside the visited ones
    (``--active-budget``; 0: the visited pairs only)."""
    epochs: int = DEFAULT_EPOCHS
    """Refit epochs after each measuring generation (``--active-epochs``; 0: measure, never refit)."""
    exact: bool = False
    """[ours] ``--active-exact``: the run learns on the model with every pair it measured answered by its
    measurement (:class:`envs.transitions.overlay.MeasuredOverlay`), not by the fit alone, so the GA cannot
    go on crediting a visited pair with more than physics measured."""
    close: int = 0
    """[ours] ``--active-close R`` (needs ``exact``): after the last generation, up to ``R`` rounds of the
    closure (:meth:`ActiveMeasurement.close`): learn the final population's Q-table again on the model
    with every pair measured so far, then measure the pairs its new greedy paths take that were never
    measured; it stops at the first round whose paths take none. A closed controller's gain on the model
    is then its gain on measured pairs alone. 0: off (the final controllers are the last generation's)."""

    @property
    def enabled(self) -> bool:
        return self.every > 0

    def validate(self) -> "ActiveConfig":
        for name, option, meaning in (("every", "--active-every", "0: off"),
                                      ("budget", "--active-budget", "0: the visited pairs only"),
                                      ("epochs", "--active-epochs", "0: never refit")):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < 0:
                raise ValueError(f"{option} must be an int >= 0 ({meaning}), got {value!r}")
        if not isinstance(self.exact, bool):
            raise ValueError(f"--active-exact is a flag (True or False), got {self.exact!r}")
        if isinstance(self.close, bool) or not isinstance(self.close, int) or self.close < 0:
            raise ValueError(f"--active-close must be an int >= 0 (0: off), got {self.close!r}")
        if self.close and not self.exact:
            raise ValueError(f"--active-close {self.close} needs --active-exact: the closure learns on the measured "
                             "pairs themselves (without it a measurement reaches the model through a refit only)")
        return self

    def to_dict(self) -> dict:
        """The config as a dict; ``exact`` and ``close`` only when set, so configs and fingerprints made before
        them read as they did."""
        data = asdict(self)
        for name in ("exact", "close"):  # omitted when off
            if not data[name]:
                del data[name]
        return data

    def measuring_generations(self, generations: int) -> int:
        """How many of ``generations`` generations measure."""
        return generations // self.every if self.every else 0


def greedy_paths(results: list[GreedyResult]) -> list[torch.Tensor]:
    """Per experiment: the steps ``[T, 2]`` (individual before, individual chosen) of its greedy trials,
    in order (the trials one after the other: left, then right for the moving target)."""
    B = results[0].states.shape[0]
    out = []
    for b in range(B):
        steps = []
        for r in results:
            actions = r.actions[b].cpu()
            taken = actions >= 0
            steps.append(torch.stack((r.states[b, :-1].cpu()[taken], actions[taken]), dim=-1))
        out.append(torch.cat(steps).to(torch.int64))
    return out


def _by_key(pairs: MeasuredPairs) -> MeasuredPairs:
    """The pairs sorted by store key (so a resumed run's pairs are in the same order)."""
    return pairs.subset(torch.argsort(pairs.keys()))


class ActiveMeasurement:
    """Active measurement of one configuration's run (see the module's docstring).

    Args:
        config: the schedule and budget.
        model: the learned model the run starts on (never changed: refits make new models).
        source: measures the pairs (physics, or a stand-in in tests).
        seed: the run's seed (the replay draws).
    """

    def __init__(self, config: ActiveConfig, model: LearnedTransitionModel, source: PairSource, *, seed: int = 0):
        self.config = config.validate()
        if not isinstance(model, LearnedTransitionModel):
            raise TypeError(f"active measurement refits a learned model (--model learned), got {type(model).__name__}")
        self.model = model
        """The current fit (the last refit's)."""
        self.source = source
        self.seed = int(seed)
        self.pairs: MeasuredPairs | None = None
        """Every pair this run measured, each once."""
        self.rounds: list[dict] = []
        """One record per measuring generation."""

    @property
    def training_model(self):
        """What the run learns on: :attr:`model`, or with ``exact`` the same with every pair this run measured
        answered by its measurement."""
        if not self.config.exact or self.pairs is None:
            return self.model
        return MeasuredOverlay(self.model, self.pairs)

    def due(self, generation: int) -> bool:
        return self.config.enabled and generation % self.config.every == 0

    def after_generation(self, runner) -> dict | None:
        """Measure (and refit) after the generation ``runner`` just ran, if it is due; puts the refitted
        model into ``runner.model`` and returns the round's record (else ``None``)."""
        generation = runner.generation
        if not self.due(generation):
            return None
        if runner.last_greedy is None:
            raise RuntimeError("active measurement needs the generation's greedy trials (QDSEGA.step first)")
        t0 = time.perf_counter()
        population, results = runner.last_greedy
        selection = select_pairs(population, greedy_paths(results), self.model, budget=self.config.budget,
                                 known=self.source.known)
        physics0 = self.source.pairs_measured
        src, dst = selection.pairs()
        new = self.source.measure(src, dst)
        earlier = self.pairs
        self.pairs = _by_key(new if earlier is None else merge_pairs(earlier, new))
        record = {"generation": generation, **selection.counts(), "physics_pairs": self.source.pairs_measured - physics0,
                  "run_pairs": len(self.pairs), "measure_s": round(time.perf_counter() - t0, 2)}
        if self.config.epochs:
            t1 = time.perf_counter()
            data = self._refit_data(new, earlier, generation)
            self.model = refit_model(self.model, data, epochs=self.config.epochs,
                                     seed=self.seed * 1_000_003 + generation)
            record.update(refit_pairs=len(data), refit_s=round(time.perf_counter() - t1, 2))
        runner.model = self.training_model
        record["model_digest"] = runner.model.digest
        self.rounds.append(record)
        return record

    def unmeasured_visits(self, runner) -> list[torch.Tensor]:
        """Per experiment: the store keys (sorted) of the distinct pairs the runner's last greedy paths take
        that this run never measured."""
        if runner.last_greedy is None:
            raise RuntimeError("the closure needs the greedy trials of the runner's controller")
        population, results = runner.last_greedy
        measured = self.pairs.keys() if self.pairs is not None else torch.empty(0, dtype=torch.int64)
        return [keys[~torch.isin(keys, measured)] for keys in path_pairs(population, greedy_paths(results))]

    def _measure_keys(self, keys: torch.Tensor) -> int:
        """Measure the pairs of store ``keys`` and add them to :attr:`pairs`; returns the physics pairs it cost."""
        physics0 = self.source.pairs_measured
        new = self.source.measure(posture_from_index(keys // NUM_POSTURES), posture_from_index(keys % NUM_POSTURES))
        self.pairs = _by_key(new if self.pairs is None else merge_pairs(self.pairs, new))
        return self.source.pairs_measured - physics0

    def measure_visits(self, runner) -> dict:
        """Measure the pairs the runner's last greedy paths take that this run never measured (a run that
        did not measure its final controllers' paths: before :meth:`close`), and put :attr:`training_model`
        into the runner. Returns ``{"open_pairs": [B], "physics_pairs": int}``."""
        unmeasured = self.unmeasured_visits(runner)
        keys = torch.unique(torch.cat(unmeasured))
        physics = self._measure_keys(keys) if keys.numel() else 0
        runner.model = self.training_model
        return {"open_pairs": [int(k.numel()) for k in unmeasured], "physics_pairs": physics}

    def close(self, runner, *, log=None) -> dict:
        """[ours] The closure (``config.close`` rounds at most; see :class:`ActiveConfig`) of the runner's
        final controllers, in place: each round learns the Q-table again (:meth:`QDSEGA.relearn`) on the
        model with every pair measured so far, and measures the pairs its new greedy paths take that were
        never measured; it stops at the first round whose paths take none. Returns the record::

            {"rounds": [{"round", "gain_mean", "open_pairs", "physics_pairs", "measure_s"}, ...],
             "gain": [B] the closed controllers' gains on the model the run ends with,
             "open_pairs": [B] pairs their paths take that were never measured (0: closed),
             "closed": bool (every experiment), "physics_pairs": int}

        The runner's model ends as :attr:`training_model` (every pair measured, answered by its measurement).
        ``log(message)``, if given, hears each round."""
        if not self.config.close:
            raise ValueError("the closure is off (ActiveConfig.close = 0)")
        rounds, physics = [], 0
        for r in range(1, self.config.close + 1):
            t0 = time.perf_counter()
            gain = runner.relearn()
            unmeasured = self.unmeasured_visits(runner)
            record = {"round": r, "gain_mean": round(float(gain.double().mean()), 4),
                      "open_pairs": [int(k.numel()) for k in unmeasured], "physics_pairs": 0}
            keys = torch.unique(torch.cat(unmeasured))
            if keys.numel():
                record["physics_pairs"] = self._measure_keys(keys)
                physics += record["physics_pairs"]
                runner.model = self.training_model
            record["measure_s"] = round(time.perf_counter() - t0, 2)
            rounds.append(record)
            if log is not None:
                log(f"closure round {r}/{self.config.close}: mean gain {record['gain_mean']:.2f}, "
                    f"{sum(record['open_pairs'])} unmeasured pairs on the paths, {record['physics_pairs']} measured")
            if not keys.numel():
                break
        gain = runner.greedy_gain()  # on the model with the last round's measurements
        open_pairs = [int(k.numel()) for k in self.unmeasured_visits(runner)]
        return {"rounds": rounds, "gain": [round(float(x), 4) for x in gain], "open_pairs": open_pairs,
                "closed": not any(open_pairs), "physics_pairs": physics}

    def _refit_data(self, new: MeasuredPairs, earlier: MeasuredPairs | None, generation: int) -> MeasuredPairs:
        """The pairs just measured, then up to as many earlier ones (not among them), drawn at random."""
        if earlier is None or len(earlier) == 0:
            return new
        old = earlier.subset(torch.nonzero(~torch.isin(earlier.keys(), new.keys())).squeeze(-1))
        if len(old) > len(new):
            g = torch.Generator().manual_seed(self.seed * 1_000_003 + generation + 500_000)
            old = old.subset(torch.sort(torch.randperm(len(old), generator=g)[: len(new)]).values)
        return merge_pairs(new, old) if len(old) else new

    # ------------------------------------------------------------ state (checkpoints)
    def state_dict(self) -> dict:
        return {
            "config": self.config.to_dict(),
            "network": {k: v.detach().cpu().clone() for k, v in self.model.network.state_dict().items()},
            "metadata": json.dumps(self.model.metadata, sort_keys=True),
            "keys": self.pairs.keys() if self.pairs is not None else torch.empty(0, dtype=torch.int64),
            "source": self.source.state_dict(),
            "rounds": [dict(r) for r in self.rounds],
        }

    def load_state_dict(self, state: dict) -> None:
        if ActiveConfig(**state["config"]) != self.config:
            raise ValueError(f"checkpoint's active measurement {state['config']} differs from this run's "
                             f"{self.config.to_dict()}")
        meta = json.loads(state["metadata"])
        arch = meta["architecture"]
        network = PairEnsemble(members=arch["members"], hidden=arch["hidden"], layers=arch["layers"],
                               extra=arch["extra"])
        network.load_state_dict(state["network"])
        self.model = LearnedTransitionModel(network, meta, self.model.config, device=self.model.device,
                                            source=self.model.source)
        self.source.load_state_dict(state["source"])
        keys = torch.as_tensor(state["keys"], dtype=torch.int64)
        self.pairs = None
        if keys.numel():  # the pairs again from the source (physics: cache hits)
            src, dst = posture_from_index(keys // NUM_POSTURES), posture_from_index(keys % NUM_POSTURES)
            self.pairs = _by_key(pairs_from_model(self.source.truth, src, dst))
        self.rounds = [dict(r) for r in state["rounds"]]
