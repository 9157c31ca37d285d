"""The package's top: every name of ``qdsega_torch.__all__`` imports and is its module's object, and
``import qdsega_torch`` stays cheap (the names load on first use)."""

from __future__ import annotations

import importlib
import subprocess
import sys
from pathlib import Path

import pytest

import qdsega_torch

ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.parametrize("name", qdsega_torch.__all__)
def test_every_exported_name_imports(name):
    namespace: dict = {}
    exec(f"from qdsega_torch import {name}", namespace)
    module = importlib.import_module(qdsega_torch._EXPORTS[name])
    assert namespace[name] is getattr(module, name)
    assert name in dir(qdsega_torch)


def test_the_main_names_are_at_the_top():
    for name in ("QDSEGA", "QDSEGAConfig", "GAConfig", "QLearningConfig", "FitnessConfig", "learn",
                 "similarity", "crossover", "mutate", "select_parents", "deduplicate", "random_population"):
        assert name in qdsega_torch.__all__, name
    from qdsega_torch.ga import operators

    assert set(operators.__all__) - {"CROSSOVER_METHODS", "DUPLICATE_MODES", "MUTATION_MODES",
                                     "SELECTION_METHODS", "CrossoverInfo"} <= set(qdsega_torch.__all__)


def test_an_unknown_name_is_an_attribute_error_and_submodules_still_import():
    with pytest.raises(AttributeError, match="no attribute 'nope'"):
        qdsega_torch.nope  # noqa: B018
    from qdsega_torch import paper  # a submodule, not an export

    assert paper.__name__ == "qdsega_torch.paper"


def test_type_checking_imports_match_the_exports():
    """The ``if TYPE_CHECKING:`` imports (what IDEs see) name the same objects as ``_EXPORTS``."""
    import ast

    tree = ast.parse((ROOT / "qdsega_torch" / "__init__.py").read_text())
    (block,) = [n for n in tree.body if isinstance(n, ast.If) and getattr(n.test, "id", None) == "TYPE_CHECKING"]
    seen = {alias.name: "qdsega_torch." + node.module for node in block.body for alias in node.names}
    assert seen == qdsega_torch._EXPORTS


def test_import_is_cheap():
    code = "import sys, qdsega_torch; print(sorted(m for m in ('torch', 'qdsega_torch.qdsega', 'envs') if m in sys.modules))"
    out = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, check=True,
                         env={"PYTHONPATH": str(ROOT), "PATH": "/usr/bin:/bin"})
    assert out.stdout.strip() == "[]", out.stdout
