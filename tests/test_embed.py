"""``deeppack.load("WxH")`` for bins with no model of their own: the smallest default model whose
bin holds the bin (turned if need be) plays it inside its frame, and never leaves the real bin."""

import numpy as np
import pytest

import deeppack
from deeppack.agents import default_host
from deeppack.agents.afterstate.embed import EmbeddedPolicy, host_for
from deeppack.env import DeepPackEnv
from deeppack.evaluate import run_episode
from deeppack.generators import make_generator

NAMES = ["3x3", "5x5", "8x5", "10x10", "20x20", "40x40", "paper-5x5", "5x5-cut"]


def test_host_for__least_area_model_that_holds_the_bin_as_it_stands_or_turned():
    assert host_for(7, 7, NAMES) == ("10x10", False)
    assert host_for(5, 8, NAMES) == ("8x5", True)  # the 8x5 bin stood on end: nothing padded
    assert host_for(8, 5, NAMES) == ("8x5", False)
    assert host_for(6, 4, NAMES) == ("8x5", False)
    assert host_for(4, 6, NAMES) == ("8x5", True)
    assert host_for(12, 9, NAMES) == ("20x20", False)
    assert host_for(3, 40, NAMES) == ("40x40", False)
    assert host_for(41, 3, NAMES) is None
    assert host_for(2, 2, ["paper-5x5", "5x5-cut"]) is None  # only "AxB" names are defaults


def test_default_host__a_bin_with_its_own_model_keeps_it():
    assert default_host(10, 10) == ("10x10", False)
    assert default_host(5, 8) == ("8x5", True)
    assert default_host(7, 7) == ("10x10", False)


def test_load__an_unshipped_bin_is_padded_only_when_asked():
    from deeppack.agents.generalist import GeneralistPolicy

    assert isinstance(deeppack.load("7x7"), GeneralistPolicy)  # the shipped generalist
    agent = deeppack.load("7x7", embed=True)
    assert isinstance(agent, EmbeddedPolicy)
    assert agent.name == "agent:7x7"
    assert agent.meta["embedded"] == {"model": "agent:10x10", "bin": [7, 7], "turned": False}
    assert (agent.config.width, agent.config.height) == (7, 7)
    assert not isinstance(deeppack.load("10x10"), EmbeddedPolicy)


def test_load__embedded_refuses_symmetry_and_too_large_bins_in_one_line():
    with pytest.raises(ValueError, match="symmetry 'transpose' is not offered"):
        deeppack.load("7x7", symmetry="transpose", embed=True)
    with pytest.raises(ValueError, match="no model named"):
        deeppack.load("9" * 30 + "x3")


def _turned_items(items):
    return [(h, w) for w, h in items]


def test_turned_exact_fit__plays_the_transposed_episode_of_the_host_model():
    """agent:5x8 is the 8x5 model on the bin turned: every episode scores what agent:8x5 scores
    on the same items turned, placement for placement (transposed)."""
    gen = make_generator("cut")
    rng = np.random.default_rng(3)
    upright, host = deeppack.load("5x8"), deeppack.load("8x5")
    for _ in range(12):
        items = gen(rng, 5, 8).items
        got, env_a = run_episode(DeepPackEnv(5, 8), upright, items)
        want, env_b = run_episode(DeepPackEnv(8, 5), host, _turned_items(items))
        assert got.pe == want.pe and got.skipped == want.skipped
        np.testing.assert_array_equal(env_a.state.free, env_b.state.free.T)


def test_same_size_unturned__is_the_model_itself():
    inner = deeppack.load("5x5", gate=False)
    wrapped = EmbeddedPolicy(deeppack.load("5x5", gate=False), 5, 5)
    gen = make_generator("paper-random")
    rng = np.random.default_rng(4)
    for _ in range(6):
        items = gen(rng, 5, 5).items
        a, env_a = run_episode(DeepPackEnv(5, 5), wrapped, items)
        b, env_b = run_episode(DeepPackEnv(5, 5), inner, items)
        assert a.pe == b.pe
        np.testing.assert_array_equal(env_a.state.free, env_b.state.free)


def test_padded__each_decision_is_the_host_models_on_the_padded_frame():
    """On a 7x7 bin, each action is the argmax of the 10x10 model's scores on the bin drawn
    top-left in its frame with the rest occupied, and every episode stays valid."""
    agent = deeppack.load("7x7", embed=True)
    host = deeppack.load("10x10")
    env = DeepPackEnv(7, 7, generator="cut")
    checked = 0
    for seed in range(5):
        obs, info = env.reset(seed=seed)
        agent.reset()
        done = False
        while not done:
            free = obs[0]
            w, h = int((obs[1] == 0).any(0).sum()), int((obs[1] == 0).any(1).sum())
            feasible = info["action_mask"][:-1].reshape(7, 7).astype(bool)
            t, disc = agent._t, agent._discarded
            frame = np.zeros((10, 10), np.uint8)
            frame[:7, :7] = free
            feas = np.zeros((10, 10), bool)
            feas[:7, :7] = feasible
            action = agent.act(obs, info["action_mask"])
            if feasible.any() and not free.all():
                host._t, host._discarded = t, disc
                (dec,) = host.score(frame, [(w, h, feas)])
                k = int(np.argmax(dec.scores[:-1]))
                want = 49 if dec.scores[-1] > dec.scores[k] else dec.rows[k] * 7 + dec.cols[k]
                assert action == want
                checked += 1
            obs, _, done, _, info = env.step(action)
            assert info["invalid"] == 0
    assert checked > 20


def test_load__a_shipped_generalist_plays_bins_without_an_exact_fit(tmp_path, monkeypatch):
    """With a generalist among the models, load("7x7") is the generalist (named agent:7x7);
    the turned exact fit (5x8) stays the turned 8x5 model; embed=True still pads."""
    import shutil

    import deeppack.agents as agents
    from deeppack.agents.generalist import GeneralistPolicy

    torch = pytest.importorskip("torch")
    from deeppack.agents.generalist import GeneralistConfig, save_generalist, torch_value
    from deeppack.agents.generalist.net import from_torch

    for name in ("8x5", "10x10"):
        for suffix in (".json", ".safetensors"):
            shutil.copy(agents.MODELS_DIR / f"{name}{suffix}", tmp_path / f"{name}{suffix}")
    torch.manual_seed(0)
    cfg = GeneralistConfig()
    save_generalist(from_torch(torch_value(cfg), cfg), tmp_path / "generalist.json")
    monkeypatch.setattr(agents, "MODELS_DIR", tmp_path)
    seven = agents.load("7x7")
    assert isinstance(seven, GeneralistPolicy) and seven.name == "agent:7x7"
    assert isinstance(agents.load("5x8"), EmbeddedPolicy)
    padded = agents.load("7x7", embed=True)
    assert isinstance(padded, EmbeddedPolicy) and padded.meta["embedded"]["model"] == "agent:10x10"
    assert agents.has_default(33, 2)  # the generalist plays any bin
    rec, _ = run_episode(DeepPackEnv(33, 2), agents.load("33x2"), [(3, 2), (1, 1), (33, 1)])
    assert rec.invalid == 0
