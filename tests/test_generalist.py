"""The generalist: one size-generic value for every bin. Its numpy net is its torch twin, one
policy object plays any bin it is handed, its lookahead is the trainer's, and its model files are
checked field by field before anything is read."""

import dataclasses
import json

import numpy as np
import pytest

from deeppack import grid as G
from deeppack.agents.generalist import (
    ConvValueNet,
    GeneralistConfig,
    GeneralistPolicy,
    StreamStats,
    load_generalist,
    save_generalist,
    score_item,
)
from deeppack.agents.generalist.net import N_GLOBALS, from_torch, planes, torch_value
from deeppack.env import DeepPackEnv
from deeppack.evaluate import run_episode
from deeppack.generators import make_generator

torch = pytest.importorskip("torch")


DEFAULT = GeneralistConfig()


def _random_net(cfg: GeneralistConfig = DEFAULT, seed: int = 0) -> ConvValueNet:
    torch.manual_seed(seed)
    module = torch_value(cfg)
    for p in module.parameters():
        torch.nn.init.normal_(p, std=0.2)
    return from_torch(module, cfg)


@pytest.mark.parametrize("coords", [False, True])
def test_numpy_value__equals_the_torch_twin_on_bins_of_any_size(coords):
    cfg = GeneralistConfig(channels=(4, 6, 5), hidden=(7, 3), prior=0.0, coords=coords)
    torch.manual_seed(1)
    module = torch_value(cfg)
    for p in module.parameters():
        torch.nn.init.normal_(p, std=0.3)
    net = from_torch(module, cfg)
    rng = np.random.default_rng(0)
    for H, W in ((3, 3), (5, 9), (12, 4)):
        grids = (rng.random((4, H, W)) < 0.5).astype(np.uint8)
        g = rng.random((4, N_GLOBALS)).astype(np.float32)
        x = np.ascontiguousarray(planes(grids, coords).transpose(0, 3, 1, 2))
        want = module(torch.from_numpy(x), torch.from_numpy(g)).detach().numpy()
        np.testing.assert_allclose(net.values(grids, g), want, rtol=1e-4, atol=1e-5)


def _prior_only(cfg: GeneralistConfig = DEFAULT) -> ConvValueNet:
    """A net whose MLP outputs zero: V is the perimeter prior alone (how training starts)."""
    t = _random_net(cfg).tensors()
    last = len(cfg.hidden)
    t[f"mlp.{last}.weight"][:] = 0
    t[f"mlp.{last}.bias"][:] = 0
    return ConvValueNet(cfg, t)


def test_prior_only__places_where_contact_is_greatest():
    """With the MLP at zero, each placement picked has the most contact of all feasible ones."""
    policy = GeneralistPolicy(_prior_only())
    env = DeepPackEnv(9, 7, generator="cut")
    rng = np.random.default_rng(2)
    for _ in range(5):
        obs, info = env.reset(seed=int(rng.integers(1 << 30)))
        policy.reset()
        done = False
        while not done:
            free, mask = obs[0], info["action_mask"]
            w, h = int((obs[1] == 0).any(0).sum()), int((obs[1] == 0).any(1).sum())
            a = policy.act(obs, mask)
            feas = mask[:-1].reshape(7, 9).astype(bool)
            if feas.any():
                contact = G.contact_map(free, w, h)
                assert a != 63 and contact.flat[a] == contact[feas].max()
            obs, _, done, _, info = env.step(a)


def test_column_bias__never_turns_a_small_item_on_a_large_bin_into_a_skip():
    """The tie-break scales the reward, so on a 40 x 40 bin a unit item is still placed (the
    strong agent's subtracted bias outweighs a unit item's 1/1600 there)."""
    net = _prior_only()
    free = np.zeros((40, 40), np.uint8)
    free[:, 39] = 1  # only the last column is free: the largest bias
    dec = score_item(net, free, 1, 1, free.astype(bool), StreamStats())
    assert dec.scores[:-1].max() > dec.scores[-1]


def test_one_policy__plays_bins_of_every_size_and_shape_with_valid_moves():
    policy = GeneralistPolicy(_random_net())
    gen = make_generator("cut")
    rng = np.random.default_rng(5)
    for W, H in ((3, 3), (5, 8), (8, 5), (13, 7), (21, 21)):
        items = gen(rng, W, H).items
        rec, _ = run_episode(DeepPackEnv(W, H), policy, items)
        assert rec.invalid == 0 and 0.0 < rec.pe <= 1.0


def test_trainer_play__decides_as_the_policy_does():
    """The trainer's episode and the policy's, on the same items, place the same cells."""
    from deeppack.training.generalist import play

    net = _random_net(seed=3)
    policy = GeneralistPolicy(net)
    gen = make_generator("paper-random")
    rng = np.random.default_rng(6)
    for W, H in ((5, 5), (9, 6)):
        for _ in range(3):
            items = gen(rng, W, H).items
            state, stats = play(net, items, W, H)
            rec, env = run_episode(DeepPackEnv(W, H), policy, items)
            np.testing.assert_array_equal(env.state.free, state.free)
            assert stats == policy.stats


@pytest.mark.parametrize("prior_rollouts", [False, True])
def test_branch_sample__options_share_one_future(prior_rollouts):
    """Each option of a branched decision is played out on the same remaining items: returns
    stay within what the option leaves free, and with greedy rollouts one option (the greedy
    one) ends exactly where the greedy episode ends."""
    from deeppack.training.generalist import branch_sample, play

    net = _random_net(seed=4)
    gen = make_generator("cut")
    seen = 0
    for seed in range(6):
        items = gen(np.random.default_rng(seed), 8, 6).items
        rng = np.random.default_rng(100 + seed)
        samples = branch_sample(net, items, 8, 6, 0.0, rng, points=1, prior_rollouts=prior_rollouts)
        for grids, g, future in samples:
            seen += 1
            share = grids.reshape(len(grids), -1).mean(1)
            assert grids.shape[1:] == (6, 8) and len(g) == len(future) == len(grids) >= 2
            assert (future >= 0).all() and (future <= share + 1e-6).all()
            if not prior_rollouts:
                state, _ = play(net, items, 8, 6)
                assert np.isclose(share - future, state.free.sum() / 48, atol=1e-6).any()
    assert seen >= 3
    many = branch_sample(net, items, 8, 6, 0.0, np.random.default_rng(1), points=4)
    assert 1 <= len(many) <= 4


def test_branch_sample__rollout_net_plays_the_branches_out():
    """With a frozen ``rollout_net`` the options are played out by it, not by the net being
    trained: a net whose learned part is zero plays the prior, so branching with it as the
    rollout net gives the returns of ``prior_rollouts`` exactly, and the trained net's own
    rollouts give other returns somewhere."""
    from deeppack.training.generalist import branch_sample

    trained, prior = _random_net(seed=4), _prior_only()
    gen = make_generator("cut")
    differ, seen = False, 0
    for seed in range(8):
        items = gen(np.random.default_rng(seed), 8, 6).items

        def sample(seed=seed, items=items, **kw):
            rng = np.random.default_rng(100 + seed)  # the same branch point each time
            return branch_sample(trained, items, 8, 6, 0.0, rng, points=2, **kw)

        frozen, reference, own = sample(rollout_net=prior), sample(prior_rollouts=True), sample()
        assert len(frozen) == len(reference) == len(own)
        for (grids, g, y), (grids_r, g_r, y_r), (_, _, y_own) in zip(
            frozen, reference, own, strict=True
        ):
            seen += 1
            np.testing.assert_array_equal(grids, grids_r)  # the options: the trained net's
            np.testing.assert_array_equal(g, g_r)
            np.testing.assert_array_equal(y, y_r)
            differ |= not np.array_equal(y, y_own)
    assert seen >= 4 and differ


def test_prior_only__is_the_net_with_its_learned_part_at_zero():
    net = _prior_only()
    rng = np.random.default_rng(8)
    for _ in range(20):
        free = (rng.random((9, 11)) < 0.8).astype(np.uint8)
        w, h = int(rng.integers(1, 4)), int(rng.integers(1, 4))
        feas = G.feasible_map(free, w, h)
        if not feas.any():
            continue
        stats = StreamStats(n=3, seen_area=10)
        a = score_item(net, free, w, h, feas, stats)
        b = score_item(net, free, w, h, feas, stats, prior_only=True)
        np.testing.assert_array_equal(a.rows, b.rows)
        np.testing.assert_allclose(a.scores, b.scores, atol=1e-6)


def test_model_file__round_trips(tmp_path):
    net = _random_net()
    path = save_generalist(net, tmp_path / "g.json", {"note": "x"})
    policy = load_generalist(path)
    for k, v in net.tensors().items():
        np.testing.assert_array_equal(policy.net.tensors()[k], v)
    assert policy.meta == {"note": "x"}


@pytest.mark.parametrize(
    "change, message",
    [
        (lambda d: d["net"].update(channels=[8, "x"]), "net channels must be a list"),
        (lambda d: d["net"].update(channels=[10**9]), "net channels must be a list"),
        (lambda d: d["net"].update(prior=float("nan")), "net prior"),
        (lambda d: d["net"].update(extra=1), "unknown net fields"),
        (lambda d: d["net"].update(hidden=[65]), "has shape"),
        (lambda d: d.update(format="other"), "not a generalist model"),
    ],
)
def test_model_file__bad_fields_are_one_line_errors(tmp_path, change, message):
    path = save_generalist(_random_net(), tmp_path / "g.json")
    doc = json.loads(path.read_text())
    change(doc)
    path.write_text(json.dumps(doc))
    with pytest.raises(ValueError, match=message):
        load_generalist(path)


def test_model_file__non_finite_weights_are_refused(tmp_path):
    net = _random_net()
    t = net.tensors()
    t["conv.0.weight"][0, 0, 0, 0] = np.nan
    bad = dataclasses.replace(net.config)
    path = save_generalist(ConvValueNet(bad, t), tmp_path / "g.json")
    with pytest.raises(ValueError, match="holds NaN or infinite values"):
        load_generalist(path)


def test_train__a_tiny_run_writes_a_model_that_loads(tmp_path):
    from deeppack.training.generalist import GeneralistTrainConfig, train

    cfg = GeneralistTrainConfig(
        net=GeneralistConfig(channels=(4,), hidden=(8,)),
        families=("cut", "paper-random"),
        sides=(3, 6),
        big_share=0.0,
        rounds=2,
        episodes_per_round=6,
        updates_per_round=3,
        batch_size=8,
        val_every=1,
        val_per_cell=1,
    )
    best = train(cfg, tmp_path / "m.json")
    assert 0.0 < best["val_pe"] <= 1.0
    policy = load_generalist(tmp_path / "m.json")
    assert policy.meta["best"]["round"] == best["round"]
    rec, _ = run_episode(DeepPackEnv(7, 4), policy, [(2, 2), (3, 1), (1, 4)])
    assert rec.invalid == 0


@pytest.mark.parametrize("channels, coords", [((8, 16), False), ((4, 6, 5), True)])
def test_pooled_placements__the_local_update_equals_the_full_pass(channels, coords):
    """Each afterstate's pooled features, computed only around the item, are those of the whole
    afterstate bin (walls and corners included)."""
    from deeppack.agents.generalist.policy import afterstates

    net = _random_net(GeneralistConfig(channels=channels, coords=coords))
    rng = np.random.default_rng(7)
    for H, W, w, h in ((10, 10, 3, 2), (5, 8, 5, 1), (23, 17, 7, 9), (3, 3, 3, 3)):
        free = (rng.random((H, W)) < 0.7).astype(np.uint8)
        rows, cols = rng.integers(0, H - h + 1, 6), rng.integers(0, W - w + 1, 6)
        local = net.pooled_placements(free, rows, cols, w, h)
        full = net.pooled(afterstates(free, w, h, rows, cols))
        np.testing.assert_allclose(local, full, atol=1e-5)


@pytest.mark.parametrize(
    "shape, pad", [((1, 10, 10), True), ((3, 13, 11), False), ((2, 40, 40), True)]
)
def test_conv__one_product_of_the_windows_equals_nine_shifted_products(monkeypatch, shape, pad):
    """A convolution computed as one product of the copied 3 x 3 windows (small inputs) and as
    nine shifted products (past ``IM2COL_BYTES``) agree to float32 rounding, on both layers."""
    import deeppack.agents.generalist.net as gnet

    net = _random_net(GeneralistConfig(channels=(8, 16), coords=True), seed=5)
    rng = np.random.default_rng(11)
    for i, cin in enumerate((4, 8)):
        x = rng.random((*shape, cin), dtype=np.float32)
        one = net._conv(i, x, pad)
        monkeypatch.setattr(gnet, "IM2COL_BYTES", 0)
        nine = net._conv(i, x, pad)
        monkeypatch.undo()
        assert (
            one.shape
            == nine.shape
            == (shape[0], *(s if pad else s - 2 for s in shape[1:]), (8, 16)[i])
        )
        np.testing.assert_allclose(one, nine, rtol=1e-5, atol=1e-5)


def test_feature_cache__decides_as_the_full_pass_and_finds_the_next_bin():
    """The policy's cache of feature maps (patched from the placement windows) gives the same
    decisions as recomputing every bin, and after a placement the next bin is found in it."""
    net = _random_net(GeneralistConfig(coords=True), seed=9)
    gen = make_generator("cut")
    rng = np.random.default_rng(10)
    for W, H in ((10, 10), (17, 6)):
        items = gen(rng, W, H).items
        cached = GeneralistPolicy(net)
        plain = GeneralistPolicy(net)
        plain.score = lambda free, entries, p=plain: [  # no cache: the full pass every time
            score_item(p.net, free, e[0], e[1], e[2], p.stats) for e in entries
        ]
        env_a, env_b = DeepPackEnv(W, H), DeepPackEnv(W, H)
        (obs_a, info_a), (obs_b, info_b) = (
            env_a.reset(options={"items": items}),
            env_b.reset(options={"items": items}),
        )
        hits, done = 0, False
        while not done:
            key = (obs_a[0].shape, obs_a[0].astype(np.uint8).tobytes())
            hits += key in cached._cache
            a = cached.act(obs_a, info_a["action_mask"])
            assert a == plain.act(obs_b, info_b["action_mask"])
            obs_a, _, done, _, info_a = env_a.step(a)
            obs_b, *_, info_b = env_b.step(a)
        assert hits >= len(items) // 2


def test_transpose__scores_a_bin_as_its_transposed_bin_is_scored():
    """With symmetry="transpose" a placement on a bin scores what the transposed placement
    scores on the transposed bin (the item and the stream turned with it): the averaged value
    is symmetric, on a rectangular bin too (its transposed frame is H x W)."""
    from deeppack.agents.generalist.net import StreamStats
    from deeppack.agents.generalist.policy import score_item

    cfg = dataclasses.replace(DEFAULT, column_bias=0.0, top_k=64)
    net = _random_net(cfg, seed=3)
    rng = np.random.default_rng(5)
    for W, H in ((6, 6), (7, 5)):
        free = (rng.random((H, W)) < 0.7).astype(np.uint8)
        w, h = 2, 1
        stats = StreamStats().see(3, 1, 3, W, H).see(1, 2, 2, W, H)
        a = score_item(net, free, w, h, G.feasible_map(free, w, h), stats, symmetry="transpose")
        ft = np.ascontiguousarray(free.T)
        b = score_item(
            net, ft, h, w, G.feasible_map(ft, h, w), stats.transposed(), symmetry="transpose"
        )
        there = {(int(r), int(c)): s for r, c, s in zip(b.rows, b.cols, b.scores[:-1], strict=True)}
        mine = zip(a.rows, a.cols, a.scores[:-1], strict=True)
        common = np.array([(s, there[(int(c), int(r))]) for r, c, s in mine])
        assert len(common) == a.rows.size > 3
        np.testing.assert_allclose(common[:, 0], common[:, 1], rtol=1e-5, atol=1e-6)
        assert abs(a.scores[-1] - b.scores[-1]) < 1e-5  # skip too
        plain = score_item(net, free, w, h, G.feasible_map(free, w, h), stats)
        assert not np.allclose(plain.scores, a.scores)  # the average is not the plain value


def test_transpose__loads_by_name_and_refuses_other_frames():
    import deeppack

    p = deeppack.load("generalist", symmetry="transpose")
    assert p.symmetry == "transpose" and deeppack.load("7x5", symmetry="transpose").symmetry == (
        "transpose"
    )
    assert deeppack.load("generalist").symmetry == "none"
    with pytest.raises(ValueError, match="symmetry"):
        deeppack.load("generalist", symmetry="d4")


def test_reconfigured__scales_the_learned_part_and_keeps_the_weights():
    net = _random_net()
    rng = np.random.default_rng(4)
    grids = (rng.random((5, 7, 9)) < 0.7).astype(np.uint8)
    g = rng.random((5, N_GLOBALS)).astype(np.float32)
    half = net.reconfigured(residual_scale=0.5)
    assert half.config == dataclasses.replace(net.config, residual_scale=0.5)
    for k, v in net.tensors().items():
        np.testing.assert_array_equal(half.tensors()[k], v)
    prior = np.float32(net.config.prior) * g[:, 1]
    np.testing.assert_allclose(
        half.values(grids, g) + prior, 0.5 * (net.values(grids, g) + prior), rtol=1e-5, atol=1e-6
    )


def test_transposed__scores_a_placement_as_the_transposed_bin_scores_it():
    """``symmetry="transposed"`` (orient="stream"'s turned decisions) is the plain score of the
    transposed bin, item and stream, placement by placement (no tie-break, every placement)."""
    cfg = GeneralistConfig(channels=(4, 5), hidden=(6,), top_k=0, column_bias=0.0)
    net = _random_net(cfg, seed=5)
    rng = np.random.default_rng(11)
    for _ in range(10):
        free = (rng.random((7, 9)) < 0.75).astype(np.uint8)
        w, h = int(rng.integers(1, 4)), int(rng.integers(1, 4))
        feas = G.feasible_map(free, w, h)
        if not feas.any():
            continue
        stats = StreamStats(n=2, seen_area=9).see(w, 1, w, 9, 7)
        turned = score_item(net, free, w, h, feas, stats, symmetry="transposed")
        plain = score_item(net, free.T.copy(), h, w, feas.T.copy(), stats.transposed())
        want = {
            (int(c), int(r)): v
            for r, c, v in zip(plain.rows, plain.cols, plain.scores[:-1], strict=True)
        }
        got = {
            (int(r), int(c)): v
            for r, c, v in zip(turned.rows, turned.cols, turned.scores[:-1], strict=True)
        }
        assert got.keys() == want.keys()
        np.testing.assert_allclose([got[k] for k in want], list(want.values()), rtol=1e-5)
        np.testing.assert_allclose(turned.scores[-1], plain.scores[-1], rtol=1e-5)
