"""The plain-torch Q-learning backend: one step of all ``B`` experiments at a time.

The definition of what :func:`qdsega_torch.learning.qlearning.learn` computes (its module docstring
gives the trial and the randomness contract); the C kernel (:mod:`qdsega_torch.learning.qlearning_fast`)
must agree with it. Works on any device; slow on the CPU (about 1 ms per step of the batch).
"""

from __future__ import annotations

import torch

from envs.util.fpmath import exp as fp_exp
from envs.task import Task, bearing_classes, target_sector, task_step

from .qlearning_inputs import LearnOutputs, draw_block, target_table


def boltzmann_draw(q_rows: torch.Tensor, temperature: float, u: torch.Tensor) -> torch.Tensor:
    """The Boltzmann action of each row by inverse CDF: ``q_rows [..., n]`` (float32), ``u [...]``
    uniforms in [0, 1) (float64) -> int64 ``[...]``::

        w[a] = exp((q[a] - max q) / T)      envs.util.fpmath.exp: the same bits on every CPU
        c    = cumsum(w)                    left to right
        a    = #{a : c[a] <= u c[n-1]}      searchsorted(right=True), clamped to n - 1

    The C kernel's draw is this one exactly (``tests/test_qlearning_draw.py``)."""
    n = q_rows.shape[-1]
    logits = (q_rows.double() - q_rows.amax(-1, keepdim=True).double()) / temperature
    cdf = torch.cumsum(fp_exp(logits), dim=-1)
    x = u[..., None] * cdf[..., -1:]
    return torch.searchsorted(cdf, x, right=True).squeeze(-1).clamp_max(n - 1)


def learn_reference(q, delta, stuck, fallen, start, cfg, task: Task, generators, out: LearnOutputs,
                    sides: torch.Tensor | None = None) -> None:
    """Run ``cfg.trials`` trials, updating ``q [B, S*n, n]`` in place and filling ``out`` (on
    ``q``'s device). ``S`` target sectors (1: the paper's posture-only state): the state's row is
    ``sector * n + posture``. ``sides``: each experiment's one target side, or None (drawn per
    trial; :func:`~qdsega_torch.learning.qlearning_inputs.draw_block`)."""
    B, n = q.shape[0], q.shape[2]
    sectors = q.shape[1] // n
    dev = q.device
    steps, K = cfg.steps, cfg.block_trials
    alpha, gamma = float(cfg.alpha), float(cfg.gamma)
    bidx = torch.arange(B, device=dev)
    start = start.to(torch.int64)
    ret_all, len_all, gain_all, term_all = out.trial_return, out.trial_steps, out.trial_gain, out.trial_terminated
    counts, bearings = out.action_counts, out.bearing_counts
    config = task.config
    u = torch.empty(B, K, steps, dtype=torch.float64, device=dev)
    side = torch.empty(B, K, dtype=torch.int64, device=dev)
    zero_pose = torch.zeros(B, 3, dtype=torch.float64, device=dev)
    targets_by_side = target_table(steps, task).to(dev)
    for k0 in range(0, cfg.trials, K):
        kb = min(K, cfg.trials - k0)
        draw_block(generators, kb, steps, task.moving, u, side, sides)
        for j in range(kb):
            T = cfg.temperature(k0 + j)
            targets = targets_by_side[(side[:, j] > 0).to(torch.int64)]  # [B, steps+1, 2]
            s = start
            pose = zero_pose
            d_prev, bearing = task.observe(pose, targets[:, 0])
            row = target_sector(bearing, config, sectors=sectors) * n + s  # the state: (sector, posture)
            d0 = d_prev
            active = torch.ones(B, dtype=torch.bool, device=dev)
            ret = torch.zeros(B, dtype=torch.float64, device=dev)
            length = torch.zeros(B, dtype=torch.int64, device=dev)
            for t in range(steps):
                a = boltzmann_draw(q[bidx, row], T, u[:, j, t])
                # the task step: motion, observation, reward, termination
                step = task_step(
                    pose, targets[:, t + 1], d_prev, stuck[bidx, s, a], fallen[bidx, s, a],
                    delta=delta[bidx, s, a].double(), task=task,
                )
                r, done = step.reward, step.terminated
                # one-step Q-learning; the next state's sector is the bearing observed after the step
                next_row = target_sector(step.bearing, config, sectors=sectors) * n + a
                q_next = q[bidx, next_row].amax(-1).double()
                q_sa = q[bidx, row, a]
                q_sa_d = q_sa.double()
                boot = torch.where(done, torch.zeros_like(q_next), q_next)
                new_q = q_sa_d + alpha * (r + gamma * boot - q_sa_d)
                q[bidx, row, a] = torch.where(active, new_q.to(q.dtype), q_sa)
                # statistics
                act = active.to(torch.int64)
                counts[bidx, row, a] += act
                bearings += bearing_classes(step.bearing, config).to(torch.int64) * act[:, None]
                ret = ret + torch.where(active, r, torch.zeros_like(r))
                length = length + act
                pose = torch.where(active[:, None], step.pose, pose)
                s = torch.where(active, a, s)
                row = torch.where(active, next_row, row)
                d_prev = torch.where(active, step.distance, d_prev)
                active = active & ~done
                if not bool(active.any()):
                    break
            ret_all[:, k0 + j] = ret
            len_all[:, k0 + j] = length
            gain_all[:, k0 + j] = d0 - d_prev
            term_all[:, k0 + j] = ~active
