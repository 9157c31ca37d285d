"""The layering holds: no module imports a layer above its own.

recipes -> benchmarks -> qdsega_torch -> envs (the library never imports the benchmarks), and inside ``qdsega_torch`` the algorithm (the GA, Q-learning,
the generation loop) never reaches into the run plumbing (run folders, options, checkpoints,
the training loop, TensorBoard, Ray, plots). Every import counts, the lazy ones inside functions
too, because a lazy import still ties the lower layer to the upper one.

On the reporting floor the statistics (``qdsega_torch.stats``) are a leaf: the evaluation and its
studies import them, never the other way; and ``evaluation.measures``, what every study scores with,
imports no study, no statistics and not the generation loop (posture helpers live in ``envs.posture``).

In ``envs`` the generic helpers (``envs.util``: fpmath, atomic writes, option checks) are a leaf, and
the searches that chose the task's constants (``envs.searches``) are run by recipes and studies, never
by the robot, the task, the envs or the transition models.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("envs", "qdsega_torch", "benchmarks")

ALGORITHM = ("qdsega_torch.ga", "qdsega_torch.learning", "qdsega_torch.qdsega")
"""The algorithm: the GA, Q-learning, and the generation loop that joins them."""
RUN_PLUMBING = ("qdsega_torch.runs",)
"""Run folders, options, checkpoints, the training loop, TensorBoard, Ray."""
STUDIES = tuple(f"qdsega_torch.evaluation.{name}" for name in (
    "closure", "correction", "far_target", "fidelity", "ga_diagnostics", "moving_target", "on_policy_report",
    "references", "replay_gap", "target_paths"))
"""The evaluation's studies (each a measurement with its summary); ``measures`` and ``policy`` are their tools."""
REPORTING = ("qdsega_torch.evaluation", "qdsega_torch.stats", "qdsega_torch.baselines", "qdsega_torch.reports")
"""What judges or competes with a learned controller: it builds on the algorithm, never under it."""

ENVS_MODULES = tuple(sorted(
    f"envs.{p.stem}" for p in (ROOT / "envs").iterdir()
    if (p.suffix == ".py" and p.stem != "__init__") or (p.is_dir() and (p / "__init__.py").is_file())))
"""The top level of ``envs``: its modules and sub-packages."""
ENVS_CORE = tuple(m for m in ENVS_MODULES if m not in ("envs.util", "envs.searches"))
"""The robot, the task, the envs and the transition models."""

RULES: tuple[tuple[tuple[str, ...], tuple[str, ...]], ...] = (
    # (modules the rule applies to, module prefixes they must not import)
    (("envs",), ("qdsega_torch", "benchmarks", "recipes")),
    (("envs.util",), ENVS_CORE + ("envs.searches",)),  # the helpers know no robot and no task
    (ENVS_CORE, ("envs.searches",)),  # nothing the envs run depends on a search
    (("qdsega_torch",), ("benchmarks", "recipes")),
    (("benchmarks",), ("recipes",)),
    (ALGORITHM, RUN_PLUMBING + REPORTING),
    (("qdsega_torch.ga",), ("qdsega_torch.learning", "qdsega_torch.qdsega")),
    (("qdsega_torch.learning",), ("qdsega_torch.ga", "qdsega_torch.qdsega")),
    (REPORTING, RUN_PLUMBING),
    # the statistics are a leaf of the reporting floor: the evaluation and its studies import them, never back
    (("qdsega_torch.stats",), ("qdsega_torch.evaluation", "qdsega_torch.baselines", "qdsega_torch.reports")),
    # the measures are what every study scores with: they import no study, no statistics, no GA loop
    (("qdsega_torch.evaluation.measures",), STUDIES + ("qdsega_torch.stats", "qdsega_torch.baselines",
                                                       "qdsega_torch.reports", "qdsega_torch.qdsega")),
)


def _within(name: str, prefix: str) -> bool:
    return name == prefix or name.startswith(prefix + ".")


def module_name(path: Path) -> str:
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def imported_modules(source: str, module: str, is_package: bool) -> set[str]:
    """Every module ``source`` (the text of ``module``) imports, relative imports resolved."""
    package = module if is_package else module.rpartition(".")[0]
    found: set[str] = set()
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Import):
            found.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")
                base = base[: len(base) - (node.level - 1)]
                stem = ".".join(base + ([node.module] if node.module else []))
            else:
                stem = node.module or ""
            found.add(stem)
            # ``from pkg import sub`` may import the submodule ``pkg.sub``
            found.update(f"{stem}.{alias.name}" for alias in node.names if alias.name != "*")
    return found


def violations(module: str, imports: set[str]) -> list[str]:
    out = []
    for applies_to, forbidden in RULES:
        if not any(_within(module, p) for p in applies_to):
            continue
        for name in sorted(imports):
            hit = next((f for f in forbidden if _within(name, f)), None)
            if hit is not None:
                out.append(f"{module} imports {name} (a module under {hit}, a layer above it)")
    return out


def package_modules() -> list[Path]:
    return sorted(p for pkg in PACKAGES for p in (ROOT / pkg).rglob("*.py"))


def test_the_walk_finds_the_packages_modules():
    names = {module_name(p) for p in package_modules()}
    assert {"envs", "envs.task", "qdsega_torch", "qdsega_torch.qdsega", "benchmarks.qlearning"} <= names
    for group in (ALGORITHM, RUN_PLUMBING, REPORTING):
        for prefix in group:
            assert any(_within(n, prefix) for n in names), f"{prefix} names no module: update the rules"


@pytest.mark.parametrize("path", package_modules(), ids=lambda p: module_name(p))
def test_no_module_imports_upward(path):
    module = module_name(path)
    imports = imported_modules(path.read_text(), module, path.name == "__init__.py")
    assert violations(module, imports) == []


def test_relative_imports_are_resolved_against_the_package():
    src = "from . import a\nfrom .b import c\nfrom ..d import e\nimport f.g\n"
    assert imported_modules(src, "pkg.sub.mod", is_package=False) == {
        "pkg.sub", "pkg.sub.a", "pkg.sub.b", "pkg.sub.b.c", "pkg.d", "pkg.d.e", "f.g"}
    assert "pkg.sub.mod.a" in imported_modules("from . import a\n", "pkg.sub.mod", is_package=True)


@pytest.mark.parametrize("module, source", [
    ("envs.task", "from qdsega_torch.qdsega import QDSEGA\n"),
    ("envs.posture", "def f():\n    import recipes.fixed_target\n"),
    ("qdsega_torch.qdsega", "from .runs.checkpoint import save_checkpoint\n"),
    ("qdsega_torch.learning.qlearning", "def f():\n    from ..runs import tensorboard\n"),
    ("qdsega_torch.ga.generation", "from ..learning.qlearning import learn\n"),
    ("qdsega_torch.qdsega", "from .stats.resampling import bootstrap_ci\n"),
    ("qdsega_torch.evaluation.measures", "import recipes\n"),
    ("qdsega_torch.stats.tables", "from ..runs.recipe_run import atomic_write_json\n"),
    ("qdsega_torch.learning.qlearning_fast", "from benchmarks.qlearning_baseline import kernel\n"),
    ("qdsega_torch.stats.tables", "from ..evaluation.measures import LABELS\n"),
    ("qdsega_torch.stats.resampling", "def f():\n    from ..reports import registry\n"),
    ("qdsega_torch.evaluation.measures", "def f():\n    from ..qdsega import start_individual\n"),
    ("qdsega_torch.evaluation.measures", "from .references import reference_controllers\n"),
    ("qdsega_torch.evaluation.measures", "from ..stats.resampling import mean_ci\n"),
    ("envs.util.checks", "from ..task import TaskConfig\n"),
    ("envs.util.fpmath", "def f():\n    from envs.robot import RobotConfig\n"),
    ("envs.gaits", "from .searches.gait_search import wave_family\n"),
    ("envs.transitions.fidelity", "def f():\n    from ..searches import turning_search\n"),
])
def test_an_upward_import_is_caught(module, source):
    assert violations(module, imported_modules(source, module, is_package=False))


@pytest.mark.parametrize("module, source", [
    ("qdsega_torch.qdsega", "from envs.task import TaskConfig\n"),
    ("qdsega_torch.runs.training_loop", "from ..qdsega import QDSEGA\n"),
    ("qdsega_torch.qdsega", "from .learning.qlearning import learn\n"),
    ("qdsega_torch.stats.tables", "from envs.task import BEARING_LABELS\n"),
    ("qdsega_torch.evaluation.ga_diagnostics", "from ..stats.resampling import mean_ci\n"),
    ("qdsega_torch.evaluation.measures", "from envs.posture import start_individual\n"),
    ("qdsega_torch.ga.operators", "from envs.posture import NUM_LEGS\n"),
    ("envs.task", "from .util.fpmath import atan2\n"),
    ("envs.searches.gait_search", "from ..transitions.fidelity import physics_rollout\n"),
    ("envs.searches.turning_search", "from .gait_search import measure_cycle\n"),
])
def test_a_downward_import_is_allowed(module, source):
    assert violations(module, imported_modules(source, module, is_package=False)) == []
