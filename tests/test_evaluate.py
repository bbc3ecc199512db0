"""The evaluator and its commands: same sequences for every policy, the env's own counts,
deduplication, summaries, and the files `deeppack evaluate` / `deeppack reproduce` promise."""

from __future__ import annotations

import csv
import json
import sys

import numpy as np
import pytest

from deeppack import benchmarks, cli, policies
from deeppack import grid as G
from deeppack.evaluate import (
    EpisodeRecord,
    Job,
    evaluate,
    evaluate_many,
    markdown_table,
    summarize,
)
from deeppack.policies.simple import FirstFit


class Recorder(FirstFit):
    """First fit that writes down every item it is shown."""

    name = "recorder"

    def __init__(self) -> None:
        self.seen: list[list[tuple[int, int]]] = []

    def reset(self, seed=None):
        self.seen.append([])

    def act(self, observation, action_mask=None):
        self.seen[-1].append(G.item_from_image(observation[1]))
        return super().act(observation, action_mask)


class AlwaysTopLeft:
    """Always answers action 0, feasible or not."""

    name = "always-top-left"

    def reset(self, seed=None):
        pass

    def act(self, observation, action_mask=None):
        return 0


def test_evaluate__every_policy_sees_the_same_sequences():
    bench = benchmarks.get("random-5x5")
    seqs = bench.sequences(8)
    a, b = Recorder(), Recorder()
    evaluate_many([Job("a", a, 5, 5, seqs), Job("b", b, 5, 5, seqs)])
    assert a.seen == b.seen and len(a.seen) == len(seqs)
    # ... and what they see is each sequence itself, in order (cut short only by a full bin).
    for seen, items in zip(a.seen, seqs, strict=True):
        assert seen == items[: len(seen)] and len(seen) >= 1


def test_evaluate__infeasible_action_counts_as_invalid_never_as_placed():
    items = [(2, 2), (1, 1), (3, 1), (2, 2)]
    (rec,) = evaluate(AlwaysTopLeft(), 3, 3, [items])
    assert rec.placed == 1 and rec.invalid == 3 and rec.skipped == 0
    assert rec.pe == pytest.approx(4 / 9)


def test_evaluate__records_follow_sequence_order_and_names():
    seqs = benchmarks.get("paper-4x4").sequences(6)
    recs = evaluate("first-fit", 4, 4, seqs)
    assert [r.episode for r in recs] == list(range(6))
    assert {r.policy for r in recs} == {"first-fit"}
    assert all(r.decisions >= r.placed + r.skipped + r.invalid for r in recs)


def test_evaluate__dedupe_gives_the_same_records_as_running_every_episode():
    seqs = benchmarks.get("table1-5x5-s2").sequences(150)
    assert len({tuple(s) for s in seqs}) < len(seqs)  # the orders repeat
    full = evaluate("max-contact", 5, 5, seqs)
    dedup = evaluate("max-contact", 5, 5, seqs, dedupe=True)
    keep = ("episode", "pe", "placed", "skipped", "invalid", "decisions")
    assert [[getattr(r, k) for k in keep] for r in full] == [
        [getattr(r, k) for k in keep] for r in dedup
    ]


def test_evaluate__workers_give_the_same_records_as_one_process():
    seqs = benchmarks.get("paper-5x5").sequences(40)
    one = evaluate("first-fit", 5, 5, seqs)
    two = evaluate("first-fit", 5, 5, seqs, workers=2)
    assert [(r.episode, r.pe, r.placed) for r in one] == [(r.episode, r.pe, r.placed) for r in two]


def test_evaluate__workers_need_policy_names():
    with pytest.raises(ValueError, match="by name"):
        evaluate(FirstFit(), 3, 3, [[(1, 1)]] * 2, workers=2)


def _rec(i: int, pe: float) -> EpisodeRecord:
    return EpisodeRecord("p", i, pe, 1, 0, 0, 2, 1e-6)


def test_summarize__mean_ci_perfect_and_time_per_decision():
    pes = [1.0, 0.5, 1.0, 0.75]
    s = summarize([_rec(i, pe) for i, pe in enumerate(pes)])
    assert s.mean_pe == pytest.approx(np.mean(pes))
    assert s.ci95 == pytest.approx(1.96 * np.std(pes, ddof=1) / 2)
    assert s.perfect == pytest.approx(0.5)
    assert s.us_per_decision == pytest.approx(1e6 * 4e-6 / 8)
    assert s.mean_optimum is None and s.gap is None


def test_summarize__gap_and_ratio_against_per_episode_optimum():
    recs = [_rec(0, 0.5), _rec(1, 0.8)]
    s = summarize(recs, optimum=[1.0, 0.8], optimum_proven=True)
    assert s.mean_optimum == pytest.approx(0.9)
    assert s.gap == pytest.approx(0.25)  # mean of (1.0 - 0.5, 0.8 - 0.8)
    assert s.ratio == pytest.approx(0.75)  # mean of (0.5, 1.0)
    assert "PE / optimum" in markdown_table([s])


def test_summarize__pe_above_the_optimum_is_an_error():
    with pytest.raises(ValueError, match="above its offline optimum"):
        summarize([_rec(0, 0.9)], optimum=[0.8])


def test_cli_evaluate__writes_the_files_it_promises(tmp_path, capsys):
    out = tmp_path / "ev"
    argv = ["evaluate", "--policy", "first-fit", "--policy", "max-contact"]
    argv += ["--benchmark", "random-5x5", "--episodes", "6", "--out", str(out), "--no-progress"]
    assert cli.main(argv) == 0
    assert "max-contact" in capsys.readouterr().out
    rows = list(csv.DictReader((out / "episodes.csv").open()))
    assert len(rows) == 12 and {r["policy"] for r in rows} == {"first-fit", "max-contact"}
    summary = json.loads((out / "summary.json").read_text())
    assert summary["benchmark"] == "random-5x5" and len(summary["policies"]) == 2
    for s in summary["policies"]:
        assert s["mean_optimum"] >= s["mean_pe"] and s["gap"] >= 0
    assert "95 % CI" in (out / "summary.md").read_text()
    assert (out / "optima.json").exists()


def test_cli_evaluate__group_runs_every_member(tmp_path, capsys):
    out = tmp_path / "grp"
    argv = ["evaluate", "--benchmark", "paper-unit", "--episodes", "2", "--out", str(out)]
    assert cli.main(argv + ["--no-progress"]) == 0
    names = [b["benchmark"] for b in json.loads((out / "summary.json").read_text())["benchmarks"]]
    assert names == list(benchmarks.GROUPS["paper-unit"])


@pytest.mark.parametrize(
    "argv",
    [
        ["evaluate", "--benchmark", "no-such-bench"],
        ["evaluate", "--policy", "no-such-policy"],
        ["evaluate", "--benchmark", "file:/no/such/file.jsonl"],
        ["reproduce", "--policy", "no-such-policy"],
    ],
    ids=["benchmark", "policy", "file", "reproduce-policy"],
)
def test_cli__bad_names_exit_2_with_one_line(argv, capsys):
    assert cli.main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith(f"deeppack {argv[0]}: error:") and "\n" not in err


@pytest.mark.slow
def test_cli_reproduce__episodes_20_writes_every_table(tmp_path, capsys):
    out = tmp_path / "rep"
    assert cli.main(["reproduce", "--episodes", "20", "--out", str(out), "--workers", "2"]) == 0
    md = (out / "reproduce.md").read_text()
    assert md == capsys.readouterr().out.rstrip("\n") + "\n"
    for heading in ("Table I:", "Table II:", "Table II(c)", "Fig. 6", "Distance to the limit"):
        assert heading in md
    # the ten rectangle heuristics (the nine cross-checked against rectpack, and columns): not
    # random, the stream options' or the polyomino baseline
    stream = ("lookahead-", "buffer-", "bins-")
    names = [
        n
        for n in policies.available()
        if n not in ("random", "bottom-left-fill") and not n.startswith(stream)
    ]
    assert len(names) == 10 and "columns" in names
    data = json.loads((out / "reproduce.json").read_text())
    assert data["policies"] == [n for n in data["policies"] if n in names]
    assert sorted(data["policies"]) == sorted(names)
    for name in names:
        assert f"`{name}`" in md
    assert "`buffer-bssf`" not in md and "`bottom-left-fill`" not in md
    for bench in data["benchmarks"].values():
        assert bench["episodes"] <= 20
        assert set(names) <= set(bench["summaries"])
    assert (out / "fig6.png").read_bytes()[:4] == b"\x89PNG"
    assert (out / "optima.json").exists()


def test_cli_evaluate__missing_ortools_names_the_eval_extra(monkeypatch, capsys):
    _hide_ortools(monkeypatch)
    argv = ["evaluate", "--policy", "first-fit", "--benchmark", "random-5x5", "--episodes", "2"]
    assert cli.main(argv + ["--no-progress"]) == 2
    err = capsys.readouterr().err.strip()
    assert "ortools" in err and "deeppack[eval]" in err and "\n" not in err


def _hide_ortools(monkeypatch) -> None:
    """Make every import of OR-Tools fail, as on a machine without the [eval] extra."""
    for mod in ("ortools", "ortools.sat", "ortools.sat.python", "ortools.sat.python.cp_model"):
        monkeypatch.setitem(sys.modules, mod, None)


def test_reproduce__agent_column_filled_where_a_model_loads_and_dash_elsewhere(
    tmp_path, monkeypatch
):
    from deeppack import reproduce as R

    # Stand-ins: "paper agent" resolves to a heuristic for 3x3 only; "strong agent" never loads.
    monkeypatch.setattr(
        R,
        "AGENT_FAMILIES",
        {"paper agent": "max-contact-{w}x{h}", "strong agent": "agent:no-such-{w}x{h}"},
    )
    real_get = policies.get

    def fake_get(name, **kw):
        return real_get("max-contact" if name == "max-contact-3x3" else name, **kw)

    import deeppack.evaluate as E

    monkeypatch.setattr(policies, "get", fake_get)
    monkeypatch.setattr(E, "get_policy", fake_get)
    monkeypatch.setattr(E, "_POLICIES", {})
    monkeypatch.setattr(policies, "available", lambda: {"first-fit": "", "max-contact": ""})
    cfg = R.ReproduceConfig(out=tmp_path, episodes=5, beyond=False, plot=False)
    report = R.reproduce(cfg)
    assert report.data["agents"] == {"paper agent": {"3x3": "max-contact-3x3"}, "strong agent": {}}
    s = report.data["benchmarks"]["paper-3x3"]["summaries"]
    assert s["max-contact-3x3"]["mean_pe"] == s["max-contact"]["mean_pe"]
    rows = {line.split(" | ")[0]: line for line in report.markdown.splitlines()}
    cells = rows["| 3x3"].strip(" |").split(" | ")
    # bin, paper, paper agent, strong agent, first-fit, max-contact
    assert cells[2] == f"{100 * s['max-contact']['mean_pe']:.1f}" and cells[3] == "—"
    assert rows["| 4x4"].strip(" |").split(" | ")[2] == "—"


class ReadmeNoSeed:
    """A policy written from the README's first protocol text: ``reset()`` with no seed."""

    def __init__(self) -> None:
        self.resets = 0

    def reset(self):
        self.resets += 1

    def act(self, observation, action_mask):
        return int(np.flatnonzero(action_mask)[0])


class KeywordSeed(ReadmeNoSeed):
    def reset(self, *, seed=None):
        self.resets += 1
        self.seed = seed


class NoReset:
    def act(self, observation, action_mask):
        return int(np.flatnonzero(action_mask)[0])


@pytest.mark.parametrize(
    "make", [ReadmeNoSeed, KeywordSeed, NoReset], ids=["reset()", "reset(*, seed)", "no-reset"]
)
def test_evaluate__policy_protocol_variants_are_accepted(make):
    seqs = benchmarks.get("paper-3x3").sequences(3)
    policy = make()
    recs = evaluate(policy, 3, 3, seqs)
    ref = evaluate(FirstFit(), 3, 3, seqs)
    assert [r.pe for r in recs] == [r.pe for r in ref]
    assert recs[0].policy == make.__name__
    if hasattr(policy, "resets"):
        assert policy.resets == 3
    if make is KeywordSeed:
        assert policy.seed == 2


def test_policy_protocol__readme_example_runs():
    import re
    from pathlib import Path

    readme = (Path(__file__).parent.parent / "README.md").read_text()
    block = re.search(r"```python\n(class MyPolicy:.*?)```", readme, re.S).group(1)
    ns: dict = {}
    exec(block, ns)
    policy = ns["MyPolicy"]()
    assert isinstance(policy, policies.PolicyProtocol)
    recs = evaluate(policy, 3, 3, benchmarks.get("paper-3x3").sequences(2))
    assert recs[0].policy == "my-policy" and recs[0].invalid == 0
