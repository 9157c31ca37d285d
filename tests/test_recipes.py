"""The recipes end to end: outputs, determinism, interrupt-and-resume, refusals, validation."""

import json
import shlex
import signal
import subprocess
import sys
import time

import pytest
from recipe_helpers import MOVING_MECHANICS, RECIPES, ROOT, run_in_process, run_recipe, without_run

FAST = ["--experiments", "1", "--generations", "3", "--population", "6", "--trials", "60", "--episodes", "1"]
"""The smoke preset made smaller, for the refusals: the default model (physics) and the correction kept."""


def stopped_at(out):
    """Where the run in ``out`` stopped, as its resume prints it: the checkpoint's generations (QDSEGA
    recipes: whole generations, in order, none twice) or PPO iteration."""
    from qdsega_torch.runs.checkpoint import load_checkpoint

    state = load_checkpoint(out / "checkpoint.pt", config_fingerprint=None)
    if "iteration" in state:  # torchrl_ppo
        assert state["iteration"] >= 1
        return f"at iteration {state['iteration']} of"
    histories = [[h["generation"] for h in c["history"]] for c in state["configs"].values()]
    assert all(h == list(range(1, len(h) + 1)) for h in histories), histories
    assert sum(map(len, histories)) >= 1
    return f"({sum(map(len, histories))} generations done)"


def start_and_stop(name, out, *args, sig=signal.SIGTERM):
    """Start recipe ``name`` into ``out``, send ``sig`` once its first checkpoint exists; returns its stderr
    and where it stopped (:func:`stopped_at`)."""
    proc = subprocess.Popen([sys.executable, str(RECIPES / name), *map(str, args), "--out", str(out)], cwd=ROOT,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.time() + 300
    while not (out / "checkpoint.pt").exists():
        assert proc.poll() is None and time.time() < deadline, "no checkpoint.pt appeared"
        time.sleep(0.05)
    proc.send_signal(sig)
    _, err = proc.communicate(timeout=300)
    assert proc.returncode in (130, -signal.SIGKILL), (proc.returncode, err[-2000:])
    assert not (out / "results.json").exists()
    return err, stopped_at(out)


def run_printed_resume_line(stderr, out, where):
    """Run exactly the ``Resume with: ...`` command a stopped recipe printed (from the repository root);
    it must say it continues ``out`` from where the checkpoint stopped (``where``: :func:`stopped_at`)."""
    (line,) = [ln for ln in stderr.splitlines() if ln.startswith("Resume with: ")]
    words = shlex.split(line[len("Resume with: "):])
    assert "--resume" in words and len(words) == 4, words  # interpreter, script, --resume DIR: nothing else
    proc = subprocess.run(words, cwd=ROOT, capture_output=True, text=True, timeout=400)
    assert proc.returncode == 0, f"{line}\n{proc.stdout[-3000:]}\n{proc.stderr[-3000:]}"
    assert f"resuming {out} {where}" in proc.stdout
    return proc


@pytest.fixture(scope="module")
def cache(tmp_path_factory):
    return tmp_path_factory.mktemp("transition-cache")


@pytest.fixture(scope="module")
def smoke_run(tmp_path_factory, cache):
    out = tmp_path_factory.mktemp("smoke") / "run"
    # the paper's four configurations as a user's smoke run trains them (physics, the correction round, video);
    # the target-aware one's run and report: tests/test_target_side.py, tests/test_target_aware.py
    proc = run_recipe("moving_target.py", "--preset", "smoke", "--no-target-aware", "--out", out, "--cache-dir", cache,
                      "--video")
    return out, proc


@pytest.mark.slow
def test_moving_target_smoke_outputs(smoke_run):
    out, proc = smoke_run
    results = json.loads((out / "results.json").read_text())
    assert set(results) >= {"preset", "config", "paper", "configs", "run"}
    assert results["preset"] == "smoke"
    # the default model: trained and evaluated in physics
    assert results["model"] == results["config"]["model"] == "physics" and results["evaluation_model"] == "physics"
    for method in ("conventional", "proposed"):
        for column in ("without_adjustment", "with_adjustment"):
            r = results["configs"][method][column]
            for where in (r, r["model"]):
                assert abs(where["left"] + where["ahead"] + where["right"] - 100.0) < 0.1
                assert 0.0 <= where["max_gain"] <= 60.0
    assert "Table 1" in (out / "results.md").read_text() and "Table 1" in proc.stdout
    # results.md is results.json rendered; on the default path the posture-only optimum's search is found
    from qdsega_torch.evaluation.measures import EPISODE_YAW_DEG
    from qdsega_torch.stats.moving_target_tables import POSTURE_OPTIMUM_SEARCHES, results_markdown

    assert results["posture_optimum"]["source"] == POSTURE_OPTIMUM_SEARCHES[0]
    assert (out / "results.md").read_text() == results_markdown(results, episode_yaw_deg=EPISODE_YAW_DEG) + "\n"
    assert (out / "results.md").read_text().count("reference: posture-only optimum [ours]") == 2
    assert (out / "trajectories-proposed-with_adjustment.png").stat().st_size > 1000
    assert (out / "episode-proposed-with_adjustment.gif").exists()
    # the run's config rebuilds the task it was made with
    from envs.task import TaskConfig, default_task

    config = json.loads((out / "config.json").read_text())
    assert TaskConfig(**config["task"]) == default_task("moving") == TaskConfig()
    assert config["calibration"] == "fastest-gait"  # the unit the moving target's path was chosen in
    assert config["task"]["moving_path"] == "sweep"


@pytest.mark.slow
def test_moving_target_tensorboard_tags(smoke_run):
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    out, _ = smoke_run
    acc = EventAccumulator(str(out / "tb" / "physics" / "proposed-with_adjustment"), size_guidance={"images": 0})
    acc.Reload()
    tags = acc.Tags()
    for tag in ("gain/mean", "fitness/mean", "diversity/unique_postures", "training/ahead_share",
                "qlearning/temperature_last_trial", "transitions/cache_hit_rate", "eval/physics/ahead",
                "eval/model/ahead", "eval/physics/max_gain"):
        assert tag in tags["scalars"], tag
    assert "fitness" in tags["histograms"] and "q_values" in tags["histograms"]
    assert "eval/trajectories_physics" in tags["images"]
    steps = [e.step for e in acc.Scalars("gain/mean")]
    assert steps == sorted(set(steps)) == [1, 2]


@pytest.mark.slow
def test_same_seed_same_results_and_printed_resume_line_after_sigterm_and_kill(tmp_path, moving_mechanics_run):
    """Two runs of one seed, each stopped and resumed, end equal to an uninterrupted one: the resume is
    exact, and so is the seed (a run that drew differently would differ from ``ref`` too)."""
    ref = moving_mechanics_run
    results = json.loads((ref / "results.json").read_text())
    # trained on the model asked for, evaluated in physics (the default model: test_moving_target_smoke_outputs)
    assert results["model"] == results["config"]["model"] == "quasi-static"
    assert results["evaluation_model"] == "physics"

    # SIGTERM: the recipe prints how to resume; that line, run exactly as printed, finishes the run
    # (with the saved options: the quasi-static model, no correction; results.json says so and equals ref's)
    term = tmp_path / "term"
    err, where = start_and_stop("moving_target.py", term, *MOVING_MECHANICS)
    run_printed_resume_line(err, term, where)
    assert without_run(term / "results.json") == without_run(ref / "results.json")
    # SIGKILL: nothing printed; --resume DIR alone continues from the last checkpoint
    kill = tmp_path / "kill"
    _, where = start_and_stop("moving_target.py", kill, *MOVING_MECHANICS, sig=signal.SIGKILL)
    assert f"resuming {kill} {where}" in run_recipe("moving_target.py", "--resume", kill).stdout
    assert without_run(kill / "results.json") == without_run(ref / "results.json")


@pytest.mark.slow
def test_corrupt_checkpoint_and_existing_run_are_refused(tmp_path, cache):
    out = tmp_path / "run"
    proc = subprocess.Popen([sys.executable, str(RECIPES / "moving_target.py"), "--preset", "smoke", *FAST,
                             "--out", str(out), "--cache-dir", str(cache)], cwd=ROOT,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    while not (out / "checkpoint.pt").exists() and proc.poll() is None:
        time.sleep(0.05)
    proc.send_signal(signal.SIGKILL)
    proc.communicate()
    # a second run into the same folder is refused
    refused = run_in_process("moving_target.py", "--preset", "smoke", *FAST, "--out", out)
    assert refused.returncode != 0 and "--resume" in refused.stderr and "--overwrite" in refused.stderr
    # other options than the saved ones: refused, naming the option
    other = run_in_process("moving_target.py", "--preset", "smoke", *FAST[:-2], "--episodes", "2", "--resume", out)
    assert other.returncode == 1 and "--episodes 2 disagrees with the resumed run's 1" in other.stderr
    # a folder without its options (a run from before they were saved): the checkpoint's fingerprint refuses
    (out / "options.json").rename(out / "options.json.bak")
    other = run_in_process("moving_target.py", "--preset", "smoke", *FAST[:-2], "--episodes", "2", "--resume", out)
    assert other.returncode != 0 and "another config" in other.stderr and "checkpoint.pt" in other.stderr
    (out / "options.json.bak").rename(out / "options.json")
    # a truncated checkpoint: refused and left alone
    ckpt = out / "checkpoint.pt"
    blob = ckpt.read_bytes()
    ckpt.write_bytes(blob[: len(blob) // 2])
    bad = run_in_process("moving_target.py", "--preset", "smoke", *FAST, "--resume", out)
    assert bad.returncode != 0 and "truncated or corrupt" in bad.stderr and str(ckpt) in bad.stderr
    assert ckpt.read_bytes() == blob[: len(blob) // 2]


@pytest.mark.parametrize("args,message", [
    (["--preset", "huge"], "--preset 'huge' is unknown"),
    (["--generations", "0"], "--generations must be an integer >= 1, got 0"),
    (["--workers", "0"], "--workers must be >= 1"),
    (["--backend", "mpi"], "--backend 'mpi' is unknown"),
    (["--device", "tpu"], "--device must be cpu or cuda"),
    (["--k-sim", "13"], "--k-sim must be an integer in 0..12, got 13"),
    (["--pm", "-0.1"], "--pm must be a probability in [0, 1], got -0.1"),
    (["--population", "1"], "--population must be an integer in 2..16777216"),
    (["--model", "mujoco"], "--model 'mujoco' is unknown; choose one of physics, quasi-static"),
    (["--address", "auto"], "--address auto is only used with --backend ray"),
    (["--survival", "best"], "unknown --survival 'best'; valid choices: generational, best-controller"),
    (["--state", "pose"], "--state"),
])
@pytest.mark.parametrize("recipe", ["moving_target", "fixed_target"])
def test_qdsega_recipes_validate_options_before_work(recipe, args, message, tmp_path):
    proc = run_in_process(f"{recipe}.py", *args, "--out", tmp_path / "x")
    assert proc.returncode == 1 and message in proc.stderr
    assert not (tmp_path / "x").exists()


def dry_run_line(*args) -> str:
    """The line of ``moving_target.py --dry-run`` that says what would run."""
    proc = run_in_process("moving_target.py", *args, "--dry-run")
    assert proc.returncode == 0, proc.stderr[-3000:]
    (line,) = [ln for ln in proc.stdout.splitlines() if ln.startswith("dry run: ")]
    return proc.stdout.splitlines()[0] + "\n" + line


def test_moving_target_presets_pick_their_model_and_sizes():
    """``reproduce`` is Tables 1-2 at 16 x 100 on the learned model; ``default`` the paper's per-generation
    size in physics; an explicit --model wins; the target-aware configuration runs unless refused."""
    reproduce = dry_run_line("--preset", "reproduce")
    assert reproduce.startswith("reproduce preset on the learned model: ")
    assert ("dry run: 5 configurations x 16 experiments x 100 generations (n = 50, 3000 trials, 2 evaluation "
            "episodes)") in reproduce
    default = dry_run_line()
    assert default.startswith("default preset on the physics model: ") and "(n = 50, 3000 trials," in default
    assert dry_run_line("--preset", "reproduce", "--model", "physics").startswith("reproduce preset on the physics")
    assert "dry run: 4 configurations" in dry_run_line("--no-target-aware")


def test_the_target_aware_configuration_alone_sees_the_target():
    from qdsega_torch.runs.options import preset_values
    from qdsega_torch.runs.run_args import EXTENSION, QDSEGARunArgs, table_configs

    args = QDSEGARunArgs()
    values = preset_values(args, {"default": dict(experiments=2, generations=3, population=50, trials=3000)})
    configs = table_configs(args, values, target_aware=True)
    assert list(configs) == ["conventional/without_adjustment", "conventional/with_adjustment",
                             "proposed/without_adjustment", "proposed/with_adjustment", EXTENSION]
    assert configs[EXTENSION].state == "posture+target"
    assert all(c.state == "posture" for n, c in configs.items() if n != EXTENSION)
    assert EXTENSION not in table_configs(args, values, target_aware=False)


@pytest.mark.parametrize("recipe", ["moving_target.py", "fixed_target.py"])
def test_a_bad_option_is_one_line(recipe, tmp_path):
    proc = run_recipe(recipe, "--backend", "mpi", "--out", tmp_path / "x", check=False, timeout=120)
    assert proc.returncode == 1 and "Traceback" not in proc.stderr
    assert proc.stderr.strip().splitlines()[-1] == f"{recipe}: error: --backend 'mpi' is unknown; choose local or ray"


def test_unwritable_out_is_refused(tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("not a folder")
    proc = run_recipe("moving_target.py", "--preset", "smoke", "--out", blocker / "sub", check=False, timeout=120)
    assert proc.returncode != 0 and "not writable" in proc.stderr


@pytest.mark.slow
def test_fixed_target_smoke_outputs(tmp_path, cache):
    """The smoke preset as a user runs it: trained and evaluated in physics, with the correction round. (Its
    stop and printed resume line: tests/test_recipe_behaviour.py, on the quasi-static model, and the
    physics model's stop and resume under Ray: tests/test_ray_backend.py's shard kill.)"""
    out = tmp_path / "fixed"
    run_recipe("fixed_target.py", "--preset", "smoke", "--out", out, "--cache-dir", cache)
    results = json.loads((out / "results.json").read_text())
    assert set(results) >= {"preset", "model", "config", "methods", "comparison", "run"}
    assert results["model"] == "physics" and results["evaluation_model"] == "physics"
    for method in ("conventional", "proposed"):
        m = results["methods"][method]
        assert len(m["gain_curve"]) == 3 and len(m["final_physics_gain"]) == 2
        assert m["paper_generations_to_38"] in (108.5, 56.2)
    assert (out / "fig2.png").stat().st_size > 1000
    assert (out / "tb" / "physics" / "proposed").is_dir()


@pytest.mark.slow
def test_torchrl_ppo_printed_resume_line(tmp_path):
    # 4 iterations, on the quasi-static model (no PyBullet measurement: the printed line is the subject; the
    # physics model's stop and resume: tests/test_torchrl_ppo.py::test_stop_and_resume_equals_uninterrupted)
    four = ["--preset", "smoke", "--total-frames", "256", "--model", "quasi-static", "--cache-dir", ""]
    run_recipe("torchrl_ppo.py", *four, "--out", tmp_path / "full")
    stopped = tmp_path / "stopped"
    err, where = start_and_stop("torchrl_ppo.py", stopped, *four)
    run_printed_resume_line(err, stopped, where)
    assert without_run(stopped / "results.json") == without_run(tmp_path / "full" / "results.json")
    assert json.loads((stopped / "results.json").read_text())["config"]["model"] == "quasi-static"


@pytest.mark.slow
def test_quasi_static_results_say_so(tmp_path):
    pytest.importorskip("envs.transitions.quasi_static", reason="envs.transitions.quasi_static (the qs branch) is not merged yet")
    out = tmp_path / "qs"
    proc = run_recipe("fixed_target.py", "--preset", "smoke", "--model", "quasi-static", "--out", out,
                      "--cache-dir", "", "--experiments", "1", "--generations", "2", "--population", "6",
                      "--trials", "60")  # the smoke preset's correction round kept: 1 experiment halves its physics
    assert "final mean gain (quasi-static)" in proc.stdout
    results = json.loads((out / "results.json").read_text())
    assert results["model"] == results["config"]["model"] == "quasi-static"
    assert results["evaluation_model"] == "physics"  # the final replay stays physics
    assert (out / "tb" / "quasi-static" / "proposed").is_dir() and not (out / "tb" / "physics").exists()
    assert results["run"]["transitions"]["kind"] == "quasi-static"
    assert len(results["methods"]["proposed"]["final_physics_gain"]) == 1  # one replay per experiment
    assert "correction" in results["methods"]["proposed"]  # corrected in physics, the tb folder still quasi-static
    assert json.loads((out / "options.json").read_text())["model"] == "quasi-static"
