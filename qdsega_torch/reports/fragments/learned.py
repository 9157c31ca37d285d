"""Generated blocks: the learned transition model (``docs/robot.md``, "The learned model").

Sources (committed): ``docs/results/learned_model/training.json`` (``recipes/train_transition_model.py
--compare``: the split by posture, the held-out error of every variant beside the quasi-static model
and the training mean, the shipped weights) and ``docs/results/learned_model/gaits.json``
(``recipes/fidelity.py --gaits``: the named gaits on every model and in full physics). The tables are
the training and fidelity code's own formatters, so a document cannot print them differently.
"""

from __future__ import annotations

from envs.transitions.fidelity import format_gait_walks
from envs.transitions.learned_training import format_error_table

from ..registry import fragment

TRAINING = "docs/results/learned_model/training.json"
GAITS = "docs/results/learned_model/gaits.json"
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
    """Fig. 2 on the learned model (shipped weights, no active measurement), replayed in physics."""
    return _fig2_learned(results)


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

