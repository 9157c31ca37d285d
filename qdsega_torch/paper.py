"""The paper's constants in one place: its two methods, its Fig. 2 threshold and numbers, its
Tables 1 and 2. Recipes and reports read them from here; nothing in the algorithm depends on them.
"""

from __future__ import annotations

METHODS = {"conventional": "uniform", "proposed": "neighboring"}
"""The paper's two methods -> the crossover each uses (``GAConfig.crossover``)."""

THRESHOLD = 38.0
"""The gain (of 40) whose crossing Fig. 2's text reports."""
PAPER_GENERATIONS = {"conventional": 108.5, "proposed": 56.2}
"""The paper's average generations to a gain above 38 (100 experiments per method)."""

TABLE_REWARDS = {"without_adjustment": "progress", "with_adjustment": "adjusted"}
"""Tables 1-2 column -> reward: ``progress`` = 100 (d(t-1) - d(t)); ``adjusted`` = the paper's eqs. (1)-(6)."""
PAPER_TABLES = {
    "conventional": {"without_adjustment": {"left": 21.7, "ahead": 50.7, "right": 27.5},
                     "with_adjustment": {"left": 17.8, "ahead": 63.4, "right": 17.8}},
    "proposed": {"without_adjustment": {"left": 21.0, "ahead": 50.6, "right": 28.2},
                 "with_adjustment": {"left": 21.9, "ahead": 63.3, "right": 14.8}},
}
"""The paper's Tables 1 and 2 (percent of steps with the target Left / Ahead / Right)."""
