"""Generated blocks: the moving target's Tables 1-3 and the correction (``recipes/moving_target.py`` runs).

Each run's ``results.json`` gives three blocks, the same for every run, so the default run's and the
reproduce run's text cannot drift apart::

    <run>-table        the configurations and the references, in physics and on the model, beside the paper,
                       and the posture-only optimum [ours] searched on the run's path (posture_optimum.json)
    <run>-findings     per method, the paper's direction (Ahead with minus without the adjustment, paired),
                       each adjusted configuration against standing still, and the target-aware state
    <run>-correction   the in-context correction, per configuration, on its report episodes

A verdict is :func:`qdsega_torch.stats.verdict.verdict` of the paired statistics the run recorded
(``results["statistics"]``); a comparison with a reference controller (measured once, on experiment 0's
episodes) is :func:`~qdsega_torch.stats.verdict.against_reference`.
"""

from __future__ import annotations

from ...evaluation.run_turns import frame_comparison
from ...paper import METHODS, TABLE_REWARDS
from ...stats.correction import correction_summary
from ...stats.moving_target_tables import (
    EXTENSION, POSTURE_OPTIMUM_SEARCHES, configurations, run_posture_optimum, same_path,
)
from ...stats.moving_target_tables import posture_optimum_row as _optimum_row
from ...stats.run_comparison import paired_run_comparison
from ...stats.start_population import TARGET_AWARE_AIMS, start_population_comparison
from ...stats.verdict import HOLDS, evidence, signed_ci, verdict, against_reference
from ..registry import fragment

__all__ = ["configurations_table", "posture_optimum_row", "same_path", "findings", "target_aware", "correction_block",
           "start_population_block", "closed_block", "corrected_block"]

REFERENCE_ROWS = {"stationary": "stationary", "straight": "straight (fastest gait)", "random": "random postures",
                  "oracle": "oracle (fastest gaits and spins by bearing)"}
REWARD_WORDS = {"without_adjustment": "without adjustment", "with_adjustment": "with adjustment"}
POSTURE_OPTIMUM, POSTURE_OPTIMUM_SWEEP45 = POSTURE_OPTIMUM_SEARCHES
"""The posture-only optimum's searches (``recipes/calibrate_target.py --posture-optimum``): on the default
path, and on the earlier default path (sweep 45 deg), which the runs made before issue 26's re-derivation met."""


def posture_optimum_row(results: dict, *optima: dict) -> str:
    """The posture-only optimum's reference row for a run's README table (7 columns): the physics scores of
    the search on the run's path (its results.json's record, else the search of ``optima`` on its path)."""
    return _optimum_row(run_posture_optimum(results, *optima), columns=7)


def _est(x: dict, fmt: str = ".1f") -> str:
    ci = "" if x.get("ci") is None else f" [{x['ci'][0]:{fmt}}, {x['ci'][1]:{fmt}}]"
    return f"{x['estimate']:{fmt}}{ci}"


def _rows(results: dict) -> list[tuple[str, dict, dict, str]]:
    """``(label, physics row, model row, paper Ahead)`` per configuration, the target-aware one last."""
    try:
        stats = results["statistics"]
    except KeyError:
        raise KeyError("results.json has no 'statistics': the tables are generated from the run's paired "
                       "statistics, which runs with every configuration's per-episode record have") from None
    rows = []
    for method in METHODS:
        for reward in TABLE_REWARDS:
            paper = results.get("paper", {}).get(method, {}).get(reward, {}).get("ahead")
            rows.append((f"{method}, {REWARD_WORDS[reward]}", stats["physics"]["configs"][method][reward],
                         stats["model"]["configs"][method][reward], "" if paper is None else f"{paper:g}"))
    if "extension" in stats:
        rows.append(("proposed, with adjustment, target-aware state [ours]",
                     stats["extension"]["physics"]["configs"]["proposed"]["target_aware"],
                     stats["extension"]["model"]["configs"]["proposed"]["target_aware"], ""))
    return rows


def configurations_table(results: dict, *optima: dict) -> str:
    """The Tables 1-3 rows of a run: physics shares and max gain with their intervals over experiments, the
    training model's Ahead and max gain, the paper's Ahead; then the reference controllers, the posture-only
    optimum (``optima``: its searches, ``posture_optimum*.json``; :func:`posture_optimum_row`) last."""
    n = results["config"]["experiments"]
    lines = [f"| configuration (physics, {n} experiments) | Left % | Ahead % [95%] | Right % | max gain [95%] | "
             f"on the {results['model']} model: Ahead %, max gain | paper Ahead % |",
             "|---|---|---|---|---|---|---|"]
    for label, phys, mod, paper in _rows(results):
        lines.append(f"| {label} | {phys['left']['estimate']:.1f} | {_est(phys['ahead'])} | "
                     f"{phys['right']['estimate']:.1f} | {_est(phys['max_gain'], '.2f')} | "
                     f"{mod['ahead']['estimate']:.1f}, {mod['max_gain']['estimate']:.2f} | {paper} |")
    for name, label in REFERENCE_ROWS.items():
        ref = results["references"][name]
        lines.append(f"| reference: {label} | {ref['left']:.1f} | {ref['ahead']:.1f} | {ref['right']:.1f} | "
                     f"{ref['max_gain']:.2f} | {ref['model']['ahead']:.1f}, {ref['model']['max_gain']:.2f} | |")
    lines.append(posture_optimum_row(results, *optima))
    return "\n".join(lines) + "\n\n" + _sides_words(results)


def _sides_words(results: dict) -> str:
    """How the run drew the target's side (a run made before ``target_side`` recorded none: per trial)."""
    side = results.get("target_side")
    if side is None or side["mode"] == "per-trial":
        return ("Target side: drawn per training trial; the evaluation episodes alternate left and right "
                "(`--target-side per-trial`).")
    aware = side.get("target_aware_training")
    return (f"Target side: one per experiment (`--target-side {side['mode']}`: experiment"
            f"{'s' if len(side['left']) > 1 else ''} {', '.join(map(str, side['left']))} left, "
            f"{', '.join(map(str, side['right']))} right) in every training trial and evaluation episode; Left / "
            f"Ahead / Right pool both groups"
            + (f"; the target-aware configuration trains {aware.replace('-', ' ')} and is evaluated on the same "
               f"episodes" if aware else "")
            + "; the references walk experiment 0's alternating episodes.")


def _difference_words(d: dict, *, n: int, unit: str, alpha: float) -> tuple[str, str]:
    test = d["paired_test"]
    p = None if test is None else test["p_value"]
    return (verdict(d["estimate"], d["ci"], p, alpha=alpha),
            f"{signed_ci(d['estimate'], d['ci'], '+.1f')} {unit} ({evidence(p, n)})")


def _against_still(row: dict, still: dict) -> str:
    ahead = against_reference(row["ahead"]["estimate"], row["ahead"]["ci"], still["ahead"])
    gain = against_reference(row["max_gain"]["estimate"], row["max_gain"]["ci"], still["max_gain"])
    return (f"Ahead {_est(row['ahead'])} % is {ahead} standing still's {still['ahead']:.1f} %, and max gain "
            f"{_est(row['max_gain'], '.2f')} is {gain} its {still['max_gain']:.2f}")


def findings(results: dict) -> str:
    """The findings of a run, each from its statistics: the paper's direction per method (Ahead with minus
    without the adjustment, paired over experiments), the adjusted controllers against standing still, and
    the target-aware state against the posture-only one and the oracle."""
    phys = results["statistics"]["physics"]
    alpha = 1.0 - phys["confidence"]
    still = results["references"]["stationary"]
    lines = []
    for method in METHODS:
        d = phys["differences"][method]["with_adjustment"]
        word, ahead = _difference_words(d["ahead"], n=d["experiments"], unit="points", alpha=alpha)
        _, gain = _difference_words(d["max_gain"], n=d["experiments"], unit="units", alpha=alpha)
        paper = results["paper"][method]
        adjusted = phys["configs"][method]["with_adjustment"]
        beats_still = all(against_reference(adjusted[k]["estimate"], adjusted[k]["ci"], still[k]) == "above"
                          for k in ("ahead", "max_gain"))
        lines.append(
            f"- **{method}**: the paper's direction (Ahead rises with the adjustment) **{word}**: Ahead {ahead}, "
            f"max gain {gain} (paper: Ahead {paper['without_adjustment']['ahead']:g} -> "
            f"{paper['with_adjustment']['ahead']:g}). With the adjustment, {_against_still(adjusted, still)}: "
            + _following_words(rise_holds=word == HOLDS, beats_still=beats_still))
    line = target_aware(results)
    if line:
        lines.append(line)
    return "\n".join(lines)


def _following_words(*, rise_holds: bool, beats_still: bool) -> str:
    """What the adjusted controllers show, from the paired rise and their place against standing still: a rise
    counts as following only where the adjusted controllers beat standing still in Ahead *and* max gain."""
    if beats_still:
        return ("the adjusted controllers follow better than standing still" +
                (", and the adjustment's rise is a rise in following." if rise_holds else
                 ", but a rise from the adjustment is not shown."))
    if rise_holds:
        return ("no following is shown: the rise stays at or below standing still's Ahead or max gain, so it comes "
                "from stopping, not from following.")
    return "no following is shown: the adjusted controllers do no better than standing still."


def target_aware(results: dict) -> str:
    """The target-aware state [ours] against the posture-only one (paired), standing still and the oracle, in
    physics and on the training model (where following is learned, before any transfer); "" without it."""
    ext = results["statistics"].get("extension")
    if ext is None:
        return ""
    alpha = 1.0 - ext["physics"]["confidence"]
    still, oracle = results["references"]["stationary"], results["references"]["oracle"]
    d = ext["physics"]["differences"]["proposed"]["target_aware"]
    row = ext["physics"]["configs"]["proposed"]["target_aware"]
    on_model = ext["model"]["configs"]["proposed"]["target_aware"]
    word_a, ahead = _difference_words(d["ahead"], n=d["experiments"], unit="points", alpha=alpha)
    word_g, gain = _difference_words(d["max_gain"], n=d["experiments"], unit="units", alpha=alpha)
    share = row["max_gain"]["estimate"] / oracle["max_gain"] if oracle["max_gain"] > 0 else float("nan")
    return (f"- **target-aware state [ours]** minus posture-only (proposed, adjusted): Ahead {ahead}, "
            f"**{word_a}**; max gain {gain}, **{word_g}**. {_against_still(row, still)}; against the oracle: Ahead "
            f"{row['ahead']['estimate']:.1f} % vs {oracle['ahead']:.1f} %, max gain {share:.2f} of its "
            f"{oracle['max_gain']:.2f}. On its training model it has the target Ahead "
            f"{on_model['ahead']['estimate']:.1f} % of the steps (max gain {on_model['max_gain']['estimate']:.2f}), "
            f"the oracle there {oracle['model']['ahead']:.1f} % ({oracle['model']['max_gain']:.2f}).")


def correction_block(results: dict) -> str:
    """The in-context correction of every configuration of a run: physics gain on the report episodes before
    and after (the kept round minus round 0, paired), the selection episodes' change beside it, and the
    per-round report means; a run whose round was chosen on the episodes that reported it says so."""
    configs = configurations(results)
    lines = ["| configuration | rounds | physics gain per round (report episodes) | kept minus round 0 [95%] | "
             "test | verdict | on the selection episodes | last round alone minus round 0 |",
             "|---|---|---|---|---|---|---|---|"]
    legacy = False
    alpha = 1.0 - results["statistics"]["physics"]["confidence"]
    for name, r in configs.items():
        if "correction" not in r:
            continue
        s = correction_summary(r["correction"], seed=results["config"]["seed"])
        if s.get("selected_on_reported_episodes"):
            legacy = True
            per = " / ".join(f"{g:.2f}" for g in s["per_round"]["physics_gain"])
            lines.append(f"| {name} | {s['rounds']} | {per} (the episodes it was chosen on) | not estimated | | | | |")
            continue
        c = s["physics_gain_change"]
        p = None if c["test"] is None else c["test"]["p_value"]
        per = " / ".join(f"{g:.2f}" for g in s["per_round"]["report_gain"])
        lines.append(f"| {name} | {s['rounds']} | {per} | {signed_ci(c['mean'], c['ci95'])} | "
                     f"{evidence(p, c['n'])} | {verdict(c['mean'], c['ci95'], p, alpha=alpha)} | "
                     f"{s['selection_gain_change']['mean']:+.2f} | {s['last_round_change']['mean']:+.2f} |")
    if len(lines) == 2:
        return "This run used no in-context correction (`--correction-rounds 0`)."
    if legacy:
        lines += ["", "This run predates the report episodes: each experiment kept the round with the largest "
                      "physics gain on the same episodes that report it, so its \"corrected minus uncorrected\" is "
                      ">= 0 by construction and is not an estimate; only the per-round gains are shown."]
    else:
        lines += ["", "The round is kept on the selection episodes (the training task's, from the start posture); "
                      "the gains are on report episodes (start yaws from a stream of their own) that neither "
                      "corrected the model nor chose the round, so the change can come out negative. \"On the "
                      "selection episodes\" is the same change where the round was chosen (>= 0 by construction); "
                      "the last column keeps the last round whatever it gained (a number of rounds fixed in advance, "
                      "no choice). Report and selection episodes differ only in the start yaw (+/-5 deg), so "
                      "choosing among the rounds' controllers helps on both: the correction's own effect is measured "
                      "against the choose-only control on the fixed target (`docs/algorithm.md` section 11)."]
    return "\n".join(lines)


def transfer(results: dict) -> str:
    """Where the paper's direction is lost: per method, Ahead with minus without the adjustment on the
    training model and in full physics (paired over experiments, each with its verdict), and the adjusted
    controllers' Ahead in both places."""
    stats = results["statistics"]
    model = results["model"]
    lines = [f"| method | Ahead with minus without the adjustment, on the {model} model (training) | in full physics | "
             f"adjusted Ahead %, {model} model / physics |", "|---|---|---|---|"]
    for method in METHODS:
        cells = []
        for where in ("model", "physics"):
            ahead = stats[where]["differences"][method]["with_adjustment"]["ahead"]
            p = ahead["paired_test"]["p_value"]
            cells.append(f"{signed_ci(ahead['estimate'], ahead['ci'], '+.1f')} points, p = {p:.2g}: "
                         f"{verdict(ahead['estimate'], ahead['ci'], p)}")
        adjusted = {where: stats[where]["configs"][method]["with_adjustment"]["ahead"]["estimate"]
                    for where in ("model", "physics")}
        lines.append(f"| {method} | {cells[0]} | {cells[1]} | {adjusted['model']:.1f} / {adjusted['physics']:.1f} |")
    n = results["config"]["experiments"]
    return "\n".join(lines) + (f"\n\n{n} experiments, paired by experiment (they share its seed); 95 % percentile "
                               "bootstrap intervals; verdicts by `qdsega_torch.stats.verdict`.")


def _register(run: str, *, target_aware_alone: bool = False, corrected: bool = True) -> None:
    source = f"docs/results/{run}/results.json"
    fragment(f"{run}-table", source, POSTURE_OPTIMUM, POSTURE_OPTIMUM_SWEEP45)(configurations_table)
    fragment(f"{run}-findings", source)(findings)
    if corrected:  # a run with --correction-rounds 0 has no correction to report
        fragment(f"{run}-correction", source)(correction_block)
    if target_aware_alone:  # docs/algorithm.md section 10 quotes the default run's
        fragment(f"{run}-target-aware", source)(target_aware)


_register("moving_target-default", target_aware_alone=True)
_register("moving_target-per-trial")  # the default job before --target-side, kept beside it
_register("moving_target-reproduce-16x100")  # on the earlier 45-deg path, quasi-static, per trial
_register("moving_target-reproduce-learned-16x100", corrected=False)  # issue 26: the re-derived path, the learned model, 16 x 100
fragment("moving_target-reproduce-learned-16x100-transfer",
         "docs/results/moving_target-reproduce-learned-16x100/results.json")(transfer)
_register("moving_target-reproduce-refit-16x100", corrected=False)  # the same on the model shipped now (777a085e)
fragment("moving_target-reproduce-refit-16x100-transfer",
         "docs/results/moving_target-reproduce-refit-16x100/results.json")(transfer)


def _paired_runs_block(cmp: dict, base_run: dict, labels: tuple[str, str],
                       names: tuple[str, str] | None = None) -> str:
    """Two runs compared per configuration (:func:`qdsega_torch.stats.run_comparison.paired_run_comparison`):
    each run's Ahead and max gain in physics and on its training model, treated minus base paired by
    experiment, and the target-aware state against issue 26's aims (Ahead >= 70 %, >= 0.8 of the oracle's max
    gain) in both runs (named by ``names``, default the labels)."""
    base, treated = labels
    model = base_run["model"]
    lines = [f"| configuration ({cmp['experiments']} experiments) | physics Ahead %, {base} -> {treated} | "
             f"physics max gain, {base} -> {treated} | {treated} minus {base}, physics: Ahead points; max gain | "
             f"on the {model} model: Ahead %, {base} -> {treated} | {treated} minus {base}, {model} model: Ahead points |",
             "|---|---|---|---|---|---|"]
    for name in cmp["physics"]["configs"]:
        cells = []
        for where in ("physics", "model"):
            rows, d = cmp[where]["configs"][name], cmp[where]["differences"][name][treated]
            words = []
            for measure, fmt in (("ahead", "+.1f"), ("max_gain", "+.2f")):
                p = d[measure]["paired_test"]["p_value"]
                words.append(f"{signed_ci(d[measure]['estimate'], d[measure]['ci'], fmt)} (p = {p:.2g}, "
                             f"{verdict(d[measure]['estimate'], d[measure]['ci'], p)})")
            cells.append((rows[base], rows[treated], words))
        (pa, pb, pw), (ma, mb, mw) = cells
        lines.append(f"| {name} | {_est(pa['ahead'])} -> {_est(pb['ahead'])} | {_est(pa['max_gain'], '.2f')} -> "
                     f"{_est(pb['max_gain'], '.2f')} | {pw[0]}; {pw[1]} | {ma['ahead']['estimate']:.1f} -> "
                     f"{mb['ahead']['estimate']:.1f} | {mw[0]} |")
    oracle = base_run["references"]["oracle"]
    aware = []
    for label, name in zip(labels, names or labels):
        rows = cmp["physics"]["configs"][EXTENSION][label]
        ahead, gain = rows["ahead"]["estimate"], rows["max_gain"]["estimate"]
        share = gain / oracle["max_gain"]
        met = ahead >= TARGET_AWARE_AIMS["ahead"] and share >= TARGET_AWARE_AIMS["oracle_max_gain_share"]
        aware.append(f"{name}, Ahead {ahead:.1f} % and {share:.2f} of the oracle's max gain "
                     f"{oracle['max_gain']:.2f}: **{'met' if met else 'not met'}**")
    return ("\n".join(lines) + f"\n\nPaired by experiment (experiment b of both runs shares its seed, side and "
            f"episodes); 95 % percentile bootstrap intervals over experiments, two-sided paired permutation tests; "
            f"verdicts by `qdsega_torch.stats.verdict`. The target-aware state against issue 26's aims (Ahead at "
            f"least {TARGET_AWARE_AIMS['ahead']:g} %, max gain at least {TARGET_AWARE_AIMS['oracle_max_gain_share']:g} "
            f"of the oracle's, in physics): " + "; ".join(aware) + ".")


def start_population_block(random_run: dict, seeded_run: dict) -> str:
    """Two runs that differ only in ``--start-population`` (:mod:`qdsega_torch.stats.start_population`), by
    :func:`_paired_runs_block`."""
    cmp = start_population_comparison(random_run, seeded_run, seed=random_run["config"]["seed"])
    base, treated = cmp["start_populations"]
    return _paired_runs_block(cmp, random_run, (base, treated), names=(f"{base} start", f"{treated} start"))


# the same with --start-population gaits: its tables are its results.md; the README shows the paired comparison
fragment("moving_target-start-population", "docs/results/moving_target-reproduce-refit-16x100/results.json",
         "docs/results/moving_target-reproduce-seeded-16x100/results.json")(start_population_block)


def _config_without(key: str):
    """``config -> config`` less ``key``: the one thing two compared runs may differ in."""
    return lambda config: {k: v for k, v in config.items() if k != key}


def closed_block(fit_run: dict, closed_run: dict) -> str:
    """The same run with ``--active-exact --active-close`` (the visited pairs measured and learned as measured,
    the final controllers closed) against the run on the fit alone, paired by experiment
    (:func:`qdsega_torch.stats.run_comparison.paired_run_comparison`), by :func:`_paired_runs_block`."""
    labels = ("fit", "closed")
    cmp = paired_run_comparison(fit_run, closed_run, labels=labels, same=_config_without("active"),
                                what="active measurement", seed=fit_run["config"]["seed"])
    return _paired_runs_block(cmp, fit_run, labels, names=("on the fit alone", "exact and closed"))


def corrected_block(fit_run: dict, corrected_run: dict) -> str:
    """The same run with the in-context correction (``--correction-rounds R``) against the run without it, paired
    by experiment (:func:`qdsega_torch.stats.run_comparison.paired_run_comparison`), by :func:`_paired_runs_block`.
    The corrected run's "model" rows are its corrected models'."""
    labels = ("uncorrected", "corrected")
    cmp = paired_run_comparison(fit_run, corrected_run, labels=labels, same=_config_without("correction"),
                                what="the in-context correction", seed=fit_run["config"]["seed"])
    return _paired_runs_block(cmp, fit_run, labels, names=("without the correction", "with it"))


# issue 26: the Tables run of the shipped model with --correction-rounds 3 (its own tables and correction block are
# its results.md), paired with the same run without the correction
fragment("moving_target-reproduce-corrected-16x100-transfer",
         "docs/results/moving_target-reproduce-corrected-16x100/results.json")(transfer)
fragment("moving_target-correction-16x100", "docs/results/moving_target-reproduce-refit-16x100/results.json",
         "docs/results/moving_target-reproduce-corrected-16x100/results.json")(corrected_block)


# issue 26: the Tables run with --active-exact --active-close 5 (its own tables are its results.md), paired with the
# run on the fit alone, and where its own model and physics part
fragment("moving_target-closed-16x100", "docs/results/moving_target-reproduce-refit-16x100/results.json",
         "docs/results/moving_target-reproduce-closed-16x100/results.json")(closed_block)
fragment("moving_target-reproduce-closed-16x100-transfer",
         "docs/results/moving_target-reproduce-closed-16x100/results.json")(transfer)


def turns_table(report: dict) -> str:
    """A moving-target run's final controllers' turning in physics against their training model's word for the
    same steps (``recipes/controller_turns.py``, :mod:`qdsega_torch.evaluation.run_turns`): per configuration the
    net yaw per episode in physics and on the model, the net yaw ratio, the per-step turn ratio and the forward
    ratio."""
    lines = ["| configuration | episodes | net yaw per episode, physics / the model for the same steps (mean absolute, "
             "deg) | net yaw ratio | per-step turn ratio | forward ratio |", "|---|---|---|---|---|---|"]

    def num(x):
        return "n/a" if x is None else f"{x:.2f}"

    for name, r in report["configs"].items():
        eps = r["episodes"]
        phys = sum(abs(e["yaw_physics_deg"]) for e in eps) / len(eps)
        model = sum(abs(e["yaw_model_deg"]) for e in eps) / len(eps)
        lines.append(f"| {name} | {len(eps)} | {phys:.1f} / {model:.1f} | {num(r['net_yaw_ratio'])} | "
                     f"{num(r['turn_ratio'])} | {num(r['table']['all']['forward_ratio'])} |")
    return "\n".join(lines) + (f"\n\nModel `{report['model']['digest']}`; one physics episode per experiment and "
                                "side (start yaw 0), every step beside the training model's motion for the same pair.")


def turns_frames_table(world: dict, body: dict) -> str:
    """The same run's final controllers walked in the two heading frames (``recipes/controller_turns.py`` and
    ``--heading-frame body``; :func:`qdsega_torch.evaluation.run_turns.frame_comparison`, paired by episode): per
    configuration each frame's net yaw, per-step turn and forward ratios, and body minus world net yaw ratio."""
    cmp = frame_comparison(world, body)
    lines = ["| configuration | episodes | net yaw ratio, world / body | body minus world, paired | per-step turn ratio, "
             "world / body | forward ratio, world / body |", "|---|---|---|---|---|---|"]

    def pair(c, key):
        return " / ".join("n/a" if c[f][key] is None else f"{c[f][key]:.2f}" for f in ("world", "body"))

    for name, c in cmp["configs"].items():
        d = c["net_yaw_ratio_difference"]
        diff = ("n/a" if d is None else
                f"{signed_ci(d['difference'], d['ci'])} (paired permutation p = {d['p_value']:.2g}, {c['episodes']} episodes), "
                f"{d['verdict']}")
        lines.append(f"| {name} | {c['episodes']} | {pair(c, 'net_yaw_ratio')} | {diff} | {pair(c, 'turn_ratio')} | "
                     f"{pair(c, 'forward_ratio')} |")
    return "\n".join(lines) + (f"\n\nModel `{cmp['model']['digest']}`; one physics episode per experiment and side (start "
                                "yaw 0) in each frame, every step beside the training model's motion for the same pair; "
                                "intervals: 95 % percentile bootstrap over episodes.")


def frames_tables(world: dict, body: dict) -> str:
    """Tables 1-2's verdicts for the same controllers in the two heading frames of the physics (``results.json``
    and ``recipes/heading_frame_tables.py``'s ``results-body.json``): per method, Ahead with minus without the
    adjustment (paired over experiments) on the training model and in physics in each frame, and the adjusted
    controllers' Ahead and max gain in the three places; then the reference controllers in both frames."""
    if body.get("heading_frame") != "body" or world.get("heading_frame", "world") != "world":
        raise ValueError("frames_tables needs a run's results.json and its body-frame re-evaluation")
    where = {"model": (world, "model"), "physics, world": (world, "physics"), "physics, body": (body, "physics")}
    lines = [f"| method | Ahead with minus without the adjustment: on the {world['model']} model / in physics, world "
             "frame / in physics, body frame | adjusted Ahead %, model / world / body | adjusted max gain, model / "
             "world / body |", "|---|---|---|---|"]
    for method in METHODS:
        cells, ahead, gain = [], [], []
        for results, side in where.values():
            stats = results["statistics"][side]
            d = stats["differences"][method]["with_adjustment"]["ahead"]
            p = d["paired_test"]["p_value"]
            cells.append(f"{signed_ci(d['estimate'], d['ci'], '+.1f')} (p = {p:.2g}, {verdict(d['estimate'], d['ci'], p)})")
            row = stats["configs"][method]["with_adjustment"]
            ahead.append(f"{row['ahead']['estimate']:.1f}")
            gain.append(f"{row['max_gain']['estimate']:.2f}")
        lines.append(f"| {method} | {' / '.join(cells)} | {' / '.join(ahead)} | {' / '.join(gain)} |")
    refs = ", ".join(f"{name} {world['references'][name]['ahead']:.1f} / {body['references'][name]['ahead']:.1f} % "
                     f"(max gain {world['references'][name]['max_gain']:.2f} / {body['references'][name]['max_gain']:.2f})"
                     for name in ("stationary", "straight", "oracle"))
    n = world["config"]["experiments"]
    return "\n".join(lines) + (f"\n\nReference controllers in physics, Ahead world / body: {refs}. {n} experiments, "
                               "paired by experiment; 95 % percentile bootstrap intervals; the same controllers, episodes "
                               "and sides in both frames.")


fragment("moving_target-reproduce-refit-16x100-turns",
         "docs/results/moving_target-reproduce-refit-16x100/turns.json")(turns_table)
fragment("moving_target-reproduce-refit-16x100-turns-frames",
         "docs/results/moving_target-reproduce-refit-16x100/turns.json",
         "docs/results/moving_target-reproduce-refit-16x100/turns-body.json")(turns_frames_table)
fragment("moving_target-reproduce-refit-16x100-frames",
         "docs/results/moving_target-reproduce-refit-16x100/results.json",
         "docs/results/moving_target-reproduce-refit-16x100/results-body.json")(frames_tables)
fragment("moving_target-reproduce-refit-32x100-turns-frames",  # the same command at 32 experiments
         "docs/results/moving_target-reproduce-refit-32x100/turns.json",
         "docs/results/moving_target-reproduce-refit-32x100/turns-body.json")(turns_frames_table)
fragment("moving_target-reproduce-refit-32x100-frames",
         "docs/results/moving_target-reproduce-refit-32x100/results.json",
         "docs/results/moving_target-reproduce-refit-32x100/results-body.json")(frames_tables)
fragment("moving_target-reproduce-closed-16x100-turns",
         "docs/results/moving_target-reproduce-closed-16x100/turns.json")(turns_table)
