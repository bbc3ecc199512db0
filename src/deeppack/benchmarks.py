"""Named, seeded benchmarks: a bin size, a generator, a number of episodes and a seed.

``get("paper-5x5").sequences()`` gives everyone the very same item sequences: the generator is
driven by ``np.random.default_rng(seed)``, one episode after another.

Groups name several benchmarks at once (``paper-table1`` is every Table I sequence,
``paper-unit`` and ``paper-squares`` are Fig. 6's lines for W = 3, 4, 5, ``paper-table2`` is
``paper-3x3``, ``paper-4x4``, ``paper-5x5``, ``pat`` is the published strip-cut files
``pat-10x10``, ``pat-20x20``, ``pat-40x40`` shipped in ``deeppack/data/pat/``); :func:`expand`
turns any name into its members.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from functools import partial
from pathlib import Path

import numpy as np

from . import paper as P
from .generators import (
    Generator,
    GuillotineCut,
    Item,
    PaperRandom,
    PaperTable1,
    PolyominoCut,
    Polyominoes,
    RandomlyTurned,
    SeveralBins,
    Squares,
    StripCut,
    Turned,
    Unit,
    make_generator,
    read_jsonl,
)


@dataclass(frozen=True)
class Benchmark:
    """A reproducible set of episodes."""

    name: str
    width: int
    height: int
    make_generator: Callable[[], Generator] | None
    """Factory for a fresh generator; ``None`` for file benchmarks."""
    episodes: int
    seed: int = 0
    description: str = ""
    paper_pe: float | None = None
    """The paper's reported mean PE on this protocol, when it reports one."""
    optimum: str = "1.0"
    """What the clairvoyant optimum is: ``"1.0"`` (perfectly packable by construction) or
    ``"compute"`` (needs the offline solver)."""
    path: str | None = None
    tags: tuple[str, ...] = field(default_factory=tuple)
    rotation: bool = False
    """Played with 90° turns allowed (``DeepPackEnv(rotation=True)``)."""
    bins: int | None = None
    """A multi-bin benchmark's open bins by default (``DeepPackEnv(bins=m)``; ``deeppack
    evaluate --bins M`` overrides); ``None`` for single-bin benchmarks."""
    preloaded: tuple[tuple[Item, ...], ...] | None = field(default=None, repr=False, compare=False)
    """A file benchmark's sequences when :func:`from_file` has read them (the file is read once)."""

    def sequences(self, episodes: int | None = None) -> list[list[Item]]:
        """The first ``episodes`` (default: all) item sequences, identical on every call.

        A file benchmark reads only the lines it needs."""
        n = self.episodes if episodes is None else min(episodes, self.episodes)
        if self.preloaded is not None:
            return [list(items) for items in self.preloaded[:n]]
        if self.path is not None:
            return [list(ep.items) for ep in read_jsonl(self.path, limit=n)]
        assert self.make_generator is not None
        gen = self.make_generator()
        rng = np.random.default_rng(self.seed)
        return [gen(rng, self.width, self.height).items for _ in range(n)]


def _paper_cut(side: int) -> Benchmark:
    return Benchmark(
        f"paper-{side}x{side}",
        side,
        side,
        GuillotineCut,
        5000,
        seed=100 + side,
        description=f"guillotine cuts of a {side} x {side} bin, sides <= ceil({side}/2): "
        "the paper's Table II test protocol, every sequence perfectly packable",
        paper_pe=P.TABLE2_CUT_PE[side],
        tags=("paper", "table2"),
    )


def _builtin() -> dict[str, Benchmark]:
    out: dict[str, Benchmark] = {}
    for side in P.BIN_SIDES:
        out[f"paper-{side}x{side}"] = _paper_cut(side)
        out[f"paper-unit-{side}x{side}"] = Benchmark(
            f"paper-unit-{side}x{side}",
            side,
            side,
            Unit,
            100,
            seed=200 + side,
            description=f"{side * side} unit items (Fig. 6, unit line)",
            paper_pe=P.FIG6_UNIT_PE[side],
            tags=("paper", "fig6", "unit"),
        )
        out[f"paper-squares-{side}x{side}"] = Benchmark(
            f"paper-squares-{side}x{side}",
            side,
            side,
            partial(Squares, tiling=True),
            5000,
            seed=300 + side,
            description=f"random square tilings of a {side} x {side} bin (Fig. 6, square line)",
            paper_pe=P.FIG6_SQUARES_PE[side],
            tags=("paper", "fig6", "squares"),
        )
    for key, (side, _) in P.TABLE1.items():
        out[f"table1-{key}"] = Benchmark(
            f"table1-{key}",
            side,
            side,
            partial(PaperTable1, key),
            5000,
            seed=400 + sorted(P.TABLE1).index(key),
            description=f"Table I sequence {key} in random orders",
            paper_pe=P.TABLE1_PAPER_PE[key],
            optimum="compute",
            tags=("paper", "table1"),
        )
    out["random-5x5"] = Benchmark(
        "random-5x5",
        5,
        5,
        PaperRandom,
        1000,
        seed=500,
        description="25 random items on 5 x 5 (the paper's training distribution)",
        optimum="compute",
        tags=("random",),
    )
    for side in (10, 20, 40):
        out[f"strip-{side}x{side}"] = Benchmark(
            f"strip-{side}x{side}",
            side,
            side,
            StripCut,
            1000,
            seed=600 + side,
            description=f"strip cuts of a {side} x {side} bin (published benchmark protocol)",
            tags=("strip",),
        )
    for side in (10, 20, 40):
        out[f"pat-{side}x{side}"] = Benchmark(
            f"pat-{side}x{side}",
            side,
            side,
            None,
            1000,
            description=f"the published strip-cut test files, {side} x {side} "
            "(JeepWay/PaT, MIT; shipped in deeppack/data/pat/)",
            path=str(PAT_DIR / f"strip-{side}x{side}.jsonl"),
            tags=("strip", "pat"),
        )
    out["cut-8x5"] = Benchmark(
        "cut-8x5",
        8,
        5,
        GuillotineCut,
        2000,
        seed=700,
        description="guillotine cuts of a rectangular 8 x 5 bin",
        tags=("rect",),
    )
    out["cut-6x6"] = Benchmark(
        "cut-6x6",
        6,
        6,
        GuillotineCut,
        2000,
        seed=706,
        description="guillotine cuts of a 6 x 6 bin, sides <= 3: the paper's Table II protocol "
        "at its camera experiment's grid",
    )
    out.update(_generalist())
    out.update(_sizes())
    out.update(_rotation())
    out.update(_polyomino())
    out.update(_multibin())
    return out


def _polyomino() -> dict[str, Benchmark]:
    """Irregular items (played with ``items="polyomino"``): the bin cut into random polyominoes
    of 3..6 cells (perfectly packable, seeds 1006 / 1010), the same cut with every piece turned a
    random number of quarter turns and rotation allowed (seed 1110), and free tetrominoes and
    pentominoes (optimum unknown, seeds 1204 / 1205). Tuning and training use seeds >= 12345."""
    out: dict[str, Benchmark] = {}
    for side in (6, 10):
        out[f"poly-cut-{side}x{side}"] = Benchmark(
            f"poly-cut-{side}x{side}",
            side,
            side,
            partial(PolyominoCut, (3, 6)),
            1000,
            seed=1000 + side,
            description=f"a {side} x {side} bin cut into random polyominoes of 3..6 cells",
            tags=("polyomino", "cut"),
        )
    out["rot:poly-cut-10x10"] = Benchmark(
        "rot:poly-cut-10x10",
        10,
        10,
        partial(PolyominoCut, (3, 6), turn=True),
        1000,
        seed=1110,
        description="poly-cut-10x10 with each piece turned 0..3 quarter turns; rotation allowed",
        tags=("polyomino", "cut", "rotation"),
        rotation=True,
    )
    for kind, n, seed in (("tetromino", 4, 1204), ("pentomino", 5, 1205)):
        out[f"{kind}-10x10"] = Benchmark(
            f"{kind}-10x10",
            10,
            10,
            partial(Polyominoes, kind),
            1000,
            seed=seed,
            description=f"{2 * 100 // n} free {kind}es on 10 x 10 (twice the bin's area), each "
            "in a random turn or mirror image",
            optimum="unknown",
            tags=("polyomino",),
        )
    return out


def _multibin() -> dict[str, Benchmark]:
    """Long streams (200 to 1000 items) for several open bins, scored by the bins they use:
    the paper's random items, and items cut from several bins at once (strip and guillotine
    cuts, whose lower bound a perfect packer reaches). Seeds 1100..1199."""
    out: dict[str, Benchmark] = {}
    specs = [
        ("bins-random-5x5", 5, 5, partial(PaperRandom, 300), "300 random items (the paper's rule)"),
        ("bins-random-10x10", 10, 10, partial(PaperRandom, 200), "200 random items"),
        ("bins-strip-10x10", 10, 10, partial(SeveralBins, StripCut(), 20), "20 bins' strip cuts"),
        ("bins-strip-20x20", 20, 20, partial(SeveralBins, StripCut(), 12), "12 bins' strip cuts"),
        ("bins-cut-10x10", 10, 10, partial(SeveralBins, GuillotineCut(), 30), "30 bins' cuts"),
        ("bins-strip-long-10x10", 10, 10, partial(SeveralBins, StripCut(), 65), "65 bins' strips"),
    ]
    for k, (name, w, h, make, what) in enumerate(specs):
        out[name] = Benchmark(
            name,
            w,
            h,
            make,
            20 if "long" in name else 50,
            seed=1100 + k,
            description=f"{what} on {w} x {h}, one long stream per episode, several open bins",
            optimum="unknown",
            tags=("multibin",),
            bins=1,
        )
    return out


def _rotation() -> dict[str, Benchmark]:
    """Strip cuts with every item turned 90° with probability 1/2 (``rot:strip``), played with
    rotation allowed: a perfect packing needs turns. Seeds 900..940."""
    out: dict[str, Benchmark] = {}
    for side in (10, 20, 40):
        out[f"rot:strip-{side}x{side}"] = Benchmark(
            f"rot:strip-{side}x{side}",
            side,
            side,
            partial(RandomlyTurned, StripCut()),
            1000,
            seed=900 + side,
            description=f"strip cuts of a {side} x {side} bin, each item turned with "
            "probability 1/2; rotation allowed",
            tags=("rotation", "strip"),
            rotation=True,
        )
    return out


def _generalist() -> dict[str, Benchmark]:
    """Stream families beyond the paper's, for judging one agent on streams it was not trained
    on: horizontal strips (strip cuts turned 90°), guillotine cuts of larger and upright bins,
    the paper's random items and many small items on 10 x 10. Seeds 800..899, disjoint from the
    other benchmarks and from training and validation seeds (>= 12345)."""
    out: dict[str, Benchmark] = {}
    for side in (10, 20, 40):
        out[f"hstrip-{side}x{side}"] = Benchmark(
            f"hstrip-{side}x{side}",
            side,
            side,
            partial(Turned, StripCut()),
            1000,
            seed=800 + side,
            description=f"strip cuts turned 90° (horizontal strips) of a {side} x {side} bin",
            tags=("generalist", "strip"),
        )
    for w, h, seed in ((10, 10, 851), (20, 20, 852), (5, 8, 853), (40, 40, 893)):
        out[f"cut-{w}x{h}"] = Benchmark(
            f"cut-{w}x{h}",
            w,
            h,
            GuillotineCut,
            1000,
            seed=seed,
            description=f"guillotine cuts of a {w} x {h} bin, sides <= half the bin's",
            tags=("generalist", "cut"),
        )
    for k, side in enumerate((10, 20, 40)):
        out[f"unit-{side}x{side}"] = Benchmark(
            f"unit-{side}x{side}",
            side,
            side,
            Unit,
            1,
            seed=870 + k,
            description=f"{side * side} unit items on {side} x {side} (one sequence)",
            tags=("generalist", "unit"),
        )
        out[f"squares-{side}x{side}"] = Benchmark(
            f"squares-{side}x{side}",
            side,
            side,
            Squares,
            1000,
            seed=873 + k,
            description=f"random square tilings of a {side} x {side} bin, sides <= half",
            tags=("generalist", "squares"),
        )
    for side, seed in ((10, 880), (20, 894)):
        out[f"random-{side}x{side}"] = Benchmark(
            f"random-{side}x{side}",
            side,
            side,
            PaperRandom,
            1000,
            seed=seed,
            description=f"{side * side} random items on {side} x {side}, sides uniform in "
            f"1..{side} (the paper's rule)",
            optimum="unknown",
            tags=("generalist", "random"),
        )
    out["small-10x10"] = Benchmark(
        "small-10x10",
        10,
        10,
        partial(PaperRandom, 40, max_side=3),
        1000,
        seed=890,
        description="40 small items on 10 x 10, sides uniform in 1..3",
        optimum="unknown",
        tags=("generalist", "random"),
    )
    mix = "mix:cut,strip,turned:strip,paper-random,small,squares"
    for k, side in enumerate((10, 20)):
        out[f"mix-{side}x{side}"] = Benchmark(
            f"mix-{side}x{side}",
            side,
            side,
            partial(make_generator, mix),
            1000,
            seed=891 + k,
            description=f"each sequence from one family, drawn with equal weights: guillotine "
            f"cuts, strips, horizontal strips, the paper's random items, 40 small items, square "
            f"tilings ({side} x {side})",
            optimum="unknown",
            tags=("generalist", "mix"),
        )
    return out


def _sizes() -> dict[str, Benchmark]:
    """Bins no shipped model was trained for (``deeppack.load("WxH")`` plays them with the
    smallest default model whose bin holds them, :mod:`deeppack.agents.afterstate.embed`):
    odd squares, rectangles in both orientations, and sizes between the shipped ones. Seeds
    861..869, disjoint from the other benchmarks and from training and validation seeds."""
    specs = [
        ("cut-7x7", 7, 7, GuillotineCut, "guillotine cuts of a 7 x 7 bin, sides <= half the bin's"),
        ("random-7x7", 7, 7, PaperRandom, "49 random items on 7 x 7 (the paper's rule)"),
        ("cut-12x9", 12, 9, GuillotineCut, "guillotine cuts of a 12 x 9 bin, sides <= half"),
        ("cut-9x12", 9, 12, GuillotineCut, "guillotine cuts of a 9 x 12 bin, sides <= half"),
        ("strip-15x15", 15, 15, StripCut, "strip cuts of a 15 x 15 bin"),
        ("hstrip-15x15", 15, 15, partial(Turned, StripCut()), "horizontal strips of 15 x 15"),
        ("strip-30x30", 30, 30, StripCut, "strip cuts of a 30 x 30 bin"),
    ]
    out: dict[str, Benchmark] = {}
    for k, (name, w, h, make, what) in enumerate(specs):
        random = make is PaperRandom
        out[name] = Benchmark(
            name,
            w,
            h,
            make,
            1000,
            seed=861 + k,
            description=what,
            optimum="unknown" if random else "1.0",
            tags=("sizes", "random" if random else "cut"),
        )
    return out


PAT_DIR = Path(__file__).resolve().parent / "data" / "pat"
"""The published strip-cut files (``strip-{10,20,40}x*.jsonl``), their LICENSE and SOURCE."""

BENCHMARKS: dict[str, Benchmark] = _builtin()

GROUPS: dict[str, tuple[str, ...]] = {
    "paper-table1": tuple(f"table1-{key}" for key in P.TABLE1),
    "paper-table2": ("paper-3x3", "paper-4x4", "paper-5x5"),
    "paper-unit": ("paper-unit-3x3", "paper-unit-4x4", "paper-unit-5x5"),
    "paper-squares": ("paper-squares-3x3", "paper-squares-4x4", "paper-squares-5x5"),
    "strip": ("strip-10x10", "strip-20x20", "strip-40x40"),
    "generalist": tuple(sorted(_generalist())),
    "sizes": tuple(_sizes()),
    "rotation": tuple(sorted(_rotation())),
    "polyomino": tuple(_polyomino()),
    "pat": ("pat-10x10", "pat-20x20", "pat-40x40"),
    "multibin": tuple(sorted(_multibin())),
}
"""Group name -> member benchmark names."""


def from_file(path: str | Path, limit: int | None = None) -> Benchmark:
    """A benchmark of the episodes in a JSON Lines file (the first ``limit`` only, when given:
    the rest of the file is not read); all lines must share one bin size."""
    episodes = read_jsonl(path, limit=limit)
    bins = {ep.bin for ep in episodes}
    if len(bins) != 1:
        raise ValueError(f"{path}: episodes have different bin sizes {sorted(bins)}")
    (W, H) = bins.pop()
    return Benchmark(
        f"file:{path}",
        W,
        H,
        None,
        len(episodes),
        description=f"{len(episodes)} episodes from {path}",
        optimum="unknown",
        path=str(path),
        preloaded=tuple(tuple(ep.items) for ep in episodes),
    )


def get(name: str, limit: int | None = None) -> Benchmark:
    """A benchmark by name, or ``file:PATH`` for a JSON Lines file (not a group: see
    :func:`expand`); ``limit`` caps how many lines of a file are read."""
    if name.startswith("file:"):
        return from_file(name[len("file:") :], limit=limit)
    if name in GROUPS:
        raise ValueError(
            f"{name!r} is a group of {len(GROUPS[name])} benchmarks ({', '.join(GROUPS[name])}); "
            "use benchmarks.expand() for its members"
        )
    if name not in BENCHMARKS:
        raise ValueError(
            f"unknown benchmark {name!r}; known: {', '.join(BENCHMARKS)}, "
            f"groups {', '.join(GROUPS)}, or file:PATH"
        )
    return BENCHMARKS[name]


def expand(name: str, limit: int | None = None) -> list[Benchmark]:
    """The benchmarks a name stands for: a group's members, or the one benchmark (``limit``:
    see :func:`get`)."""
    if name in GROUPS:
        return [BENCHMARKS[member] for member in GROUPS[name]]
    return [get(name, limit=limit)]
