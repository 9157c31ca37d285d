"""PostureModelEnv speed: env steps/s (robot-steps/s) at B = 1, 64, 1024 robots in one env, every
transition already cached (the regime QDSEGA learns in). Part of ``recipes/benchmark.py``."""

from __future__ import annotations

import time

import torch


def run(steps: int = 50, batches=(1, 64, 1024)) -> dict:
    from envs import PostureModelEnv, PostureTransitionModel, forward_cycle

    cycle = forward_cycle()
    model = PostureTransitionModel(workers=1)
    model.prefetch(torch.cat([torch.zeros(1, 12, dtype=torch.int64), cycle]), torch.cat([cycle[:1], cycle[[1, 2, 3, 0]]]))

    def policy(td):
        td["action"] = cycle[td["step_index"].reshape(-1) % 4]
        return td

    out = {}
    for b in batches:
        env = PostureModelEnv(b, model=model, max_steps=10_000)
        env.rollout(3, policy)  # warm up
        t0 = time.perf_counter()
        env.rollout(steps, policy, break_when_any_done=False)
        out[str(b)] = round(b * steps / (time.perf_counter() - t0), 1)
    model.close()
    return out


if __name__ == "__main__":
    import json

    print(json.dumps(run(), indent=2))
