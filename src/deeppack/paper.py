"""The Deep-Pack paper's data and printed figures (Kundu, Dutta, Kumar, 2019), in one place.

Pure data, importing nothing from deeppack: the item sequences of its Table I, the packing
efficiencies it prints (Table I, Table II, Table II(c), Fig. 6), and the figures published by the
strip-cut benchmark's authors. The generators, the benchmarks and ``deeppack reproduce`` read
them from here.
"""

from __future__ import annotations

# Table I: name -> (bin side, [(count, w, h), ...]), with the corrections recorded in README
# ("Reproducing the paper").
TABLE1: dict[str, tuple[int, list[tuple[int, int, int]]]] = {
    "4x4-unit": (4, [(16, 1, 1)]),
    "4x4-one": (4, [(1, 4, 4)]),
    "4x4-s1": (4, [(1, 3, 3), (7, 1, 1)]),
    "4x4-s2": (4, [(3, 2, 2), (4, 1, 1)]),
    "4x4-r1": (4, [(1, 3, 2), (1, 1, 4), (1, 2, 2), (1, 1, 2)]),
    "4x4-r2": (4, [(1, 1, 1), (1, 1, 3), (1, 3, 1), (1, 3, 3)]),
    "4x4-r3": (4, [(1, 4, 2), (2, 2, 2)]),
    "5x5-unit": (5, [(25, 1, 1)]),
    "5x5-one": (5, [(1, 5, 5)]),
    "5x5-s1": (5, [(4, 2, 2), (9, 1, 1)]),
    "5x5-s2": (5, [(1, 3, 3), (3, 2, 2), (4, 1, 1)]),
    "5x5-r1": (5, [(4, 2, 2), (1, 1, 4), (1, 4, 1), (1, 1, 1)]),
    "5x5-r2": (5, [(1, 2, 5), (1, 3, 3), (1, 3, 2)]),
    "5x5-r3": (5, [(1, 4, 4), (1, 1, 4), (1, 4, 1), (1, 1, 1)]),
}

# The paper's reported efficiency for each Table I sequence.
TABLE1_PAPER_PE: dict[str, float] = {
    "4x4-unit": 1.0,
    "4x4-one": 1.0,
    "4x4-s1": 0.84,
    "4x4-s2": 0.97,
    "4x4-r1": 0.93,
    "4x4-r2": 0.98,
    "4x4-r3": 1.0,
    "5x5-unit": 1.0,
    "5x5-one": 1.0,
    "5x5-s1": 0.91,
    "5x5-s2": 0.95,
    "5x5-r1": 0.93,
    "5x5-r2": 1.0,
    "5x5-r3": 1.0,
}

BIN_SIDES: tuple[int, ...] = (3, 4, 5)
"""The square bins the paper trains and tests on (Table II, Fig. 6)."""

# Table II (and Fig. 6's "rectangles and squares" line): the paper's agent on guillotine cuts.
TABLE2_CUT_PE: dict[int, float] = {3: 0.90, 4: 0.95, 5: 0.91}
# Fig. 6: unit items (1.0 for every bin side) and squares only.
FIG6_UNIT_PE: dict[int, float] = {3: 1.0, 4: 1.0, 5: 1.0}
FIG6_SQUARES_PE: dict[int, float] = {3: 1.0, 4: 0.94, 5: 0.95}
# Table II(c): each baseline's figure, and the paper's own method in that table.
TABLE2C: dict[str, float] = {"shelf": 0.72, "shelf-next-fit": 0.73, "skyline": 0.85}
TABLE2C_AGENT = 0.91
# The published strip-cut files' project (JeepWay/PaT: masked PPO with a transformer, thesis
# abstract): its mean PE per bin side.
PAT_PUBLISHED: dict[int, float] = {20: 0.872, 40: 0.831}
