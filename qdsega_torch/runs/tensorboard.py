"""TensorBoard logging for QDSEGA runs: one writer (run) per configuration so runs overlay."""

from __future__ import annotations

import math
from pathlib import Path

import torch
from torch.utils.tensorboard import SummaryWriter

from ..qdsega import GenerationRecord


def open_writer(log_dir: str | Path, *, resume_step: int | None = None) -> SummaryWriter:
    """A SummaryWriter; on resume ``purge_step`` drops events at or after the step we restart from,
    so TensorBoard shows no duplicated steps."""
    return SummaryWriter(str(log_dir), purge_step=resume_step)


def log_generation(writer: SummaryWriter, record: GenerationRecord, *, cache_hit_rate: float) -> None:
    """Per-generation scalars and histograms (step = generation number, 1-based)."""
    step = record.generation
    gain, fit = record.gain.double(), record.fitness.double()
    writer.add_scalar("gain/mean", gain.mean().item(), step)
    writer.add_scalar("gain/min", gain.min().item(), step)
    writer.add_scalar("gain/max", gain.max().item(), step)
    writer.add_scalar("fitness/mean", fit.mean().item(), step)
    writer.add_scalar("fitness/max", fit.max(-1).values.mean().item(), step)
    writer.add_scalar("diversity/mean_hamming", record.mean_hamming.double().mean().item(), step)
    writer.add_scalar("diversity/unique_postures", record.unique.double().mean().item(), step)
    attempted = int(record.crossover_attempted.sum())
    if attempted:
        writer.add_scalar("crossover/mate_found_share", int(record.crossover_crossed.sum()) / attempted, step)
    shares = record.bearing_shares.double().mean(0)
    for label, value in zip(("left", "ahead", "right"), shares.tolist()):
        writer.add_scalar(f"training/{label}_share", value, step)
    writer.add_scalar("training/mean_return", record.mean_return.double().mean().item(), step)
    writer.add_scalar("qlearning/temperature_last_trial", record.temperature_last, step)
    writer.add_scalar("qlearning/agent_steps_per_s", record.learn_steps_per_s, step)
    writer.add_scalar("transitions/measured", record.pairs_measured, step)
    writer.add_scalar("transitions/cached", record.pairs_looked_up - record.pairs_measured, step)
    writer.add_scalar("transitions/cache_hit_rate", cache_hit_rate, step)
    writer.add_scalar("time/generation_s", record.elapsed_s, step)
    writer.add_histogram("fitness", fit.flatten(), step)
    writer.add_histogram("q_values", record.q_values.double().flatten(), step)


def trajectory_figure(episodes: list, title: str):
    """Top view of evaluation episodes: robot (centre) path and target path, metres."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(5, 5), dpi=100)
    for i, ep in enumerate(episodes):
        color = f"C{i % 10}"
        ax.plot(ep.poses[:, 0], ep.poses[:, 1], "-", color=color, lw=1.5, label="robot" if i == 0 else None)
        ax.plot(ep.targets[:, 0], ep.targets[:, 1], ":", color=color, lw=1.5, label="target" if i == 0 else None)
        ax.plot(ep.targets[-1, 0], ep.targets[-1, 1], "x", color=color)
    ax.plot([0], [0], "ko", ms=4)
    ax.set_aspect("equal")
    ax.set_xlabel("x [m] (start heading)")
    ax.set_ylabel("y [m] (left)")
    ax.set_title(title, fontsize=9)
    ax.grid(alpha=0.3)
    ax.legend(loc="upper left", fontsize=8)
    fig.tight_layout()
    return fig


def log_video(writer: SummaryWriter, tag: str, frames: list, fps: int = 8) -> str:
    """Log a physics episode as a TensorBoard video (needs moviepy); else as an image strip.

    Returns what was logged ("video" or "images")."""
    video = torch.as_tensor(torch.stack([torch.as_tensor(f) for f in frames])).permute(0, 3, 1, 2)[None]
    try:
        import moviepy  # noqa: F401

        writer.add_video(tag, video, fps=fps)
        return "video"
    except ImportError:
        step = max(1, math.ceil(len(frames) / 8))
        strip = torch.cat([torch.as_tensor(f) for f in frames[::step]], dim=1)
        writer.add_image(tag + "_frames", strip, dataformats="HWC")
        return "images"


def log_evaluation(writer_dir: str | Path, result: dict, *, step: int, title: str, physics_logs: list,
                   figure_path: str | Path, frames: list | None = None, gif_path: str | Path | None = None,
                   hparams: dict | None = None) -> str | None:
    """Log one configuration's moving-target evaluation (``evaluation.moving_target``) to its run.

    Writes the physics and model measures (``eval/physics/<label>``, ``eval/model/<label>``) at
    ``step``, the trajectory figure of ``physics_logs`` (also saved to ``figure_path``), with
    ``frames`` the episode video (also saved as a GIF to ``gif_path``), and ``hparams`` with the
    final metrics (``result``'s ``ahead``, ``max_gain`` and ``final_model_gain_mean``).

    Returns what the video was logged as (``"video"`` or ``"images"``), or None without frames.
    """
    from ..evaluation.measures import LABELS

    writer = open_writer(writer_dir)
    kind = None
    try:
        for label in (*LABELS, "max_gain"):
            writer.add_scalar(f"eval/physics/{label}", result[label], step)
            writer.add_scalar(f"eval/model/{label}", result["model"][label], step)
        fig = trajectory_figure(physics_logs, title)
        fig.savefig(figure_path)
        writer.add_figure("eval/trajectories_physics", fig, step)
        if frames:
            kind = log_video(writer, "eval/physics_episode", frames)
            if gif_path is not None:
                import imageio.v2 as imageio

                imageio.mimsave(gif_path, frames, duration=0.12)
        if hparams is not None:
            writer.add_hparams(
                hparams,
                {"hparam/ahead": result["ahead"], "hparam/max_gain": result["max_gain"],
                 "hparam/final_gain": result["final_model_gain_mean"]},
                run_name=".",
            )
    finally:
        writer.close()
    return kind
