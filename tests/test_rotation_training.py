"""Training with turns allowed: the vector simulator with ``rotation=True`` replayed against the
env, the Double DQN and its two trainers on the ``2*W*H + 1`` action space (run for real with
tiny budgets), a DQN in an env of the other layout, and the afterstate trainer's
``rotation`` field."""

from __future__ import annotations

import json

import numpy as np
import pytest

torch = pytest.importorskip("torch")

from deeppack import benchmarks, cli  # noqa: E402
from deeppack.agents import load  # noqa: E402
from deeppack.agents.dqn.config import make_config  # noqa: E402
from deeppack.env import DeepPackEnv  # noqa: E402
from deeppack.evaluate import evaluate, summarize  # noqa: E402
from deeppack.generators import make_generator  # noqa: E402
from deeppack.types import ActionCodec  # noqa: E402
from deeppack.vecenv import VecPackEnv  # noqa: E402

torch.set_num_threads(1)


def test_vecenv_rotation__same_observations_masks_and_rewards_as_the_env():
    gen = make_generator("rot:cut")
    rng = np.random.default_rng(3)
    seqs = [gen(rng, 4, 3).items for _ in range(6)]
    vec = VecPackEnv(4, 3, len(seqs), rotation=True)
    envs = [DeepPackEnv(4, 3, rotation=True) for _ in seqs]
    infos = []
    for i, (env, items) in enumerate(zip(envs, seqs, strict=True)):
        vec.reset(i, items)
        obs, info = env.reset(options={"items": items})
        infos.append(info)
        assert (vec.obs[i] == obs).all()
    assert vec.masks.shape == (len(seqs), 25)
    pick = np.random.default_rng(0)
    while not vec.done.all():
        actions = np.zeros(len(seqs), np.int64)
        for i, info in enumerate(infos):
            assert (vec.masks[i] == info["action_mask"].astype(bool)).all()
            actions[i] = pick.choice(np.flatnonzero(info["action_mask"]))
        rewards, dones = vec.step(actions)
        for i, env in enumerate(envs):
            if infos[i]["episode_over"]:
                continue
            obs, r, done, _, infos[i] = env.step(int(actions[i]))
            assert (vec.obs[i] == obs).all() and rewards[i] == pytest.approx(r)
            assert dones[i] == done
            infos[i]["episode_over"] = done


def test_cli_train__deeppack_preset_with_rotation_trains_and_acts_validly(tmp_path, capsys):
    out = tmp_path / "run"
    rc = cli.main(
        ["train", "--preset", "deeppack", "--bin", "3x3", "--rotation", "--steps", "12000",
         "--seed", "3", "--out", str(out), "--no-progress",
         "--set", "schedule.eval_interval=2000", "--set", "schedule.eval_episodes=200"]
    )  # fmt: skip
    assert rc == 0
    assert "best validation PE" in capsys.readouterr().out
    meta = json.loads((out / "model.json").read_text())
    assert meta["config"]["env"]["rotation"] is True
    assert meta["training"]["command"].split().count("--rotation") == 1
    policy = load(out / "model.json")
    assert policy.n_actions == 19 and policy.rotation
    seqs = benchmarks.get("paper-3x3").sequences(300)
    env = DeepPackEnv(3, 3, rotation=True)
    turned = 0
    for items in seqs[:50]:
        obs, info = env.reset(options={"items": items})
        done = False
        while not done:
            a = policy.act(obs, info["action_mask"])
            assert info["action_mask"][a] == 1
            obs, _, done, _, info = env.step(a)
            turned += info["placement"]["rotated"]
    assert turned > 0
    agent = summarize(evaluate(policy, 3, 3, seqs, rotation=True))
    rand = summarize(evaluate("random", 3, 3, seqs, rotation=True))
    assert agent.mean_invalid == 0.0
    assert agent.mean_pe > rand.mean_pe + 0.05, (agent.mean_pe, rand.mean_pe)


def test_train_paper_loop__rotation_network_has_2wh_plus_1_outputs(tmp_path):
    from deeppack.training.dqn import train

    cfg = make_config("paper", 3, 3).replace(
        env={"rotation": True},
        dqn={"learning_starts": 50},
        schedule={"total_steps": 100, "eval_interval": 100, "eval_episodes": 10},
    )
    res = train(cfg, tmp_path / "r", progress=False)
    assert res.policy.n_actions == 19
    q = res.policy.q_values(np.ones((1, 2, 3, 3), np.uint8))
    assert q.shape == (1, 19)
    assert load(tmp_path / "r" / "model.json").codec == ActionCodec(3, 3, rotation=True)


def test_dqn_policy__other_action_layouts(tmp_path):
    from deeppack.training.dqn_vec import train

    cfg = make_config("deeppack", 3, 3).replace(
        env={"num_envs": 8}, schedule={"total_steps": 64, "eval_interval": 64, "eval_episodes": 5}
    )
    train(cfg, tmp_path / "plain", progress=False)
    plain = load(tmp_path / "plain" / "model.json")
    # a network without turns in an env with turns: places items as they arrive, skip mapped
    env = DeepPackEnv(3, 3, rotation=True)
    for items in benchmarks.get("paper-3x3").sequences(20):
        obs, info = env.reset(options={"items": items})
        done = False
        while not done:
            a = plain.act(obs, info["action_mask"])
            assert info["action_mask"][a] == 1 and (a == 18 or a < 9)
            obs, _, done, _, info = env.step(a)
    # a network with turns in an env without them: a one-line error naming both
    train(cfg.replace(env={"rotation": True}), tmp_path / "rot", progress=False)
    turning = load(tmp_path / "rot" / "model.json")
    obs, info = DeepPackEnv(3, 3).reset(seed=0)
    with pytest.raises(ValueError, match="19 actions"):
        turning.act(obs, info["action_mask"])
    with pytest.raises(ValueError, match="must be true or false"):
        cfg.replace(env={"rotation": "yes"})


def test_cli_train__rotation_refused_by_the_staged_dp_trainer(capsys):
    argv = ["train", "--bin", "3x3", "--generator", "paper-random", "--rotation", "--steps", "9"]
    assert cli.main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert "--rotation does not apply" in err and "\n" not in err


def test_afterstate_train__rotation_plays_turns_and_the_model_acts_validly(tmp_path):
    from deeppack.agents.afterstate import StrongNetConfig, load_model
    from deeppack.training.afterstate import StrongTrainConfig, play, train

    cfg = StrongTrainConfig(
        net=StrongNetConfig(width=5, height=5, hidden=(32, 16)),
        generator="rot:strip",
        rotation=True,
        warm_episodes=40,
        warm_updates=40,
        iterations=2,
        episodes_per_iter=30,
        updates_per_iter=20,
        val_every=1,
        val_episodes=20,
    )
    res = train(cfg, tmp_path / "m", verbose=False)
    assert res["best"]["val_pe"] > 0.5
    policy = load_model(tmp_path / "m.json")
    assert json.loads((tmp_path / "m.json").read_text())["meta"]["train"]["rotation"] is True
    seqs = [make_generator("rot:strip")(np.random.default_rng(s), 5, 5).items for s in range(20)]
    codec = ActionCodec(5, 5, rotation=True)
    ep_turns = sum(
        int(((a < codec.skip) & (a >= codec.cells)).sum())
        for a in (play(policy.net, s, 5, 5, True, rotation=True).actions for s in seqs)
    )
    assert ep_turns > 0  # the trainer's simulator turns items
    recs = evaluate(policy, 5, 5, seqs, rotation=True)
    assert all(r.invalid == 0 for r in recs)
    with pytest.raises(ValueError, match="crn_pairs"):
        StrongTrainConfig(rotation=True, crn_pairs=4)
