"""Reproduce the paper's evaluation: Table I, Table II, Table II(c), Fig. 6, and the limit.

:func:`reproduce` runs every registered heuristic, and the trained agents of each family in
:data:`AGENT_FAMILIES` (the paper preset ``agent:paper-WxH``, the strong agent ``agent:WxH``)
wherever :func:`deeppack.load` can load one for the bin, on the very same benchmark sequences.
A section beyond the paper adds the strip-cut benchmarks, a rectangular bin and, when given, the
published strip-cut files. It writes, in the output folder:

- ``reproduce.md``: the tables, each with the paper's own figure in a column beside ours;
- ``reproduce.json``: the configuration, machine, timings and every summary
  (:class:`~deeppack.evaluate.Summary`) by benchmark and policy;
- ``fig6.png``: Fig. 6 (PE against W for unit, square and rectangular items), ours vs the paper;
- ``optima.json``: the cache of offline optima (CP-SAT), reused by later runs.

Deterministic policies are run once per distinct sequence (Table I's 5000 random orders of a
handful of items hold only a few hundred distinct orders); each repeat gets a copy of the record,
so means are exactly those of running all 5000. ``random`` and any policy whose ``deterministic``
attribute is ``False`` run every episode.
"""

from __future__ import annotations

import json
import os
import platform
import time
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any

from . import benchmarks as B
from . import paper as P
from .evaluate import Job, Summary, evaluate_many, markdown_table, summarize
from .fileio import fresh_dir
from .solvers.offline import OptimumCache, benchmark_optima

SIDES = P.BIN_SIDES

# The paper's Fig. 6 (read from its text: unit 1.0 for every W; squares 1.0 / 0.94 / 0.95;
# rectangles and squares 0.90 / 0.95 / 0.91), the same numbers as the benchmarks' paper_pe.
FIG6_LINES: dict[str, str] = {
    "unit": "paper-unit-{s}x{s}",
    "squares": "paper-squares-{s}x{s}",
    "rectangles": "paper-{s}x{s}",
}
# Agent column -> model spec pattern, formatted with the bin's width w and height h.
AGENT_FAMILIES: dict[str, str] = {
    "paper agent": "agent:paper-{w}x{h}",
    "strong agent": "agent:{w}x{h}",
}
# Specialist models run on one benchmark besides the families above (a row in its table):
# the model trained on the paper's random items, on the distance-to-the-limit benchmark.
SPECIALISTS: dict[str, str] = {"random-5x5": "agent:random-5x5"}
# Beyond the paper: benchmarks every learned packer is also judged on.
BEYOND = ("strip-10x10", "strip-20x20", "strip-40x40", "cut-8x5")
# The published strip-cut files (JeepWay/PaT test data, shipped as the benchmarks pat-WxH) and
# that project's figures (masked PPO with a transformer, thesis abstract); ReproduceConfig.pat
# may name another folder holding files of these names.
PAT_FILES = {s: f"strip-{s}x{s}.jsonl" for s in (10, 20, 40)}
# Column order: the paper's three baselines first, then the rest by name.
_FIRST = ("shelf", "shelf-next-fit", "skyline")


@dataclass
class ReproduceConfig:
    """What :func:`reproduce` runs; the CLI ``deeppack reproduce`` mirrors it."""

    out: Path | None = None
    """Folder for reproduce.md, reproduce.json, fig6.png and optima.json; ``None``: a fresh
    ``runs/reproduce-YYYYmmdd-HHMMSS`` (the shipped ``docs/results`` is written only when named
    here)."""
    episodes: int | None = None
    """Cap on episodes per benchmark (default: each benchmark's own count, 5000 for the
    paper's tables)."""
    workers: int = 1
    """Processes to spread episodes over."""
    policies: list[str] | None = None
    """Heuristics to run (default: every registered policy but ``random``)."""
    include_random: bool = False
    """Also run ``random`` (slowest to evaluate: it cannot be deduplicated)."""
    agent: bool = True
    """Add the trained agents (:data:`AGENT_FAMILIES`) wherever one loads for the bin."""
    beyond: bool = True
    """Add the section beyond the paper (strip cuts, a rectangular bin)."""
    pat: Path | None = None
    """Folder with the published strip-cut files (``strip-10x10.jsonl`` ...); ``None``: the
    copies shipped with deeppack (benchmarks ``pat-10x10``, ``pat-20x20``, ``pat-40x40``).
    Part of the section beyond the paper (left out with ``beyond=False``)."""
    optimum_time_limit: float = 10.0
    """CP-SAT seconds per sequence for the offline optimum."""
    plot: bool = True
    """Draw fig6.png (needs matplotlib)."""
    progress: bool = False
    """Show a progress bar on stderr."""


@dataclass
class Report:
    """What :func:`reproduce` measured, and the Markdown it wrote."""

    markdown: str
    data: dict[str, Any] = field(default_factory=dict)
    files: list[Path] = field(default_factory=list)


NOT_IN_TABLES = ("bottom-left-fill",)
"""Registered heuristics the paper's tables leave out: the polyomino baseline (its own tables
are in the README's polyomino section). The stream options' heuristics (``lookahead-``,
``buffer-``, ``bins-``, :mod:`deeppack.policies.stream`) are left out too: without their
option they are not what their names say."""


def heuristics(include_random: bool = False) -> list[str]:
    """The rectangle heuristics of the tables, in table order (the paper's three baselines
    first): every registered policy but ``random`` (unless asked), the stream options' and
    :data:`NOT_IN_TABLES`."""
    from . import policies

    stream = ("lookahead-", "buffer-", "bins-")
    names = [
        n
        for n in policies.available()
        if (include_random or n != "random") and not n.startswith(stream) and n not in NOT_IN_TABLES
    ]
    return [n for n in _FIRST if n in names] + sorted(n for n in names if n not in _FIRST)


def load_agents(
    bins: list[tuple[int, int]],
) -> tuple[dict[str, dict[tuple[int, int], str]], dict[str, str]]:
    """Which agents load: ``({family: {(w, h): spec}}, {spec: why not})``."""

    found: dict[str, dict[tuple[int, int], str]] = {f: {} for f in AGENT_FAMILIES}
    missing: dict[str, str] = {}
    for family, pattern in AGENT_FAMILIES.items():
        for w, h in bins:
            spec = pattern.format(w=w, h=h)
            if _loads(spec, missing):
                found[family][(w, h)] = spec
    return found, missing


def _loads(spec: str, missing: dict[str, str]) -> bool:
    """Whether policy ``spec`` loads; if not, records why in ``missing``."""
    from . import policies

    try:
        policies.get(spec)
    except Exception as exc:  # any failure to load means "no agent column / row"
        missing[spec] = f"{type(exc).__name__}: {exc}".splitlines()[0]
        return False
    return True


def _deterministic(spec: str) -> bool:
    from .evaluate import cached_policy

    if spec == "random":
        return False
    return bool(getattr(cached_policy(spec), "deterministic", True))


def _pct(x: float | None, digits: int = 1) -> str:
    return "—" if x is None else f"{100 * x:.{digits}f}"


def _sequence_text(key: str) -> str:
    return ", ".join(f"{n} – {w}x{h}" for n, w, h in P.TABLE1[key][1])


def _row(cells: list[str]) -> str:
    return "| " + " | ".join(cells) + " |"


def _header(first: list[str], cols: list[str]) -> list[str]:
    head = first + cols
    return [_row(head), _row(["---"] * len(first[:1]) + ["---:"] * (len(head) - 1))]


@dataclass
class Measurements:
    """Everything :func:`measure` ran and found; the tables and the JSON are built from this."""

    names: list[str]
    """Heuristics, in column order."""
    benches: dict[str, B.Benchmark]
    """Every benchmark evaluated, by name."""
    groups: dict[str, Any]
    """``table1``, ``table2``, ``fig6`` (line -> benchmarks), ``limit``, ``beyond``, ``pat``
    (side -> benchmark)."""
    seqs: dict[str, list]
    """Each benchmark's sequences."""
    agents: dict[str, dict[tuple[int, int], str]]
    """Agent family -> ``{(w, h): spec}`` of the models that load."""
    agent_missing: dict[str, str]
    """Agent spec -> why it did not load."""
    specialists: dict[str, str]
    """Benchmark name -> the specialist model run on it."""
    summaries: dict[str, dict[str, Summary]]
    """Benchmark name -> policy spec -> summary."""
    optima: dict[str, dict[str, Any]]
    """Benchmark name -> ``{"kind", "mean", "proven"}`` of its offline optima."""
    seconds: dict[str, float]
    """``episodes`` and ``optimum`` timings."""

    @property
    def agent_specs(self) -> list[str]:
        """Every agent spec evaluated: the families' in name order, then the specialists'."""
        specs = sorted({spec for fam in self.agents.values() for spec in fam.values()})
        return specs + sorted(set(self.specialists.values()) - set(specs))

    def specs_for(self, b: B.Benchmark) -> list[str]:
        """The policies run on ``b``: the heuristics, its bin's agents, its specialist."""
        key = (b.width, b.height)
        fams = [fam[key] for fam in self.agents.values() if key in fam]
        return (
            self.names + fams + ([self.specialists[b.name]] if b.name in self.specialists else [])
        )

    def agent_cells(self, b: B.Benchmark) -> list[str]:
        """Mean PE (%) of each agent family on ``b``, "—" where none loads."""
        out = []
        for fam in self.agents.values():
            spec = fam.get((b.width, b.height))
            out.append(_pct(self.summaries[b.name][spec].mean_pe) if spec else "—")
        return out

    def cells(self, b: B.Benchmark) -> list[str]:
        """Mean PE (%) of each heuristic on ``b``."""
        return [_pct(self.summaries[b.name][n].mean_pe) for n in self.names]

    def count(self, bs: list[B.Benchmark]) -> str:
        """The benchmarks' episode counts, e.g. ``"5000"``."""
        return "/".join(sorted({str(len(self.seqs[b.name])) for b in bs}))

    @property
    def columns(self) -> list[str]:
        """The policy columns of the benchmark tables."""
        return list(AGENT_FAMILIES) + [f"`{n}`" for n in self.names]


def benchmark_groups(cfg: ReproduceConfig) -> dict[str, Any]:
    """The benchmarks of each table (``pat``: the shipped files, or read from ``cfg.pat``)."""
    pat: dict[int, B.Benchmark] = {}
    if cfg.pat is None and cfg.beyond:
        pat = {side: B.BENCHMARKS[f"pat-{side}x{side}"] for side in PAT_FILES}
    elif cfg.pat is not None:
        for side, fname in PAT_FILES.items():
            path = Path(cfg.pat) / fname
            if not path.exists():
                raise FileNotFoundError(f"--pat {cfg.pat}: no {fname} there")
            pat[side] = B.from_file(path)
    return {
        "table1": [B.BENCHMARKS[f"table1-{k}"] for k in P.TABLE1],
        "table2": [B.BENCHMARKS[f"paper-{s}x{s}"] for s in SIDES],
        "fig6": {
            line: [B.BENCHMARKS[p.format(s=s)] for s in SIDES] for line, p in FIG6_LINES.items()
        },
        "limit": B.BENCHMARKS["random-5x5"],
        "beyond": [B.BENCHMARKS[n] for n in BEYOND] if cfg.beyond else [],
        "pat": pat,
    }


def measure(cfg: ReproduceConfig) -> Measurements:
    """Evaluate every policy on every benchmark of the report and solve the offline optima
    (cached in ``cfg.out / "optima.json"``)."""
    if cfg.workers < 1:
        raise ValueError("workers must be at least 1")
    if cfg.episodes is not None and cfg.episodes < 1:
        raise ValueError("episodes must be at least 1")
    from . import policies

    names = list(cfg.policies) if cfg.policies else heuristics(cfg.include_random)
    for n in names:
        policies.get(n)  # unknown name: ValueError before any work
    groups = benchmark_groups(cfg)
    all_benches = [*groups["table1"], *groups["table2"]]
    all_benches += [b for v in groups["fig6"].values() for b in v]
    all_benches += [groups["limit"], *groups["beyond"], *groups["pat"].values()]
    benches = {b.name: b for b in all_benches}

    bins = sorted({(b.width, b.height) for b in benches.values()})
    agents, agent_missing = (
        load_agents(bins) if cfg.agent else ({f: {} for f in AGENT_FAMILIES}, {})
    )
    specialists = {}
    if cfg.agent:
        for bench_name, spec in SPECIALISTS.items():
            if _loads(spec, agent_missing):
                specialists[bench_name] = spec
    seqs = {name: b.sequences(cfg.episodes) for name, b in benches.items()}
    m = Measurements(names, benches, groups, seqs, agents, agent_missing, specialists, {}, {}, {})
    det = {n: _deterministic(n) for n in names + m.agent_specs}
    jobs = [
        Job((name, spec), spec, b.width, b.height, seqs[name], dedupe=det[spec])
        for name, b in benches.items()
        for spec in m.specs_for(b)
    ]
    t0 = time.perf_counter()
    results = evaluate_many(jobs, workers=cfg.workers, progress=cfg.progress, desc="reproduce")
    m.seconds["episodes"] = time.perf_counter() - t0

    t0 = time.perf_counter()
    cfg.out.mkdir(parents=True, exist_ok=True)
    cache = OptimumCache(cfg.out / "optima.json")
    for name, b in benches.items():
        opt, proven = benchmark_optima(
            b.optimum, seqs[name], b.width, b.height, cache=cache, time_limit=cfg.optimum_time_limit
        )
        m.optima[name] = {
            "kind": b.optimum,
            "mean": None if opt is None else sum(opt) / len(opt),
            "proven": proven,
        }
        m.summaries[name] = {
            spec: summarize(results[(name, spec)], opt, proven) for spec in m.specs_for(b)
        }
    cache.save()
    m.seconds["optimum"] = time.perf_counter() - t0
    return m


def table1_md(m: Measurements) -> list[str]:
    """Table I: each fixed item set in random orders, the paper's figure and the optimum."""
    bs = m.groups["table1"]
    md = [
        f"### Table I: fixed item sets, {m.count(bs)} random orders each (mean PE, %)",
        "",
        *_header(["bin", "sequence (count – w x h)", "paper (DRL)", "optimum"], m.columns),
    ]
    for b in bs:
        key = b.name[len("table1-") :]
        first = [f"{b.width}x{b.height}", _sequence_text(key), _pct(b.paper_pe)]
        md.append(_row([*first, _pct(m.optima[b.name]["mean"]), *m.agent_cells(b), *m.cells(b)]))
    return md


def table2_md(m: Measurements) -> list[str]:
    """Table II: guillotine cuts per bin side, the paper's figure beside ours."""
    bs = m.groups["table2"]
    md = [
        f"### Table II: guillotine-cut rectangles and squares, {m.count(bs)} sequences per bin "
        "(mean PE, %)",
        "",
        *_header(["bin", "paper (DRL)"], m.columns),
    ]
    for b in bs:
        md.append(_row([f"{b.width}x{b.height}", _pct(b.paper_pe), *m.agent_cells(b), *m.cells(b)]))
    return md


def table2c_md(m: Measurements) -> list[str]:
    """Table II(c): every method on the paper-5x5 sequences, with CI, perfect share and speed."""
    b5 = B.BENCHMARKS["paper-5x5"]
    md = [
        f"### Table II(c): every method on the same {len(m.seqs[b5.name])} paper-5x5 sequences",
        "",
        "| method | paper | ours: mean PE | 95 % CI | perfect | µs / decision |",
        "| --- | ---: | ---: | ---: | ---: | ---: |",
    ]
    rows = [(f"`{n}`", n, P.TABLE2C.get(n)) for n in m.names]
    for family, pattern in AGENT_FAMILIES.items():
        spec = pattern.format(w=5, h=5)
        paper = P.TABLE2C_AGENT if family == "paper agent" else None
        note = " (the paper's method)" if family == "paper agent" else ""
        rows.append((f"{family} `{spec}`{note}", spec, paper))
    for label, spec, paper in rows:
        s = m.summaries[b5.name].get(spec)
        if s is None:
            md.append(_row([label, _pct(paper, 0), "—", "—", "—", "—"]))
            continue
        stats = [_pct(s.mean_pe, 2), f"± {_pct(s.ci95, 2)}", _pct(s.perfect)]
        md.append(_row([label, _pct(paper, 0), *stats, f"{s.us_per_decision:.1f}"]))
    return md


def fig6_md(m: Measurements) -> list[str]:
    """Fig. 6 as a table (the figure itself is :func:`deeppack.plots.fig6`)."""
    md = [
        "### Fig. 6: mean PE (%) against the bin side W, by item type",
        "",
        *_header(["items", "W", "episodes", "paper (DRL)"], m.columns),
    ]
    for line, bs in m.groups["fig6"].items():
        for b in bs:
            first = [line, str(b.width), str(len(m.seqs[b.name])), _pct(b.paper_pe)]
            md.append(_row([*first, *m.agent_cells(b), *m.cells(b)]))
    return [*md, "", "![Fig. 6](fig6.png)", ""]


def limit_md(m: Measurements) -> list[str]:
    """Distance to the limit: every policy against each sequence's offline optimum."""
    limit = m.groups["limit"]
    title = (
        f"Distance to the limit: {limit.name} ({len(m.seqs[limit.name])} sequences of 25 random "
        "items on 5 x 5) against each sequence's offline optimum"
    )
    return [markdown_table(list(m.summaries[limit.name].values()), title)]


def beyond_md(m: Measurements) -> list[str]:
    """Beyond the paper: strip cuts, a rectangular bin, the published strip-cut files."""
    beyond, pat = m.groups["beyond"], m.groups["pat"]
    if not beyond and not pat:
        return []
    md = [
        "",
        "### Beyond the paper: strip cuts, a rectangular bin, the published strip-cut files "
        "(mean PE, %; every sequence perfectly packable)",
        "",
        *_header(["benchmark", "bin", "episodes", "published"], m.columns),
    ]
    rows = [(b.name, b, None) for b in beyond]
    rows += [
        (f"published {PAT_FILES[side]}", b, P.PAT_PUBLISHED.get(side)) for side, b in pat.items()
    ]
    for label, b, published in rows:  # _pct(None) is "—"
        first = [label, f"{b.width}x{b.height}", str(len(m.seqs[b.name])), _pct(published)]
        md.append(_row([*first, *m.agent_cells(b), *m.cells(b)]))
    return md


def report_json(cfg: ReproduceConfig, m: Measurements, seconds: float) -> dict[str, Any]:
    """``reproduce.json``: the configuration, machine, timings and every summary."""
    return {
        "config": {k: (str(v) if isinstance(v, Path) else v) for k, v in asdict(cfg).items()},
        "machine": {
            "platform": platform.platform(),
            "processor": platform.processor(),
            "cpu_count": os.cpu_count(),
        },
        "seconds": {"total": seconds, **m.seconds},
        "policies": m.names,
        "agents": {f: {f"{w}x{h}": s for (w, h), s in fam.items()} for f, fam in m.agents.items()},
        "agents_missing": m.agent_missing,
        "benchmarks": {
            name: {
                "bin": [b.width, b.height],
                "episodes": len(m.seqs[name]),
                "seed": b.seed,
                "paper_pe": b.paper_pe,
                "optimum": m.optima[name],
                "summaries": {k: s.as_dict() for k, s in m.summaries[name].items()},
            }
            for name, b in m.benches.items()
        },
        "paper_table2c": {**P.TABLE2C, "agent": P.TABLE2C_AGENT},
        "pat_published": {f"{s}x{s}": v for s, v in P.PAT_PUBLISHED.items()},
    }


def reproduce(cfg: ReproduceConfig) -> Report:
    """Run the paper's evaluation and write the report files into ``cfg.out``."""
    t_start = time.perf_counter()
    if cfg.out is None:
        cfg = replace(cfg, out=fresh_dir("reproduce"))
    m = measure(cfg)
    md = table1_md(m) + [""] + table2_md(m) + [""] + table2c_md(m) + [""] + fig6_md(m)
    md += limit_md(m) + beyond_md(m)
    loaded = ", ".join(m.agent_specs) if m.agent_specs else "none"
    md += ["", f"Agents loaded: {loaded}."]
    text = "\n".join(md) + "\n"

    files = [cfg.out / "reproduce.md", cfg.out / "reproduce.json", cfg.out / "optima.json"]
    if cfg.plot:
        from .plots import fig6

        files.append(fig6(cfg.out / "fig6.png", m.summaries, m.groups["fig6"], m.names, m.agents))
    data = report_json(cfg, m, time.perf_counter() - t_start)
    (cfg.out / "reproduce.md").write_text(text)
    (cfg.out / "reproduce.json").write_text(json.dumps(data, indent=1) + "\n")
    return Report(text, data, files)
