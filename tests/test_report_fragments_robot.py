"""The robot and speed fragments render what their JSON says: a changed number in the input changes
the rendered row, a missing key is an error naming it, and the derived figures (a model's distance
from the recovered start, the units of a gait) follow from the inputs alone. Made-up JSON only."""

from __future__ import annotations

import copy
import math

import pytest

from qdsega_torch.reports.fragments import robot, speed

START = (-0.001, 0.0005)


def _seq(end, model_end, *, distance=None, heading_physics=0.0, heading_model=0.0, pct=5.0, err=0.5,
         denominator="centre_distance"):
    """A fidelity sequence walked from START: the physics distance follows from its end unless given."""
    d = math.hypot(end[0] - START[0], end[1] - START[1]) if distance is None else distance
    return {"physics_final_pose": [*end, 0.0], "model_final_pose": [*model_end, 0.0], "centre_distance_m": d,
            "headline_denominator": denominator, "position_error_pct": pct, "heading_physics_deg": heading_physics,
            "heading_model_deg": heading_model, "heading_error_deg": err}


def _walks(pct, err):
    return {"count": 2, "population": 10, "mean_position_error_pct": pct, "mean_heading_error_deg": err,
            "walks": [_seq((0.02, 0.03), (0.02, 0.02), denominator="head_path")]}


def _part(scale):
    """The gaits of one model: the model walks ``scale`` times the physics distance forward."""
    return {
        "forward": _seq((0.5, 0.0005), (START[0] + scale * 0.501, 0.0005)),
        "wave3": _seq((0.9, 0.0005), (START[0] + scale * 0.901, 0.0005)),
        "fastest": _seq((1.4, 0.0005), (START[0] + 0.01, 0.0005), pct=99.0),
        "turn_left": _seq((0.0, 0.003), (0.0, 0.003), heading_physics=100.0, heading_model=98.0,
                          denominator="head_path"),
        "turn_right": _seq((0.001, -0.002), (0.001, -0.002), heading_physics=-100.0, heading_model=-97.0,
                           denominator="head_path"),
        "random_walks": _walks(3.0, 4.0),
    }


@pytest.fixture
def fidelity():
    report = _part(1.1)
    report["quasi_static"] = {**_part(1.05), "config": {"displacement_scale": 0.4}, "random_walks": _walks(8.0, 6.0),
                              "pairs": {"pairs": 1234, "correlation": {"dx": 0.5, "dy": 0.1, "dyaw": 0.4},
                                        "stuck_agreement": 0.9, "stuck_reference": 0.05, "stuck_candidate": 0.1}}
    report["targets"] = {"position_error_pct_max": 10.0, "heading_error_deg_max": 10.0}
    report["targets_met"] = True
    report["robot_config"] = {"body_length": 0.5}
    return report


def test_the_shared_start_is_recovered_and_models_measured_from_it(fidelity):
    start = robot.shared_start(fidelity)
    assert start == pytest.approx(START, abs=1e-9)
    assert robot.model_distance_m(fidelity["quasi_static"]["wave3"], start) == pytest.approx(1.05 * 0.901, abs=1e-6)


def test_sequences_that_do_not_share_a_start_are_an_error(fidelity):
    fidelity["forward"]["centre_distance_m"] += 0.01
    with pytest.raises(ValueError, match="do not share one start"):
        robot.shared_start(fidelity)


def test_a_changed_distance_changes_the_rendered_row(fidelity):
    before = robot.robot_fidelity_quasi_static(fidelity)
    assert "| wave3 | 0.901 m, +0.0 deg | 0.946 m, +0.0 deg | 5.0% of distance |" in before
    changed = copy.deepcopy(fidelity)
    changed["quasi_static"]["wave3"]["model_final_pose"][0] += 0.1
    after = robot.robot_fidelity_quasi_static(changed)
    assert "| wave3 | 0.901 m, +0.0 deg | 1.046 m, +0.0 deg |" in after
    assert before.replace("0.946 m", "1.046 m") == after


def test_a_missing_key_raises_an_error_naming_it(fidelity):
    del fidelity["quasi_static"]["pairs"]["stuck_agreement"]
    with pytest.raises(KeyError, match=r"fidelity\.json: no 'stuck_agreement'"):
        robot.robot_qs_pairs(fidelity)
    del fidelity["turn_left"]
    with pytest.raises(KeyError, match="no 'turn_left'"):
        robot.robot_fidelity_measured(fidelity)


def test_finding_words_follow_the_numbers(fidelity):
    assert "holds; the model over-predicts" in robot.robot_fidelity_measured(fidelity)
    fidelity["targets_met"] = False
    fidelity["forward"]["model_final_pose"][0] = START[0] + 0.4
    assert "does not hold; the model under-predicts" in robot.robot_fidelity_measured(fidelity)
    summary = robot.robot_qs_summary(fidelity)
    units = 40 * 1.05 * 0.901 / fidelity["fastest"]["centre_distance_m"]
    assert f"gains {units:.1f} of those units: so on it the fixed task's 40 units are out of reach" in summary
    assert "leaves the forward gait at +5.0 %" in summary


def _gait(name, distance, qs, *, phase_map=(1, 0, 0), leg_cycle=(0, 1, 2)):
    return {"name": name, "phases": len(leg_cycle), "phase_map": list(phase_map), "leg_cycle": list(leg_cycle),
            "cycle": [[g] * 12 for g in leg_cycle], "physics": {"distance_m": distance, "yaw_deg": 0.5},
            "physics_model": {"distance_m": distance * 0.9}, "quasi_static": {"distance_m": qs}}


def test_the_gait_table_takes_the_quasi_static_walk_from_the_fidelity_report(fidelity):
    wave_physics = fidelity["wave3"]["centre_distance_m"]
    search = {"search": {"gaits": [_gait("w-a", wave_physics, 1.2), _gait("w-b", 0.8, 0.7, phase_map=(1, 1, 0))]},
              "summary": {"best": {"name": "w-a"}}}
    table = robot.robot_gait_search(search, fidelity, rows=("w-a", "w-b"), labels={}, twins={"w-a": "wave3"})
    assert f"| wave3, cycle 0 1 2, phase r mod 3 | 3 | **{wave_physics:.3f} m** |" in table
    assert "| 0.946 m | `000000000000/111111111111/222222222222` |" in table  # fidelity's walk, not the search's 1.2
    assert "| wave3, cycle 0 1 2, phase (r + s) mod 3 | 3 | 0.800 m | +0.5 deg | 0.720 m | 0.700 m* |" in table
    with pytest.raises(ValueError, match="not the same gait"):
        robot.robot_gait_search(search, fidelity, rows=("w-b",), labels={}, twins={"w-b": "wave3"})
    with pytest.raises(KeyError, match="no gait named 'w-c'"):
        robot.robot_gait_search(search, fidelity, rows=("w-c",), labels={}, twins={})


def test_on_policy_tables_show_missing_ratios_as_dashes():
    row = {"steps": 3, "forward_mae_mm": 1.234, "lateral_mae_mm": 0.5, "yaw_mae_deg": 0.25, "forward_bias_mm": -0.0,
           "forward_ratio": 0.5, "turn_ratio": None}
    report = {"errors": {"physics": {"g": {"all": row}}}}
    assert robot.on_policy_table(report, model="physics", group="g").splitlines()[-1] == \
        "| all | 3 | 1.23 | 0.50 | 0.25 | -0.00 | 0.50 | - |"
    report["errors"]["physics"]["g"]["all"]["steps"] = 4
    assert "| all | 4 |" in robot.on_policy_table(report, model="physics", group="g")
    with pytest.raises(KeyError, match="no 'errors.quasi-static'"):
        robot.on_policy_table(report, model="quasi-static", group="g")


def test_the_qlearning_table_and_the_schedule_follow_the_rates():
    cell = {"fast": 10_000_000, "baseline": 2_500_000, "ratio": 4.0}
    bench = {"qlearning": {"grid": {"fixed/progress": {"B=64,n=50": cell}},
                           "schedule_paper": {"fast": 10_000_000, "baseline": 2_000_000, "ratio": 5.0}, "reference": 66_000}}
    text = speed.speed_qlearning(bench, columns=("B=64,n=50",))
    assert "| fixed/progress | **10.00 M** vs 2.50 M (4.00x) |" in text
    assert "(1.2e10 agent-steps) takes about 20 min here, against 100 min" in text
    bench["qlearning"]["schedule_paper"]["fast"] = 5_000_000
    assert "takes about 40 min here" in speed.speed_qlearning(bench, columns=("B=64,n=50",))
    del bench["qlearning"]["reference"]
    with pytest.raises(KeyError, match=r"bench-qlearning-2core\.json: no 'reference'"):
        speed.speed_qlearning(bench, columns=("B=64,n=50",))
