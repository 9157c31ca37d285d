"""A smoke run of each recipe the docs quote numbers from, through its command line at the smallest
size its options allow: what it prints and writes has the documented shape and sensible values."""

import json
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def printed_json(stdout):
    """The JSON document a recipe prints (PyBullet prints its build time to stdout first)."""
    return json.loads(stdout[stdout.index("{"):])


def run(name, *args, timeout=600):
    proc = subprocess.run([sys.executable, str(ROOT / "recipes" / name), *map(str, args)], cwd=ROOT,
                          capture_output=True, text=True, timeout=timeout)
    assert proc.returncode == 0, f"{name} failed ({proc.returncode}):\n{proc.stdout[-3000:]}\n{proc.stderr[-3000:]}"
    return proc


@pytest.mark.slow
def test_ga_diagnostics_reports_its_four_measurements(tmp_path):
    out = tmp_path / "diag.json"
    proc = run("ga_diagnostics.py", "--experiments", "2", "--repeats", "2", "--generations", "2", "--json", out)
    result = json.loads(out.read_text())
    printed = dict(line.split(" ", 1) for line in proc.stdout.splitlines() if line[:2] in ("1_", "2_", "3_", "4_"))
    assert list(printed) == ["1_trajectories", "2_luck", "3_gait_gamma_0.7", "3_gait_gamma_0.95", "3_wave3_gamma_0.7",
                             "4_ga_steps"]
    assert all(json.loads(text) == result[name] for name, text in printed.items())  # the JSON is what was printed
    assert result["model"] == "quasi-static" and result["experiments"] == 2
    t = result["1_trajectories"]
    assert len(t["final_distance"]) == len(t["final_lateral_units"]) == len(t["final_yaw_deg"]) == 2
    assert all(0.0 <= d <= 60.0 for d in t["final_distance"]) and 0 <= t["reached"] <= 2
    assert -60.0 <= t["gain"]["mean"] <= 40.0  # gain = 40 - final distance
    luck = result["2_luck"]
    assert len(luck["per_population_mean"]) == len(luck["per_population_std"]) == 2
    assert all(s >= 0 for s in luck["per_population_std"])
    for gamma in (0.7, 0.95):
        g = result[f"3_gait_gamma_{gamma}"]
        assert g["gamma"] == gamma and all(0.0 <= s <= 1.0 for s in g["gait_share_of_steps"])
    steps = result["4_ga_steps"]
    assert len(steps["gain_by_generation"]) == 2
    assert 0.0 <= steps["path_postures_surviving_a_ga_step"]["mean"] <= 1.0
    assert steps["share_of_ga_steps_after_which_the_gain_fell"] in (0.0, 0.5, 1.0)  # 2 experiments x 1 step


@pytest.mark.slow
def test_calibrate_target_prints_the_configured_target_distance():
    from envs.task import TaskConfig

    result = printed_json(run("calibrate_target.py", timeout=300).stdout)
    # the default task: 40 units = the fastest gait's head progress in 100 physics steps (within 2 %)
    assert result["calibration"] == "fastest-gait" and result["matches_task_config"] is True
    assert TaskConfig().unit_m * 40 == pytest.approx(result["target_distance_m"], rel=0.02)
    assert result["target_distance_m"] == pytest.approx(TaskConfig().target_distance_m, abs=5e-4)
    assert result["unit_m"] == pytest.approx(result["target_distance_m"] / 40, abs=1e-6)
    old = printed_json(run("calibrate_target.py", "--calibration", "canonical-80", timeout=300).stdout)
    # today's calibration by name: the forward gait's head progress in 80 of 100 steps
    assert old["matches_task_config"] is True and old["gait"] == "forward" and old["steps"] == 80
    assert old["target_distance_m"] < old["head_progress_100_steps_m"] < 2 * old["target_distance_m"]
    assert TaskConfig.for_calibration("canonical-80").unit_m == pytest.approx(old["target_distance_m"] / 40, abs=2e-5)


@pytest.mark.slow
def test_benchmark_writes_the_printed_figures(tmp_path):
    out = tmp_path / "bench.json"
    proc = run("benchmark.py", "--only", "model_env", "--json", out)
    printed, written = printed_json(proc.stdout), json.loads(out.read_text())
    assert printed == written and list(written) == ["host", "model_env"]  # every run says where it ran
    assert written["host"]["cpus"] >= 1
    rates = written["model_env"]
    assert list(rates) == ["1", "64", "1024"]  # robot-steps/s at B robots
    assert all(1.0 < r < 1e9 for r in rates.values())
    assert "[benchmark] model_env: " in proc.stderr


@pytest.mark.slow
def test_fidelity_reports_both_models_per_gait(tmp_path):
    out = tmp_path / "fidelity.json"
    proc = run("fidelity.py", "--steps", "8", "--random-walks", "1", "--json", out, "--cache-dir", tmp_path / "cache")
    report = json.loads(out.read_text())
    for gait in ("forward", "turn_left", "turn_right"):
        for where in (report[gait], report["quasi_static"][gait]):
            assert where["position_error_m"] >= 0 and where["heading_error_deg"] >= 0
            assert where["heading_error_deg"] == pytest.approx(
                abs(where["heading_physics_deg"] - where["heading_model_deg"]), abs=0.05)
    assert report["forward"]["centre_distance_m"] > 0.01  # 8 steps of the forward gait move the robot
    assert "quasi-static model" in proc.stdout


@pytest.mark.slow
def test_fidelity_history_and_heading_write_their_reports(tmp_path):
    history = tmp_path / "history.json"
    proc = run("fidelity.py", "--history", "--steps", "2", "--history-orders", "1,2", "--history-heading-orders", "1",
               "--json", history)
    report = json.loads(history.read_text())
    assert report["heading_frame"] == "world" and report["orders"] == [1, 2] and report["heading_orders"] == [1]
    assert set(report["gaits"]["fastest"]) == {"order 1", "order 2", "order 1 at heading", "full physics"}
    assert report["gaits"]["fastest"]["order 2"] == report["gaits"]["fastest"]["full physics"]  # 2 steps: all of it
    assert "| fastest |" in proc.stdout
    heading = tmp_path / "heading.json"
    proc = run("fidelity.py", "--heading", "--steps", "1", "--heading-pairs", "1", "--oracle-episodes", "0",
               "--json", heading)
    report = json.loads(heading.read_text())
    assert set(report["gaits"]) == {"world", "body"} and report["pairs"]["pairs"] == 1
    assert "oracle_turns" not in report and "| 45 |" in proc.stdout


@pytest.mark.slow
def test_calibrate_quasi_static_prints_and_writes_the_fit(tmp_path):
    from envs.transitions.quasi_static import QuasiStaticConfig

    out = tmp_path / "calibration.json"
    proc = run("calibrate_quasi_static.py", "--steps", "20", "--json", out, timeout=300)
    result = json.loads(out.read_text())
    scale = result["displacement_scale"]
    assert f"displacement_scale = {scale:.4f}" in proc.stdout and f"wrote {out}" in proc.stdout
    assert 0.0 < scale <= 1.0 and result["steps"] == 20
    # the fit: sum r / sum r^2 of the geometric / physics distance ratios of the fitted gaits
    r = [result["distance_m"][g]["geometric"] / result["distance_m"][g]["physics"] for g in result["fit"]]
    assert scale == pytest.approx(sum(r) / sum(x * x for x in r), abs=1e-4)
    for g in result["fit"]:
        assert result["distance_m"][g]["quasi_static"] == pytest.approx(scale * result["distance_m"][g]["geometric"],
                                                                         rel=2e-3)
    assert result["quasi_static_config"]["displacement_scale"] == scale
    assert set(QuasiStaticConfig().__dataclass_fields__) == set(result["quasi_static_config"])
