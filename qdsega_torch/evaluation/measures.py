"""Evaluation of learned controllers: the paper's Tables 1-2 measures, in physics and on the model.

Over the steps after the moving target starts to move, the target's bearing ``L_z`` is
counted as Left (``L_z > 15``), Ahead (``-15 <= L_z <= 15``) or Right (``L_z < -15``), in
percent; and the *max gain* is the largest distance closed toward the target after it starts
to move: ``max_t (d(t_move) - d(t))`` in paper units, ``t >= t_move``.
"""

from __future__ import annotations

import hashlib
import math
from collections.abc import Sequence
from dataclasses import dataclass

import torch

from envs.task import BEARING_LABELS as LABELS
from envs.task import TaskConfig, bearing_classes


def position_counts(bearing_deg: torch.Tensor, valid: torch.Tensor | None = None) -> torch.Tensor:
    """Counts ``[..., 3]`` of left / ahead / right over the last dim (time) of ``bearing_deg``,
    counting only where ``valid`` (same shape) is True."""
    classes = bearing_classes(bearing_deg)
    if valid is not None:
        classes = classes & valid.unsqueeze(-1)
    return classes.sum(-2)


def percentages(counts: torch.Tensor) -> torch.Tensor:
    """Counts ``[..., 3]`` -> percentages summing to 100 (zeros where there are no counts)."""
    counts = counts.to(torch.float64)
    total = counts.sum(-1, keepdim=True)
    return torch.where(total > 0, 100.0 * counts / total.clamp_min(1e-12), torch.zeros_like(counts))


def max_gain_after(distances: torch.Tensor, start_step: int, valid: torch.Tensor | None = None) -> torch.Tensor:
    """``max_{t >= start_step} d(start_step) - d(t)`` over the last dim of ``distances`` [..., T+1].

    ``valid[..., t]`` masks time steps after an episode ended (their distance is not used).
    """
    ref = distances[..., start_step : start_step + 1]
    closed = ref - distances[..., start_step:]
    if valid is not None:
        closed = torch.where(valid[..., start_step:], closed, torch.full_like(closed, -math.inf))
    return closed.max(-1).values.clamp_min(0.0)


@dataclass
class EpisodeLog:
    """One evaluation episode's trajectory (time along dim 0; index 0 = after reset)."""

    poses: torch.Tensor        # [T+1, 3]
    targets: torch.Tensor      # [T+1, 2]
    distances: torch.Tensor    # [T+1]
    bearings: torch.Tensor     # [T+1]
    rewards: torch.Tensor      # [T]
    side: int

    @classmethod
    def from_rollout(cls, td) -> "EpisodeLog":
        """From a TorchRL rollout (``[T]`` tensordict of ``LeggedRobotEnv`` or one row of ``PostureModelEnv``)."""
        first = td[0]
        nxt = td["next"]
        cat = lambda a, b: torch.cat((a.unsqueeze(0), b), 0)  # noqa: E731
        return cls(
            poses=cat(first["pose"], nxt["pose"]).double(),
            targets=cat(first["target_position"], nxt["target_position"]).double(),
            distances=cat(first["target_distance"], nxt["target_distance"]).squeeze(-1).double(),
            bearings=cat(first["target_bearing"], nxt["target_bearing"]).squeeze(-1).double(),
            rewards=nxt["reward"].squeeze(-1).double(),
            side=int(first["target_side"].reshape(-1)[0]),
        )


def episode_measures(log: EpisodeLog, hold_steps: int) -> dict:
    """Left / ahead / right counts over the steps after the target starts moving, and the max gain.

    ``"beyond"``: how many of those steps have the target beyond the side bins, ``|L_z| >
    TaskConfig.side_bin_deg`` (45 deg), where eq. (6)'s -100 applies (:func:`beyond_side_bin_share`
    pools it; :func:`summarize` leaves it out)."""
    after = log.bearings[hold_steps + 1 :] if log.bearings.shape[0] > hold_steps + 1 else log.bearings[-1:]
    counts = position_counts(after)
    start = min(hold_steps, log.distances.shape[0] - 1)
    return {
        "counts": counts,
        "beyond": int((after.abs() > TaskConfig().side_bin_deg).sum()),
        "max_gain": float(max_gain_after(log.distances, start)),
        "final_distance": float(log.distances[-1]),
        "steps": int(log.rewards.shape[0]),
        "return": float(log.rewards.sum()),
        "fingerprint": episode_fingerprint(log),
    }


def episode_fingerprint(log: EpisodeLog) -> str:
    """A short digest of an episode's trajectory (poses and bearings to 1e-4): episodes with the same
    fingerprint are one episode replayed, and count once in ``distinct_episodes``."""
    values = torch.cat((log.poses.reshape(-1), log.bearings.reshape(-1))).to(torch.float64)
    rounded = torch.round(values * 1e4).to(torch.int64).numpy().tobytes()
    return hashlib.sha256(rounded + bytes([log.side & 0xFF])).hexdigest()[:16]


def summarize(measures: list[dict]) -> dict:
    """Aggregate episode measures: percentages of the pooled counts, max gain mean / std / min / max."""
    if not measures:
        raise ValueError("no episodes to summarize")
    counts = torch.stack([m["counts"] for m in measures]).sum(0)
    pct = percentages(counts)
    gains = torch.tensor([m["max_gain"] for m in measures], dtype=torch.float64)
    out = {label: round(float(p), 2) for label, p in zip(LABELS, pct)}
    out.update(
        max_gain=round(float(gains.mean()), 3),
        max_gain_std=round(float(gains.std(unbiased=False)), 3),
        max_gain_min=round(float(gains.min()), 3),
        max_gain_max=round(float(gains.max()), 3),
        episodes=len(measures),
        distinct_episodes=len({m["fingerprint"] for m in measures}) if all("fingerprint" in m for m in measures)
        else len(measures),
    )
    return out


def beyond_side_bin_share(measures: Sequence[dict]) -> float:
    """Percent of the pooled measured steps of ``measures`` (:func:`episode_measures`) with the target
    beyond the side bins (``|L_z| > 45`` deg: eq. (6)'s penalty applies), rounded to 2 decimals."""
    if not measures:
        raise ValueError("no episodes to pool")
    steps = sum(int(m["counts"].sum()) for m in measures)
    return round(100.0 * sum(m["beyond"] for m in measures) / steps, 2) if steps else 0.0


def episode_record(measures: Sequence[dict], *, experiments: int) -> dict:
    """A JSON-able episode record (the input of ``stats.tables``) from :func:`episode_measures`
    dicts, experiment-major: ``measures[b * E + e]`` is experiment b's episode e (``E = len(measures) // experiments``)."""
    if experiments < 1 or len(measures) == 0 or len(measures) % experiments:
        raise ValueError(f"experiments must be >= 1 and divide the {len(measures)} episodes, got {experiments}")
    e = len(measures) // experiments
    counts = [[[int(c) for c in measures[b * e + i]["counts"]] for i in range(e)] for b in range(experiments)]
    gains = [[round(float(measures[b * e + i]["max_gain"]), 4) for i in range(e)] for b in range(experiments)]
    return {"counts": counts, "max_gain": gains}


# ------------------------------------------------------------------------------------ controllers
def alternating_sides(episodes: int) -> list[int]:
    """Evaluation target sides: left, right, left, ... (balanced and the same in physics and model)."""
    return [1 if i % 2 == 0 else -1 for i in range(episodes)]


EPISODE_YAW_DEG = 5.0
"""Evaluation episodes start the robot turned by a yaw drawn uniformly from +/- this many degrees
[ours]: physics is deterministic, so without it the episodes of one side replay each other; 5 deg
is a third of the 15 deg Ahead bin, small beside the 45 deg the target sweeps."""


@dataclass(frozen=True)
class Episode:
    """What varies between evaluation episodes: the target's side and the robot's start yaw."""

    side: int
    """+1: the target moves to the robot's left; -1: to its right."""
    start_yaw_deg: float
    """The robot's yaw at the start (deg, + = left), about facing the target's start."""


def evaluation_episodes(episodes: int, *, seed: int, stream: int = 0, yaw_deg: float = EPISODE_YAW_DEG,
                        side: int | None = None) -> list[Episode]:
    """``episodes`` evaluation episodes: sides left, right, left, ... (:func:`alternating_sides`,
    balanced) and start yaws uniform in ``[-yaw_deg, yaw_deg]`` from a generator seeded by
    ``(seed, stream)`` (``stream``: e.g. the experiment, so experiments get their own episodes while
    every controller of one experiment, and the references, meet the same ones). ``yaw_deg = 0``:
    every episode of one side is the same episode. ``side`` (+1 / -1): every episode to that side
    (an experiment's one side, ``target_side="per-experiment"``), with the same start yaws."""
    if isinstance(episodes, bool) or not isinstance(episodes, int) or episodes < 1:
        raise ValueError(f"episodes must be an int >= 1, got {episodes!r}")
    if not (math.isfinite(yaw_deg) and 0.0 <= yaw_deg < 90.0):
        raise ValueError(f"yaw_deg must be in [0, 90) degrees, got {yaw_deg}")
    if side is not None and (isinstance(side, bool) or side not in (1, -1)):
        raise ValueError(f"side must be None, +1 (left) or -1 (right), got {side!r}")
    g = torch.Generator().manual_seed((int(seed) * 1_000_003 + int(stream)) % (2**63))
    yaws = (torch.rand(episodes, generator=g, dtype=torch.float64) * 2.0 - 1.0) * yaw_deg
    sides = alternating_sides(episodes) if side is None else [int(side)] * episodes
    return [Episode(s, round(float(y), 6)) for s, y in zip(sides, yaws)]


def _first_done_cut(td):
    """Keep a single-robot rollout up to and including its first done step."""
    done = td["next", "done"].reshape(-1)
    if bool(done.any()):
        end = int(done.nonzero()[0]) + 1
        td = td[:end]
    return td


def rollout_physics(env, policy, start_posture: torch.Tensor, side: int, *, frames: list | None = None,
                    start_yaw_deg: float = 0.0):
    """One episode of ``policy`` in a physics env from ``start_posture`` (turned by ``start_yaw_deg``);
    returns the rollout tensordict. With ``frames``, appends an RGB frame after the reset and after
    every step."""
    from tensordict import TensorDict
    from torchrl.envs.utils import step_mdp

    td = env.reset(TensorDict({"start_posture": start_posture, "target_side": torch.tensor([side]),
                               "start_yaw": torch.tensor([math.radians(start_yaw_deg)], dtype=torch.float64)}, []))
    td = td.exclude("start_posture", "start_yaw")  # reset options, not part of the trajectory
    if frames is None:
        return env.rollout(env.options.max_steps, policy, auto_reset=False, tensordict=td, break_when_any_done=True)
    steps = []
    frames.append(env.render())
    for _ in range(env.options.max_steps):
        td = policy(td)
        td = env.step(td)
        frames.append(env.render())
        steps.append(td.clone())
        if bool(td["next", "done"]):
            break
        td = step_mdp(td)  # the next observation, without reward and done, as a rollout does
    return torch.stack(steps)


def evaluate_policy(
    policy, start_genes: torch.Tensor, *, physics_env, model_env_factory, episodes: int | list[Episode],
    hold_steps: int, video_frames: list | None = None, model_policy=None,
) -> tuple[list, list, list, list]:
    """Evaluate ``policy`` (a ``TensorDictModule`` writing ``"action"``) on the moving target.

    ``episodes``: a list of :class:`Episode` (:func:`evaluation_episodes`), or a count for that many
    with the sides of :func:`alternating_sides` and no start yaw; each from ``start_genes``:
    one at a time in ``physics_env`` (skipped when it is None), and all at once on the model env
    ``model_env_factory(episodes, start_genes)`` (skipped when it is None), run by ``model_policy`` (default ``policy``; a
    policy that draws random numbers can be given a fresh copy so both start from its seed).
    With ``video_frames``, the first physics episode's RGB frames are appended to it.

    Returns (physics measures list, model measures list, physics episode logs, model episode logs),
    the measures those of :func:`episode_measures`.
    """
    from tensordict import TensorDict

    if isinstance(episodes, int):
        episodes = [Episode(side, 0.0) for side in alternating_sides(episodes)]
    count = len(episodes)
    phys_logs, model_logs = [], []
    if physics_env is not None:
        for i, ep in enumerate(episodes):
            frames = video_frames if (video_frames is not None and i == 0) else None
            td = rollout_physics(physics_env, policy, start_genes, ep.side, frames=frames, start_yaw_deg=ep.start_yaw_deg)
            phys_logs.append(EpisodeLog.from_rollout(td))
    if model_env_factory is not None:
        env = model_env_factory(count, start_genes)
        reset = env.reset(TensorDict({
            "target_side": torch.tensor([ep.side for ep in episodes]).reshape(-1, 1),
            "start_yaw": torch.tensor([math.radians(ep.start_yaw_deg) for ep in episodes],
                                      dtype=torch.float64).reshape(-1, 1),
        }, [count]))
        td = env.rollout(env.options.max_steps, model_policy if model_policy is not None else policy, auto_reset=False,
                         tensordict=reset.exclude("start_yaw"), break_when_any_done=False, break_when_all_done=True)
        for i in range(count):
            model_logs.append(EpisodeLog.from_rollout(_first_done_cut(td[i])))
    phys = [episode_measures(log, hold_steps) for log in phys_logs]
    model = [episode_measures(log, hold_steps) for log in model_logs]
    return phys, model, phys_logs, model_logs


def evaluate_controller(
    population: torch.Tensor, q_table: torch.Tensor, start: int, *, physics_env, model_env_factory,
    episodes: int | list[Episode], hold_steps: int, video_frames: list | None = None,
) -> tuple[list, list, list, list]:
    """Evaluate one experiment's greedy controller on the moving target from individual ``start``
    (:func:`evaluate_policy` of :func:`~qdsega_torch.evaluation.policy.qtable_policy`).

    Returns (physics measures list, model measures list, physics episode logs, model episode logs).
    """
    from .policy import qtable_policy

    task = physics_env.task_config if physics_env is not None else TaskConfig()  # its sectors' bins
    return evaluate_policy(
        qtable_policy(population, q_table, task=task), population[start], physics_env=physics_env,
        model_env_factory=model_env_factory, episodes=episodes, hold_steps=hold_steps, video_frames=video_frames,
    )


def physics_gains(population: torch.Tensor, q_table: torch.Tensor) -> list[float]:
    """Each experiment's greedy controller (``population [B, n, 12]``, ``q_table [B, n, n]``)
    replayed in full physics on the fixed target from its start individual: the gain
    ``d(0) - d(end)`` per experiment, rounded to 4 decimals (Fig. 2's physics replay)."""
    return physics_replays(population, q_table)["gain"]


def physics_replays(population: torch.Tensor, q_table: torch.Tensor, *, heading_frame: str = "world") -> dict:
    """:func:`physics_gains` with the robot's ``heading_frame`` (:class:`envs.robot.LeggedRobot`'s) and each
    episode's final heading: ``{"gain": [B], "heading_deg": [B]}`` (the body's yaw at the end, in the world
    the robot walks, unwrapped over the steps; 4 decimals)."""
    from envs import LeggedRobotEnv
    from envs.frames import wrap_angle

    from envs.posture import start_individual
    from .policy import qtable_policy

    env = LeggedRobotEnv(target="fixed", reward="progress", heading_frame=heading_frame)
    starts = start_individual(population, torch.zeros(12, dtype=torch.int64))
    gains, headings = [], []
    try:
        for b in range(population.shape[0]):
            td = rollout_physics(env, qtable_policy(population[b], q_table[b]), population[b][starts[b]], 1)
            d0, d1 = float(td[0]["target_distance"]), float(td[-1]["next", "target_distance"])
            gains.append(round(d0 - d1, 4))
            yaw = td["next", "pose"][..., 2] - td["pose"][..., 2]
            headings.append(round(math.degrees(float(wrap_angle(yaw.to(torch.float64)).sum())), 4))
    finally:
        env.close()
    return {"gain": gains, "heading_deg": headings}
