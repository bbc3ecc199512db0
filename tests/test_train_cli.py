"""``deeppack train`` for every preset, run for real with budgets of seconds: ``--steps`` is a
decision budget everywhere, a flag that does not apply is an error naming it, an unknown preset
lists them all, one ``--set`` syntax, the same logs for every trainer."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import pytest

pytest.importorskip("torch")

from deeppack import cli, load  # noqa: E402
from deeppack.agents.afterstate import StrongPolicy  # noqa: E402
from deeppack.commands.train import DQN_ONLY, PRESETS  # noqa: E402

# the afterstate trainer with every per-round cost cut down
TINY_AFTERSTATE = ["--set", "warm_updates=20", "--set", "episodes_per_iter=20",
                   "--set", "updates_per_iter=10", "--set", "val_every=1",
                   "--set", "val_episodes=20", "--set", "batch_size=32"]  # fmt: skip
TINY_EXPECTED = ["--set", "episodes=200", "--set", "steps_per_stage=5",
                 "--set", "val_episodes=20"]  # fmt: skip


def _rows(path: Path) -> list[dict[str, str]]:
    with path.open(newline="") as fh:
        return list(csv.DictReader(fh))


def _train(*args: str) -> int:
    return cli.main(["train", "--no-progress", *args])


@pytest.mark.parametrize("steps", [100, 700])
def test_train_cli__steps_honoured_by_strong_preset(tmp_path, capsys, steps: int) -> None:
    out = tmp_path / "run"
    assert _train("--preset", "strong", "--bin", "3x3", "--steps", str(steps), "--seed", "1",
                  "--out", str(out), *TINY_AFTERSTATE) == 0  # fmt: skip
    rows = _rows(out / "metrics.csv")
    decisions = int(rows[-1]["step"])
    # cut at the episode that reaches the budget: a 3x3 cut episode has at most 9 items
    assert steps <= decisions < steps + 9
    assert f"done: {decisions} decisions" in capsys.readouterr().out


def test_train_cli__steps_spans_the_warm_start_and_rounds(tmp_path) -> None:
    out = tmp_path / "run"
    assert _train("--preset", "afterstate", "--bin", "3x3", "--steps", "400", "--out", str(out),
                  "--set", "warm_episodes=30", *TINY_AFTERSTATE) == 0  # fmt: skip
    rows = _rows(out / "metrics.csv")
    assert rows[0]["round"] == "0" and int(rows[0]["step"]) < 400  # 30 warm-start episodes
    assert int(rows[-1]["round"]) >= 2  # then rounds of 20 episodes until the budget
    assert 400 <= int(rows[-1]["step"]) < 409
    evals = _rows(out / "eval.csv")
    assert evals[-1]["step"] == rows[-1]["step"]  # the last, cut round is validated


def test_train_cli__steps_honoured_by_staged_dp_preset(tmp_path, capsys) -> None:
    out = tmp_path / "run"
    assert _train("--preset", "expected", "--bin", "3x3", "--steps", "2000", "--out", str(out),
                  *TINY_EXPECTED) == 0  # fmt: skip
    rows = _rows(out / "metrics.csv")
    # 9 items an episode: two rounds of 200 episodes would be 3600 decisions; the second is cut
    assert [int(r["step"]) for r in rows] == [0, 1800, 2007]
    assert [int(r["episodes"]) for r in rows] == [0, 200, 223]
    assert "done: 2007 decisions (223 episodes)" in capsys.readouterr().out


def test_train_cli__steps_honoured_by_paper_preset(tmp_path, capsys) -> None:
    out = tmp_path / "run"
    assert _train("--preset", "paper", "--bin", "3x3", "--steps", "100", "--out", str(out),
                  "--set", "network.upscale=1", "--set", "dqn.learning_starts=50",
                  "--set", "schedule.eval_episodes=5") == 0  # fmt: skip
    assert "done: 104 steps" in capsys.readouterr().out  # 8 envs: within one vector step
    evals = _rows(out / "eval.csv")  # the final validation at least
    assert evals and all(0 <= float(row["skipped"]) <= 9 for row in evals)  # items per episode


@pytest.mark.parametrize("preset", ["strong", "afterstate", "expected"])
@pytest.mark.parametrize("flag", [*DQN_ONLY.values()])
def test_train_cli__flag_not_for_preset_is_an_error(tmp_path, capsys, preset, flag) -> None:
    value = [] if flag == "--resume" else ["cpu" if flag == "--device" else "0"]
    rc = _train("--preset", preset, "--bin", "3x3", "--out", str(tmp_path / "r"), flag, *value)
    err = capsys.readouterr().err
    assert rc == 2 and f"{flag} does not apply to --preset {preset}" in err
    assert len(err.strip().splitlines()) == 1 and not (tmp_path / "r").exists()


def test_train_cli__unknown_preset_lists_all(capsys) -> None:
    assert _train("--preset", "nope") == 2
    err = capsys.readouterr().err
    assert "unknown preset 'nope'" in err and len(err.strip().splitlines()) == 1
    for name in PRESETS:
        assert f"{name}:" in err
    assert set(PRESETS) == {"paper", "deeppack", "strong", "afterstate", "expected"}


@pytest.mark.parametrize(
    ("preset", "pair", "says"),
    [
        ("paper", "dqn.nope=1", "unknown key 'dqn.nope' for DQNConfig"),
        ("paper", "dqn=1", "'dqn' is a section"),
        ("paper", "dqn.batch_size=big", "dqn.batch_size takes int values"),
        ("strong", "nope=1", "unknown key 'nope' for StrongTrainConfig"),
        ("strong", "strong.rounds=8", "unknown key 'strong.rounds'"),
        ("expected", "net.nope=1", "unknown key 'net.nope' for StrongNetConfig"),
        ("expected", "rounds", "--set expects KEY=VALUE"),
    ],
    ids=["paper-unknown", "paper-section", "paper-type", "strong-unknown", "strong-old-prefix",
         "expected-nested", "no-equals"],
)  # fmt: skip
def test_train_cli__set_with_unknown_key_is_a_one_line_error(capsys, preset, pair, says) -> None:
    assert _train("--preset", preset, "--bin", "3x3", "--set", pair) == 2
    err = capsys.readouterr().err
    assert says in err and len(err.strip().splitlines()) == 1


def test_train_cli__set_reaches_nested_fields_of_the_strong_config(tmp_path) -> None:
    out = tmp_path / "run"
    assert _train("--preset", "strong", "--bin", "3x3", "--steps", "50", "--out", str(out),
                  "--set", "net.hidden=[16,8]", *TINY_AFTERSTATE) == 0  # fmt: skip
    policy = load(str(out / "model.json"))
    assert policy.config.hidden == (16, 8) and policy.meta["train"]["max_steps"] == 50


def test_train_cli__strong_preset_writes_the_logs_of_the_dqn_trainer(tmp_path, capsys) -> None:
    out = tmp_path / "run"
    rc = cli.main(
        [
            "train",
            "--preset",
            "strong",
            "--bin",
            "3x3",
            "--steps",
            "150",
            "--out",
            str(out),
            *TINY_AFTERSTATE,
        ]
    )  # fmt: skip (progress bar on)
    assert rc == 0
    err = capsys.readouterr().err
    assert "/150" in err and "step/s" in err  # tqdm: count of the total, rate (and the ETA)
    for name in ("metrics.csv", "eval.csv", "curves.png", "model.json", "model.safetensors"):
        assert (out / name).is_file(), name
    header = (out / "metrics.csv").read_text().splitlines()[0].split(",")
    assert {"step", "episodes", "seconds", "steps_per_s", "loss", "recent_pe", "eval_pe"} <= set(
        header
    )
    assert (out / "eval.csv").read_text().startswith("step,")


def test_train_cli__default_preset_is_strong_and_resume_keeps_the_runs_own(tmp_path, capsys):
    out = tmp_path / "s"
    assert _train("--bin", "3x3", "--steps", "30", "--out", str(out), *TINY_AFTERSTATE) == 0
    policy = load(str(out / "model.json"))
    assert isinstance(policy, StrongPolicy) and policy.meta["train"]["generator"] == "cut"
    # a second run into the same directory is refused
    assert _train("--bin", "3x3", "--out", str(out)) == 2
    assert "already holds a run" in capsys.readouterr().err
    # --resume without --preset is the Double-DQN path (here: no run there, a clear error)
    assert _train("--out", str(tmp_path / "none"), "--resume") == 2
    assert "checkpoint" in capsys.readouterr().err


def test_train_cli__runs_are_named_env_exp_seed_time(tmp_path, monkeypatch) -> None:
    monkeypatch.chdir(tmp_path)
    assert _train("--preset", "strong", "--bin", "3x3", "--steps", "30", "--seed", "4",
                  *TINY_AFTERSTATE) == 0  # fmt: skip
    (run,) = (tmp_path / "runs").iterdir()
    env, exp, seed, stamp = run.name.split("__")
    assert (env, exp, seed) == ("cut-3x3", "strong", "4") and len(stamp) == 15
    meta = json.loads((run / "model.json").read_text())
    assert meta["meta"]["train"]["seed"] == 4


def test_train_cli__bin_is_parsed_as_wxh(capsys) -> None:
    with pytest.raises(SystemExit) as exc:
        _train("--bin", "5")
    assert exc.value.code == 2
    assert "--bin must look like WxH" in capsys.readouterr().err
