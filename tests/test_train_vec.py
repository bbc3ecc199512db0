"""The vectorised trainer (``--preset deeppack``), run for real with tiny budgets: it learns a
3 x 3 bin beyond random in seconds, keeps the best validated model, records its command, is
reproducible, and resumes exactly (after ``stop_at``, before and after its first validation, and
after Ctrl-C), refusing a checkpoint of another bin, network or trainer."""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

torch = pytest.importorskip("torch")

from deeppack import benchmarks, cli  # noqa: E402
from deeppack.agents import load  # noqa: E402
from deeppack.agents.dqn import checkpoint as ckpt  # noqa: E402
from deeppack.agents.dqn.config import make_config  # noqa: E402
from deeppack.agents.dqn.masks import skip_only_when_stuck  # noqa: E402
from deeppack.evaluate import evaluate, summarize  # noqa: E402
from deeppack.training.dqn import train as train_paper  # noqa: E402
from deeppack.training.dqn_vec import train  # noqa: E402

torch.set_num_threads(1)


def tiny(steps: int = 1500, **schedule):
    sched = {"total_steps": steps, "eval_interval": 500, "eval_episodes": 50, **schedule}
    return make_config("deeppack", 3, 3).replace(
        env={"num_envs": 16}, dqn={"learning_starts": 200}, schedule=sched
    )


def test_cli_train__deeppack_preset_beats_random_at_3x3(tmp_path, capsys):
    out = tmp_path / "run"
    rc = cli.main(
        ["train", "--preset", "deeppack", "--bin", "3x3", "--steps", "6000", "--seed", "3",
         "--out", str(out), "--no-progress", "--set", "schedule.eval_interval=2000",
         "--set", "schedule.eval_episodes=200"]
    )  # fmt: skip
    assert rc == 0
    said = capsys.readouterr().out
    assert "done: 6016 steps" in said and "best validation PE" in said
    meta = json.loads((out / "model.json").read_text())
    assert meta["training"]["command"] == (
        "deeppack train --preset deeppack --bin 3x3 --steps 6000 --seed 3 "
        "--set schedule.eval_interval=2000 --set schedule.eval_episodes=200"
    )
    best = max(meta["training"]["validation"], key=lambda row: row["pe"])
    assert meta["validation"] == best and meta["step"] == best["step"]
    seqs = benchmarks.get("paper-3x3").sequences(300)
    agent = summarize(evaluate(load(out / "model.json"), 3, 3, seqs))
    rand = summarize(evaluate("random", 3, 3, seqs))
    assert agent.mean_invalid == 0.0
    assert agent.mean_pe > rand.mean_pe + 0.1, (agent.mean_pe, rand.mean_pe)


def test_train_vec__same_seed_gives_the_same_run(tmp_path):
    a = train(tiny(), tmp_path / "a", progress=False)
    b = train(tiny(), tmp_path / "b", progress=False)
    for k, v in a.policy.net.state_dict().items():
        assert torch.equal(v, b.policy.net.state_dict()[k]), k
    assert [m["loss"] for m in a.metrics] == [m["loss"] for m in b.metrics]


def test_train_vec__policy_skips_only_when_nothing_fits(tmp_path):
    res = train(tiny(steps=300), tmp_path / "r", progress=False)
    policy = load(tmp_path / "r" / "model.json")
    assert policy.skip_only_when_stuck and res.policy.skip_only_when_stuck
    obs = np.ones((2, 2, 3, 3), dtype=np.uint8)
    obs[:, 1, :1, :1] = 0  # a 1 x 1 item
    obs[1, 0] = 0
    obs[1, 0, 2, 2] = 1  # one free cell
    masks = np.zeros((2, 10), dtype=np.int8)
    masks[:, -1] = 1
    masks[0, :9] = 1
    masks[1, 8] = 1
    assert (policy.act_batch(obs, masks) < 9).all()  # a placement wherever one fits
    masks[1, 8] = 0
    assert policy.act(obs[1], masks[1]) == 9  # nothing fits: skip
    assert skip_only_when_stuck(masks).tolist() == [[True] * 9 + [False], [False] * 9 + [True]]


def test_train_vec__per_env_trainer_refuses_skip_only_when_stuck(tmp_path):
    from deeppack.training.dqn import train as train_loop

    with pytest.raises(ValueError, match="vectorised trainer only"):
        train_loop(tiny(steps=100), tmp_path / "r", progress=False)


def small(steps: int = 400):
    """A deeppack-preset config small enough to run three times in a few seconds."""
    return make_config("deeppack", 3, 3).replace(
        env={"num_envs": 8},
        network={"upscale": 1},
        dqn={"batch_size": 8, "learning_starts": 50, "target_update_interval": 40,
             "train_frequency": 1, "n_step": 3},  # n_step: pending transitions are replayed
        optim={"lr": 1e-2, "lr_end": 1e-2},  # validation PE moves: the best is not the last
        schedule={"total_steps": steps, "eval_interval": 100, "eval_episodes": 10,
                  "checkpoint_interval": 200, "log_interval": 50},
    )  # fmt: skip


def _no_seconds(rows):
    return [{k: v for k, v in r.items() if k not in ("seconds", "steps_per_s")} for r in rows]


def _csv_no_seconds(path):
    lines = [line.split(",") for line in path.read_text().splitlines()]
    drop = {i for i, name in enumerate(lines[0]) if name in ("seconds", "steps_per_s")}
    return [[v for i, v in enumerate(row) if i not in drop] for row in lines]


def test_train_vec__stopped_twice_and_resumed_ends_as_the_uninterrupted_run(tmp_path):
    # stopped before the first validation (no best model yet), then mid-log-interval with a
    # best model, then run to the end: weights, evals, metrics and the best model all agree
    whole = train(small(), tmp_path / "whole", progress=False)
    part = tmp_path / "part"
    first = train(small(), part, progress=False, stop_at=60)
    assert first.interrupted and first.step == 64 and not first.evals
    assert json.loads((part / "checkpoint.json").read_text())["step"] == 64
    second = train(small(), part, resume=True, progress=False, stop_at=230)
    assert second.interrupted and second.step == 232
    resumed = train(small(), part, resume=True, progress=False)
    assert resumed.step == 400 and not resumed.interrupted
    online_whole = ckpt.load_checkpoint(tmp_path / "whole")[1]  # the last online networks
    online_part = ckpt.load_checkpoint(part)[1]
    assert online_whole.keys() == online_part.keys()
    for k, v in online_whole.items():
        assert torch.equal(v, online_part[k]), k
    for k, v in whole.policy.net.state_dict().items():  # the best validated networks
        assert torch.equal(v, resumed.policy.net.state_dict()[k]), k
    assert (tmp_path / "whole" / "model.safetensors").read_bytes() == (
        part / "model.safetensors"
    ).read_bytes()
    meta_whole = json.loads((tmp_path / "whole" / "model.json").read_text())
    meta_part = json.loads((part / "model.json").read_text())
    assert meta_whole["step"] == meta_part["step"] < 400  # the best validated, not the last
    assert _no_seconds([meta_whole["validation"]]) == _no_seconds([meta_part["validation"]])
    assert _no_seconds(whole.evals) == _no_seconds(resumed.evals)
    assert len(resumed.evals) == 4
    np.testing.assert_equal(_no_seconds(resumed.metrics), _no_seconds(whole.metrics))  # nan ok
    assert _csv_no_seconds(part / "eval.csv") == _csv_no_seconds(tmp_path / "whole" / "eval.csv")


def test_train_vec__a_run_without_resume_is_unchanged_by_checkpointing(tmp_path):
    # checkpoints (periodic and at stop_at) consume no randomness: a stopped run's first steps
    # match the uninterrupted run's metrics row for row
    whole = train(small(), tmp_path / "whole", progress=False)
    part = train(small(), tmp_path / "part", progress=False, stop_at=300)
    keep = len(part.metrics)
    np.testing.assert_equal(_no_seconds(part.metrics), _no_seconds(whole.metrics[:keep]))


def test_cli_train__deeppack_resume_of_another_bin_network_or_trainer_is_refused(tmp_path, capsys):
    out = tmp_path / "run"
    train(small(steps=64), out, progress=False)
    rc = cli.main(["train", "--preset", "deeppack", "--bin", "4x4", "--out", str(out), "--resume",
                   "--no-progress"])  # fmt: skip
    assert rc == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "3 x 3 bin, not 4 x 4" in err[0]
    with pytest.raises(ValueError, match="another network"):
        train(small(steps=64).replace(network={"hidden": 32}), out, resume=True)
    with pytest.raises(ValueError, match="another config"):
        train(small(steps=64).replace(dqn={"gamma": 0.5}), out, resume=True)
    with pytest.raises(ValueError, match="resume it with --preset deeppack"):
        train_paper(small(steps=64), out, resume=True)
    rc = cli.main(["train", "--preset", "paper", "--out", str(out), "--resume", "--no-progress"])
    assert rc == 2 and "resume it with --preset deeppack" in capsys.readouterr().err
    paper = tmp_path / "paper"
    cfg = make_config("paper", 3, 3).replace(
        env={"num_envs": 2}, network={"upscale": 1}, schedule={"total_steps": 20}
    )
    train_paper(cfg, paper, progress=False)
    with pytest.raises(ValueError, match="resume it with --preset paper"):
        train(small(steps=64), paper, resume=True)


def test_cli_train__deeppack_ctrl_c_writes_a_checkpoint_that_resumes(tmp_path):
    out = tmp_path / "run"
    args = [sys.executable, "-m", "deeppack", "train", "--preset", "deeppack", "--bin", "3x3",
            "--steps", "100000", "--seed", "2", "--out", str(out), "--checkpoint-interval", "64",
            "--eval-interval", "64", "--no-progress", "--set", "network.upscale=1",
            "--set", "env.num_envs=8", "--set", "dqn.batch_size=8",
            "--set", "dqn.learning_starts=50", "--set", "schedule.eval_episodes=10"]  # fmt: skip
    proc = subprocess.Popen(args, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 60
    while not (out / "checkpoint.json").is_file():
        assert proc.poll() is None and time.monotonic() < deadline, proc.communicate()
        time.sleep(0.02)
    proc.send_signal(signal.SIGINT)
    stdout, stderr = proc.communicate(timeout=60)
    assert proc.returncode == 130, stderr
    assert "interrupted, checkpoint and best model written" in stdout
    meta = json.loads((out / "checkpoint.json").read_text())
    assert 0 < meta["step"] < 100000 and f"{meta['step']} steps" in stdout
    assert meta["trainer"] == "deeppack.training.dqn_vec" and (out / "model.json").is_file()
    # --resume without --preset finds the vectorised trainer from the checkpoint
    end = meta["step"] + 16
    rc = subprocess.run(
        [sys.executable, "-m", "deeppack", "train", "--out", str(out), "--resume",
         "--steps", str(end), "--no-progress"],
        capture_output=True, text=True, timeout=60,
    )  # fmt: skip
    assert rc.returncode == 0, rc.stderr
    assert f"done: {end} steps" in rc.stdout
    assert json.loads((out / "checkpoint.json").read_text())["step"] == end


def test_load__a_deeppack_run_directory_gives_its_best_validated_model(tmp_path):
    res = train(small(steps=200), tmp_path / "r", progress=False)
    from_dir = load(tmp_path / "r").net.state_dict()
    for k, v in res.policy.net.state_dict().items():
        assert torch.equal(v, from_dir[k]), k


@pytest.mark.parametrize(
    ("extra", "validated_on"),
    [
        ([], "strip"),
        (["--set", "schedule.eval_generator=cut"], "cut"),
    ],
    ids=["follows-the-generator", "set-wins"],
)
def test_cli_train__deeppack_generator_flag_moves_validation_to_that_stream(
    tmp_path, capsys, extra, validated_on
):
    out = tmp_path / "run"
    rc = cli.main(
        ["train", "--preset", "deeppack", "--bin", "3x3", "--generator", "strip", "--steps", "64",
         "--out", str(out), "--no-progress", "--set", "schedule.eval_episodes=8", *extra]
    )  # fmt: skip
    assert rc == 0
    assert f"held-out {validated_on} sequences" in capsys.readouterr().out
    cfg = json.loads((out / "model.json").read_text())["config"]
    assert cfg["env"]["generator"] == "strip"
    assert cfg["schedule"]["eval_generator"] == validated_on
