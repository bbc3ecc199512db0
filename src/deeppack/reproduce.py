"""Reproduce the paper's evaluation: Table I, Table II, Table II(c), Fig. 6, and the limit.

:func:`reproduce` runs every registered heuristic (and the trained agent ``agent:paper-WxW``
for each bin size where :func:`deeppack.load` can load one) on the very same benchmark sequences
and writes, in the output folder:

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
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

from . import benchmarks as B
from .evaluate import Job, Summary, evaluate_many, markdown_table, summarize
from .generators import TABLE1
from .optimum import OptimumCache, benchmark_optima

SIDES = (3, 4, 5)

# The paper's Table II(c): its own method's name in that table and each baseline's figure.
PAPER_TABLE2C: dict[str, float] = {"shelf": 0.72, "shelf-next-fit": 0.73, "skyline": 0.85}
PAPER_TABLE2C_AGENT = 0.91
# The paper's Fig. 6 (read from its text: unit 1.0 for every W; squares 1.0 / 0.94 / 0.95;
# rectangles and squares 0.90 / 0.95 / 0.91), the same numbers as the benchmarks' paper_pe.
FIG6_LINES: dict[str, str] = {
    "unit": "paper-unit-{s}x{s}",
    "squares": "paper-squares-{s}x{s}",
    "rectangles": "paper-{s}x{s}",
}
_FIG6_TITLES = {
    "unit": "unit items (W² of 1 x 1)",
    "squares": "squares only (tilings)",
    "rectangles": "rectangles and squares (cuts)",
}
# Column order: the paper's three baselines first, then the rest by name.
_FIRST = ("shelf", "shelf-next-fit", "skyline")


@dataclass
class ReproduceConfig:
    """What :func:`reproduce` runs; the CLI ``deeppack reproduce`` mirrors it."""

    out: Path = Path("docs/results")
    """Folder for reproduce.md, reproduce.json, fig6.png and optima.json."""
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
    """Add ``agent:paper-WxW`` wherever it loads."""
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


def heuristics(include_random: bool = False) -> list[str]:
    """Registered policy names in table order (the paper's three baselines first)."""
    from . import policies

    names = [n for n in policies.available() if include_random or n != "random"]
    return [n for n in _FIRST if n in names] + sorted(n for n in names if n not in _FIRST)


def load_agents(sides: tuple[int, ...] = SIDES) -> tuple[dict[int, str], dict[int, str]]:
    """``({side: "agent:paper-SxS"} for loadable agents, {side: why not} for the others)``."""
    from . import policies

    found, missing = {}, {}
    for s in sides:
        spec = f"agent:paper-{s}x{s}"
        try:
            policies.get(spec)
        except Exception as exc:  # any failure to load means "no agent column"
            missing[s] = f"{type(exc).__name__}: {exc}".splitlines()[0]
        else:
            found[s] = spec
    return found, missing


def _deterministic(spec: str) -> bool:
    from . import policies

    if spec == "random":
        return False
    return bool(getattr(policies.get(spec), "deterministic", True))


def _pct(x: float | None, digits: int = 1) -> str:
    return "—" if x is None else f"{100 * x:.{digits}f}"


def _sequence_text(key: str) -> str:
    return ", ".join(f"{n} – {w}x{h}" for n, w, h in TABLE1[key][1])


def _row(cells: list[str]) -> str:
    return "| " + " | ".join(cells) + " |"


def _header(first: list[str], cols: list[str]) -> list[str]:
    head = first + cols
    return [_row(head), _row(["---"] * len(first[:1]) + ["---:"] * (len(head) - 1))]


def reproduce(cfg: ReproduceConfig) -> Report:
    """Run the paper's evaluation and write the report files into ``cfg.out``."""
    t_start = time.perf_counter()
    if cfg.workers < 1:
        raise ValueError("workers must be at least 1")
    if cfg.episodes is not None and cfg.episodes < 1:
        raise ValueError("episodes must be at least 1")
    from . import policies

    names = list(cfg.policies) if cfg.policies else heuristics(cfg.include_random)
    for n in names:
        policies.get(n)  # unknown name: ValueError before any work
    agents, agent_missing = load_agents() if cfg.agent else ({}, {})

    table1 = [B.BENCHMARKS[f"table1-{k}"] for k in TABLE1]
    table2 = [B.BENCHMARKS[f"paper-{s}x{s}"] for s in SIDES]
    fig6 = {line: [B.BENCHMARKS[p.format(s=s)] for s in SIDES] for line, p in FIG6_LINES.items()}
    limit = [B.BENCHMARKS["random-5x5"]]
    benches = {b.name: b for b in table1 + table2 + [b for v in fig6.values() for b in v] + limit}

    seqs = {name: b.sequences(cfg.episodes) for name, b in benches.items()}
    det = {n: _deterministic(n) for n in names + list(agents.values())}
    jobs = []
    for name, b in benches.items():
        specs = names + ([agents[b.width]] if b.width == b.height and b.width in agents else [])
        for spec in specs:
            jobs.append(Job((name, spec), spec, b.width, b.height, seqs[name], dedupe=det[spec]))
    t0 = time.perf_counter()
    results = evaluate_many(jobs, workers=cfg.workers, progress=cfg.progress, desc="reproduce")
    t_eval = time.perf_counter() - t0

    t0 = time.perf_counter()
    cfg.out.mkdir(parents=True, exist_ok=True)
    cache = OptimumCache(cfg.out / "optima.json")
    summaries: dict[str, dict[str, Summary]] = {}
    opt_info: dict[str, dict[str, Any]] = {}
    for name, b in benches.items():
        opt, proven = benchmark_optima(
            b.optimum, seqs[name], b.width, b.height, cache=cache, time_limit=cfg.optimum_time_limit
        )
        opt_info[name] = {
            "kind": b.optimum,
            "mean": None if opt is None else sum(opt) / len(opt),
            "proven": proven,
        }
        summaries[name] = {
            spec: summarize(results[(name, spec)], opt, proven)
            for spec in names + list(agents.values())
            if (name, spec) in results
        }
    cache.save()
    t_opt = time.perf_counter() - t0

    def agent_col(b: B.Benchmark) -> str:
        spec = agents.get(b.width)
        return _pct(summaries[b.name][spec].mean_pe) if spec else "—"

    def cells(b: B.Benchmark) -> list[str]:
        return [_pct(summaries[b.name][n].mean_pe) for n in names]

    def _count(bs: list[B.Benchmark]) -> str:
        return "/".join(sorted({str(len(seqs[b.name])) for b in bs}))

    md: list[str] = []
    policy_cols = [f"`{n}`" for n in names]
    md += [
        f"### Table I: fixed item sets, {_count(table1)} random orders each (mean PE, %)",
        "",
        *_header(
            ["bin", "sequence (count – w x h)", "paper (DRL)", "optimum", "agent"], policy_cols
        ),
    ]
    for b in table1:
        key = b.name[len("table1-") :]
        md.append(
            _row(
                [
                    f"{b.width}x{b.height}",
                    _sequence_text(key),
                    _pct(b.paper_pe),
                    _pct(opt_info[b.name]["mean"]),
                    agent_col(b),
                    *cells(b),
                ]
            )
        )
    md += [
        "",
        f"### Table II: guillotine-cut rectangles and squares, {_count(table2)} sequences per bin "
        "(mean PE, %)",
        "",
        *_header(["bin", "paper (DRL)", "agent"], policy_cols),
    ]
    for b in table2:
        md.append(_row([f"{b.width}x{b.height}", _pct(b.paper_pe), agent_col(b), *cells(b)]))
    b5 = B.BENCHMARKS["paper-5x5"]
    md += [
        "",
        f"### Table II(c): every method on the same {len(seqs[b5.name])} paper-5x5 sequences",
        "",
        "| method | paper | ours: mean PE | 95 % CI | perfect | µs / decision |",
        "| --- | ---: | ---: | ---: | ---: | ---: |",
    ]
    rows = [(n, PAPER_TABLE2C.get(n)) for n in names]
    rows.append((agents.get(5, "agent:paper-5x5"), PAPER_TABLE2C_AGENT))
    for spec, paper in rows:
        s = summaries[b5.name].get(spec)
        label = f"`{spec}`" + (" (the paper's method)" if spec.startswith("agent:") else "")
        if s is None:
            md.append(_row([label, _pct(paper, 0), "—", "—", "—", "—"]))
            continue
        md.append(
            _row(
                [
                    label,
                    _pct(paper, 0),
                    _pct(s.mean_pe, 2),
                    f"± {_pct(s.ci95, 2)}",
                    _pct(s.perfect),
                    f"{s.us_per_decision:.1f}",
                ]
            )
        )
    md += [
        "",
        "### Fig. 6: mean PE (%) against the bin side W, by item type",
        "",
        *_header(["items", "W", "episodes", "paper (DRL)", "agent"], policy_cols),
    ]
    for line, bs in fig6.items():
        for b in bs:
            md.append(
                _row(
                    [
                        line,
                        str(b.width),
                        str(len(seqs[b.name])),
                        _pct(b.paper_pe),
                        agent_col(b),
                        *cells(b),
                    ]
                )
            )
    md += ["", "![Fig. 6](fig6.png)", ""]
    rb = limit[0]
    md.append(
        markdown_table(
            list(summaries[rb.name].values()),
            f"Distance to the limit: {rb.name} ({len(seqs[rb.name])} sequences of 25 random items "
            "on 5 x 5) against each sequence's offline optimum",
        )
    )
    md += [
        "",
        "Agent columns: "
        + (", ".join(agents.values()) if agents else "none loadable")
        + "".join(f"; paper-{s}x{s}: {why}" for s, why in agent_missing.items()),
    ]
    text = "\n".join(md) + "\n"

    files = []
    if cfg.plot:
        files.append(plot_fig6(cfg.out / "fig6.png", summaries, fig6, names, agents))
    seconds = time.perf_counter() - t_start
    data = {
        "config": {k: (str(v) if isinstance(v, Path) else v) for k, v in asdict(cfg).items()},
        "machine": {
            "platform": platform.platform(),
            "processor": platform.processor(),
            "cpu_count": os.cpu_count(),
        },
        "seconds": {"total": seconds, "episodes": t_eval, "optimum": t_opt},
        "policies": names,
        "agents": agents,
        "agents_missing": {str(k): v for k, v in agent_missing.items()},
        "benchmarks": {
            name: {
                "bin": [b.width, b.height],
                "episodes": len(seqs[name]),
                "seed": b.seed,
                "paper_pe": b.paper_pe,
                "optimum": opt_info[name],
                "summaries": {k: s.as_dict() for k, s in summaries[name].items()},
            }
            for name, b in benches.items()
        },
        "paper_table2c": {**PAPER_TABLE2C, "agent": PAPER_TABLE2C_AGENT},
    }
    (cfg.out / "reproduce.md").write_text(text)
    (cfg.out / "reproduce.json").write_text(json.dumps(data, indent=1) + "\n")
    files = [cfg.out / "reproduce.md", cfg.out / "reproduce.json", cache.path, *files]
    return Report(text, data, [f for f in files if f is not None])


def plot_fig6(
    path: Path,
    summaries: dict[str, dict[str, Summary]],
    fig6: dict[str, list[B.Benchmark]],
    names: list[str],
    agents: dict[int, str],
) -> Path:
    """Fig. 6 as a PNG: one panel per item type, PE against W, the paper's line beside ours."""
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError as exc:  # pragma: no cover - depends on the environment
        raise ModuleNotFoundError(
            "fig6.png needs matplotlib; install it with: pip install 'deeppack[eval]'",
            name="matplotlib",
        ) from exc
    fig, axes = plt.subplots(1, len(fig6), figsize=(4.2 * len(fig6) + 2.0, 4.0), sharey=True)
    cmap = plt.get_cmap("tab10")
    for ax, (line, bs) in zip(axes, fig6.items(), strict=True):
        sides = [b.width for b in bs]
        ax.plot(sides, [b.paper_pe for b in bs], "k--o", lw=2.5, label="paper (DRL)", zorder=5)
        if agents:
            pts = [
                (b.width, summaries[b.name][agents[b.width]].mean_pe)
                for b in bs
                if b.width in agents
            ]
            ax.plot(*zip(*pts, strict=True), "r-s", lw=2.5, label="agent (ours)", zorder=6)
        for i, n in enumerate(names):
            ax.plot(
                sides,
                [summaries[b.name][n].mean_pe for b in bs],
                "-",
                marker=".",
                color=cmap(i % 10),
                lw=1.2,
                label=n,
            )
        ax.set_title(_FIG6_TITLES.get(line, line))
        ax.set_xlabel("bin side W")
        ax.set_xticks(sides)
        ax.grid(alpha=0.3)
    axes[0].set_ylabel("mean packing efficiency")
    handles, labels = axes[0].get_legend_handles_labels()
    fig.legend(handles, labels, fontsize=8, loc="center right")
    fig.suptitle("Fig. 6 reproduced: the paper's DRL figures beside ours")
    fig.tight_layout(rect=(0, 0, 0.85, 1))
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
