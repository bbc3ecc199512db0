"""The strong agent: fast scoring = plain forward pass, masking, save/load, a real tiny training."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from deeppack import benchmarks as B
from deeppack import grid as G
from deeppack.agents.afterstate import (
    StrongNetConfig,
    StrongPolicy,
    ValueNet,
    afterstate_features,
    load_model,
    save_model,
    score_placements,
    shipped,
)
from deeppack.env import DeepPackEnv
from deeppack.evaluate import evaluate, summarize
from deeppack.generators import GuillotineCut, PaperRandom
from deeppack.training.afterstate import Episode, StrongTrainConfig, lambda_targets, train
from deeppack.types import PackState


def _random_net(
    width: int, height: int, history: bool = True, seed: int = 0, perimeter: bool = False
) -> ValueNet:
    cfg = StrongNetConfig(
        width=width, height=height, hidden=(16, 8), history=history, perimeter=perimeter
    )
    rng = np.random.default_rng(seed)
    sizes = [cfg.n_features, *cfg.hidden, 1]
    weights = [
        (
            rng.normal(size=(sizes[i], sizes[i + 1])).astype(np.float32),
            rng.normal(size=sizes[i + 1]).astype(np.float32),
        )
        for i in range(len(sizes) - 1)
    ]
    return ValueNet(cfg, weights)


@pytest.mark.parametrize(
    ("history", "perimeter"),
    [(True, False), (False, False), (True, True)],
    ids=["history", "no-history", "history+perimeter"],
)
def test_score_placements__prefix_sum_path_equals_plain_forward(
    history: bool, perimeter: bool
) -> None:
    net = _random_net(6, 4, history=history, perimeter=perimeter)
    free = np.ones((4, 6), np.uint8)
    free[0, :3] = 0
    free[2:, 5] = 0
    w, h, t, d = 2, 2, 3, 4
    dec = score_placements(net, free, w, h, t, d)
    feas = G.feasible_map(free, w, h)
    assert sorted(zip(dec.rows, dec.cols, strict=True)) == sorted(
        zip(*np.nonzero(feas), strict=True)
    )
    feats = [
        afterstate_features(G.place(free, w, h, r, c), t + 1, d, history, perimeter)
        for r, c in zip(dec.rows, dec.cols, strict=True)
    ]
    feats.append(afterstate_features(free, t + 1, d + w * h, history, perimeter))
    expected = net.values(np.stack(feats))
    expected[:-1] += w * h / free.size
    np.testing.assert_allclose(dec.scores, expected, rtol=1e-4, atol=1e-4)


def test_free_perimeter__hand_drawn() -> None:
    from deeppack.agents.afterstate import free_perimeter

    assert free_perimeter(np.ones((2, 3), np.uint8)) == 10
    free = np.array([[0, 1, 1], [1, 1, 1]], np.uint8)  # L-shape: still 10 edges
    assert free_perimeter(free) == 10
    assert free_perimeter(np.zeros((2, 2), np.uint8)) == 0


def test_strong_policy__only_takes_actions_the_mask_allows() -> None:
    net = _random_net(5, 5, seed=3)
    policy = StrongPolicy(net)
    env = DeepPackEnv(5, 5, generator=PaperRandom())
    for seed in range(20):
        obs, info = env.reset(seed=seed)
        policy.reset(seed)
        done = False
        while not done:
            a = policy.act(obs, info["action_mask"])
            assert info["action_mask"][a] == 1
            obs, _, done, _, info = env.step(a)
        assert info["invalid"] == 0


def test_strong_policy__restricted_mask_is_obeyed() -> None:
    net = _random_net(5, 5, seed=4)
    policy = StrongPolicy(net)
    obs = np.stack([np.ones((5, 5), np.uint8), G.item_image(2, 1, 5, 5)])
    mask = np.zeros(26, np.int8)
    mask[[7, 18, 25]] = 1
    for _ in range(5):
        policy.reset()
        assert policy.act(obs, mask) in (7, 18, 25)
    only_skip = np.zeros(26, np.int8)
    only_skip[-1] = 1
    assert policy.act(obs, only_skip) == 25


def test_prior__zero_residual_acts_exactly_like_max_contact() -> None:
    from deeppack.policies.simple import MaxContact

    cfg = StrongNetConfig(width=6, height=5, hidden=(8,), perimeter=True, prior=0.25)
    rng = np.random.default_rng(1)
    weights = [
        (rng.normal(size=(cfg.n_features, 8)).astype(np.float32), np.zeros(8, np.float32)),
        (np.zeros((8, 1), np.float32), np.zeros(1, np.float32)),
    ]
    strong, base = StrongPolicy(ValueNet(cfg, weights)), MaxContact()
    env = DeepPackEnv(6, 5, generator=GuillotineCut())
    for seed in range(20):
        obs, info = env.reset(seed=seed)
        strong.reset()
        done = False
        while not done:
            a = strong.act(obs, info["action_mask"])
            assert a == base.act(obs, info["action_mask"])
            obs, _, done, _, info = env.step(a)


def test_strong_policy__other_bin_size_is_refused() -> None:
    policy = StrongPolicy(_random_net(5, 5))
    obs = np.stack([np.ones((4, 4), np.uint8), G.item_image(1, 1, 4, 4)])
    with pytest.raises(ValueError, match="5 x 5 bin"):
        policy.act(obs)


def test_lambda_targets__hand_computed() -> None:
    ep = Episode(
        x=np.zeros((3, 1), np.float32),
        r=np.array([0.1, 0.2, 0.3], np.float32),
        q=np.array([np.nan, 0.6, 0.5], np.float32),
        explored=np.array([False, False, False]),
        pe=0.6,
    )
    y = lambda_targets(ep, 0.5)
    # y2 = 0; y1 = 0.5 * q2 + 0.5 * (r2 + y2) = 0.4; y0 = 0.5 * 0.6 + 0.5 * (0.2 + 0.4) = 0.6
    np.testing.assert_allclose(y, [0.6, 0.4, 0.0], atol=1e-6)
    ep.explored[2] = True  # an exploratory action at t = 2 cuts the trace: y1 = q2
    np.testing.assert_allclose(lambda_targets(ep, 0.5)[1], 0.5, atol=1e-6)


def test_train__tiny_real_run_saves_a_model_that_loads_with_identical_actions(tmp_path) -> None:
    cfg = StrongTrainConfig(
        net=StrongNetConfig(width=3, height=3, hidden=(32, 16)),
        generator="cut",
        warm_episodes=200,
        warm_updates=100,
        iterations=4,
        episodes_per_iter=100,
        updates_per_iter=100,
        val_every=2,
        val_episodes=100,
    )
    res = train(cfg, tmp_path / "m", log=tmp_path / "m.csv", verbose=False)
    assert (tmp_path / "m.safetensors").is_file() and (tmp_path / "m.json").is_file()
    assert len(res["curve"]) == 3 and res["best"]["val_pe"] > 0.5
    a = load_model(tmp_path / "m.json")
    save_model(a.net, tmp_path / "copy", a.meta)
    b = load_model(tmp_path / "copy")
    env = DeepPackEnv(3, 3, generator=GuillotineCut())
    for seed in range(10):
        obs, info = env.reset(seed=seed)
        a.reset(), b.reset()
        done = False
        while not done:
            act = a.act(obs, info["action_mask"])
            assert act == b.act(obs, info["action_mask"])
            obs, _, done, _, info = env.step(act)


def test_load_model__missing_file_is_a_clear_error(tmp_path) -> None:
    with pytest.raises(FileNotFoundError, match="not found"):
        load_model(tmp_path / "nope.json")


def test_shipped_5x5__beats_max_contact_on_paper_5x5_sample() -> None:
    path = shipped("5x5")
    assert path is not None
    seqs = B.get("paper-5x5").sequences(300)
    strong = summarize(evaluate(load_model(path), 5, 5, seqs))
    base = summarize(evaluate("max-contact", 5, 5, seqs))
    assert strong.mean_invalid == 0
    assert strong.mean_pe > base.mean_pe


def test_cli_train__preset_strong_writes_a_model_that_loads_by_path(tmp_path, capsys) -> None:
    from deeppack import cli, load

    out = tmp_path / "run"
    rc = cli.main(
        ["train", "--preset", "strong", "--bin", "3x3", "--steps", "500", "--out", str(out),
         "--no-progress", "--set", "warm_episodes=100", "--set", "warm_updates=50",
         "--set", "episodes_per_iter=50", "--set", "updates_per_iter=50",
         "--set", "val_every=1", "--set", "val_episodes=50"]
    )  # fmt: skip
    assert rc == 0 and "done:" in capsys.readouterr().out
    policy = load(str(out / "model.json"))
    assert isinstance(policy, StrongPolicy) and policy.config.width == 3
    assert cli.main(["train", "--preset", "strong", "--bin", "3x3", "--out", str(out)]) == 2


def test_crn_pair__both_branches_share_the_future_and_return_placed_area() -> None:
    from deeppack.training.afterstate import crn_pair, play

    net = _random_net(5, 5, seed=5)
    rng = np.random.default_rng(0)
    items = GuillotineCut()(np.random.default_rng(1), 5, 5).items
    pair = None
    while pair is None:
        pair = crn_pair(net, items, rng)
    xa, xb, ga, gb = pair
    assert xa.shape == xb.shape == (net.config.n_features,) and not np.array_equal(xa, xb)
    # each branch's future area is at most the free area its afterstate leaves
    for x, g in ((xa, ga), (xb, gb)):
        assert 0.0 <= g <= x[:25].sum() / 25 + 1e-6
    # play() from a mid-episode start continues the counters
    free = np.ones((5, 5), np.uint8)
    ep = play(
        net,
        [(1, 1)],
        5,
        5,
        True,
        start=PackState(free, np.zeros((5, 5), np.int32), t=7, discarded=3),
    )
    np.testing.assert_allclose(ep.x[0][-2:], [8 / 25, 3 / 25])


@pytest.mark.parametrize(
    "name",
    ["3x3", "4x4", "5x5", "5x5-cut", "6x6", "8x5", "10x10", "20x20", "40x40", "random-5x5"],
)
def test_shipped_models__load_by_name_and_refuse_another_bin(name: str) -> None:
    from deeppack import load

    policy = load(name)
    cfg = policy.config
    assert isinstance(policy, StrongPolicy) and policy.name == f"agent:{name}"
    figures = policy.meta["benchmarks"]
    assert figures and all(0 < f["mean_pe"] <= 1 and f["command"] for f in figures.values())
    if policy.meta.get("ensemble"):
        assert len(policy.nets) == len(policy.meta["members"]) > 1
    env = DeepPackEnv(cfg.width, cfg.height, generator=GuillotineCut())
    obs, info = env.reset(seed=0)
    assert info["action_mask"][policy.act(obs, info["action_mask"])] == 1
    other = np.stack([np.ones((2, 7), np.uint8), G.item_image(1, 1, 7, 2)])
    with pytest.raises(ValueError, match=f"{cfg.width} x {cfg.height} bin"):
        policy.act(other)


def test_load__a_model_loaded_by_path_is_named_by_its_path_not_a_shipped_name(tmp_path) -> None:
    from deeppack import load

    path = save_model(_random_net(5, 5), tmp_path / "5x5")  # the stem of a shipped model
    policy = load(str(path))
    assert policy.name == f"agent:{path}" and policy.name != "agent:5x5"
    assert load("5x5").name == "agent:5x5"


def test_ensemble__scores_are_the_members_mean_and_survive_save_load(tmp_path) -> None:
    a, b = _random_net(5, 4, perimeter=True, seed=1), _random_net(5, 4, perimeter=True, seed=2)
    free = np.ones((4, 5), np.uint8)
    free[1:, 0] = 0
    da, db = score_placements(a, free, 2, 1, 2, 3), score_placements(b, free, 2, 1, 2, 3)
    de = score_placements([a, b], free, 2, 1, 2, 3)
    # each member's score is area + prior terms + its V, so the mean of the scores is the score
    # of the mean V
    np.testing.assert_allclose(de.scores, (da.scores + db.scores) / 2, rtol=1e-5, atol=1e-6)
    path = save_model([a, b], tmp_path / "ens")
    loaded = load_model(path)
    assert len(loaded.nets) == 2
    seqs = B.get("random-5x5").sequences()[:5]
    seqs = [[(min(w, 5), min(h, 4)) for w, h in s] for s in seqs]
    direct = StrongPolicy([a, b], name="ens")
    recs_a = evaluate(direct, 5, 4, seqs)
    recs_b = evaluate(loaded, 5, 4, seqs)
    assert [r.pe for r in recs_a] == [r.pe for r in recs_b]


def test_ensemble__members_with_different_configs_are_refused(tmp_path) -> None:
    with pytest.raises(ValueError, match="member 1 has config"):
        StrongPolicy([_random_net(5, 4), _random_net(5, 4, perimeter=True)])
    save_model(_random_net(5, 4), tmp_path / "a")
    save_model(_random_net(4, 4), tmp_path / "b")
    from deeppack.agents.afterstate import combine_models

    with pytest.raises(ValueError, match="member 1 has config"):
        combine_models([tmp_path / "a.json", tmp_path / "b.json"], tmp_path / "c")


def test_load_model__corrupt_weights_file_is_a_clear_error(tmp_path) -> None:
    path = save_model(_random_net(3, 3), tmp_path / "m")
    path.with_suffix(".safetensors").write_bytes(b"not safetensors at all")
    with pytest.raises(ValueError, match="not a readable safetensors file"):
        load_model(path)


def test_load_model__bad_member_count_is_a_clear_error(tmp_path) -> None:
    import json

    path = save_model([_random_net(3, 3, seed=1), _random_net(3, 3, seed=2)], tmp_path / "e")
    doc = json.loads(path.read_text())
    for bad in ("two", 0, 3):
        doc["members"] = bad
        path.write_text(json.dumps(doc))
        with pytest.raises(ValueError, match="members|missing tensors"):
            load_model(path)


def test_cli_train__preset_strong_on_random_items_uses_the_staged_dp_trainer(tmp_path, capsys):
    from deeppack import cli, load

    out = tmp_path / "run"
    rc = cli.main(
        ["train", "--preset", "strong", "--bin", "3x3", "--generator", "paper-random",
         "--out", str(out), "--no-progress", "--set", "rounds=1",
         "--set", "episodes=500", "--set", "steps_per_stage=20",
         "--set", "val_episodes=100"]
    )  # fmt: skip
    text = capsys.readouterr().out
    assert rc == 0 and "staged DP" in text and "exact online optimum" in text
    policy = load(str(out / "model.json"))
    assert policy.meta["trainer"] == "deeppack.training.expected" and policy.config.width == 3
    assert (out / "eval.csv").read_text().startswith("step,round,")
    assert (out / "metrics.csv").read_text().startswith("step,round,")


def test_save_model__float16_file_is_half_the_size_and_scores_alike(tmp_path) -> None:
    net = _random_net(6, 5, perimeter=True, seed=3)
    full = save_model(net, tmp_path / "f32")
    half = save_model(net, tmp_path / "f16", dtype=np.float16)
    size = full.with_suffix(".safetensors").stat().st_size
    assert half.with_suffix(".safetensors").stat().st_size < 0.6 * size
    loaded = load_model(half)
    assert loaded.net.weights[0][0].dtype == np.float32  # computed in float32
    free = np.ones((5, 6), np.uint8)
    free[0, :2] = 0
    a, b = score_placements(net, free, 2, 2, 1, 0), score_placements(loaded.net, free, 2, 2, 1, 0)
    np.testing.assert_allclose(a.scores, b.scores, rtol=0.02, atol=0.05)


def test_value_net_reconfigured__scales_the_learned_part_and_keeps_the_weights():
    net = _random_net(6, 5, seed=3)
    x = np.random.default_rng(2).random((4, net.config.n_features)).astype(np.float32)
    half = net.reconfigured(residual_scale=0.5)
    assert half.config == dataclasses.replace(net.config, residual_scale=0.5)
    for (a, b), (c, d) in zip(half.weights, net.weights, strict=True):
        np.testing.assert_array_equal(a, c)
        np.testing.assert_array_equal(b, d)
    np.testing.assert_allclose(half.values(x), 0.5 * net.values(x), rtol=1e-5, atol=1e-6)
