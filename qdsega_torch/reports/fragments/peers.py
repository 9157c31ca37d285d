"""Generated block: QDSEGA beside its peers (SB3 PPO, an EvoTorch GA, our TorchRL PPO, the named gaits)
on the fixed and the moving target, every score in full physics, every method's physics cost counted.

Sources (committed, each beside its ``options.json``; the commands in the README's "Peers at an
equal physics budget"):

- ``docs/results/peers-fixed-20k`` and ``peers-moving-20k``: ``recipes/peers.py``, 4 seeds, 20,000
  full-physics steps a (task, method, seed);
- ``docs/results/torchrl_ppo-fixed-20k`` and ``torchrl_ppo-moving-20k``: ``recipes/torchrl_ppo.py
  --env physics`` (``--target fixed`` for the first), 4 seeds, 19,712 and 20,000 frames;
- QDSEGA's runs: the paper protocol on the learned model and the physics-measured 4 x 10 run (fixed
  target); the 16 x 100 reproduce run on the quasi-static model and the default main job (moving), the
  latter as it ran on the moving target's earlier path (sweep 45 deg), where the peers ran too: the
  moving comparison is on that path (:data:`MOVING_PATH_NOTE`).

A measured transition pair counts as one physics step (its settle, like a reset's, is not a step);
a run's pairs are shared by all its experiments, so QDSEGA's cost is given for the whole run, and
per experiment as its evaluation steps plus an equal share of the pairs. On the moving target every
physics step of the run is counted from its ``results.json`` (:func:`moving_physics_steps`): the
measured pairs, every evaluation episode's steps and the in-context correction's episodes.
"""

from __future__ import annotations

from ...stats.resampling import mean_ci, permutation_test
from ..registry import fragment

PEERS_FIXED = "docs/results/peers-fixed-20k/results.json"
PEERS_MOVING = "docs/results/peers-moving-20k/results.json"
TORCHRL_FIXED = "docs/results/torchrl_ppo-fixed-20k/results.json"
TORCHRL_MOVING = "docs/results/torchrl_ppo-moving-20k/results.json"
QDSEGA_LEARNED = "docs/results/fixed_target-learned-paper-100x200/results.json"
QDSEGA_MEASURED = "docs/results/fixed_target-physics-4x10/results.json"
QDSEGA_MOVING = "docs/results/moving_target-default-sweep45/results.json"
MOVING_PATH_NOTE = ("All on the moving target's earlier path (sweep 45 deg at 0.5 units/step), where every row here was "
                    "measured; issue 26 re-derived the default path (sweep 60 deg), on which these have not been rerun.")
"""The moving comparison's path: the peers' and TorchRL PPO's runs (made at the sweep-45 default, before their
results recorded the task) and QDSEGA's two runs share it."""
QDSEGA_MOVING_16 = "docs/results/moving_target-reproduce-16x100/results.json"
PEERS_MOVING_60 = "docs/results/peers-moving-sweep60-20k/results.json"
"""The same peers rerun on the re-derived default path (sweep 60 deg, issue 26); TorchRL PPO not yet."""
QDSEGA_MOVING_60 = "docs/results/moving_target-default/results.json"
QDSEGA_MOVING_16_60 = "docs/results/moving_target-reproduce-refit-16x100/results.json"
MOVING_PATH_NOTE_60 = ("All on the moving target's default path (sweep 60 deg at 0.5 units/step, issue 26); TorchRL PPO "
                       "has not been rerun on it (its row on the earlier path is in the block below).")
PEER_NAMES = {"sb3-ppo": "Stable-Baselines3 PPO", "evotorch-ga": "EvoTorch GA, open-loop cycles k = 2..6",
              "torchrl-ppo": "TorchRL PPO"}
EVALUATION_STEPS = 100
"""One fixed-target replay episode: at most 100 steps (what each QDSEGA experiment's replay costs)."""


def _interval(values: list[float], digits: int = 2) -> str:
    s = mean_ci(values)
    if s["ci95"] is None:
        return f"{s['mean']:.{digits}f}"
    lo, hi = s["ci95"]
    return f"{s['mean']:.{digits}f} [{lo:.{digits}f}, {hi:.{digits}f}]"


def _bootstrap(entry: dict, digits: int = 2) -> str:
    lo, hi = entry["ci"]
    return f"{entry['estimate']:.{digits}f} [{lo:.{digits}f}, {hi:.{digits}f}]"


def _units(peers: dict, task: str) -> dict[str, list[dict]]:
    """The peers' results of ``task`` by method, in seed order (a result without ``"task"`` is from a
    run of the fixed target only, written before the recipe had the moving one)."""
    by_method: dict[str, list[dict]] = {}
    for r in peers["results"]:
        if r.get("task", "fixed") == task:
            by_method.setdefault(r["method"], []).append(r)
    return by_method


def _unit_wall(peers: dict, r: dict) -> float:
    """A unit's wall time: under ``run`` (the recipe today) or in the result (older runs)."""
    if "wall_s" in r:
        return r["wall_s"]
    return next(u["wall_s"] for u in peers["run"]["unit_wall_s"]
                if (u["task"], u["method"], u["seed"]) == (r["task"], r["method"], r["seed"]))


def _steps_range(results: list[dict]) -> str:
    steps = sorted(r["physics_steps"] for r in results)
    return f"{steps[0]:,}" if steps[0] == steps[-1] else f"{steps[0]:,}-{steps[-1]:,}"


def _qdsega_fixed_rows(run: dict, label: str) -> tuple[list[str], dict[str, list[float]]]:
    pairs = run["run"]["transitions"].get("pairs") or run["run"]["transitions"]["misses"]
    experiments = sum(run["methods"][m]["experiments"] for m in run["methods"])
    minutes = run["run"]["elapsed_s"] / 60
    rows, gains = [], {}
    for method, m in run["methods"].items():
        gains[method] = m["final_physics_gain"]
        share = pairs / experiments + EVALUATION_STEPS
        rows.append(f"| QDSEGA {method}, {label} | {m['experiments']} experiments | {pairs:,} pairs for the run "
                    f"({experiments} experiments) + {EVALUATION_STEPS} each; {share:,.0f} an experiment | "
                    f"{minutes:.0f} min for the run | {_interval(m['final_physics_gain'])} |")
    return rows, gains


def _torchrl_fixed(torchrl: dict) -> tuple[str, list[float]]:
    """Our TorchRL PPO's row on the fixed target and its gains a seed: the frames it trained on plus
    its one evaluation episode's steps."""
    seeds = torchrl["seeds"].values()
    gains = [s["physics"]["gain_units"] for s in seeds]
    steps = [s["env_steps"] + s["physics"]["steps"] for s in seeds]
    wall = sum(r["seconds"]["total"] for r in torchrl["run"]["seeds"].values()) / len(gains) / 60
    span = f"{min(steps):,}" if min(steps) == max(steps) else f"{min(steps):,}-{max(steps):,}"
    return (f"| TorchRL PPO (`recipes/torchrl_ppo.py --target fixed --env physics`) | {len(gains)} | {span} a seed | "
            f"{wall:.1f} min a seed | {_interval(gains)} |"), gains


@fragment("peers-fixed", PEERS_FIXED, TORCHRL_FIXED, QDSEGA_LEARNED, QDSEGA_MEASURED)
def peers_fixed(peers: dict, torchrl: dict, learned: dict, measured: dict) -> str:
    budget = peers["budget_physics_steps"]
    lines = ["| method (fixed target, progress reward) | seeds | physics steps | wall time | gain in full physics, "
             "mean [95% CI] |", "|---|---|---|---|---|"]
    best_peer, peer_gains = None, {}
    for method, results in _units(peers, "fixed").items():
        gains = [r["gain_units"] for r in results]
        peer_gains[method] = gains
        wall = sum(_unit_wall(peers, r) for r in results) / len(results) / 60
        lines.append(f"| {PEER_NAMES[method]} | {len(results)} | {_steps_range(results)} a seed (budget {budget:,}) | "
                     f"{wall:.1f} min a seed | {_interval(gains)} |")
    row, peer_gains["torchrl-ppo"] = _torchrl_fixed(torchrl)
    lines.append(row)
    best_peer = max(peer_gains, key=lambda m: mean_ci(peer_gains[m])["mean"])  # the first of equals
    rows, learned_gains = _qdsega_fixed_rows(learned, "learned model, 100 x 200 (the paper's protocol)")
    lines += rows
    rows, _ = _qdsega_fixed_rows(measured, "physics-measured model, 4 x 10")
    lines += rows
    for name, ref in peers["references"].items():
        lines.append(f"| gait `{name}` (open loop, found by `recipes/gait_search.py`) | - | {ref['physics_steps']} | - | "
                     f"{ref['gain_units']:.2f} |")
    best = max(learned_gains, key=lambda m: mean_ci(learned_gains[m])["mean"])
    test = permutation_test(learned_gains[best], peer_gains[best_peer])
    diff = mean_ci(learned_gains[best])["mean"] - mean_ci(peer_gains[best_peer])["mean"]
    pairs = learned["run"]["transitions"]["pairs"]
    experiments = sum(m["experiments"] for m in learned["methods"].values())
    share = pairs / experiments + EVALUATION_STEPS
    lines += ["", f"At {budget:,} physics steps a seed the best peer is the {PEER_NAMES[best_peer]} "
              f"({mean_ci(peer_gains[best_peer])['mean']:.2f} units); QDSEGA {best} on the learned model replays "
              f"{mean_ci(learned_gains[best])['mean']:.2f} in full physics, {diff:+.2f} units (two-sample "
              f"permutation test over {len(learned_gains[best])} experiments and {len(peer_gains[best_peer])} "
              f"seeds, p = {test['p_value']:.4f}). The learned model's {pairs:,} pairs were measured once for all "
              f"{experiments} of its experiments: {share:,.0f} physics steps an experiment with its replay, "
              f"{share / budget:.2f}x a peer's budget; one experiment alone would cost {pairs + EVALUATION_STEPS:,}, "
              f"{(pairs + EVALUATION_STEPS) / budget:.1f}x."]
    return "\n".join(lines)


def _per_experiment(entry: dict) -> tuple[list[float], list[float]]:
    """One QDSEGA configuration's Ahead % and max gain per experiment, from its physics episodes'
    bearing counts (``[experiment][episode][Left, Ahead, Right]``) and max gains."""
    physics = entry["per_episode"]["physics"]
    ahead = [100.0 * sum(c[1] for c in episodes) / sum(sum(c) for c in episodes) for episodes in physics["counts"]]
    gains = [sum(g) / len(g) for g in physics["max_gain"]]
    return ahead, gains


def _qdsega_moving(run: dict, label: str) -> tuple[list[str], dict[str, tuple[list[float], list[float]]]]:
    """The rows of one QDSEGA moving-target run (bootstrap intervals over experiments, as in Tables
    1-2) and each learner's per-experiment (Ahead %, max gain)."""
    stats = run["statistics"]["physics"]["configs"]
    rows, learners = [], {}
    # a run made before --target-side records none: its training drew the side per trial
    side = "one per experiment" if run.get("target_side", {}).get("mode") == "per-experiment" else "per trial"
    entries = [(f"QDSEGA {method}, {adjustment.replace('_', ' ')}", "posture", side,
                run["configs"][method][adjustment], s)
               for method, configs in stats.items() for adjustment, s in configs.items()]
    aware = run["statistics"]["extension"]["physics"]["configs"]["proposed"].get("target_aware")
    if aware is not None:
        entries.append(("QDSEGA proposed, with adjustment, target-aware state [ours]", "posture, target bin", "both",
                        run["extension"]["proposed/with_adjustment/target-aware"], aware))
    for name, observation, side, entry, s in entries:
        name = f"{name}; {label}"
        rows.append(f"| {name} | {observation} | {side} | {s['experiments']} | (the run's) | "
                    f"{_bootstrap(s['ahead'], 1)} | {_bootstrap(s['max_gain'])} |")
        learners[name] = _per_experiment(entry)
    return rows, learners


def _learners(run: dict) -> list[dict]:
    """Every configuration's entry of a QDSEGA moving-target run: the paper's four, then the extension's."""
    return [entry for configs in run["configs"].values() for entry in configs.values()] + list(
        run.get("extension", {}).values())


def moving_physics_steps(run: dict) -> dict:
    """Every physics step of a QDSEGA moving-target run, from its ``results.json``: ``"pairs"`` (the
    transitions it measured: its training model's, 0 on a model that measures none), ``"evaluation"``
    (each physics evaluation episode: its ``hold_steps`` before the target moves plus the steps whose
    bearing it counted after), ``"correction"`` (the in-context correction's selection and report
    episodes), ``"total"``, and ``"learners"``: experiments x configurations, which share the pairs.
    The reference controllers' episodes are not QDSEGA's cost and are left out."""
    hold = run["config"]["task"]["hold_steps"]
    learners = _learners(run)
    evaluation = sum(hold + sum(counts) for entry in learners  # counts: [experiment][episode][L, A, R]
                     for experiment in entry["per_episode"]["physics"]["counts"] for counts in experiment)
    correction = sum(entry.get("correction", {}).get("physics_steps", 0) for entry in learners)
    pairs = run["run"]["transitions"]["misses"] if run["model"] == "physics" else 0
    count = sum(len(entry["per_episode"]["physics"]["counts"]) for entry in learners)
    return {"pairs": pairs, "evaluation": evaluation, "correction": correction,
            "total": pairs + evaluation + correction, "learners": count}


def _moving_cost(run: dict) -> str:
    steps = moving_physics_steps(run)
    training = _moving_training(run)
    return (f"| (this QDSEGA run: {run['config']['experiments']} experiments x {run['config']['generations']} "
            f"generations a configuration) | | | | {training} + {steps['evaluation']:,} evaluation + "
            f"{steps['correction']:,} correction steps = {steps['total']:,} for the run, "
            f"{steps['total'] / steps['learners']:,.0f} a learner ({steps['learners']} experiment-configurations); "
            f"{run['run']['elapsed_s'] / 60:.0f} min | | |")


def _moving_training(run: dict) -> str:
    """What a QDSEGA moving-target run's training cost in physics: its measured pairs (the physics-measured
    model), or none beyond what its fast model was made from (a run with active measurement is not counted
    here: none is shown beside the peers)."""
    if run["model"] == "physics":
        return f"{moving_physics_steps(run)['pairs']:,} measured pairs"
    if run["model"] == "learned":
        pairs = run["run"]["transitions"].get("pairs")
        made_from = f"its {pairs:,} training pairs, measured once for every run" if pairs else "its training pairs"
        return f"no physics in training beyond the learned model's ({made_from})"
    return f"no physics in training ({run['model']} model)"


def _moving_block(peers: dict, torchrl: dict | None, main: dict, reproduce: dict, *, sweep: float, note: str,
                  main_label: str) -> str:
    """Peers, TorchRL PPO (None: no row) and two QDSEGA runs (``reproduce``: a 16 x 100 run, whose references the table shows;
    ``main``: the default main job) on the moving target's path with sweep ``sweep`` deg, which every source must
    have (``ValueError`` otherwise; a peers run made before it recorded its task counts as sweep 45, the default
    then)."""
    budget = peers["budget_physics_steps"]
    lines = ["| method (moving target, adjusted reward) | observation | target side | seeds | physics steps | "
             "Ahead % in full physics [95% CI] | max gain [95% CI] |", "|---|---|---|---|---|---|---|"]
    learners: dict[str, tuple[list[float], list[float]]] = {}
    for method, results in _units(peers, "moving").items():
        aware = method == "sb3-ppo"
        wall = sum(_unit_wall(peers, r) for r in results) / len(results) / 60
        ahead, gains = [r["ahead_pct"] for r in results], [r["max_gain"] for r in results]
        learners[PEER_NAMES[method]] = ahead, gains
        lines.append(f"| {PEER_NAMES[method]} | {'posture, pose, target' if aware else 'none (open loop)'} | "
                     f"{'both' if aware else 'one per seed'} | {len(results)} | {_steps_range(results)} a seed, "
                     f"{wall:.1f} min | {_interval(ahead, 1)} | {_interval(gains)} |")
    if torchrl is not None:
        seeds = torchrl["seeds"]
        steps = [s["env_steps"] + s["physics"]["episodes"] * EVALUATION_STEPS for s in seeds.values()]
        ahead = [s["physics"]["ahead"] for s in seeds.values()]
        gains = [s["physics"]["max_gain"] for s in seeds.values()]
        learners["TorchRL PPO"] = ahead, gains
        lines.append(f"| TorchRL PPO (`recipes/torchrl_ppo.py --env physics`) | posture, target distance and bearing | "
                     f"both | {len(seeds)} | {max(steps):,} a seed at most | {_interval(ahead, 1)} | {_interval(gains)} |")
    config = reproduce["config"]
    for run, label in ((reproduce, f"{reproduce['model']} model, {config['experiments']} x {config['generations']}"),
                       (main, main_label)):
        rows, found = _qdsega_moving(run, label)
        lines += rows + [_moving_cost(run)]
        learners.update(found)
    for name, ref in reproduce["references"].items():
        lines.append(f"| reference: {name} | | both | - | - | {ref['ahead']:.1f} | {ref['max_gain']:.2f} |")
    optimum = reproduce.get("posture_optimum", {}).get("physics")
    if optimum is not None:  # a run made after the posture-only optimum joined the references
        lines.append(f"| reference: posture-only optimum [ours] (best fixed posture sequence a side, its own "
                     f"{optimum['episodes']} episodes) | | one per side | - | - | {optimum['ahead']:.1f} | "
                     f"{optimum['max_gain']:.2f} |")
    sweeps = {run["config"]["task"]["sweep_deg"] for run in (main, reproduce)}
    sweeps |= {p.get("task_config", {}).get("sweep_deg", 45.0) for p in (peers, torchrl) if p is not None}
    if sweeps != {sweep}:
        raise ValueError(f"this comparison is on the sweep-{sweep:g} path; its runs have sweeps {sorted(sweeps)}")
    ranked = sorted(learners, key=lambda n: -mean_ci(learners[n][0])["mean"])
    best, second = ranked[:2]
    test = permutation_test(learners[best][0], learners[second][0])
    oracle = reproduce["references"]["oracle"]["ahead"]
    lines += ["", note + f" Peers: {budget:,} full-physics steps a seed, their {peers['options']['episodes']} evaluation "
              "episodes included" + ("; TorchRL PPO: its frames plus its evaluation episodes" if torchrl is not None else "")
              + ". QDSEGA: bootstrap intervals "
              f"over its experiments, as in Tables 1-2; the references as the {config['experiments']} x "
              f"{config['generations']} run measured them, on its episodes.", "",
              f"Most Ahead: {best} ({mean_ci(learners[best][0])['mean']:.1f} %), then {second} "
              f"({mean_ci(learners[second][0])['mean']:.1f} %): {test['difference']:+.1f} points, two-sample "
              f"permutation test p = {test['p_value']:.4f} ({len(learners[best][0])} against "
              f"{len(learners[second][0])} seeds or experiments); the oracle, which knows the target's path, keeps it "
              f"Ahead {oracle:.1f} %."]
    return "\n".join(lines)


@fragment("peers-moving", PEERS_MOVING, TORCHRL_MOVING, QDSEGA_MOVING, QDSEGA_MOVING_16)
def peers_moving(peers: dict, torchrl: dict, main: dict, reproduce: dict) -> str:
    """On the moving target's earlier path (sweep 45), where the peers first ran."""
    return _moving_block(peers, torchrl, main, reproduce, sweep=45.0, note=MOVING_PATH_NOTE,
                         main_label="the default main job, sweep 45")


@fragment("peers-moving-sweep60", PEERS_MOVING_60, QDSEGA_MOVING_60, QDSEGA_MOVING_16_60)
def peers_moving_sweep60(peers: dict, main: dict, reproduce: dict) -> str:
    """On the default path (sweep 60): the peers, the default main job and the ``--preset reproduce`` run."""
    return _moving_block(peers, None, main, reproduce, sweep=60.0, note=MOVING_PATH_NOTE_60,
                         main_label="the default main job")
