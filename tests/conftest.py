"""How the suite shares two cores (the README runs it with ``pytest -n auto --dist loadgroup``).

The suite is mostly one-threaded (PyBullet, the recipes' subprocesses), so pytest-xdist's workers
each take a core. Two rules make that pay without repeating work:

* **A shared fixture runs once.** Tests that use a module-scoped fixture (a recipe run several
  tests read, a trained model) are one ``xdist_group`` per module, and the tests that use a session
  fixture of this file one group per fixture, so one worker runs them all; the other tests are
  scheduled one by one.
* **The long work starts first.** The work units (a group, or a single test) are ordered by their
  number of ``slow`` tests, most first (collection order within a tie), so the groups of recipe runs
  start early and the workers end together instead of one finishing a long group alone. xdist
  would sort the units by their number of tests instead; ``pytest_configure`` below turns that
  off (``--no-loadscope-reorder``).

Without ``-n`` (one process) nothing is reordered or grouped.
"""

from __future__ import annotations

import pytest


def pytest_configure(config: pytest.Config) -> None:
    if hasattr(config.option, "loadscopereorder"):  # pytest-xdist is installed
        config.option.loadscopereorder = False  # keep the order made below


def _group(item: pytest.Item) -> str | None:
    """The ``xdist_group`` of ``item``: its module if it uses a module-scoped fixture (whose setup would be
    paid again on every worker running one of the module's tests), else the suite's own session fixture it
    uses (``moving_mechanics_run``: made once, not once a worker), else none."""
    info = getattr(item, "_fixtureinfo", None)
    if info is None:
        return None
    defs = [d[-1] for d in info.name2fixturedefs.values() if d]
    if any(d.scope == "module" for d in defs):
        return item.module.__name__
    shared = sorted(d.argname for d in defs if d.scope == "session" and d.baseid)  # ours, not a plugin's
    return "+".join(shared) or None


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    if not hasattr(config, "workerinput"):  # not an xdist worker: keep pytest's order
        return
    units: dict[str, list[pytest.Item]] = {}
    for item in items:
        group = _group(item)
        if group is None:
            group = item.nodeid
        else:
            item.add_marker(pytest.mark.xdist_group(group))
        units.setdefault(group, []).append(item)
    # the most slow tests first (a group of recipe runs, then a single one), collection order within a tie
    ordered = sorted(units.values(), key=lambda unit: -sum(i.get_closest_marker("slow") is not None for i in unit))
    items[:] = [item for unit in ordered for item in unit]


@pytest.fixture(scope="session")
def moving_mechanics_run(tmp_path_factory):
    """An uninterrupted ``moving_target.py`` run of :data:`recipe_helpers.MOVING_MECHANICS` (about 40 s):
    what a Ray run and a stopped-and-resumed run of the same options must equal. Its folder."""
    from recipe_helpers import MOVING_MECHANICS, run_recipe

    out = tmp_path_factory.mktemp("moving-mechanics") / "run"
    run_recipe("moving_target.py", *MOVING_MECHANICS, "--out", out)
    return out
