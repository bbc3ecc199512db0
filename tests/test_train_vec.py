"""The vectorised trainer (``--preset deeppack``), run for real with tiny budgets: it learns a
3 x 3 bin beyond random in seconds, keeps the best validated model, records its command, is
reproducible, and refuses ``--resume``."""

from __future__ import annotations

import json

import numpy as np
import pytest

torch = pytest.importorskip("torch")

from deeppack import benchmarks, cli  # noqa: E402
from deeppack.agents import load  # noqa: E402
from deeppack.agents.dqn.config import make_config  # noqa: E402
from deeppack.agents.dqn.masks import skip_only_when_stuck  # noqa: E402
from deeppack.evaluate import evaluate, summarize  # noqa: E402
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


def test_cli_train__deeppack_preset_refuses_resume(tmp_path, capsys):
    rc = cli.main(["train", "--preset", "deeppack", "--out", str(tmp_path), "--resume"])
    assert rc == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--resume does not apply to --preset deeppack" in err[0]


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
