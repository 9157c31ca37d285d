"""What the README promises of the recipes' runs, through their command lines: ``--overwrite``,
Ctrl-C, resume (with changed run-only options, under Ray, ``ga_ablation``), ``--dry-run``'s cost,
``--replot``.

The runs train on the quasi-static model (no PyBullet measurement) at the smallest sizes, without the
in-context correction (its physics episodes are no subject here: it runs after training, and
tests/test_recipes.py's smoke runs and quasi-static run keep it), so a run takes seconds; the final
physics replay still runs. Where a run is stopped, the checkpoint it
left says how many generations were done, and the resumed run must say it starts there and end
with the uninterrupted run's results.
"""

import json
import os
import shlex
import signal
import subprocess
import time
from pathlib import Path

import pytest

from qdsega_torch.runs.checkpoint import load_checkpoint
from recipe_helpers import ROOT, recipe_cmd, run_in_process, run_recipe, without_run

QS = ["--preset", "smoke", "--model", "quasi-static", "--experiments", "1", "--generations", "3",
      "--population", "6", "--trials", "60", "--cache-dir", "", "--correction-rounds", "0"]
"""fixed_target.py in seconds: 2 methods x 3 generations, no correction (the smoke preset's 1 round of physics
episodes per experiment and method cost twice the rest of the run)."""
GENERATIONS = 2 * 3
ABLATION = ["--preset", "smoke", "--variants", "paper-ga", "fresh-q", "--experiments", "2", "--generations", "6",
            "--population", "6", "--trials", "60", "--seed", "5"]  # seed 5: not the default, so resume must know it


def generations_done(out):
    """Generations the checkpoint in ``out`` holds, per configuration (what a resume starts from)."""
    state = load_checkpoint(Path(out) / "checkpoint.pt", config_fingerprint=None)
    return {name: [h["generation"] for h in c["history"]] for name, c in state["configs"].items()}


def stop(name, out, *args, sig=signal.SIGTERM, group=False):
    """Start recipe ``name`` into ``out``, send ``sig`` once its first checkpoint exists (to its whole
    process group with ``group``, as Ctrl-C in a terminal does) and wait for it to stop. Returns its
    stderr and the generations its checkpoint holds."""
    proc = subprocess.Popen(recipe_cmd(name, *args, "--out", out), cwd=ROOT, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, start_new_session=group)
    deadline = time.time() + 300
    while not (out / "checkpoint.pt").exists():
        assert proc.poll() is None and time.time() < deadline, "no checkpoint.pt appeared"
        time.sleep(0.02)
    if group:
        os.killpg(proc.pid, sig)
    else:
        proc.send_signal(sig)
    _, err = proc.communicate(timeout=300)
    assert proc.returncode == 130, (proc.returncode, err[-3000:])
    assert f"{signal.Signals(sig).name}: stopped; the last checkpoint is {out / 'checkpoint.pt'}" in err
    assert not (out / "results.json").exists()
    done = generations_done(out)
    for history in done.values():  # whole generations, in order, none twice
        assert history == list(range(1, len(history) + 1))
    return err, done


def resume_line(stderr):
    (line,) = [ln for ln in stderr.splitlines() if ln.startswith("Resume with: ")]
    words = shlex.split(line[len("Resume with: "):])
    assert words[-2] == "--resume" and len(words) == 4, words  # interpreter, script, --resume DIR: nothing else
    return words


def resume(words, out, done, *extra, check=True):
    """Run the printed resume command (plus ``extra``); it must say it starts where the checkpoint stopped.
    Without ``check`` (a resume that must be refused before any work) it runs in this process."""
    if not check:
        return run_in_process(Path(words[1]).name, *words[2:], *extra)
    proc = subprocess.run([*words, *map(str, extra)], cwd=ROOT, capture_output=True, text=True, timeout=400)
    assert proc.returncode == 0, f"{proc.stdout[-3000:]}\n{proc.stderr[-3000:]}"
    total = sum(len(h) for h in done.values())
    assert f"resuming {out} ({total} generations done)" in proc.stdout
    return proc


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    """An uninterrupted fixed_target run (seed 0)."""
    out = tmp_path_factory.mktemp("reference") / "run"
    run_recipe("fixed_target.py", *QS, "--out", out)
    return out


@pytest.mark.slow
def test_overwrite_replaces_the_run(tmp_path, reference):
    out = tmp_path / "run"
    run_recipe("fixed_target.py", *QS, "--seed", "1", "--out", out)
    (out / "stale.txt").write_text("left by the old run")
    seed1 = without_run(out / "results.json")
    refused = run_in_process("fixed_target.py", *QS, "--out", out)
    assert refused.returncode == 1 and "--overwrite to replace it" in refused.stderr
    run_recipe("fixed_target.py", *QS, "--out", out, "--overwrite")
    assert not (out / "stale.txt").exists()  # the old folder's content is gone ...
    assert json.loads((out / "options.json").read_text())["seed"] == 0  # ... its options replaced
    assert without_run(out / "results.json") == without_run(reference / "results.json") != seed1
    # the TensorBoard runs hold the new run's event files only, as many as a fresh run writes (no old ones beside)
    for method in ("conventional", "proposed"):
        events = [len(list((where / "tb" / "quasi-static" / method).glob("events.out.tfevents.*")))
                  for where in (out, reference)]
        assert events[0] == events[1] >= 1


@pytest.mark.slow
def test_ctrl_c_stops_at_a_checkpoint_and_the_resumed_run_ends_as_an_uninterrupted_one(tmp_path, reference):
    out = tmp_path / "run"
    err, done = stop("fixed_target.py", out, *QS, sig=signal.SIGINT, group=True)
    assert 1 <= sum(len(h) for h in done.values()) < GENERATIONS  # stopped inside the run, not after it
    resume(resume_line(err), out, done)
    assert without_run(out / "results.json") == without_run(reference / "results.json")


@pytest.mark.slow
def test_resume_takes_changed_run_only_options_and_refuses_others(tmp_path, reference):
    out = tmp_path / "run"
    err, done = stop("fixed_target.py", out, *QS)
    words = resume_line(err)
    before = (out / "checkpoint.pt").read_bytes()
    for option, value, saved in (("--seed", "1", "0"), ("--pm", "0.3", "0.2"), ("--generations", "4", "3")):
        refused = resume(words, out, done, option, value, check=False)
        assert refused.returncode == 1, refused.stderr[-2000:]
        assert f"{option} {value} disagrees with the resumed run's {saved}" in refused.stderr
        assert (out / "checkpoint.pt").read_bytes() == before  # a refusal leaves the run as it was
    resume(words, out, done, "--workers", "2", "--cache-dir", str(tmp_path / "cache"))
    assert without_run(out / "results.json") == without_run(reference / "results.json")
    assert json.loads((out / "options.json").read_text())["workers"] is None  # the saved options stay the run's


@pytest.mark.slow
def test_resume_under_ray_ends_as_the_local_run(tmp_path, reference):
    pytest.importorskip("ray", reason="Ray is not installed (pip install .[ray])")
    out = tmp_path / "run"
    err, done = stop("fixed_target.py", out, *QS)
    env = {k: v for k, v in os.environ.items() if k != "RAY_ADDRESS"}  # a fresh local instance, stopped at the end
    proc = subprocess.run([*resume_line(err), "--backend", "ray"], cwd=ROOT, capture_output=True, text=True,
                          timeout=600, env=env)
    assert proc.returncode == 0, f"{proc.stdout[-3000:]}\n{proc.stderr[-3000:]}"
    assert f"resuming {out} ({sum(len(h) for h in done.values())} generations done)" in proc.stdout
    results = json.loads((out / "results.json").read_text())
    assert results["run"]["backend"] == "ray"
    # the method the local run had not finished trained on Ray; one it had finished was not redone
    finished = [m for m, h in done.items() if len(h) == 3]
    assert all(not results["run"]["ray"][m] for m in finished)
    assert any(results["run"]["ray"][m] for m in ("conventional", "proposed") if m not in finished)
    assert without_run(out / "results.json") == without_run(reference / "results.json")


@pytest.mark.slow
def test_ga_ablation_resumes_with_its_printed_line(tmp_path):
    full = tmp_path / "full"
    run_recipe("ga_ablation.py", *ABLATION, "--out", full)
    out = tmp_path / "stopped"
    err, done = stop("ga_ablation.py", out, *ABLATION)
    assert sum(len(h) for h in done.values()) >= 1
    resume(resume_line(err), out, done)
    assert without_run(out / "results.json") == without_run(full / "results.json")


@pytest.mark.slow
def test_replot_redraws_the_figure_from_results_json(reference):
    figure = reference / "fig2.png"
    drawn, results = figure.read_bytes(), (reference / "results.json").read_bytes()
    figure.unlink()
    proc = run_recipe("fixed_target.py", "--replot", reference, timeout=120)
    assert f"wrote {figure}" in proc.stdout
    assert figure.read_bytes() == drawn  # the same figure, from the results alone
    assert (reference / "results.json").read_bytes() == results


@pytest.mark.slow
def test_replot_draws_what_results_json_says(tmp_path, reference):
    # a copy whose results say otherwise: the figure follows the results, not the run's state
    other = tmp_path / "other"
    other.mkdir()
    data = json.loads((reference / "results.json").read_text())
    for curve in data["fig2"]["methods"].values():
        curve["mean_curve"] = [40.0 - g for g in curve["mean_curve"]]
    (other / "results.json").write_text(json.dumps(data))
    run_recipe("fixed_target.py", "--replot", other, timeout=120)
    assert (other / "fig2.png").read_bytes() != (reference / "fig2.png").read_bytes()
    assert sorted(p.name for p in other.iterdir()) == ["fig2.png", "results.json"]  # nothing else written


# ----------------------------------------------------------------------------- the cost printed first
def printed_cost(stdout, preset, model):
    (line,) = [ln for ln in stdout.splitlines() if ln.startswith(f"{preset} preset on the {model} model: ")]
    blob = line.split("estimated cost ", 1)[1]
    return json.loads(blob[: blob.rindex("}") + 1])


def check_learn_hours(cost):
    rate = cost["measured_agent_steps_per_s"]
    assert 1e4 < rate < 1e10  # a Q-learning rate this kernel can have (agent-steps/s), measured now
    assert cost["learn_hours"] == pytest.approx(cost["agent_steps"] / rate / 3600, abs=0.006)


def dry_run(name, *args):
    """``recipes/<name> args`` (with ``--dry-run``) in this process: it prints and returns before any work."""
    proc = run_in_process(name, *args)
    assert proc.returncode == 0, proc.stderr[-3000:]
    return proc


def test_dry_run_prints_the_paper_cost_and_does_nothing_else(tmp_path):
    out = tmp_path / "never"
    proc = dry_run("fixed_target.py", "--preset", "paper", "--dry-run", "--out", out)
    cost = printed_cost(proc.stdout, "paper", "physics")
    # 2 methods x 100 experiments x 200 generations x 3,000 trials x 100 steps
    assert cost["agent_steps"] == 2 * 100 * 200 * 3000 * 100
    # 100 x (generation 1 shared + 2 methods x 199) experiment-generations of 0.873 x 50^2 new pairs at 81
    # pairs per CPU-second (both measured on the 4 x 10 physics run, as the physics-protocol-cost fragment)
    assert cost["measure_core_hours"] == round(100 * (1 + 2 * 199) * 0.873 * 2500 / 81 / 3600, 1) == 298.6
    assert cost["physics_eval_core_hours"] == round(2 * 100 * 1 * 100 * 0.02 / 3600, 2)
    check_learn_hours(cost)
    assert "dry run: 2 methods x 100 experiments x 200 generations (n = 50, 3000 trials); nothing was run" in proc.stdout
    assert not out.exists()


def test_dry_run_cost_follows_the_options(tmp_path):
    proc = dry_run("moving_target.py", "--preset", "reproduce", "--experiments", "10", "--generations", "20",
                   "--model", "quasi-static", "--dry-run", "--out", tmp_path / "never")
    cost = printed_cost(proc.stdout, "reproduce", "quasi-static")
    # 4 configurations of the paper + the target-aware one, 2 evaluation episodes of 100 steps at 0.02 s
    assert cost["agent_steps"] == 5 * 10 * 20 * 3000 * 100
    assert cost["physics_eval_core_hours"] == round(5 * 10 * 2 * 100 * 0.02 / 3600, 2)
    assert "measure_core_hours" not in cost  # the quasi-static model measures nothing
    check_learn_hours(cost)
    fewer = printed_cost(dry_run("moving_target.py", "--preset", "smoke", "--no-target-aware", "--population", "10",
                                 "--model", "physics", "--dry-run", "--out", tmp_path / "never").stdout,
                         "smoke", "physics")
    assert fewer["agent_steps"] == 4 * 1 * 2 * 100 * 100  # the smoke preset: 1 experiment x 2 generations x 100
    assert fewer["measure_core_hours"] == round(1 * (1 + 4 * 1) * 0.873 * 100 / 81 / 3600, 1)
    assert not (tmp_path / "never").exists()
