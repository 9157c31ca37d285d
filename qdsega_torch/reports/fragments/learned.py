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
        tail += (f" The shipped weights (`{final['weights'].split('envs/', 1)[-1]}`, model digest "
                 f"`{final['digest']}`, {final['bytes'] / 1e6:.2f} MB) are trained on all "
                 f"{training['pairs']:,} pairs with the first row's settings.")
    return "\n\n".join([head, format_error_table(training["held_out"]), tail])


@fragment("learned-gaits", GAITS)
def gaits(walks: dict) -> str:
    """The named gaits walked on each model and in full physics."""
    return format_gait_walks(walks["gaits"], walks["steps"])
