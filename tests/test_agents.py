"""The learned agent's pieces: the Double-DQN target, masked argmax, exploration, replay,
n-step returns, the Q-network, config round trips, model files and loading."""

from __future__ import annotations

import json

import numpy as np
import pytest

torch = pytest.importorskip("torch")

from deeppack.agents import load  # noqa: E402
from deeppack.agents.dqn import checkpoint as ckpt  # noqa: E402
from deeppack.agents.dqn.config import PRESETS, TrainConfig, make_config  # noqa: E402
from deeppack.agents.dqn.network import ObservationEncoder, build_network  # noqa: E402
from deeppack.agents.dqn.policy import AgentPolicy  # noqa: E402
from deeppack.agents.dqn.replay import NStepAccumulator, ReplayBuffer  # noqa: E402
from deeppack.agents.dqn.update import (  # noqa: E402
    LinearSchedule,
    double_dqn_target,
    epsilon_greedy,
    masked_argmax,
)
from deeppack.env import DeepPackEnv  # noqa: E402

# ------------------------------------------------------------------------- Double-DQN target


def _target_case():
    rewards = torch.tensor([1.0, 0.5, -5.0])
    dones = torch.tensor([0.0, 1.0, 0.0])
    discounts = torch.tensor([0.95, 0.95, 0.9025])
    next_q_online = torch.tensor([[1.0, 3.0, 2.0], [0.0, 0.0, 5.0], [4.0, 1.0, 0.0]])
    next_q_target = torch.tensor([[10.0, 20.0, 30.0], [7.0, 8.0, 9.0], [2.0, 6.0, 1.0]])
    return rewards, dones, discounts, next_q_online, next_q_target


def test_double_dqn_target__online_picks_target_values_by_hand():
    r, d, g, q_on, q_tg = _target_case()
    y = double_dqn_target(r, d, g, q_on, q_tg)
    # row 0: online argmax = 1, target value 20 -> 1 + 0.95 * 20
    # row 1: terminal -> reward only
    # row 2: online argmax = 0, target value 2 -> -5 + 0.9025 * 2
    assert y.tolist() == pytest.approx([20.0, 0.5, -5.0 + 0.9025 * 2.0])


def test_double_dqn_target__plain_dqn_takes_max_of_target():
    r, d, g, q_on, q_tg = _target_case()
    y = double_dqn_target(r, d, g, q_on, q_tg, double=False)
    assert y.tolist() == pytest.approx([1.0 + 0.95 * 30.0, 0.5, -5.0 + 0.9025 * 6.0])


def test_double_dqn_target__masked_argmax_never_bootstraps_from_infeasible_action():
    r, d, g, q_on, q_tg = _target_case()
    mask = torch.tensor([[True, False, True], [True, True, True], [False, True, True]])
    y = double_dqn_target(r, d, g, q_on, q_tg, next_mask=mask)
    # row 0: action 1 masked out -> online picks 2 (value 2 > 1), target value 30
    # row 2: action 0 masked out -> online picks 1, target value 6
    assert y.tolist() == pytest.approx([1.0 + 0.95 * 30.0, 0.5, -5.0 + 0.9025 * 6.0])


def test_double_dqn_target__carries_no_gradient():
    r, d, g, q_on, q_tg = _target_case()
    q_on.requires_grad_(True)
    assert not double_dqn_target(r, d, g, q_on, q_tg).requires_grad


def test_masked_argmax__ties_go_to_lowest_index_and_mask_is_respected():
    q = torch.tensor([[1.0, 5.0, 5.0, 0.0], [9.0, 1.0, 2.0, 3.0]])
    assert masked_argmax(q).tolist() == [1, 0]
    mask = torch.tensor([[True, False, True, True], [False, False, False, True]])
    assert masked_argmax(q, mask).tolist() == [2, 3]


# ------------------------------------------------------------------------- acting, schedules


def test_epsilon_greedy__masked_random_actions_are_always_feasible():
    rng = np.random.default_rng(0)
    q = np.zeros((500, 6))
    masks = np.zeros((500, 6), dtype=bool)
    masks[:, [1, 4, 5]] = True
    actions = epsilon_greedy(q, masks, 1.0, rng)
    assert set(actions.tolist()) == {1, 4, 5}


def test_epsilon_greedy__zero_epsilon_is_the_argmax_masked_or_not():
    rng = np.random.default_rng(0)
    q = np.array([[0.0, 3.0, 1.0], [2.0, 0.0, 1.0]])
    assert epsilon_greedy(q, None, 0.0, rng).tolist() == [1, 0]
    masks = np.array([[True, False, True], [False, True, True]])
    assert epsilon_greedy(q, masks, 0.0, rng).tolist() == [2, 2]


def test_epsilon_greedy__unmasked_random_actions_cover_every_action():
    actions = epsilon_greedy(np.zeros((2000, 5)), None, 1.0, np.random.default_rng(1))
    assert sorted(set(actions.tolist())) == [0, 1, 2, 3, 4]


def test_linear_schedule__ends_at_end_and_stays():
    sched = LinearSchedule(1.0, 0.0, 100)
    assert [sched(0), sched(50), sched(100), sched(500)] == [1.0, 0.5, 0.0, 0.0]
    assert "100 steps" in repr(sched)


# ------------------------------------------------------------------------- replay, n-step


def test_replay__wraps_around_and_state_round_trips():
    buf = ReplayBuffer(3, (2, 2, 2), 5)
    for i in range(5):
        obs = np.full((2, 2, 2), i % 2, dtype=np.uint8)
        buf.add(obs, i, float(i), obs, i == 4, 0.95, np.array([1, 0, 1, 0, 1], dtype=bool))
    assert len(buf) == 3 and buf.pos == 2
    assert sorted(buf.actions.tolist()) == [2, 3, 4]
    other = ReplayBuffer(3, (2, 2, 2), 5)
    other.load_state_arrays(buf.state_arrays())
    a = buf.sample(16, np.random.default_rng(3))
    b = other.sample(16, np.random.default_rng(3))
    for x, y in zip(a, b, strict=True):
        np.testing.assert_array_equal(x, y)
    assert a.obs.dtype == np.uint8 and a.next_masks.dtype == bool


def test_replay__state_of_another_shape_is_refused():
    small = ReplayBuffer(4, (2, 2, 2), 5)
    small.add(np.zeros((2, 2, 2)), 0, 0.0, np.zeros((2, 2, 2)), False, 0.9, np.ones(5, bool))
    with pytest.raises(ValueError, match="shape"):
        ReplayBuffer(4, (2, 3, 3), 10).load_state_arrays(small.state_arrays())


def test_n_step__three_step_returns_by_hand_and_episode_end_flushes():
    acc = NStepAccumulator(3, 0.5)
    m = np.ones(2, dtype=bool)
    o = [np.full((1,), i) for i in range(5)]
    assert acc.push(o[0], 0, 1.0, o[1], False, m) == []
    assert acc.push(o[1], 1, 2.0, o[2], False, m) == []
    (t,) = acc.push(o[2], 2, 4.0, o[3], False, m)
    assert (t[1], t[2], int(t[3][0]), t[4], t[5]) == (
        0,
        1.0 + 0.5 * 2.0 + 0.25 * 4.0,
        3,
        False,
        0.125,
    )
    out = acc.push(o[3], 3, 8.0, o[4], True, m)
    # on termination every pending step is flushed with what is left of the episode
    assert [(x[1], x[2], x[4]) for x in out] == [
        (1, 2.0 + 2.0 + 2.0, True),
        (2, 8.0, True),
        (3, 8.0, True),
    ]


def test_n_step__one_step_is_the_plain_transition():
    acc = NStepAccumulator(1, 0.95)
    (t,) = acc.push(np.zeros(1), 4, 0.7, np.ones(1), False, np.ones(2, dtype=bool))
    assert (t[1], t[2], t[5]) == (4, 0.7, 0.95)


# ------------------------------------------------------------------------- network, config


@pytest.mark.parametrize("side", [3, 4, 5, 10], ids=lambda s: f"{s}x{s}")
def test_paper_network__outputs_one_q_value_per_action(side):
    cfg = make_config("paper", side, side)
    net = build_network(cfg.network, side, side)
    obs = torch.ones(3, 2, side, side, dtype=torch.uint8)
    assert net(obs).shape == (3, side * side + 1)


def test_encoder__side_by_side_puts_bin_left_item_right_and_upscales():
    obs = torch.zeros(1, 2, 2, 3, dtype=torch.uint8)
    obs[0, 0, 0, 0] = 1  # bin: one free cell at (0, 0)
    obs[0, 1, 1, 2] = 1  # item channel: one 1 at (1, 2)
    x = ObservationEncoder(("bin", "item"), "side_by_side", 2)(obs)
    assert x.shape == (1, 1, 4, 12)
    assert x[0, 0, :2, :2].eq(1).all() and x[0, 0, :, 2:6].eq(0).all()
    assert x[0, 0, 2:4, 10:12].eq(1).all() and x[0, 0].sum() == 8


def test_config__round_trips_through_json_and_refuses_unknown_fields():
    cfg = make_config("paper", 4, 4).replace(dqn={"n_step": 3, "mask_target": True})
    again = TrainConfig.from_dict(json.loads(json.dumps(cfg.to_dict())))
    assert again == cfg and again.network.channels == ("bin", "item")
    bad = cfg.to_dict()
    bad["dqn"]["no_such_field"] = 1
    with pytest.raises(ValueError, match="no_such_field"):
        TrainConfig.from_dict(bad)
    with pytest.raises(ValueError, match="unknown preset"):
        make_config("nope", 5, 5)
    assert "paper" in PRESETS


# ------------------------------------------------------------------------- model files, loading


def _saved_model(tmp_path, side=3, seed=0):
    cfg = make_config("paper", side, side)
    torch.manual_seed(seed)
    net = build_network(cfg.network, side, side)
    meta = {"name": "tiny", "config": cfg.to_dict(), "bin": [side, side], "step": 0}
    return ckpt.save_model(tmp_path / "tiny", net.state_dict(), meta), net


def _observations(side, n=20, seed=0):
    env = DeepPackEnv(side, side)
    rng = np.random.default_rng(seed)
    obs, info = env.reset(seed=seed)
    out, masks = [], []
    for _ in range(n):
        out.append(obs)
        masks.append(info["action_mask"])
        feasible = np.flatnonzero(info["action_mask"])
        obs, _, done, _, info = env.step(int(rng.choice(feasible)))
        if done:
            obs, info = env.reset()
    return np.stack(out), np.stack(masks)


def test_load__saved_model_acts_like_the_network_it_saved(tmp_path):
    path, net = _saved_model(tmp_path)
    obs, masks = _observations(3)
    policy = load(path)
    with torch.inference_mode():
        expect = net(torch.from_numpy(obs)).argmax(1).numpy()
    assert [policy.act(o, m) for o, m in zip(obs, masks, strict=True)] == expect.tolist()
    np.testing.assert_array_equal(policy.act_batch(obs, masks), expect)
    assert policy.name == f"agent:{path}"  # by path, not by the name in its JSON
    # loading by the .safetensors path or the stem gives the same policy
    assert load(tmp_path / "tiny.safetensors").act(obs[0], masks[0]) == expect[0]


def test_load__masked_policy_only_takes_feasible_actions(tmp_path):
    path, _ = _saved_model(tmp_path)
    obs, masks = _observations(3, n=40, seed=2)
    policy = load(path, masked=True)
    acts = policy.act_batch(obs, masks)
    assert all(masks[i, a] == 1 for i, a in enumerate(acts))
    assert [policy.act(o, m) for o, m in zip(obs, masks, strict=True)] == acts.tolist()


def test_load__refuses_observation_of_wrong_shape(tmp_path):
    path, _ = _saved_model(tmp_path)
    policy = load(path)
    with pytest.raises(ValueError, match=r"\(2, 3, 3\).*got \(2, 5, 5\)"):
        policy.act(np.ones((2, 5, 5), dtype=np.uint8))
    with pytest.raises(ValueError, match="got"):
        policy.act_batch(np.ones((2, 3, 3), dtype=np.uint8))


def test_load__corrupt_weights_give_a_clear_error(tmp_path):
    path, _ = _saved_model(tmp_path)
    (tmp_path / "tiny.safetensors").write_bytes(b"\x00garbage, not safetensors")
    with pytest.raises(ValueError, match="not a readable safetensors file"):
        load(path)
    path.write_text("{ not json")
    with pytest.raises(ValueError, match="not a valid deeppack JSON"):
        load(path)


def test_load__weights_for_another_network_are_refused(tmp_path):
    path, _ = _saved_model(tmp_path, side=3)
    meta = json.loads(path.read_text())
    meta["config"]["network"]["hidden"] = 32  # the JSON now says another network
    path.write_text(json.dumps(meta))
    with pytest.raises(ValueError, match="does not fit the network"):
        load(path)


def test_check_compatible__names_the_other_bin_size_and_network():
    cfg = make_config("paper", 4, 4)
    meta = {"bin": [4, 4], "config": cfg.to_dict(), "source": "model x"}
    with pytest.raises(ValueError, match="4 x 4 bin, not 5 x 5"):
        ckpt.check_compatible(meta, 5, 5, cfg.to_dict()["network"])
    other = make_config("paper", 4, 4).replace(network={"upscale": 1}).to_dict()["network"]
    with pytest.raises(ValueError, match="another network.*upscale"):
        ckpt.check_compatible(meta, 4, 4, other)


def test_load__unknown_name_lists_shipped_models():
    with pytest.raises(ValueError, match="no model named 'no-such-model'"):
        load("no-such-model")


def test_agent_policy__satisfies_the_policy_protocol(tmp_path):
    from deeppack.policies import PolicyProtocol

    path, _ = _saved_model(tmp_path)
    policy = load(path)
    assert isinstance(policy, AgentPolicy) and isinstance(policy, PolicyProtocol)
    policy.reset(seed=3)


@pytest.mark.parametrize("side", [3, 4, 5], ids=lambda s: f"paper-{s}x{s}")
def test_load__shipped_paper_models_load_by_name_and_carry_their_figures(side):
    policy = load(f"paper-{side}x{side}")
    obs, masks = _observations(side, n=8)
    actions = policy.act_batch(obs, masks)
    assert [policy.act(o, m) for o, m in zip(obs, masks, strict=True)] == actions.tolist()
    assert all(0 <= a <= side * side for a in actions)
    assert policy.meta["config"]["preset"] == "deeppack" and policy.meta["bin"] == [side, side]
    assert policy.masked and policy.skip_only_when_stuck
    assert policy.meta["training"]["command"].startswith(
        f"deeppack train --preset deeppack --bin {side}x{side} "
    )
    assert f"paper-{side}x{side}" in policy.meta["figures"]
    with pytest.raises(ValueError, match="got"):
        policy.act(np.ones((2, side + 1, side + 1), dtype=np.uint8))
