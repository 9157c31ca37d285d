"""``--correction-rounds`` defaults to the preset's: 1 in ``smoke`` (it checks that the correction runs),
3 in every other preset (their results unchanged); given, it wins; a resumed run keeps its saved rounds."""

from __future__ import annotations

import importlib
import sys
from pathlib import Path

import pytest

from qdsega_torch.runs.options import CORRECTION_ROUNDS, preset_correction_rounds
from qdsega_torch.runs.recipe_run import save_options

ROOT = Path(__file__).resolve().parents[1]


def _recipe(name: str):
    sys.path.insert(0, str(ROOT))
    try:
        return importlib.import_module(f"recipes.{name}")
    finally:
        sys.path.remove(str(ROOT))


@pytest.mark.parametrize("name", ["fixed_target", "moving_target"])
def test_the_preset_sets_the_rounds_unless_given(name):
    recipe = _recipe(name)
    assert CORRECTION_ROUNDS == 3 and preset_correction_rounds("smoke") == 1 and preset_correction_rounds("reproduce") == 0
    expected = {"smoke": 1, "reproduce": 0}
    for preset in recipe.PRESETS:
        args = recipe.parse_args(["--preset", preset, "--model", "quasi-static"])
        assert args.correction_rounds is None  # not given
        config = recipe.effective_config(args).to_dict()
        assert config["correction"]["rounds"] == args.correction_rounds == expected.get(preset, 3), preset
        assert "correction_rounds" not in config  # the preset's sizes alone are spread into the config
        given = recipe.parse_args(["--preset", preset, "--model", "quasi-static", "--correction-rounds", "2"])
        assert recipe.effective_config(given).correction_rounds == 2


def test_a_resumed_run_keeps_its_saved_rounds(tmp_path):
    recipe = _recipe("fixed_target")
    old = recipe.parse_args(["--preset", "smoke", "--model", "quasi-static", "--correction-rounds", "3"])
    save_options(tmp_path, old)  # e.g. a smoke run from before the preset set the rounds
    resumed = recipe.parse_args(["--resume", str(tmp_path)])
    assert recipe.effective_config(resumed).correction_rounds == 3
    with pytest.raises(ValueError, match="--correction-rounds 1 disagrees"):
        recipe.parse_args(["--resume", str(tmp_path), "--correction-rounds", "1"])


def test_help_says_where_the_default_comes_from(capsys):
    recipe = _recipe("fixed_target")
    with pytest.raises(SystemExit):
        recipe.parse_args(["--help"])
    text = " ".join(capsys.readouterr().out.replace("│", " ").split())
    assert "Default: the preset's, 1 for ``smoke``" in text and "3 for every other" in text
