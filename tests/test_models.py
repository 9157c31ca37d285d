"""``envs.make_transition_model``: the recipes' ``--model`` names."""

import pytest

from envs import TRANSITION_MODELS, make_transition_model


def test_model_names():
    assert tuple(TRANSITION_MODELS) == ("physics", "quasi-static", "learned")  # the registry, in --help order


@pytest.mark.parametrize("kind", ["mujoco", "Physics", ""])
def test_unknown_model_names_the_option_and_the_choices(kind):
    with pytest.raises(ValueError, match=rf"--model '{kind}' is unknown; choose one of physics, quasi-static, learned"):
        make_transition_model(kind)


def test_physics_is_the_measured_transition_model_with_the_given_options(tmp_path):
    from envs.robot import RobotConfig
    from envs.transitions.measured_model import PostureTransitionModel

    config = RobotConfig()
    model = make_transition_model("physics", config=config, workers=1, cache_dir=tmp_path)
    try:
        assert isinstance(model, PostureTransitionModel)
        assert model.config is config and model.workers == 1 and model.cache_dir is not None
        assert str(tmp_path) in str(model.cache_dir)
    finally:
        model.close()


def test_quasi_static_ignores_the_measurement_options():
    pytest.importorskip("envs.transitions.quasi_static", reason="envs.transitions.quasi_static (the qs branch) is not merged yet")
    from envs.robot import RobotConfig

    config = RobotConfig()
    model = make_transition_model("quasi-static", config=config, cache_dir="/nonexistent", workers=7)
    assert model.kind == "quasi-static" and model.config == config
