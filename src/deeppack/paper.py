"""The paper's data and printed figures (Kundu et al., Deep-Pack), for the modules that need them
without reaching up into :mod:`deeppack.benchmarks`.

Only pure data lives here (no imports from the rest of the package).
"""

from __future__ import annotations

BIN_SIDES: tuple[int, ...] = (3, 4, 5)
"""The square bins the paper trains and tests on (Table II, Fig. 6): 3 x 3, 4 x 4, 5 x 5."""

TABLE2_PE: dict[int, float] = {3: 0.90, 4: 0.95, 5: 0.91}
"""Table II(c): the paper's mean PE of its agent on guillotine-cut test sequences, by bin side."""

FIG6_SQUARES_PE: dict[int, float] = {3: 1.0, 4: 0.94, 5: 0.95}
"""Fig. 6, square line: the paper's mean PE on random square tilings, by bin side."""
