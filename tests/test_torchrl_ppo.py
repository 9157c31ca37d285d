"""The TorchRL PPO baseline: ``recipes/torchrl_ppo.py`` end to end through its command line (the smoke
preset trains, evaluates and logs; stop and resume; Ray), and its library parts
(``qdsega_torch.runs.ppo_run``: options, checks, refusals; ``qdsega_torch.baselines.ppo_training``: the envs)."""

from __future__ import annotations

import dataclasses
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
    from qdsega_torch.runs import ppo_run as torchrl_ppo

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

    from envs import PostureTransitionModel
    from qdsega_torch.baselines.ppo import TaskFeatures, make_actor_critic
    from qdsega_torch.baselines.ppo_training import make_model_env
    from qdsega_torch.runs.ppo_run import parse_args

    args = parse_args(["--preset", "smoke", "--out", "x"])
    model = PostureTransitionModel(workers=1, private_cache=True)
    env = make_model_env(3, model, args, seed=0)
    actor, critic = make_actor_critic(env.action_spec_unbatched, hidden=args.hidden, device="cpu")
    td = env.reset()
    assert td["observation"].shape == (3, TaskFeatures.SIZE)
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


# ============================================================================ the fixed target
def test_greedy_gain_scores_the_fixed_target_as_the_peers_do():
    """The fixed target's score is Fig. 2's gain: the fastest gait, replayed through the TorchRL physics
    env and ``greedy_gain``, gains what the peers' Gymnasium measurement committed for it."""
    from envs.gaits import GAITS
    from qdsega_torch.baselines.ppo import greedy_gain
    from qdsega_torch.baselines.ppo_training import make_physics_env
    from qdsega_torch.runs.ppo_run import PPOArgs

    cycle = GAITS["fastest"]()

    def gait(td):
        td["action"] = cycle[int(td["step_index"]) % len(cycle)]
        return td

    env = make_physics_env(PPOArgs(target="fixed", env="physics"), seed=0)
    try:
        score = greedy_gain(env, gait, max_steps=100)
    finally:
        env.close()
    committed = json.loads((REPO / "docs/results/peers-fixed-20k/results.json").read_text())
    reference = committed["references"]["fastest"]  # it reaches the target's reach before step 100
    assert score == {"gain_units": pytest.approx(reference["gain_units"], abs=1e-3), "steps": reference["physics_steps"]}


def test_fixed_target_smoke_reports_gains(tmp_path):
    out = tmp_path / "run"
    proc = subprocess.run([sys.executable, str(RECIPE), "--preset", "smoke", "--target", "fixed", "--model", "learned",
                           "--out", str(out)], cwd=REPO, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    results = json.loads((out / "results.json").read_text())
    assert results["config"]["target"] == "fixed"
    from envs.task import TaskConfig

    assert results["task_config"] == {**json.loads(json.dumps(dataclasses.asdict(TaskConfig())))}  # names its task
    for where in ("physics", "model"):  # one episode from the start posture, its steps counted
        assert set(results[where]) == {"gain_units", "steps"}
        assert 1 <= results[where]["steps"] <= results["config"]["max_steps"]
    assert "fixed target" in proc.stdout and "gain" in proc.stdout


def test_the_moving_target_leaves_target_out_of_the_config():
    """Runs saved before ``--target`` (moving only) keep their config and checkpoint fingerprints."""
    from qdsega_torch.runs.ppo_run import PPOArgs, effective_config

    assert "target" not in effective_config(PPOArgs())
    assert effective_config(PPOArgs(target="fixed"))["target"] == "fixed"


# ============================================================================ config validation, refusals
def _ppo_run():
    from qdsega_torch.runs import ppo_run

    return ppo_run


@pytest.mark.parametrize("argv, words", [
    (["--reward", "nope"], ["--reward", "nope", "progress"]),
    (["--target", "arc"], ["--target", "arc", "moving, fixed"]),
    (["--env", "mujoco"], ["--env", "mujoco", "physics"]),
    (["--preset", "huge"], ["--preset", "huge", "smoke"]),
    (["--total-frames", "0"], ["--total-frames", "0", ">= 1"]),
    (["--num-envs", "-2"], ["--num-envs", "-2", ">= 1"]),
    (["--seeds", "0"], ["--seeds", "0", ">= 1"]),
    (["--workers", "0"], ["--workers", "0", ">= 1"]),
    (["--lr", "0"], ["--lr", "0.0", "> 0"]),
    (["--gamma", "1.5"], ["--gamma", "1.5", "(0, 1]"]),
    (["--device", "tpu"], ["--device", "tpu", "cuda"]),
    (["--backend", "spark"], ["--backend", "spark", "ray"]),
    (["--address", "auto"], ["--address", "auto", "--backend ray"]),
    (["--num-envs", "3", "--frames-per-batch", "64"], ["--frames-per-batch", "64", "multiple of --num-envs"]),
])
def test_invalid_options_are_named(argv, words, capsys):
    with pytest.raises(SystemExit) as exc:
        _ppo_run().parse_args(["--out", "x", *argv])
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert all(w in err for w in words), err


def test_refusals_before_any_work(tmp_path):
    from qdsega_torch.runs.checkpoint import CheckpointError, save_checkpoint
    from qdsega_torch.runs.recipe_run import prepare_out_dir

    ppo = _ppo_run()

    def out_dir(argv):
        args = ppo.parse_args(argv)
        return args, prepare_out_dir(args.out, default_prefix="runs/torchrl_ppo", resume=bool(args.resume),
                                     overwrite=bool(args.overwrite))

    with pytest.raises(ValueError, match="--out .* is not writable"):
        out_dir(["--preset", "smoke", "--out", "/proc/no/such/run"])
    done = tmp_path / "done"
    done.mkdir()
    (done / "results.json").write_text("{}")
    with pytest.raises(FileExistsError, match="--resume"):
        out_dir(["--preset", "smoke", "--out", str(done)])
    with pytest.raises(FileNotFoundError, match="no checkpoint.pt"):
        out_dir(["--resume", str(tmp_path / "nothing")])
    # a truncated checkpoint, then one of another config: refused when the seed loads it, before training
    run = tmp_path / "run"
    run.mkdir()
    config = ppo.effective_config(ppo.parse_args(["--preset", "smoke", "--out", str(run)]))
    (run / "config.json").write_text(json.dumps({"preset": "smoke", "config": config}))
    save_checkpoint(run / "checkpoint.pt", {"iteration": 1}, config_fingerprint="someone-else")
    blob = (run / "checkpoint.pt").read_bytes()
    (run / "checkpoint.pt").write_bytes(blob[:-10])
    args, out = out_dir(["--resume", str(run), "--cache-dir", ""])
    with pytest.raises(CheckpointError, match="truncated or corrupt"):
        ppo.train_seed(args, args.seed, ppo.seed_dir(args, out, args.seed))
    (run / "checkpoint.pt").write_bytes(blob)
    with pytest.raises(CheckpointError, match="another config"):
        ppo.train_seed(args, args.seed, ppo.seed_dir(args, out, args.seed))


def test_resume_takes_saved_options(tmp_path):
    from qdsega_torch.runs.recipe_run import save_options

    ppo = _ppo_run()
    started = ppo.parse_args(["--preset", "smoke", "--reward", "adjusted", "--out", "x"])
    save_options(tmp_path, started)
    args = ppo.parse_args(["--resume", str(tmp_path)])
    assert ppo.effective_config(args) == ppo.effective_config(started) and args.out == str(tmp_path)


def test_cli_error_is_one_line():
    proc = subprocess.run([sys.executable, str(RECIPE), "--preset", "smoke", "--out", "/proc/no/such/run"],
                          cwd=REPO, capture_output=True, text=True, timeout=120)
    assert proc.returncode == 1 and proc.stderr.strip().splitlines()[-1].startswith("torchrl_ppo.py: error: --out")
    assert "Traceback" not in proc.stderr


# ============================================================================ checkpoint / resume, backends
FOUR = ["--preset", "smoke", "--total-frames", "256"]  # 4 iterations: a stop lands in the middle


def _without_run(path: Path) -> dict:
    results = json.loads(path.read_text())
    results.pop("run")
    return results


def _scalars(out: Path, tag: str) -> list[tuple[int, float]]:
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    acc = EventAccumulator(str(out))
    acc.Reload()
    return [(e.step, e.value) for e in acc.Scalars(tag)]


@pytest.fixture(scope="module")
def shared_cache(tmp_path_factory):
    return tmp_path_factory.mktemp("ppo_cache") / "transitions"


def _run(argv, timeout=400):
    proc = subprocess.run([sys.executable, str(RECIPE), *argv], cwd=REPO, capture_output=True, text=True,
                          timeout=timeout)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    return proc


@pytest.mark.slow
def test_stop_and_resume_equals_uninterrupted(tmp_path, shared_cache):
    import signal
    import time

    cache = ["--cache-dir", str(shared_cache)]
    _run([*FOUR, "--out", str(tmp_path / "full"), *cache])
    out = tmp_path / "stopped"
    proc = subprocess.Popen([sys.executable, str(RECIPE), *FOUR, "--out", str(out), *cache], cwd=REPO,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 300
    while not (out / "checkpoint.pt").exists():
        assert proc.poll() is None and time.monotonic() < deadline, "no checkpoint.pt appeared"
        time.sleep(0.05)
    proc.send_signal(signal.SIGTERM)
    stdout, stderr = proc.communicate(timeout=300)
    assert proc.returncode == 130, stdout[-2000:] + stderr[-2000:]
    assert f"--resume {out}" in stderr and not (out / "results.json").exists()
    # where it stopped: the checkpoint's iteration, inside the run (1 of 4 at least done, not all)
    from qdsega_torch.runs.checkpoint import load_checkpoint

    stopped_at = load_checkpoint(out / "checkpoint.pt", config_fingerprint=None)["iteration"]
    assert 1 <= stopped_at < 4
    # a plain rerun into the stopped folder is refused, --resume continues it
    from recipe_helpers import run_in_process

    refused = run_in_process(RECIPE.name, *FOUR, "--out", str(out))
    assert refused.returncode == 1 and "--resume" in refused.stderr
    resumed = _run(["--resume", str(out), *cache])
    assert f"resuming {out} at iteration {stopped_at} of 4" in resumed.stdout  # from the checkpoint, not before it
    assert _without_run(out / "results.json") == _without_run(tmp_path / "full" / "results.json")
    assert json.loads((out / "results.json").read_text())["run"]["resumed_at_iteration"] == stopped_at
    # TensorBoard: the same steps once each, with the same values
    for tag in ("train/reward", "train/loss_objective"):
        assert _scalars(out, tag) == _scalars(tmp_path / "full", tag)


@pytest.mark.slow
def test_ray_and_local_seeds_agree(tmp_path, shared_cache, smoke_run):
    pytest.importorskip("ray")
    cache = ["--cache-dir", str(shared_cache)]
    argv = ["--preset", "smoke", "--seeds", "2", *cache]
    _run([*argv, "--out", str(tmp_path / "local")])
    _run([*argv, "--backend", "ray", "--out", str(tmp_path / "ray")], timeout=600)
    local = _without_run(tmp_path / "local" / "results.json")
    assert local == _without_run(tmp_path / "ray" / "results.json")
    assert set(local["seeds"]) == {"0", "1"} and local["config"]["seeds"] == 2
    assert local["mean"]["physics"]["ahead"] == pytest.approx(
        sum(r["physics"]["ahead"] for r in local["seeds"].values()) / 2, abs=1e-4)
    # seed 0 of the two equals the single-seed smoke run
    single = _without_run(smoke_run[0] / "results.json")
    assert {k: single[k] for k in ("env_steps", "train", "physics", "model")} == local["seeds"]["0"]
    assert (tmp_path / "ray" / "seed-1" / "checkpoint.pt").exists()
    ray_run = json.loads((tmp_path / "ray" / "results.json").read_text())["run"]
    assert ray_run["backend"] == "ray"
