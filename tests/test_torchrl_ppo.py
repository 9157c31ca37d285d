"""End-to-end check of ``recipes/torchrl_ppo.py``: the smoke preset trains, evaluates and logs."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
RECIPE = REPO / "recipes" / "torchrl_ppo.py"

EVAL_KEYS = ("left", "ahead", "right", "max_gain")


@pytest.fixture(scope="module")
def smoke_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("torchrl_ppo") / "run"
    cache = out.parent / "cache"  # hermetic: its own transition cache
    proc = subprocess.run(
        [sys.executable, str(RECIPE), "--preset", "smoke", "--out", str(out), "--cache-dir", str(cache)],
        cwd=REPO, capture_output=True, text=True, timeout=300,
    )
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    return out, proc.stdout


@pytest.mark.slow
def test_smoke_results_json(smoke_run):
    out, stdout = smoke_run
    results = json.loads((out / "results.json").read_text())
    assert {"preset", "config", "env_steps", "physics", "model", "run"} <= set(results)
    assert results["preset"] == "smoke"
    config = results["config"]
    assert config["env"] == "model" and config["reward"] == "progress" and config["seed"] == 0
    assert results["env_steps"] == config["total_frames"] > 0
    # what depends on the machine lives under "run" only
    assert "out" not in config and "seconds" in results["run"] and "host" in results["run"]
    for name in ("physics", "model"):
        summary = results[name]
        assert set(EVAL_KEYS) <= set(summary)
        assert summary["episodes"] == config["episodes"]
        assert abs(summary["left"] + summary["ahead"] + summary["right"] - 100.0) < 0.05
        assert all(0.0 <= summary[k] <= 100.0 for k in ("left", "ahead", "right"))
        assert summary["max_gain"] >= 0.0
    assert "physics" in stdout and "model" in stdout  # the final table


@pytest.mark.slow
def test_smoke_tensorboard_tags(smoke_run):
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    out, _ = smoke_run
    events = list(out.glob("events.out.tfevents.*"))
    assert events, f"no TensorBoard event file in {out}"
    acc = EventAccumulator(str(out))
    acc.Reload()
    tags = set(acc.Tags()["scalars"])
    expected = {"train/loss_objective", "train/loss_critic", "train/loss_entropy", "train/episode_reward"}
    expected |= {f"eval/{env}/{key}" for env in ("physics", "model") for key in EVAL_KEYS}
    assert expected <= tags, f"missing tags: {sorted(expected - tags)}"
    results = json.loads((out / "results.json").read_text())
    for env in ("physics", "model"):
        for key in EVAL_KEYS:
            (event,) = acc.Scalars(f"eval/{env}/{key}")
            assert event.value == pytest.approx(results[env][key], rel=1e-5, abs=1e-4)


def test_args_presets_and_overrides():
    sys.path.insert(0, str(REPO / "recipes"))
    try:
        import torchrl_ppo
    finally:
        sys.path.remove(str(REPO / "recipes"))
    smoke = torchrl_ppo.parse_args(["--preset", "smoke", "--out", "x"])
    default = torchrl_ppo.parse_args(["--out", "x"])
    assert smoke.total_frames < default.total_frames and smoke.preset == "smoke"
    over = torchrl_ppo.parse_args(["--preset", "smoke", "--total-frames", "64", "--reward", "adjusted", "--out", "x"])
    assert over.total_frames == 64 and over.reward == "adjusted" and over.num_envs == smoke.num_envs
    assert torchrl_ppo.parse_args([]).out.startswith("runs")
    with pytest.raises(SystemExit):
        torchrl_ppo.parse_args(["--reward", "nope"])
    with pytest.raises(SystemExit):
        torchrl_ppo.parse_args(["--num-envs", "3", "--frames-per-batch", "64"])


def test_per_leg_policy_matches_action_spec():
    import torch
    from torchrl.envs import ExplorationType, set_exploration_type

    from envs import PostureModelEnv, PostureTransitionModel

    sys.path.insert(0, str(REPO / "recipes"))
    try:
        import torchrl_ppo
    finally:
        sys.path.remove(str(REPO / "recipes"))
    args = torchrl_ppo.parse_args(["--preset", "smoke", "--out", "x"])
    model = PostureTransitionModel(workers=1, private_cache=True)
    env = torchrl_ppo.make_model_env(3, model, args, seed=0)
    actor, critic = torchrl_ppo.make_actor_critic(args, env.action_spec_unbatched, "cpu")
    td = env.reset()
    assert td["observation"].shape == (3, torchrl_ppo.TaskFeatures.SIZE)
    assert td["observation"].dtype == torch.float32
    assert torch.allclose(td["observation"][:, :48].sum(-1), torch.full((3,), 12.0))
    torch.manual_seed(0)
    out = actor(td.clone())
    assert out["action"].dtype == torch.int64 and out["action"].shape == (3, 12)
    assert env.action_spec.is_in(out["action"])
    assert out["action_log_prob"].shape == (3,)
    assert critic(td.clone())["state_value"].shape == (3, 1)
    with set_exploration_type(ExplorationType.MODE):
        a, b = actor(td.clone())["action"], actor(td.clone())["action"]
    assert torch.equal(a, b) and torch.equal(a, out["logits"].argmax(-1))
