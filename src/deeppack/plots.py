"""Matplotlib figures, imported lazily: nothing else in deeppack imports matplotlib.

- :func:`fig6`: the paper's Fig. 6 reproduced (``deeppack reproduce``);
- :func:`training_curves`: a training run's curves (``curves.png``).

A missing matplotlib raises ``ModuleNotFoundError`` naming the extra to install.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

FIG6_TITLES = {
    "unit": "unit items (W² of 1 x 1)",
    "squares": "squares only (tilings)",
    "rectangles": "rectangles and squares (cuts)",
}


def _pyplot(what: str, extra: str) -> Any:
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError as exc:  # pragma: no cover - depends on the environment
        raise ModuleNotFoundError(
            f"{what} needs matplotlib; install it with: pip install 'deeppack[{extra}]'",
            name="matplotlib",
        ) from exc
    return plt


def fig6(
    path: Path,
    summaries: dict[str, dict[str, Any]],
    fig6: dict[str, list[Any]],
    names: list[str],
    agents: dict[str, dict[tuple[int, int], str]],
) -> Path:
    """Fig. 6 as a PNG: one panel per item type, PE against W, the paper's line beside ours.

    Args:
        path: the PNG to write.
        summaries: benchmark name -> policy spec -> :class:`~deeppack.evaluate.Summary`.
        fig6: item type -> its benchmarks by bin side.
        names: the heuristics to draw.
        agents: agent family -> ``{(w, h): spec}``.
    """
    plt = _pyplot("fig6.png", "eval")
    fig, axes = plt.subplots(1, len(fig6), figsize=(4.2 * len(fig6) + 2.0, 4.0), sharey=True)
    cmap = plt.get_cmap("tab10")
    agent_styles = {"paper agent": "r-s", "strong agent": "m-^"}
    for ax, (line, bs) in zip(axes, fig6.items(), strict=True):
        sides = [b.width for b in bs]
        ax.plot(sides, [b.paper_pe for b in bs], "k--o", lw=2.5, label="paper (DRL)", zorder=5)
        for family, fam in agents.items():
            pts = [
                (b.width, summaries[b.name][fam[(b.width, b.height)]].mean_pe)
                for b in bs
                if (b.width, b.height) in fam
            ]
            if pts:
                xs, ys = zip(*pts, strict=True)
                style = agent_styles.get(family, "-s")
                ax.plot(xs, ys, style, lw=2.5, label=family, zorder=6)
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
        ax.set_title(FIG6_TITLES.get(line, line))
        ax.set_xlabel("bin side W")
        ax.set_xticks(sides)
        ax.grid(alpha=0.3)
    axes[0].set_ylabel("mean packing efficiency")
    handles, labels = [], []
    for ax in axes:  # every label once, whichever panel has it
        for h, lab in zip(*ax.get_legend_handles_labels(), strict=True):
            if lab not in labels:
                handles.append(h)
                labels.append(lab)
    fig.legend(handles, labels, fontsize=8, loc="center right")
    fig.suptitle("Fig. 6 reproduced: the paper's DRL figures beside ours")
    fig.tight_layout(rect=(0, 0, 0.85, 1))
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def training_curves(
    path: Path,
    metrics: list[dict[str, Any]],
    evals: list[dict[str, Any]],
    title: str,
    eval_key: str = "pe",
) -> Path:
    """A run's curves as PNG (the paper's Fig. 5): the loss (top) and the packing efficiency of
    the training episodes and of the validations (bottom) against decisions (environment steps).

    Args:
        path: the PNG to write (atomically: a temporary file, then a rename).
        metrics: rows keyed ``step``, ``loss``, ``recent_pe`` (``metrics.csv``).
        evals: validation rows keyed ``step`` and ``eval_key`` (``eval.csv``).
        title: the figure's title.
        eval_key: the validation PE's key.
    """
    plt = _pyplot("curves.png", "train")
    steps = [m["step"] for m in metrics]
    fig, (ax_loss, ax_pe) = plt.subplots(2, 1, figsize=(6, 5), sharex=True)
    ax_loss.plot(steps, [m["loss"] for m in metrics], lw=1)
    ax_loss.set_ylabel("loss")
    ax_loss.set_title(title)
    ax_pe.plot(steps, [m["recent_pe"] for m in metrics], lw=1, label="training episodes")
    if evals:
        ax_pe.plot(
            [e["step"] for e in evals], [e[eval_key] for e in evals], "o-", ms=3, label="validation"
        )
    ax_pe.set_ylabel("packing efficiency")
    ax_pe.set_xlabel("decisions (environment steps)")
    ax_pe.set_ylim(0, 1.02)
    ax_pe.legend(loc="lower right")
    fig.tight_layout()
    import io

    from .fileio import atomic_write_bytes

    buf = io.BytesIO()  # a temporary file unique to this writer, then a rename
    fig.savefig(buf, format="png", dpi=100)
    plt.close(fig)
    atomic_write_bytes(path, buf.getvalue())
    return path


def pe_vs_k(path: Path, curves: dict[str, dict[str, list[tuple[int, float, float]]]], title: str):
    """PE against ``k`` (lookahead or buffer size), one panel per stream family.

    Args:
        path: the PNG to write.
        curves: ``{family: {line label: [(k, mean PE, 95 % CI half-width), ...]}}``.
        title: the figure's title.
    """
    plt = _pyplot("the PE-vs-k plot", "eval")
    fig, axes = plt.subplots(1, len(curves), figsize=(4.2 * len(curves), 3.4), squeeze=False)
    for ax, (family, lines) in zip(axes[0], curves.items(), strict=True):
        for label, pts in lines.items():
            ks, pe, ci = zip(*pts, strict=True)
            ax.errorbar(
                ks,
                [100 * p for p in pe],
                yerr=[100 * c for c in ci],
                marker="o",
                capsize=3,
                label=label,
            )
        ax.set_title(family)
        ax.set_xlabel("k")
        ax.set_ylabel("mean PE (%)")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
