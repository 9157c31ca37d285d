"""Recipe plumbing: the tyro option parser, saving a run's options and taking them back on --resume."""

from __future__ import annotations

import json
import shlex
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import ClassVar

import pytest

from qdsega_torch.runs.recipe_run import load_options, parse_dataclass_args, resume_command, save_options


@dataclass
class Opts:
    """Options of a toy recipe (``None`` = the preset's value)."""

    RUN_ONLY: ClassVar[tuple[str, ...]] = ("workers", "video")

    preset: str = "default"
    """Sizes: ``default`` or ``smoke``."""
    trials: int | None = None
    """Q-learning trials per generation."""
    k_sim: int = 4
    """Genes a mate shares."""
    pc: float = 0.5
    """Crossover probability."""
    cache_dir: str | None = "/tmp/cache"
    """Transition cache ('' to disable)."""
    workers: int | None = None
    """Measuring processes."""
    video: bool = False
    """Record a video."""
    deterministic: bool = False
    """Only deterministic kernels."""
    out: str | None = None
    """Output folder."""
    resume: str | None = None
    """Continue this run."""
    overwrite: bool = False
    """Replace a run."""


def parse(*argv, **kw):
    return parse_dataclass_args(Opts, list(argv), description="toy", **kw)


def test_options_are_named_after_fields_and_typed_by_annotations():
    args = parse("--k-sim", "3", "--pc", "0.25", "--trials", "50", "--cache-dir", "", "--video")
    assert (args.k_sim, args.pc, args.trials, args.cache_dir, args.video) == (3, 0.25, 50, "", True)
    assert isinstance(args.pc, float) and isinstance(args.k_sim, int)
    defaults = parse()
    assert defaults == Opts()  # None stays None: "the preset's value"
    assert defaults.trials is None and defaults.video is False


def test_help_shows_each_fields_docstring(capsys):
    with pytest.raises(SystemExit) as exc:
        parse("--help")
    assert exc.value.code == 0
    text = capsys.readouterr().out
    for flag, doc in (("--k-sim", "Genes a mate shares"), ("--cache-dir", "Transition cache"),
                      ("--overwrite", "Replace a run")):
        assert flag in text and doc in text
    assert "toy" in text and "--no-video" not in text  # switches are plain flags


@pytest.mark.parametrize("argv", [["--trials", "many"], ["--k-sim", "1.5"], ["--video", "yes"], ["--nope", "1"]])
def test_malformed_options_exit_2(argv, capsys):
    with pytest.raises(SystemExit) as exc:
        parse(*argv)
    assert exc.value.code == 2


def test_presets_replace_the_defaults_and_given_options_win():
    presets = {"default": {}, "smoke": {"trials": 7, "k_sim": 2, "video": True}}
    smoke = parse("--preset", "smoke", presets=presets)
    assert (smoke.trials, smoke.k_sim, smoke.video) == (7, 2, True)
    assert parse("--preset", "smoke", "--k-sim", "4", presets=presets).k_sim == 4  # equal to the class default: kept
    assert parse(presets=presets).trials is None
    with pytest.raises(ValueError, match=r"--preset 'huge' is unknown; choose one of default, smoke"):
        parse("--preset", "huge", presets=presets)


def test_resume_alone_takes_the_saved_options(tmp_path):
    started = parse("--preset", "smoke", "--trials", "100", "--k-sim", "3", "--deterministic", "--out", str(tmp_path))
    save_options(tmp_path, started)
    saved = json.loads((tmp_path / "options.json").read_text())
    assert saved["trials"] == 100 and "resume" not in saved and "overwrite" not in saved
    resumed = parse("--resume", str(tmp_path))
    assert resumed.resume == str(tmp_path) and resumed.out == str(tmp_path)
    assert (resumed.preset, resumed.trials, resumed.k_sim, resumed.deterministic) == ("smoke", 100, 3, True)
    # options that agree may be repeated; run-only ones may change
    again = parse("--resume", str(tmp_path), "--trials", "100", "--deterministic", "--workers", "2", "--video")
    assert (again.trials, again.workers, again.video, again.k_sim) == (100, 2, True, 3)


def test_resume_refuses_options_that_disagree_by_name(tmp_path):
    save_options(tmp_path, parse("--trials", "100", "--out", str(tmp_path)))
    with pytest.raises(ValueError, match=r"--trials 50 disagrees with the resumed run's 100"):
        parse("--resume", str(tmp_path), "--trials", "50")
    with pytest.raises(ValueError, match=r"--k-sim 5 disagrees .*; --pc 0.1 disagrees .*options\.json"):
        parse("--resume", str(tmp_path), "--k-sim", "5", "--pc", "0.1")
    with pytest.raises(ValueError, match=r"--deterministic disagrees with the resumed run"):
        parse("--resume", str(tmp_path), "--deterministic")
    with pytest.raises(ValueError, match=r"--out .*elsewhere disagrees with --resume"):
        parse("--resume", str(tmp_path), "--out", str(tmp_path / "elsewhere"))
    with pytest.raises(ValueError, match=r"--overwrite cannot be given with --resume"):
        parse("--resume", str(tmp_path), "--overwrite")


def test_resume_without_saved_options_uses_the_given_ones(tmp_path, capsys):
    args = parse("--resume", str(tmp_path), "--trials", "9")
    assert args.trials == 9 and args.out == str(tmp_path)
    assert "no options.json" in capsys.readouterr().err


def test_unreadable_or_foreign_options_are_refused(tmp_path):
    (tmp_path / "options.json").write_text("{not json")
    with pytest.raises(ValueError, match="cannot read"):
        load_options(Opts, tmp_path)
    (tmp_path / "options.json").write_text(json.dumps({"trials": 3, "env": "physics"}))
    with pytest.raises(ValueError, match=r"does not know \(--env\)"):
        parse("--resume", str(tmp_path))


def test_resume_command_is_this_interpreter_and_script(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "recipes").mkdir()
    script = tmp_path / "recipes" / "x.py"
    words = shlex.split(resume_command(script, Path("runs") / "my run"))
    assert words[1:] == ["recipes/x.py", "--resume", "runs/my run"]
    assert Path(words[0]).resolve() == Path(sys.executable).resolve()
