"""The trainer, run for real with tiny budgets: the CLI, determinism, exact resume (after a
checkpoint, Ctrl-C and SIGKILL), refusing mismatched checkpoints, and learning a tiny bin."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

torch = pytest.importorskip("torch")

from deeppack import cli  # noqa: E402
from deeppack.agents import load  # noqa: E402
from deeppack.agents.dqn.config import make_config  # noqa: E402
from deeppack.training.dqn import train  # noqa: E402

torch.set_num_threads(1)


def tiny(side: int = 3, steps: int = 300, **schedule):
    """A paper-preset config with a budget of a few hundred steps."""
    sched = {
        "total_steps": steps,
        "eval_interval": 100,
        "eval_episodes": 10,
        "checkpoint_interval": 100,
        "log_interval": 50,
        **schedule,
    }
    return make_config("paper", side, side).replace(
        env={"num_envs": 2},
        network={"upscale": 1},
        dqn={"batch_size": 8, "learning_starts": 50, "target_update_interval": 40},
        schedule=sched,
    )


def _weights(policy):
    return {k: v.clone() for k, v in policy.net.state_dict().items()}


def _assert_same_weights(a, b):
    assert a.keys() == b.keys()
    for k in a:
        assert torch.equal(a[k], b[k]), k


def _probe(side: int = 3):
    rng = np.random.default_rng(7)
    obs = np.ones((64, 2, side, side), dtype=np.uint8)
    obs[:, 0] = rng.integers(0, 2, size=(64, side, side))
    obs[:, 1, :1, :2] = 0
    return obs


def test_cli_train__short_run_writes_checkpoint_curves_and_a_loadable_model(tmp_path, capsys):
    out = tmp_path / "run"
    rc = cli.main(
        ["train", "--preset", "paper", "--bin", "3x3", "--steps", "200", "--out", str(out),
         "--seed", "1",
         "--eval-interval", "100", "--checkpoint-interval", "100", "--no-progress",
         "--set", "network.upscale=1", "--set", "dqn.learning_starts=50",
         "--set", "schedule.eval_episodes=10"]
    )  # fmt: skip
    assert rc == 0
    assert "done: 200 steps" in capsys.readouterr().out
    for name in ("checkpoint.json", "metrics.csv", "eval.csv", "curves.png", "model.json"):
        assert (out / name).is_file(), name
    meta = json.loads((out / "checkpoint.json").read_text())
    assert meta["step"] == 200 and meta["config"]["schedule"]["seed"] == 1
    assert meta["bin"] == [3, 3] and meta["updates"] == (200 - 50) // 2
    assert [e["step"] for e in meta["evals"]] == [104, 200]  # 8 envs: steps go by 8
    rows = (out / "metrics.csv").read_text().splitlines()
    assert rows[0].startswith("step,updates,episodes") and rows[-1].startswith("200,75,")
    policy = load(out / "model.json")
    assert policy.act_batch(_probe()).shape == (64,)
    # a second run into the same directory is refused; --resume of a finished run is a no-op
    assert cli.main(["train", "--preset", "paper", "--bin", "3x3", "--out", str(out),
                     "--no-progress"]) == 2  # fmt: skip
    assert "already holds a run" in capsys.readouterr().err


def test_cli_train__resume_of_another_bin_size_is_refused(tmp_path, capsys):
    out = tmp_path / "run"
    train(tiny(3, steps=60), out, progress=False)
    rc = cli.main(["train", "--bin", "4x4", "--out", str(out), "--resume", "--no-progress"])
    assert rc == 2
    assert "3 x 3 bin, not 4 x 4" in capsys.readouterr().err


def test_cli_train__resume_continues_with_the_runs_own_config(tmp_path, capsys):
    out = tmp_path / "run"
    train(tiny(3, steps=120), out, progress=False, stop_at=60)
    assert cli.main(["train", "--out", str(out), "--resume", "--no-progress"]) == 0
    assert "done: 120 steps" in capsys.readouterr().out  # not the preset's 20,000
    meta = json.loads((out / "checkpoint.json").read_text())
    assert meta["step"] == 120 and meta["config"]["network"]["upscale"] == 1


def test_train__same_seed_gives_the_same_run(tmp_path):
    a = train(tiny(steps=200), tmp_path / "a", progress=False)
    b = train(tiny(steps=200), tmp_path / "b", progress=False)
    _assert_same_weights(_weights(a.policy), _weights(b.policy))
    np.testing.assert_array_equal(a.policy.act_batch(_probe()), b.policy.act_batch(_probe()))
    np.testing.assert_array_equal([m["loss"] for m in a.metrics], [m["loss"] for m in b.metrics])
    c = train(tiny(steps=200).replace(schedule={"seed": 5}), tmp_path / "c", progress=False)
    wa, wc = _weights(a.policy), _weights(c.policy)
    assert not all(torch.equal(wa[k], wc[k]) for k in wa)


def test_train__stop_and_resume_continues_exactly(tmp_path):
    whole = train(tiny(steps=300), tmp_path / "whole", progress=False)
    part = train(tiny(steps=300), tmp_path / "part", progress=False, stop_at=150)
    assert part.interrupted and part.step == 150
    assert json.loads((tmp_path / "part" / "checkpoint.json").read_text())["step"] == 150
    resumed = train(tiny(steps=300), tmp_path / "part", resume=True, progress=False)
    assert resumed.step == 300 and not resumed.interrupted
    _assert_same_weights(_weights(whole.policy), _weights(resumed.policy))
    np.testing.assert_array_equal(
        [m["loss"] for m in whole.metrics], [m["loss"] for m in resumed.metrics]
    )
    drop_time = [{k: v for k, v in e.items() if k != "seconds"} for e in whole.evals]
    assert drop_time == [{k: v for k, v in e.items() if k != "seconds"} for e in resumed.evals]
    # the exported model gives the same actions as the uninterrupted run
    np.testing.assert_array_equal(
        load(tmp_path / "part" / "model.json").act_batch(_probe()),
        whole.policy.act_batch(_probe()),
    )


def test_train__resume_with_another_config_is_refused(tmp_path):
    train(tiny(steps=60), tmp_path / "r", progress=False)
    with pytest.raises(ValueError, match="another network"):
        train(tiny(steps=60).replace(network={"hidden": 32}), tmp_path / "r", resume=True)
    with pytest.raises(ValueError, match="another config"):
        train(tiny(steps=60).replace(dqn={"gamma": 0.5}), tmp_path / "r", resume=True)


def _cli_process(out: Path, steps: int, resume: bool = False) -> subprocess.Popen:
    args = [sys.executable, "-m", "deeppack", "train", "--preset", "paper", "--bin", "3x3",
            "--steps", str(steps),
            "--out", str(out), "--checkpoint-interval", "100", "--eval-interval", "0",
            "--no-progress", "--set", "network.upscale=1", "--set", "env.num_envs=2",
            "--set", "dqn.batch_size=8", "--set", "dqn.learning_starts=50",
            "--set", "dqn.target_update_interval=40", "--set", "schedule.eval_episodes=10",
            "--set", "schedule.log_interval=50"]  # fmt: skip
    if resume:
        args.append("--resume")
    return subprocess.Popen(args, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def _wait_for_checkpoint(out: Path, proc: subprocess.Popen, timeout: float = 60.0) -> int:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        path = out / "checkpoint.json"
        if path.is_file():
            return json.loads(path.read_text())["step"]
        assert proc.poll() is None, proc.communicate()
        time.sleep(0.02)
    raise AssertionError("no checkpoint appeared")


@pytest.mark.slow
def test_cli_train__ctrl_c_checkpoints_and_sigkill_resumes_exactly(tmp_path):
    steps = 1500
    out = tmp_path / "killed"
    proc = _cli_process(out, steps)
    _wait_for_checkpoint(out, proc)
    proc.send_signal(signal.SIGINT)
    stdout, _ = proc.communicate(timeout=60)
    assert proc.returncode == 130 and "interrupted, checkpoint written" in stdout
    stopped_at = json.loads((out / "checkpoint.json").read_text())["step"]
    assert 0 < stopped_at < steps

    proc = _cli_process(out, steps, resume=True)
    deadline = time.monotonic() + 60
    while json.loads((out / "checkpoint.json").read_text())["step"] <= stopped_at:
        assert proc.poll() is None and time.monotonic() < deadline
        time.sleep(0.02)
    os.kill(proc.pid, signal.SIGKILL)
    proc.communicate()
    killed_at = json.loads((out / "checkpoint.json").read_text())["step"]
    assert killed_at > stopped_at

    proc = _cli_process(out, steps, resume=True)
    stdout, stderr = proc.communicate(timeout=120)
    assert proc.returncode == 0, stderr
    whole = train(
        tiny(steps=steps, checkpoint_interval=100, eval_interval=0), tmp_path / "whole",
        progress=False,
    )  # fmt: skip
    _assert_same_weights(_weights(whole.policy), _weights(load(out / "model.json")))


@pytest.mark.slow
def test_train__learns_to_fill_a_2x2_bin_of_unit_items(tmp_path):
    cfg = make_config("paper", 2, 2).replace(
        env={"generator": "unit", "num_envs": 4},
        network={"upscale": 3},
        dqn={"batch_size": 16, "learning_starts": 200, "target_update_interval": 100,
             "train_frequency": 1},
        schedule={"total_steps": 1500, "eval_interval": 500, "eval_episodes": 20,
                  "checkpoint_interval": 0},
    )  # fmt: skip
    result = train(cfg, tmp_path / "unit", progress=False)
    assert result.evals[-1]["pe"] == 1.0
    assert result.evals[-1]["invalid"] == 0.0


def test_train__resume_mid_log_interval_gives_the_uninterrupted_metrics(tmp_path):
    # Stopped between two metric rows: the losses since the last row are part of the checkpoint,
    # so the resumed metrics.csv has the uninterrupted run's losses (timings aside).
    whole = train(tiny(steps=300), tmp_path / "whole", progress=False)
    train(tiny(steps=300), tmp_path / "part", progress=False, stop_at=130)
    resumed = train(tiny(steps=300), tmp_path / "part", resume=True, progress=False)
    keep = ("step", "updates", "episodes", "epsilon", "lr", "loss", "recent_pe", "eval_pe")
    rows = [{k: m[k] for k in keep} for m in whole.metrics]
    np.testing.assert_equal([{k: m[k] for k in keep} for m in resumed.metrics], rows)  # nan == nan
