"""Generated blocks: the learned transition model (``docs/robot.md``, "The learned model").

Sources (committed): ``docs/results/learned_model/held_out.json`` (``recipes/fidelity.py --held-out``: the
shipped model on held-out pairs of random postures; ``learned_model-f78791bd/`` holds the earlier model's files),
``docs/results/learned_model/training.json`` (``recipes/train_transition_model.py
--compare``: the split by posture, the held-out error of every variant beside the quasi-static model
and the training mean, the shipped weights) and ``docs/results/learned_model/gaits.json``
(``recipes/fidelity.py --gaits``: the named gaits on every model and in full physics). The tables are
the training and fidelity code's own formatters, so a document cannot print them differently. The Fig. 2 blocks
read the learned-model runs' ``results.json`` under ``docs/results/fixed_target-learned-*/`` (each block names its
run), the last of them the paper's protocol on measured pairs (``fixed_target-learned-exact-paper-100x200``).
"""

from __future__ import annotations

import statistics

from envs.transitions.fidelity import format_gait_walks
from envs.transitions.held_out import format_held_out
from envs.transitions.learned_training import format_error_table

from ..registry import fragment

TRAINING = "docs/results/learned_model/training.json"
GAITS = "docs/results/learned_model/gaits.json"
HELD_OUT = "docs/results/learned_model/held_out.json"
"""The shipped model: its training (split-by-posture table), its named gaits, its error on the held-out pairs of
random postures (``recipes/fidelity.py --held-out``)."""
HELD_OUT_F78791BD = "docs/results/learned_model-f78791bd/held_out.json"
GAITS_F78791BD = "docs/results/learned_model-f78791bd/gaits.json"
"""The named gaits of the model the committed learned-model runs used (``f78791bdd03acd3b``, the weights shipped
until the retraining on random populations; its training is ``learned_model-f78791bd/training.json``)."""
HELD_OUT_AIM = 0.4
"""Issue 25's aim: the learned model's held-out dx and dyaw MAE at most this share of the quasi-static model's."""
GAIT_AIM_SHARE, GAIT_AIM_DEG = 0.05, 5.0
"""Issue 25's aim for the named gaits: 100-step distance within 5 % of full physics, heading within 5 deg."""


@fragment("learned-held-out", TRAINING)
def held_out(training: dict) -> str:
    """The split, the held-out error table of every variant, the training times and the shipped weights."""
    split = training["split"]
    head = (f"{training['pairs']:,} measured pairs of {split['postures']:,} distinct postures (robot digest "
            f"`{training['robot_digest']}`, pairs sha256 `{training['pairs_sha256'][:12]}`); "
            f"{split['held_out_postures']:,} postures held out ({100 * split['held_out']:.0f} %, seed "
            f"{split['seed']}, each with its mirror image): {split['train_pairs']:,} training pairs touch no "
            f"held-out posture, the {training['held_out']['test_pairs']:,} test pairs have both ends held out.")
    seconds = ", ".join(f"{name} {s:.0f} s" for name, s in training["train_seconds"].items())
    tail = f"Training time on {training['threads']} thread(s): {seconds}."
    final = training.get("final")
    if final:
        tail += (f" The shipped weights (`envs/{final['weights'].split('envs/', 1)[-1]}`, model digest "
                 f"`{final['digest']}`, {final['bytes'] / 1e6:.2f} MB) are trained on all "
                 f"{training['pairs']:,} pairs with the first row's settings.")
    rows = training["held_out"]["rows"]
    ratio = {k: rows["learned"][f"{k}_mae_{u}"] / rows["quasi-static"][f"{k}_mae_{u}"] for k, u in (("dx", "mm"), ("dyaw", "deg"))}
    met = all(r <= HELD_OUT_AIM for r in ratio.values())
    aim = (f"Against the aim (issue 25: dx and dyaw MAE at most {HELD_OUT_AIM:g} of the quasi-static model's): "
           f"{ratio['dx']:.2f} and {ratio['dyaw']:.2f}, **{'met' if met else 'not met'}**; the stuck flag is right on "
           f"{100 * rows['learned']['stuck_accuracy']:.1f} % of the test pairs against the base rate's "
           f"{100 * training['held_out']['stuck_base_rate']:.1f} %.")
    return "\n\n".join([head, format_error_table(training["held_out"]), aim, tail])


@fragment("learned-held-out-random", HELD_OUT, HELD_OUT_F78791BD)
def held_out_random(report: dict, earlier: dict) -> str:
    """The shipped model and the quasi-static one on the held-out pairs of random postures (``recipes/fidelity.py
    --held-out``), and the earlier shipped model's shares on the same pairs."""
    model, old = report["learned_model"], earlier["learned_model"]
    if (report["seed"], report["populations"]) != (earlier["seed"], earlier["populations"]):
        raise ValueError("the two held-out reports measured different populations: their errors do not compare")
    new_row, old_row = report["rows"]["learned"], earlier["rows"]["learned"]
    return (f"{report['populations']} random populations of {report['population']} postures (seed {report['seed']}), "
            f"every pair of each: {report['test_pairs']:,} pairs, measured in physics apart from any run. The shipped "
            f"model is fitted to {model['pairs']:,} pairs (sha256 `{model['pairs_sha256'][:12]}`).\n\n"
            + format_held_out(report)
            + f"\n\nThe earlier shipped model (fitted to the {old['pairs']:,} pairs of one main job, sha256 "
              f"`{old['pairs_sha256'][:12]}`) on the same pairs: dx and dyaw MAE {old_row['dx_mae_ratio']:.2f} and "
              f"{old_row['dyaw_mae_ratio']:.2f} of the quasi-static model's (now {new_row['dx_mae_ratio']:.2f} and "
              f"{new_row['dyaw_mae_ratio']:.2f}), stuck accuracy {100 * old_row['stuck_accuracy']:.1f} % (now "
              f"{100 * new_row['stuck_accuracy']:.1f} %).")


@fragment("learned-gaits", GAITS)
def gaits(walks: dict) -> str:
    """The named gaits walked on each model and in full physics."""
    table = walks["gaits"]
    worst = []
    for gait, row in table.items():
        truth, fit = row["full physics"], row["learned"]
        if gait.startswith("spin"):
            worst.append(f"{gait} {fit['heading_deg'] - truth['heading_deg']:+.1f} deg of {truth['heading_deg']:+.1f}")
        else:
            worst.append(f"{gait} {100 * (fit['forward_m'] / truth['forward_m'] - 1):+.0f} % "
                         f"(heading {fit['heading_deg'] - truth['heading_deg']:+.1f} deg)")
    within = all(abs(r["learned"]["heading_deg"] - r["full physics"]["heading_deg"]) <= GAIT_AIM_DEG
                 and (g.startswith("spin") or abs(r["learned"]["forward_m"] / r["full physics"]["forward_m"] - 1)
                      <= GAIT_AIM_SHARE) for g, r in table.items())
    return (format_gait_walks(table, walks["steps"]) + "\n\n"
            f"The learned model against full physics: {'; '.join(worst)}. The aim (issue 25: every gait within "
            f"{100 * GAIT_AIM_SHARE:.0f} % in distance and {GAIT_AIM_DEG:g} deg in heading) is "
            f"**{'met' if within else 'not met'}**. (\"physics\" is the physics-measured model, \"full physics\" "
            f"PyBullet itself.)")


FIG2_LEARNED = "docs/results/fixed_target-learned-8x40/results.json"
FIG2_LEARNED_ACTIVE = "docs/results/fixed_target-learned-active-8x40/results.json"
FIG2_LEARNED_REFIT = "docs/results/fixed_target-learned-refit-8x40/results.json"
"""The same run as ``FIG2_LEARNED`` on the model shipped now (fitted to random populations as well)."""


def _climb_words(summary: dict, method: str) -> str:
    from ...stats.verdict import evidence, signed_ci, verdict
    from .fixed_target import require

    climb = require(summary, f"methods.{method}.climb")
    paired = require(climb, "paired")
    word = verdict(climb["mean"], climb["ci95"], paired["p_value"])
    return (f"{method}: last minus first generation {signed_ci(climb['mean'], climb['ci95'])} "
            f"({evidence(paired['p_value'], summary['methods'][method]['experiments'])}), {word}; rose in "
            f"{climb['rose']} of {summary['methods'][method]['experiments']}")


def _fig2_learned(results: dict) -> str:
    from .fixed_target import METHODS, _crossover_finding, _fig2_rows, require

    g = require(results, "config.generations")
    summary = require(results, "fig2")
    rows = _fig2_rows(results, generations=(1, g // 4, g // 2, g), model_words="learned model")
    ratios = {m: [p / q for p, q in zip(require(results, f"methods.{m}.final_physics_gain"),
                                        require(results, f"methods.{m}.final_model_gain"))] for m in METHODS}
    replay = "; ".join(f"{m} {sum(r) / len(r):.2f} (lowest {min(r):.2f})" for m, r in ratios.items())
    word, numbers = _crossover_finding(summary)
    lines = rows + [
        "",
        "Does it climb (paired, per experiment)? " + "; ".join(_climb_words(summary, m) for m in METHODS) + ".",
        f"Proposed minus conventional {word}: {numbers}. The final controllers replayed in full physics keep, "
        f"per experiment, a mean physics / model gain ratio of {replay}.",
    ]
    corrected = [_correction_words(results, m) for m in METHODS if "correction" in results["methods"][m]]
    if corrected:
        lines += ["", "With the in-context correction (round chosen on the selection episodes, gains on the report "
                      "episodes): " + "; ".join(corrected) + "."]
    return "\n".join(lines)


def _correction_words(results: dict, method: str) -> str:
    from ...stats.verdict import evidence, signed_ci, verdict
    from .fixed_target import require

    s = require(results, f"methods.{method}.correction.summary")
    change = s["physics_gain_change"]
    p = change["test"]["p_value"]
    ratio = s["corrected"]["ratio"]
    return (f"{method} {s['uncorrected']['physics_gain']['mean']:.2f} -> {s['corrected']['physics_gain']['mean']:.2f} "
            f"in physics ({s['rounds']} rounds), {signed_ci(change['mean'], change['ci95'])} "
            f"({evidence(p, s['experiments'])}), {verdict(change['mean'], change['ci95'], p)}; kept ratio "
            f"{ratio['mean']:.2f} [{ratio['ci95'][0]:.2f}, {ratio['ci95'][1]:.2f}], lowest "
            f"{s['ratio_min']['corrected']:.2f}")


@fragment("fig2-learned", FIG2_LEARNED)
def fig2_learned(results: dict) -> str:
    """Fig. 2 on the learned model (its earlier weights, no active measurement), replayed in physics."""
    return _fig2_learned(results)


@fragment("fig2-learned-refit", FIG2_LEARNED_REFIT, FIG2_LEARNED)
def fig2_learned_refit(results: dict, earlier: dict) -> str:
    """The same run on the model shipped now, and its physics replay beside the earlier model's."""
    from .fixed_target import METHODS, require

    def replay(r: dict) -> dict:
        return {m: [p / q for p, q in zip(require(r, f"methods.{m}.final_physics_gain"),
                                          require(r, f"methods.{m}.final_model_gain"))] for m in METHODS}

    now, before = replay(results), replay(earlier)
    shares = "; ".join(f"{m} {sum(now[m]) / len(now[m]):.2f} (lowest {min(now[m]):.2f}; the earlier model "
                       f"{sum(before[m]) / len(before[m]):.2f}, lowest {min(before[m]):.2f})" for m in METHODS)
    physics = "; ".join(f"{m} {sum(require(results, f'methods.{m}.final_physics_gain')) / len(now[m]):.2f} "
                        f"(the earlier model {sum(require(earlier, f'methods.{m}.final_physics_gain')) / len(before[m]):.2f})"
                        for m in METHODS)
    model = require(results, "run.transitions")
    return (f"Model `{model['digest']}` ({model['pairs']:,} pairs, sha256 `{model['pairs_sha256'][:12]}`).\n\n"
            + _fig2_learned(results)
            + f"\n\nUncorrected replay ratio, per experiment, mean: {shares}. Uncorrected gain in full physics, mean: "
              f"{physics}.")


@fragment("fig2-learned-active", FIG2_LEARNED_ACTIVE)
def fig2_learned_active(results: dict) -> str:
    """The same with active measurement, and what it measured."""
    from .fixed_target import require

    active = require(results, "config.active")
    measured = "; ".join(f"{m} {require(results, f'methods.{m}.active.physics_pairs'):,} pairs measured in physics "
                         f"over {len(require(results, f'methods.{m}.active.rounds'))} rounds"
                         for m in ("conventional", "proposed"))
    return (_fig2_learned(results) + f"\n\nActive measurement (every {active['every']} generation(s), budget "
            f"{active['budget']} uncertain pairs per experiment, {active['epochs']} refit epochs): {measured}.")


FIG2_LEARNED_PAPER = "docs/results/fixed_target-learned-paper-100x200/results.json"
MODEL_CEILING_SHARE = 0.95
"""The second threshold of the pre-registered analysis (``docs/algorithm.md`` section 12): this share of the
learned model's own fastest-gait gain, since the learned model's ceiling (about 35.4 units) is below 38."""
REPLAY_AIM_MEAN, REPLAY_AIM_LOWEST = 0.9, 0.75
"""Issue 25's aim for the final controllers replayed in full physics: physics / model gain ratio per experiment,
mean at least 0.9 and none below 0.75."""


def model_ceiling_threshold(results: dict, walks: dict, *, model: str = "learned") -> tuple[float, float]:
    """``(ceiling, threshold)`` in units: the fastest gait's gain on ``model`` (a column of the gaits file:
    ``"learned"``, or ``"physics"`` for the physics-measured model), 40 x (its 100-step distance on that model) /
    (the unit's distance, ``config.task.target_distance_m``), and 95 % of it. The gaits file must have walked the
    run's own learned model."""
    from .fixed_target import require

    unit_m = require(results, "config.task.target_distance_m")
    ran_on, walked = results["run"]["transitions"].get("digest"), walks["models"]["learned"].get("digest")
    if ran_on != walked:
        raise ValueError(f"the run used learned model {ran_on}, the gaits file walked {walked}: the ceiling must be "
                         "the run's own model's")
    if model not in walks["models"]:
        raise ValueError(f"model must be one of {sorted(walks['models'])}, got {model!r}")
    ceiling = 40.0 * require(walks, f"gaits.fastest.{model}.forward_m") / unit_m
    return ceiling, MODEL_CEILING_SHARE * ceiling


def _threshold_words(summary: dict, threshold: float, words: str) -> str:
    """Per method the mean curve's first generation above ``threshold`` and the per-experiment mean (censored,
    bootstrap interval), then conventional minus proposed, paired, with its t interval and verdict."""
    from ...stats.resampling import mean_ci
    from ...stats.verdict import evidence, signed_ci, verdict
    from .fixed_target import METHODS, require

    parts = []
    censored = {}
    for m in METHODS:
        s = require(summary, f"methods.{m}")
        censored[m] = [f if f is not None else s["censored_at"] for f in s["first_above"]]
        first = s["mean_curve_first_above"]
        fa = s["first_above_mean"]
        bound = "at least " if fa["lower_bound"] else ""
        parts.append(f"{m}: the mean curve {'first exceeds it at generation ' + str(first) if first else 'never exceeds it'}"
                     f"; {s['reached']} of {s['experiments']} experiments ever do; per experiment (never = "
                     f"{s['censored_at']}) {bound}{fa['estimate']:.1f} [{fa['ci'][0]:.1f}, {fa['ci'][1]:.1f}]")
    diff = mean_ci([a - b for a, b in zip(censored["conventional"], censored["proposed"])])
    p = require(summary, "comparison.paired.p_value")
    word = verdict(diff["mean"], diff["ci95"], p)
    n = len(censored["conventional"])
    return (f"Threshold {threshold:.2f} ({words}): " + "; ".join(parts) + f". Conventional minus proposed (how "
            f"much earlier the proposed method gets there), paired: {signed_ci(diff['mean'], diff['ci95'], '+.1f')} "
            f"generations ({evidence(p, n)}): proposed earlier {word}.")


def _physics_crossover_words(results: dict) -> str:
    """Proposed minus conventional on the final controllers replayed in full physics, paired by experiment (the
    model's ranking need not survive the replay)."""
    from ...stats.resampling import mean_ci, paired_permutation_test
    from ...stats.verdict import evidence, signed_ci, verdict
    from .fixed_target import require

    conv = require(results, "methods.conventional.final_physics_gain")
    prop = require(results, "methods.proposed.final_physics_gain")
    diff = mean_ci([p - c for p, c in zip(prop, conv)])
    p = paired_permutation_test(prop, conv)["p_value"]
    return (f"In full physics (the final controllers replayed), proposed minus conventional: "
            f"{signed_ci(diff['mean'], diff['ci95'])} units ({evidence(p, len(conv))}), "
            f"{verdict(diff['mean'], diff['ci95'], p)}; proposed ahead in {sum(a > b for a, b in zip(prop, conv))} "
            f"of {len(conv)}.")


@fragment("fig2-learned-paper", FIG2_LEARNED_PAPER, GAITS_F78791BD)
def fig2_learned_paper(results: dict, walks: dict) -> str:
    """Fig. 2 at the paper's protocol on the learned model, reported as pre-registered in ``docs/algorithm.md``
    section 12: both thresholds (38, and 95 % of the model's fastest-gait gain), the paired crossover tests,
    the climb, and the physics replay against its aim."""
    import torch

    from ...stats.fig2 import fig2_summary
    from .fixed_target import METHODS, require

    ceiling, second = model_ceiling_threshold(results, walks)
    curves = {m: torch.tensor(require(results, f"methods.{m}.gain_curves"), dtype=torch.float64) for m in METHODS}
    at_second = fig2_summary(curves, threshold=second)
    per_method = {m: [p / q for p, q in zip(require(results, f"methods.{m}.final_physics_gain"),
                                            require(results, f"methods.{m}.final_model_gain"))] for m in METHODS}
    ratios = [r for m in METHODS for r in per_method[m]]
    met = all(sum(r) / len(r) >= REPLAY_AIM_MEAN and min(r) >= REPLAY_AIM_LOWEST for r in per_method.values())
    below = sum(r < REPLAY_AIM_LOWEST for r in ratios)
    lines = _fig2_learned(results).split("\n")
    return "\n".join(lines + [
        "",
        _physics_crossover_words(results),
        "",
        _threshold_words(require(results, "fig2"), require(results, "fig2.threshold"), "the paper's")
        + f" The learned model's own ceiling (the fastest gait on it) is {ceiling:.2f} units.",
        "",
        _threshold_words(at_second, second, f"{100 * MODEL_CEILING_SHARE:.0f} % of that ceiling, fixed before the "
                                            "run"),
        "",
        f"The physics replay against its aim (issue 25: per-experiment ratio mean at least {REPLAY_AIM_MEAN:g}, none "
        f"below {REPLAY_AIM_LOWEST:g}, for each method): **{'met' if met else 'not met'}**; {below} of "
        f"{len(ratios)} final controllers below {REPLAY_AIM_LOWEST:g}.",
    ])


REPLAY_GAP_PAPER = "docs/results/fixed_target-learned-paper-100x200/replay_gap.json"


def replay_gap_table(gap: dict) -> str:
    """A run's replay split (``recipes/replay_gap.py``): per method the mean gains on the model, pair-exact and in
    physics, the replay ratio as the pair factor times the context factor (of the means, and the medians over
    experiments), and how many controllers each factor alone puts below the aim's 0.75."""
    def num(x):
        return "n/a" if x is None else f"{x:.2f}"

    lines = ["| method | gain on the model / pair-exact / in physics (mean) | replay = pair factor x context factor "
             "(of the means) | medians over experiments | controllers below 0.75: replay, by the pairs, by the "
             "context |", "|---|---|---|---|---|"]
    for method, r in gap["methods"].items():
        m, f, med, low = r["mean"], r["factors_of_means"], r["median"], r["below_0_75"]
        lines.append(f"| {method} | {m['model_gain']:.2f} / {m['pair_exact_gain']:.2f} / {m['physics_gain']:.2f} | "
                     f"{num(f['replay'])} = {num(f['pair_factor'])} x {num(f['context_factor'])} | "
                     f"{num(med['replay'])}, {num(med['pair_factor'])}, {num(med['context_factor'])} | "
                     f"{low['replay']}, {low['pair_factor']}, {low['context_factor']} of {r['experiments']} |")
    pairs = {method: sum(r["pairs_measured"]) / r["experiments"] for method, r in gap["methods"].items()}
    return ("\n".join(lines) + f"\n\nModel `{gap['model']['digest']}`. The pair-exact gain is the same controller on "
            f"the same tables with every pair its greedy path takes measured alone in physics (a settled step, as the "
            f"physics-measured model measures); its paths take "
            + ", ".join(f"{p:.1f} distinct pairs ({m})" for m, p in pairs.items()) + " per controller.")


fragment("fig2-learned-paper-replay-gap", REPLAY_GAP_PAPER)(replay_gap_table)


FIG2_LEARNED_EXACT = "docs/results/fixed_target-learned-exact-8x40/results.json"
REPLAY_GAP_EXACT = "docs/results/fixed_target-learned-exact-8x40/replay_gap.json"


def _replay_ratios(results: dict) -> dict[str, list[float]]:
    from .fixed_target import METHODS, require

    return {m: [p / q for p, q in zip(require(results, f"methods.{m}.final_physics_gain"),
                                      require(results, f"methods.{m}.final_model_gain"))] for m in METHODS}


@fragment("fig2-learned-exact", FIG2_LEARNED_EXACT, FIG2_LEARNED_REFIT)
def fig2_learned_exact(results: dict, without: dict) -> str:
    """The same run with ``--active-exact`` (the visited pairs measured and learned as measured): Fig. 2's
    statistics, what it measured, and the uncorrected physics replay per method against issue 25's aim, beside
    the same run without active measurement."""
    from ...stats.resampling import mean_ci, paired_permutation_test
    from ...stats.verdict import evidence, signed_ci, verdict
    from .fixed_target import METHODS, require

    active = require(results, "config.active")
    measured = "; ".join(f"{m} {require(results, f'methods.{m}.active.physics_pairs'):,} pairs measured in physics "
                         f"over {len(require(results, f'methods.{m}.active.rounds'))} rounds" for m in METHODS)
    now, before = _replay_ratios(results), _replay_ratios(without)
    words = []
    for m in METHODS:
        mean, low = sum(now[m]) / len(now[m]), min(now[m])
        met = mean >= REPLAY_AIM_MEAN and low >= REPLAY_AIM_LOWEST
        words.append(f"{m} {mean:.2f}, lowest {low:.2f}: **{'met' if met else 'not met'}** (without active "
                     f"measurement {sum(before[m]) / len(before[m]):.2f}, lowest {min(before[m]):.2f}); gain in full "
                     f"physics {sum(require(results, f'methods.{m}.final_physics_gain')) / len(now[m]):.2f} (without "
                     f"{sum(require(without, f'methods.{m}.final_physics_gain')) / len(before[m]):.2f})")
    paired = []
    for m in METHODS:  # experiment b of both runs shares its seed (common random numbers): paired by experiment
        for label, a, b in (("replay ratio", now[m], before[m]),
                            ("gain in full physics", require(results, f"methods.{m}.final_physics_gain"),
                             require(without, f"methods.{m}.final_physics_gain"))):
            diff = mean_ci([x - y for x, y in zip(a, b)])
            p = paired_permutation_test(a, b)["p_value"]
            paired.append(f"{m} {label} {signed_ci(diff['mean'], diff['ci95'])} ({evidence(p, len(a))}), "
                          f"{verdict(diff['mean'], diff['ci95'], p)}")
    return (_fig2_learned(results)
            + f"\n\nActive measurement, exact (every {active['every']} generation(s), budget {active['budget']} "
              f"uncertain pairs, {active['epochs']} refit epochs, measured pairs answered by their measurement): "
              f"{measured}.\n\nUncorrected replay ratio per experiment against issue 25's aim (mean at least "
              f"{REPLAY_AIM_MEAN:g}, none below {REPLAY_AIM_LOWEST:g}): " + "; ".join(words) + ".\n\nExact minus "
              "without, paired by experiment: " + "; ".join(paired) + ".")


fragment("fig2-learned-exact-replay-gap", REPLAY_GAP_EXACT)(replay_gap_table)


FIG2_LEARNED_CLOSED = "docs/results/fixed_target-learned-closed-8x40/results.json"


def _aim_words(ratios: list[float]) -> str:
    mean, low = sum(ratios) / len(ratios), min(ratios)
    met = mean >= REPLAY_AIM_MEAN and low >= REPLAY_AIM_LOWEST
    return f"{mean:.2f}, lowest {low:.2f}: **{'met' if met else 'not met'}**"


@fragment("fig2-learned-closed", FIG2_LEARNED_CLOSED, FIG2_LEARNED_EXACT)
def fig2_learned_closed(results: dict, unclosed: dict) -> str:
    """The exact run again with ``--active-close``: its generations are the exact run's (the same curves, checked),
    its final controllers closed; per method the closure's rounds and physics pairs, the uncorrected and the
    corrected replay ratios against issue 25's aim, and closed minus unclosed in physics, paired by experiment."""
    from ...stats.resampling import mean_ci, paired_permutation_test
    from ...stats.verdict import evidence, signed_ci, verdict
    from .fixed_target import METHODS, _mean, require

    lines = ["| | " + " | ".join(METHODS) + " |", "|---|" + "---|" * len(METHODS)]
    same = all(require(results, f"methods.{m}.gain_curves") == require(unclosed, f"methods.{m}.gain_curves")
               for m in METHODS)
    if not same:
        raise ValueError("the closed run's generations differ from the exact run's: not the same run closed")
    closure = {m: require(results, f"methods.{m}.closure") for m in METHODS}
    now, before = _replay_ratios(results), _replay_ratios(unclosed)

    def row(label, cell):
        lines.append(f"| {label} | " + " | ".join(cell(m) for m in METHODS) + " |")

    row("closure: rounds run; unmeasured pairs the new paths took, per round; physics pairs",
        lambda m: f"{len(closure[m]['rounds'])}; " + " / ".join(str(sum(r['open_pairs'])) for r in closure[m]["rounds"])
        + f"; {closure[m]['physics_pairs']}")
    row("experiments closed (their paths take no unmeasured pair)",
        lambda m: f"{sum(n == 0 for n in closure[m]['open_pairs'])} of {len(closure[m]['open_pairs'])}")
    row("final controllers' gain on the model, unclosed -> closed (mean)",
        lambda m: f"{_mean(require(unclosed, f'methods.{m}.final_model_gain')):.2f} -> "
                  f"{_mean(require(results, f'methods.{m}.final_model_gain')):.2f}")
    row("gain replayed in full physics, unclosed -> closed (mean)",
        lambda m: f"{_mean(require(unclosed, f'methods.{m}.final_physics_gain')):.2f} -> "
                  f"{_mean(require(results, f'methods.{m}.final_physics_gain')):.2f}")
    row(f"replay ratio (aim: mean at least {REPLAY_AIM_MEAN:g}, none below {REPLAY_AIM_LOWEST:g}), unclosed",
        lambda m: _aim_words(before[m]))
    row("replay ratio, closed", lambda m: _aim_words(now[m]))

    def corrected(m):  # the kept round (chosen on the selection episodes), its gain on the report episodes
        c = require(results, f"methods.{m}.correction")
        ratios = [p / q for p, q in zip(c["kept_report_gain"], c["kept_model_gain"])]
        return _aim_words(ratios) + f" ({c['summary']['rounds']} rounds, report episodes)"
    row("replay ratio, closed and corrected in context", corrected)
    paired = []
    for m in METHODS:  # the same experiments and generations: closed minus unclosed, paired
        a, b = require(results, f"methods.{m}.final_physics_gain"), require(unclosed, f"methods.{m}.final_physics_gain")
        diff, p = mean_ci([x - y for x, y in zip(a, b)]), paired_permutation_test(a, b)["p_value"]
        paired.append(f"{m} {signed_ci(diff['mean'], diff['ci95'])} ({evidence(p, len(a))}), "
                      f"{verdict(diff['mean'], diff['ci95'], p)}")
    return ("\n".join(lines) + "\n\nClosed minus unclosed, gain in full physics, paired by experiment: "
            + "; ".join(paired) + ".")


CLOSURE_PAPER = "docs/results/fixed_target-learned-paper-100x200/closure.json"


def closure_table(report: dict) -> str:
    """A finished run's final controllers closed after the run (``recipes/close_controllers.py``): per method the
    rounds, the gains on the model and in physics before and after, the replay ratio (mean with its interval,
    median, lowest, how many below the aim's 0.75) before and after, the physics change paired by experiment, and
    proposed minus conventional in physics before and after (paired: the experiments share their seeds)."""
    from ...stats.resampling import mean_ci, paired_permutation_test
    from ...stats.verdict import evidence, signed_ci, verdict
    from .fixed_target import METHODS, _mean, require

    def ratio_words(summary: dict) -> str:
        kept = [r for r in summary["ratio"] if r is not None]
        ci = summary["mean_ci"]
        below = sum(r < REPLAY_AIM_LOWEST for r in kept)
        return (f"{signed_ci(ci['mean'], ci['ci95'], '.2f')}, median {statistics.median(kept):.2f}, lowest "
                f"{summary['lowest']:.2f}; {below} of {len(summary['ratio'])} below {REPLAY_AIM_LOWEST:g}")

    methods = require(report, "methods")
    lines = ["| | " + " | ".join(METHODS) + " |", "|---|" + "---|" * len(METHODS)]

    def row(label, cell):
        lines.append(f"| {label} | " + " | ".join(cell(methods[m]) for m in METHODS) + " |")

    row("closure rounds; unmeasured pairs the new paths took, per round; physics pairs (cache misses)",
        lambda r: f"{len(r['closure']['rounds'])}; " + " / ".join(str(sum(q["open_pairs"])) for q in r["closure"]["rounds"])
        + f"; {r['physics_pairs']:,}")
    row("experiments closed", lambda r: f"{sum(n == 0 for n in r['closure']['open_pairs'])} of {r['experiments']}")
    row("gain on the model, as trained -> closed (mean)",
        lambda r: f"{_mean(r['model_gain_before']):.2f} -> {_mean(r['model_gain']):.2f}")
    row("gain replayed in full physics, as trained -> closed (mean)",
        lambda r: f"{_mean(r['physics_gain_before']):.2f} -> {_mean(r['physics_gain']):.2f}")
    row("closed minus as trained, in full physics (paired)",
        lambda r: f"{signed_ci(r['physics_change']['mean'], r['physics_change']['ci95'])} "
                  f"({evidence(r['physics_change']['test']['p_value'], r['experiments'])}), "
                  f"{verdict(r['physics_change']['mean'], r['physics_change']['ci95'], r['physics_change']['test']['p_value'])}")
    row("replay ratio as trained: mean [95% t]", lambda r: ratio_words(r["replay_before"]))
    row("replay ratio closed: mean [95% t]", lambda r: ratio_words(r["replay"]))
    crossover = []
    for label, key in (("as trained", "physics_gain_before"), ("closed", "physics_gain")):
        a, b = methods["proposed"][key], methods["conventional"][key]
        diff, p = mean_ci([x - y for x, y in zip(a, b)]), paired_permutation_test(a, b)["p_value"]
        crossover.append(f"{label} {signed_ci(diff['mean'], diff['ci95'])} ({evidence(p, len(a))}), "
                         f"{verdict(diff['mean'], diff['ci95'], p)}")
    return ("\n".join(lines) + f"\n\nModel `{report['model']['digest']}`, at most {report['rounds']} rounds, "
            f"{report['elapsed_s'] / 60:.0f} min on one measuring worker. Proposed minus conventional in full "
            "physics, paired by experiment: " + "; ".join(crossover) + ".")


fragment("fig2-learned-paper-closure", CLOSURE_PAPER)(closure_table)


FIG2_LEARNED_CLOSED_20 = "docs/results/fixed_target-learned-closed-20x100/results.json"


@fragment("fig2-learned-closed-20x100", FIG2_LEARNED_CLOSED_20)
def fig2_learned_closed_run(results: dict) -> str:
    """A run exact and closed from the start (``--active-exact --active-close``): Fig. 2's statistics on the learned
    model with its measured pairs, what it measured, and the closed controllers' replay ratios, uncorrected and
    corrected, against issue 25's aim."""
    from .fixed_target import METHODS, require

    closure = {m: require(results, f"methods.{m}.closure") for m in METHODS}
    active = {m: require(results, f"methods.{m}.active") for m in METHODS}
    ratios = _replay_ratios(results)
    words = []
    for m in METHODS:
        c = require(results, f"methods.{m}.correction")
        corrected = [p / q for p, q in zip(c["kept_report_gain"], c["kept_model_gain"])]
        words.append(f"{m}: {active[m]['physics_pairs']:,} physics pairs (cache misses) in {len(active[m]['rounds'])} generations, "
                     f"{closure[m]['physics_pairs']} more in {len(closure[m]['rounds'])} closure rounds, "
                     f"{sum(n == 0 for n in closure[m]['open_pairs'])} of {len(closure[m]['open_pairs'])} closed; "
                     f"replay ratio closed {_aim_words(ratios[m])}; closed and corrected in context "
                     f"({c['summary']['rounds']} rounds, report episodes) {_aim_words(corrected)}")
    return (_fig2_learned(results) + "\n\nExact and closed (issue 25's replay aim: mean at least "
            f"{REPLAY_AIM_MEAN:g}, none below {REPLAY_AIM_LOWEST:g}): " + "; ".join(words) + ".")


FIG2_LEARNED_EXACT_PAPER = "docs/results/fixed_target-learned-exact-paper-100x200/results.json"
"""The paper's protocol exact and closed (``--active-exact --active-close 5``, 100 x 200), its analysis pre-registered
in ``docs/algorithm.md``; reported against the gaits of the model it ran on (``GAITS``)."""


def _paper_thresholds(results: dict, walks: dict) -> list[str]:
    """The paper-protocol runs' threshold paragraphs, as pre-registered in ``docs/algorithm.md``: 38 (the paper's),
    95 % of the learned model's and of the physics-measured model's fastest-gait gain (from ``walks``, the gaits
    of the run's own model), and, where neither mean curve reaches 38, a sentence saying so beside the ceilings."""
    import torch

    from ...stats.fig2 import fig2_summary
    from .fixed_target import METHODS, require

    ceilings = {name: model_ceiling_threshold(results, walks, model=column)
                for name, column in (("the learned model's", "learned"), ("the physics-measured model's", "physics"))}
    curves = {m: torch.tensor(require(results, f"methods.{m}.gain_curves"), dtype=torch.float64) for m in METHODS}
    out = [_threshold_words(require(results, "fig2"), require(results, "fig2.threshold"), "the paper's")]
    for name, (ceiling, threshold) in ceilings.items():
        out.append(_threshold_words(fig2_summary(curves, threshold=threshold), threshold,
                                    f"{100 * MODEL_CEILING_SHARE:.0f} % of {name} fastest-gait gain, "
                                    f"{ceiling:.2f}, fixed before the run"))
    if not any(require(results, f"fig2.methods.{m}.mean_curve_first_above") for m in METHODS):
        out.append(f"Neither method's mean curve reaches 38 in {require(results, 'config.generations')} "
                   "generations; the ceilings are " + " and ".join(f"{c:.2f} ({n})" for n, (c, _) in ceilings.items())
                   + ".")
    return out


WALL_TIME_AIM_S = 2 * 3600
"""Issue 25's time for the paper's protocol on one machine: 2 hours on 2 cores, physics measurement included."""


def fig2_unmeasured_paper(results: dict, walks: dict) -> str:
    """Fig. 2 at the paper's protocol on the shipped learned model with the in-context correction and nothing
    measured for the model, reported as pre-registered in ``docs/algorithm.md`` ("... on the shipped learned
    model, on one machine"): the three thresholds, the crossover on the model and in physics, the climb, the
    replay as trained and corrected against issue 25's aim, and the command's wall time against its 2 hours
    (``run.elapsed_s``, which covers one sitting: the run must not have been resumed)."""
    from .fixed_target import METHODS, require

    ratios = _replay_ratios(results)
    replay = []
    for m in METHODS:
        c = require(results, f"methods.{m}.correction")
        corrected = [p / q for p, q in zip(c["kept_report_gain"], c["kept_model_gain"])]
        replay.append(f"{m}: as trained {_aim_words(ratios[m])}; corrected in context ({c['summary']['rounds']} "
                      f"rounds, report episodes) {_aim_words(corrected)}")
    run = require(results, "run")
    elapsed, cpus = require(run, "elapsed_s"), require(run, "host.cpus")
    tables = require(run, "transitions")
    steps = sum(require(results, f"methods.{m}.correction.physics_steps") for m in METHODS)
    timing = (f"The whole command took {elapsed / 60:.0f} min on this {cpus}-core machine, "
              f"{'within' if elapsed <= WALL_TIME_AIM_S else 'beyond'} issue 25's {WALL_TIME_AIM_S // 3600} hours: "
              f"the learned model's tables {tables['compute_seconds'] / 60:.0f} min of it ({tables['hits']:,} pairs "
              f"at {tables['computed_pairs_per_s']:,.0f} pairs/s); the correction's {steps:,} physics steps and the "
              "Q-learning the rest.")
    return "\n\n".join([_fig2_learned(results), _physics_crossover_words(results), *_paper_thresholds(results, walks),
                        f"The replay against issue 25's aim (per-experiment ratio mean at least {REPLAY_AIM_MEAN:g}, "
                        f"none below {REPLAY_AIM_LOWEST:g}): " + "; ".join(replay) + ".", timing])


FIG2_LEARNED_REFIT_PAPER = "docs/results/fixed_target-learned-refit-paper-100x200/results.json"
"""The paper's protocol on the shipped model with the correction, nothing measured for the model, timed on 2 cores;
its analysis pre-registered in ``docs/algorithm.md``."""
fragment("fig2-learned-refit-paper", FIG2_LEARNED_REFIT_PAPER, GAITS)(fig2_unmeasured_paper)
REPLAY_GAP_REFIT_PAPER = "docs/results/fixed_target-learned-refit-paper-100x200/replay_gap.json"
fragment("fig2-learned-refit-paper-replay-gap", REPLAY_GAP_REFIT_PAPER)(replay_gap_table)


@fragment("fig2-learned-exact-paper", FIG2_LEARNED_EXACT_PAPER, GAITS)
def fig2_measured_paper(results: dict, walks: dict) -> str:
    """Fig. 2 at the paper's protocol on the learned model with its measured pairs (``--active-exact
    --active-close``), reported as pre-registered in ``docs/algorithm.md`` ("Fig. 2 at the paper's protocol on
    measured pairs"): threshold 38 and the two ceilings (95 % of the learned model's and of the physics-measured
    model's fastest-gait gain), the crossover on the model and in physics, the climb, the replay of the closed and
    of the closed and corrected controllers against issue 25's aim, the closure, and the physics pairs with their
    measuring time."""
    from .fixed_target import METHODS, require

    thresholds = _paper_thresholds(results, walks)
    ratios = _replay_ratios(results)
    measured, replay = [], []
    for m in METHODS:
        active, closure = require(results, f"methods.{m}.active"), require(results, f"methods.{m}.closure")
        seconds = sum(r["measure_s"] for r in active["rounds"]) + sum(r["measure_s"] for r in closure["rounds"])
        measured.append(f"{m} {active['physics_pairs']:,} pairs in {len(active['rounds'])} generations and "
                        f"{closure['physics_pairs']:,} in {len(closure['rounds'])} closure rounds, "
                        f"{seconds / 3600:.2f} h measuring; "
                        f"{sum(n == 0 for n in closure['open_pairs'])} of {len(closure['open_pairs'])} closed")
        c = require(results, f"methods.{m}.correction")
        corrected = [p / q for p, q in zip(c["kept_report_gain"], c["kept_model_gain"])]
        replay.append(f"{m}: closed {_aim_words(ratios[m])}; closed and corrected in context "
                      f"({c['summary']['rounds']} rounds, report episodes) {_aim_words(corrected)}")
    paragraphs = [_fig2_learned(results), _physics_crossover_words(results), *thresholds]
    paragraphs += ["Physics pairs (cache misses) and the closure: " + "; ".join(measured) + ".",
                   f"The replay against issue 25's aim (per-experiment ratio mean at least {REPLAY_AIM_MEAN:g}, none "
                   f"below {REPLAY_AIM_LOWEST:g}): " + "; ".join(replay) + "."]
    return "\n\n".join(paragraphs)


CORRECTION_REFIT_PAPER = "docs/results/fixed_target-learned-refit-paper-100x200/correction-refit.json"
"""The timed paper-protocol run's final controllers corrected again with a refit (``recipes/refit_correction.py``),
its analysis pre-registered in ``docs/algorithm.md`` section 11."""
REFIT_PROTOTYPE_EXPERIMENTS = {"conventional": (0, 1, 3, 5, 12, 19, 44, 46), "proposed": (0, 1, 12, 27, 45, 66, 75, 94)}
"""The experiments of that run the refit was shaped on (its prototype, ``docs/algorithm.md`` section 11): the
report also gives the comparison without them."""


@fragment("fig2-learned-refit-paper-correction-refit", CORRECTION_REFIT_PAPER, FIG2_LEARNED_REFIT_PAPER)
def correction_refit_table(report: dict, results: dict) -> str:
    """The correction with a refit beside the run's own correction, on the same final controllers (the same rounds,
    episodes and choice), as pre-registered: per method the kept controllers' replay ratio (mean with its interval,
    lowest, how many below the aim's 0.75) and physics gain, plain and refit; refit minus plain in physics gain and
    in ratio, paired by experiment (:func:`~qdsega_torch.stats.correction.compare_corrections`); the same on the
    experiments the refit was not shaped on."""
    from ...stats.correction import compare_corrections
    from ...stats.verdict import evidence, signed_ci, verdict
    from .fixed_target import METHODS, require

    refits = {m: require(report, f"methods.{m}.correction") for m in METHODS}
    plains = {m: require(results, f"methods.{m}.correction") for m in METHODS}
    for m in METHODS:
        if refits[m]["model_gain"][0] != plains[m]["model_gain"][0]:
            raise ValueError(f"{CORRECTION_REFIT_PAPER}: {m}'s round 0 is not the run's: not the same controllers")
        if any(b >= len(plains[m]["kept_report_gain"]) for b in REFIT_PROTOTYPE_EXPERIMENTS[m]):
            raise ValueError(f"REFIT_PROTOTYPE_EXPERIMENTS names experiments the run does not have ({m})")

    def untouched(record: dict, m: str) -> dict:
        keep = [b for b in range(len(record["kept_report_gain"])) if b not in REFIT_PROTOTYPE_EXPERIMENTS[m]]
        return {k: [record[k][b] for b in keep] for k in ("kept_model_gain", "kept_report_gain")}

    every = {m: compare_corrections(refits[m], plains[m], lowest=REPLAY_AIM_LOWEST) for m in METHODS}
    rest = {m: compare_corrections(untouched(refits[m], m), untouched(plains[m], m), lowest=REPLAY_AIM_LOWEST)
            for m in METHODS}

    def ratio_words(side: dict) -> str:
        ci = side["ratio"]
        met = ci["mean"] >= REPLAY_AIM_MEAN and side["below"] == 0
        return (f"{signed_ci(ci['mean'], ci['ci95'], '.2f')}, lowest {side['lowest']:.3f}; {side['below']} of "
                f"{ci['n']} below {REPLAY_AIM_LOWEST:g}: **{'met' if met else 'not met'}**")

    def paired_words(change: dict, fmt: str = "+.2f") -> str:
        p = change["test"]["p_value"]
        return (f"{signed_ci(change['mean'], change['ci95'], fmt)} ({evidence(p, change['n'])}), "
                f"{verdict(change['mean'], change['ci95'], p)}")

    lines = ["| kept controllers (report episodes) | " + " | ".join(METHODS) + " |", "|---|" + "---|" * len(METHODS)]

    def row(label, cell):
        lines.append(f"| {label} | " + " | ".join(cell(m) for m in METHODS) + " |")

    row("replay ratio, the run's correction: mean [95% t], lowest; below the aim", lambda m: ratio_words(every[m]["before"]))
    row(f"replay ratio, with the refit ({report['refit_epochs']} epochs a round)", lambda m: ratio_words(every[m]["after"]))
    row("physics gain, the run's correction -> with the refit (mean)",
        lambda m: f"{every[m]['before']['physics_gain']['mean']:.2f} -> {every[m]['after']['physics_gain']['mean']:.2f}")
    row("refit minus the run's correction, physics gain (paired)", lambda m: paired_words(every[m]["physics_change"]))
    row("refit minus the run's correction, replay ratio (paired)",
        lambda m: paired_words(every[m]["ratio_change"], fmt="+.3f"))
    row("without the experiments the refit was shaped on: replay ratio, the run's correction",
        lambda m: ratio_words(rest[m]["before"]))
    row("the same, with the refit", lambda m: ratio_words(rest[m]["after"]))
    row("the same, refit minus the run's correction, physics gain (paired)", lambda m: paired_words(rest[m]["physics_change"]))
    minutes = sum(require(report, f"methods.{m}.elapsed_s") for m in METHODS) / 60
    steps = sum(refits[m]["physics_steps"] for m in METHODS)
    return ("\n".join(lines) + f"\n\nModel `{report['model']['digest']}`, {report['rounds']} rounds (the run's), "
            f"{steps:,} physics steps, {minutes:.0f} min on {report['host']['cpus']} cores "
            "(the episodes on 2 workers, the refits in the main process).")
