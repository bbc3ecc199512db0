"""The env's stream options (issue 15): lookahead=k, buffer=k, bins=m; their codecs, heuristics,
agents and multi-bin metrics."""

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from hypothesis import given, settings
from hypothesis import strategies as st

import deeppack
from deeppack import grid as G
from deeppack import transition
from deeppack.env import DeepPackEnv
from deeppack.evaluate import bins_lower_bound, evaluate, paired, summarize_bins
from deeppack.policies import get
from deeppack.stream import StreamPackEnv
from deeppack.types import ActionCodec, BinsCodec, BufferCodec, PackState

ITEMS = [(2, 3), (3, 2), (1, 1), (4, 4), (2, 2), (5, 1), (1, 5), (3, 3)]


def play(env, policy, items, seed=0, on_step=None):
    obs, info = env.reset(seed=seed, options={"items": items})
    policy.reset(seed)
    done, total = info["episode_over"], 0.0
    while not done:
        a = policy.act(obs, info["action_mask"])
        assert info["action_mask"][a], (policy.name, a)
        if on_step is not None:
            on_step(a, info)
        obs, r, done, _, info = env.step(a)
        total += r
    return info, total


# ------------------------------------------------------------------ defaults and options
def test_defaults__build_the_plain_env_with_the_same_episode():
    plain, same = DeepPackEnv(), DeepPackEnv(lookahead=0, buffer=1, bins=None)
    assert type(plain) is DeepPackEnv and type(same) is DeepPackEnv
    assert type(gym.make(deeppack.ENV_ID, lookahead=0).unwrapped) is DeepPackEnv
    o1, i1 = plain.reset(seed=3)
    o2, i2 = same.reset(seed=3)
    assert o1.tobytes() == o2.tobytes() and i1.keys() == i2.keys()


@pytest.mark.parametrize(
    "kwargs, message",
    [
        ({"lookahead": -1}, "lookahead must be an integer >= 0"),
        ({"lookahead": 1.5}, "lookahead must be an integer"),
        ({"lookahead": True}, "lookahead must be an integer"),
        ({"buffer": 0}, "buffer must be an integer >= 1"),
        ({"buffer": "3"}, "buffer must be an integer"),
        ({"bins": 0}, "bins must be an integer >= 1"),
        ({"bins": 65}, "bins must be at most 64"),
        ({"buffer": 2, "bins": 2}, "buffer and bins cannot be combined"),
        ({"lookahead": 1, "layout": "side_by_side"}, "stacked layout only"),
    ],
)
def test_bad_option__one_line_value_error(kwargs, message):
    with pytest.raises(ValueError, match=message) as exc:
        DeepPackEnv(5, 5, **kwargs)
    assert "\n" not in str(exc.value)


OPTIONS = [
    {"lookahead": 1},
    {"lookahead": 3},
    {"buffer": 2},
    {"buffer": 3, "lookahead": 2},
    {"bins": 1},
    {"bins": 3, "lookahead": 1},
    {"lookahead": 2, "rotation": True},
    {"buffer": 2, "rotation": True},
    {"bins": 2, "rotation": True},
]
OPTION_IDS = [",".join(f"{a}={b}" for a, b in k.items()) for k in OPTIONS]


@pytest.mark.parametrize(
    "kwargs", OPTIONS, ids=lambda k: ",".join(f"{a}={b}" for a, b in k.items())
)
def test_check_env__passes_for_each_option(kwargs):
    env = gym.make(deeppack.ENV_ID, width=4, height=3, **kwargs)
    assert isinstance(env.unwrapped, StreamPackEnv)
    check_env(env.unwrapped, skip_render_check=True)
    obs, info = env.reset(seed=0)
    assert env.observation_space.contains(obs)
    assert info["action_mask"].shape == (env.action_space.n,)


@pytest.mark.parametrize(
    "kwargs", OPTIONS, ids=lambda k: ",".join(f"{a}={b}" for a, b in k.items())
)
def test_sync_make_vec__stacks_each_option(kwargs):
    vec = gym.make_vec(deeppack.ENV_ID, num_envs=2, vectorization_mode="sync", **kwargs)
    obs, info = vec.reset(seed=0)
    for _ in range(30):
        obs, _, _, _, info = vec.step([int(np.flatnonzero(m)[0]) for m in info["action_mask"]])
    assert obs.shape[0] == 2


def test_vector_entry_point__refuses_the_options_clearly():
    with pytest.raises(ValueError, match="vectorization_mode='sync'"):
        gym.make_vec(deeppack.ENV_ID, num_envs=2, vectorization_mode="vector_entry_point", bins=2)


# ------------------------------------------------------------------ codecs
def test_buffer_codec__is_the_issue_encoding_and_round_trips():
    c = BufferCodec(5, 4, 3)
    assert c.n == 3 * 20 + 3 and c.encode(2, 1, 3) == 2 * 20 + 1 * 5 + 3
    assert c.discard(1) == 3 * 20 + 1 and c.decode(c.discard(1)) == (1, None)
    assert c.decode(c.encode(2, 1, 3)) == (2, ActionCodec(5, 4).encode(1, 3))
    r = BufferCodec(5, 4, 3, rotation=True)
    assert r.n == 3 * 40 + 3 and r.encode(1, 2, 0, 1) == 40 + 20 + 10
    with pytest.raises(ValueError, match="outside Discrete"):
        c.decode(c.n)


def test_bins_codec__is_the_issue_encoding_and_round_trips():
    c = BinsCodec(5, 4, 2)
    assert c.n == 2 * 20 + 2 and c.encode(1, 3, 4) == 20 + 15 + 4
    assert c.close(1) == 41 and c.decode(41) == (1, None)
    assert BinsCodec(5, 4, 2, rotation=True).close(0) == 80


# ------------------------------------------------------------------ lookahead
def test_lookahead__shows_the_next_items_then_all_ones():
    env = DeepPackEnv(5, 5, lookahead=2)
    obs, info = env.reset(options={"items": [(2, 3), (1, 4), (5, 1)]})
    assert obs.shape == (4, 5, 5) and env.action_space.n == 26
    assert info["upcoming"] == ((1, 4), (5, 1))
    assert (obs[2] == 0).sum() == 4 and (obs[2, :4, :1] == 0).all()
    assert (obs[3, :1, :5] == 0).all()
    obs, _, _, _, info = env.step(0)
    assert info["upcoming"] == ((5, 1), (0, 0)) and obs[3].all()


def test_lookahead__plays_the_plain_episode():
    plain, look = DeepPackEnv(5, 5), DeepPackEnv(5, 5, lookahead=3)
    o1, i1 = plain.reset(options={"items": ITEMS})
    o2, i2 = look.reset(options={"items": ITEMS})
    rng = np.random.default_rng(0)
    done = False
    while not done:
        assert (o1 == o2[:2]).all() and (i1["action_mask"] == i2["action_mask"]).all()
        a = int(rng.choice(np.flatnonzero(i1["action_mask"])))
        o1, r1, done, _, i1 = plain.step(a)
        o2, r2, d2, _, i2 = look.step(a)
        assert r1 == r2 and done == d2


def test_lookahead_heuristic__at_zero_is_max_contact():
    from deeppack.benchmarks import get as bench

    seqs = bench("strip-10x10").sequences(5)
    a = [r.pe for r in evaluate("max-contact", 10, 10, seqs)]
    b = [r.pe for r in evaluate("lookahead-max-contact", 10, 10, seqs, options={"lookahead": 0})]
    assert a == b


# ------------------------------------------------------------------ buffer
def test_buffer__places_the_chosen_item_and_refills_its_slot():
    env = DeepPackEnv(5, 5, buffer=2, lookahead=1)
    obs, info = env.reset(options={"items": [(2, 2), (3, 1), (1, 1), (4, 1)]})
    assert obs.shape == (4, 5, 5) and env.action_space.n == 2 * 25 + 2
    assert info["buffer"] == ((2, 2), (3, 1)) and info["upcoming"] == ((1, 1),)
    c = env.codec
    obs, _, _, _, info = env.step(c.encode(1, 4, 2))  # item 1 (3 x 1) at row 4, col 2
    assert info["placement"] == {
        "placed": True,
        "row": 4,
        "col": 2,
        "width": 3,
        "height": 1,
        "slot": 1,
    }
    assert info["buffer"] == ((2, 2), (1, 1)) and info["upcoming"] == ((4, 1),)
    assert (obs[0, 4, 2:5] == 0).all()
    obs, _, _, _, info = env.step(c.discard(0))
    assert info["skipped"] == 1 and info["buffer"] == ((4, 1), (1, 1))
    env.step(c.discard(0))
    _, _, _, _, info = env.step(c.discard(1))  # the stream is over: slot 1 empties last
    assert info["episode_over"]


def test_buffer__empty_slot_actions_are_masked():
    env = DeepPackEnv(4, 4, buffer=3)
    _, info = env.reset(options={"items": [(2, 2)]})
    c, m = env.codec, info["action_mask"]
    assert m[: c.block].any() and m[c.discard(0)] == 1
    assert not m[c.block : 3 * c.block].any() and m[c.discard(1)] == m[c.discard(2)] == 0


# ------------------------------------------------------------------ bins
def test_bins__places_closes_and_counts_bins_opened():
    env = DeepPackEnv(3, 3, bins=2)
    obs, info = env.reset(options={"items": [(3, 3), (2, 2), (3, 2)]})
    c = env.codec
    assert obs.shape == (3, 3, 3) and env.action_space.n == 2 * 9 + 2
    _, r, _, _, info = env.step(c.encode(0, 0, 0))
    assert r == -1 and info["bins_used"] == 1 and info["placement"]["bin"] == 0
    _, r, _, _, info = env.step(c.encode(1, 0, 0))  # 2 x 2 into bin 1
    assert r == -1 and info["bins_used"] == 2
    m = info["action_mask"]  # 3 x 2 fits neither open bin: only the close actions
    assert not m[: 2 * c.block].any() and m[c.close(0)] == m[c.close(1)] == 1
    _, r, _, _, info = env.step(c.close(0))
    assert r == 0 and info["bins_closed"] == 1 and info["closed_pe"] == 1.0
    _, r, done, _, info = env.step(c.encode(0, 0, 0))
    assert done and r == -1 and info["bins_used"] == 3 and info["area"] == 9 + 4 + 6


def test_bins__infeasible_or_closing_an_empty_bin_changes_nothing():
    env = DeepPackEnv(3, 3, bins=2)
    env.reset(options={"items": [(3, 3), (1, 1)]})
    c = env.codec
    env.step(c.encode(0, 0, 0))
    _, _, _, _, info = env.step(c.encode(0, 0, 0))  # bin 0 is full
    assert info["invalid"] == 1 and info["items_left"] == 1
    _, _, _, _, info = env.step(c.close(1))  # bin 1 is empty
    assert info["invalid"] == 2 and info["bins_closed"] == 0


@settings(max_examples=25, deadline=None)
@given(
    st.lists(st.tuples(st.integers(1, 4), st.integers(1, 3)), min_size=1, max_size=25),
    st.integers(1, 3),
    st.integers(0, 2**16),
)
def test_bins_property__closed_bins_frozen_items_packed_once_area_exact(items, m, seed):
    env = DeepPackEnv(4, 3, bins=m)
    _, info = env.reset(options={"items": items})
    rng = np.random.default_rng(seed)
    frozen: list[np.ndarray] = []
    done, total = False, 0.0
    while not done:
        a = int(rng.choice(np.flatnonzero(info["action_mask"])))
        _, r, done, _, info = env.step(a)
        total += r
        closed = env.closed_bins
        for k, s in enumerate(closed):  # nothing is ever placed into a closed bin
            if k == len(frozen):
                frozen.append(s.ids.copy())
            assert (s.ids == frozen[k]).all()
        placed = info["placed"]
        assert info["area"] == sum(w * h for w, h in items[:placed])
    states = [*env.closed_bins, *env.state]
    counts = sum(int(s.ids.max()) for s in states)
    assert counts == len(items) == info["placed"]  # every item packed, exactly once
    assert total == -info["bins_used"] >= -len(items)
    assert info["bins_used"] >= bins_lower_bound(items, 4, 3)


@settings(max_examples=25, deadline=None)
@given(
    st.lists(st.tuples(st.integers(1, 4), st.integers(1, 4)), min_size=0, max_size=20),
    st.integers(2, 4),
    st.integers(0, 2**16),
)
def test_buffer_property__area_placed_plus_discarded_is_area_seen(items, k, seed):
    env = DeepPackEnv(4, 4, buffer=k)
    _, info = env.reset(options={"items": items})
    rng = np.random.default_rng(seed)
    done = info["episode_over"]
    while not done:
        a = int(rng.choice(np.flatnonzero(info["action_mask"])))
        _, _, done, _, info = env.step(a)
        s = env.state
        held = [it for it in env.buffer_items if it is not None]
        if not done:  # the items that entered the buffer are a prefix of the stream
            entered = len(items) - (info["items_left"] - len(held))
            seen = sum(w * h for w, h in items[:entered]) - sum(w * h for w, h in held)
            assert (16 - int(s.free.sum())) + s.discarded == seen
            assert s.placed + s.skipped + s.invalid == entered - len(held) == s.t
    assert env.state.full or env.state.t == len(items)


def test_step_bins__is_step_on_the_chosen_bin():
    codec = BinsCodec(3, 3, 2)
    states = (PackState.empty(3, 3), PackState.empty(3, 3))
    after, placement, invalid, closed = transition.step_bins(
        states, (2, 1), codec.encode(1, 2, 0), codec
    )
    one, p1, _ = transition.step(states[1], (2, 1), ActionCodec(3, 3).encode(2, 0))
    assert (after[1].free == one.free).all() and placement == p1 and after[0] is states[0]
    assert not invalid and closed is None


# ------------------------------------------------------------------ heuristics and rectpack
def _rectpack_bins(algo, items, W, H):
    from rectpack import MaxRectsBssf, PackingMode, newPacker

    packer = newPacker(
        mode=PackingMode.Online, bin_algo=algo, pack_algo=MaxRectsBssf, rotation=False
    )
    packer.add_bin(W, H, count=float("inf"))
    for i, (w, h) in enumerate(items):
        packer.add_rect(w, h, rid=i)
    return len(packer)


@pytest.mark.parametrize(
    "name, algo, m",
    [("bins-next-fit", "BNF", 1), ("bins-first-fit", "BFF", 24), ("bins-best-fit", "BBF", 24)],
)
def test_bins_heuristics__use_the_bins_rectpack_online_uses(name, algo, m):
    from rectpack import PackingBin

    rng = np.random.default_rng(7)
    for W, H in ((5, 5), (6, 4)):
        for _ in range(4):
            n = int(rng.integers(10, 40))
            items = [(int(rng.integers(1, W + 1)), int(rng.integers(1, H + 1))) for _ in range(n)]
            info, _ = play(DeepPackEnv(W, H, bins=m), get(name), items)
            assert info["bins_used"] == _rectpack_bins(getattr(PackingBin, algo), items, W, H)


@pytest.mark.parametrize(
    "name, kwargs",
    [
        ("lookahead-max-contact", {"lookahead": 2}),
        ("lookahead-maxrects-bssf", {"lookahead": 1, "rotation": True}),
        ("buffer-largest-area", {"buffer": 3}),
        ("buffer-bssf", {"buffer": 2, "rotation": True}),
        ("buffer-max-contact", {"buffer": 2, "lookahead": 1}),
        ("buffer-columns", {"buffer": 3}),
        ("buffer-columns", {"buffer": 2, "rotation": True, "lookahead": 1}),
        ("bins-best-fit", {"bins": 2, "lookahead": 1}),
        ("bins-max-contact", {"bins": 3}),
        ("bins-max-contact", {"bins": 2, "rotation": True, "lookahead": 1}),
        ("lookahead-agent:5x5", {"lookahead": 2}),
        ("buffer-agent:5x5", {"buffer": 3}),
        ("bins-agent:5x5", {"bins": 2}),
    ],
)
def test_stream_policies__take_only_feasible_actions(name, kwargs):
    env = DeepPackEnv(5, 5, **kwargs)
    for seed in range(2):
        items = env.generator(np.random.default_rng(seed), 5, 5).items
        info, _ = play(env, get(name), items, seed)
        assert info["invalid"] == 0


def test_stream_policy__refuses_a_plain_observation_in_one_line():
    env = DeepPackEnv(5, 5, bins=2)
    obs, info = env.reset(seed=0)
    with pytest.raises(ValueError, match="not a lookahead mask"):
        get("lookahead-max-contact").act(obs, info["action_mask"])
    with pytest.raises(ValueError, match="needs the env's action mask"):
        get("bins-best-fit").act(obs, None)


# ------------------------------------------------------------------ evaluation
def test_summarize_bins__bins_used_bound_and_ratio():
    seqs = [[(3, 3)] * 4, [(2, 2), (2, 2)]]
    recs = evaluate("bins-first-fit", 3, 3, seqs, options={"bins": 2})
    s = summarize_bins(recs)
    assert [r.bins_used for r in recs] == [4, 2] and [r.lower_bound for r in recs] == [4, 1]
    assert s.mean_bins == 3 and s.ratio == 1.5 and s.closed_pe == pytest.approx(0.5)
    with pytest.raises(ValueError, match="multi-bin records"):
        summarize_bins(evaluate("first-fit", 3, 3, seqs))
    assert "bins_used" not in evaluate("first-fit", 3, 3, seqs)[0].as_dict()


def test_paired__mean_difference_and_ci():
    mean, ci = paired([1.0, 2.0, 3.0], [0.0, 1.0, 1.0])
    assert mean == pytest.approx(4 / 3) and ci > 0


def test_cli_evaluate__multibin_benchmark_table_and_bad_option(capsys):
    from deeppack.cli import main

    assert (
        main(
            [
                "evaluate",
                "--benchmark",
                "bins-strip-10x10",
                "--episodes",
                "1",
                "--bins",
                "2",
                "--policy",
                "bins-best-fit",
                "--no-progress",
            ]
        )
        == 0
    )
    out = capsys.readouterr().out
    assert "2 open bins" in out and "| bins-best-fit | 1 |" in out
    assert main(["evaluate", "--buffer", "0", "--no-progress"]) == 2
    assert "buffer must be an integer >= 1" in capsys.readouterr().err


@pytest.mark.parametrize(
    "name, options", [("lookahead-agent:5x5", {"lookahead": 0}), ("buffer-agent:5x5", None)]
)
def test_stream_agents__without_the_option_are_the_strong_agent(name, options):
    from deeppack.benchmarks import get as bench

    seqs = bench("paper-5x5").sequences(15)
    plain = [r.pe for r in evaluate("agent:5x5", 5, 5, seqs)]
    assert [r.pe for r in evaluate(name, 5, 5, seqs, options=options)] == plain


def _buffer_actions(policy, k: int, n: int = 6) -> list[int]:
    env = DeepPackEnv(5, 5, buffer=k)
    actions = []
    for seed in range(n):
        obs, info = env.reset(seed=seed)
        policy.reset()
        done = False
        while not done:
            a = policy.act(obs, info["action_mask"])
            actions.append(a)
            obs, _, done, _, info = env.step(a)
    return actions


def test_buffer_agent__searches_two_moves_from_a_buffer_of_three_and_one_below():
    from deeppack.agents.afterstate.stream import stream_agent

    default = stream_agent("buffer", "5x5")
    assert default.depth is None
    assert _buffer_actions(default, 2) == _buffer_actions(stream_agent("buffer", "5x5", depth=1), 2)
    two = _buffer_actions(stream_agent("buffer", "5x5", depth=2), 3)
    assert _buffer_actions(default, 3) == two
    assert two != _buffer_actions(stream_agent("buffer", "5x5", depth=1), 3)
    for bad in (5, 0, True, 2.0):
        with pytest.raises(ValueError, match=r"depth must be 1\.\.4 or None"):
            stream_agent("buffer", "5x5", depth=bad)


def test_buffer_agent__a_third_move_searched_only_where_three_items_are_held():
    from deeppack.agents.afterstate.stream import stream_agent

    # with a buffer of 2 a third move has no item left to search: depth 3 plays as depth 2
    two, three = (stream_agent("buffer", "5x5", depth=d) for d in (2, 3))
    assert _buffer_actions(three, 2, n=3) == _buffer_actions(two, 2, n=3)
    assert _buffer_actions(three, 3, n=4) != _buffer_actions(two, 3, n=4)


def test_stream_agents__keep_the_models_skip_margin():
    """The lookahead and buffer agents judge skips and discards with the model's skip margin,
    as the plain agent does: with it the 20x20 model packs all 400 unit items, without it
    (skip_margin=0) it skips many of them."""
    from deeppack.agents.afterstate.stream import stream_agent
    from deeppack.benchmarks import get as bench

    (items,) = bench("unit-20x20").sequences(1)
    for kind, options in (("lookahead", {"lookahead": 1}), ("buffer", {"buffer": 2})):
        shipped = stream_agent(kind, "20x20", strips=False)  # the model's own margin at work
        assert shipped.skip_margin == 0.01
        plain = stream_agent(kind, "20x20", skip_margin=0, strips=False)
        assert evaluate(shipped, 20, 20, [items], options=options)[0].pe == 1.0
        assert evaluate(plain, 20, 20, [items], options=options)[0].pe < 0.7


def test_lost_share__counts_seen_items_that_fit_nowhere_and_none_on_a_full_bin():
    from deeppack.agents.afterstate.stream import lost_share

    free = np.zeros((4, 4), np.uint8)
    free[:, 3] = 1  # one free column: 1 x 4 fits, 2 x 1 does not (nor 1 x 2 turned)
    assert lost_share(free, [(1, 4), (2, 1)], rotation=False) == 2 / 16
    assert lost_share(free, [(4, 1)], rotation=False) == 4 / 16
    assert lost_share(free, [(4, 1)], rotation=True) == 0.0  # turned, it fits the column
    assert lost_share(np.zeros((4, 4), np.uint8), [(1, 1)], rotation=False) == 0.0
    assert lost_share(free, [], rotation=False) == 0.0


@pytest.mark.parametrize(
    "kind, options", [("buffer", {"buffer": 3}), ("lookahead", {"lookahead": 4})]
)
def test_dead_items__the_lazy_best_is_the_best_of_every_corrected_option(
    kind, options, monkeypatch
):
    """``dead=True`` corrects the last move's options best first and stops early; the option it
    then takes scores what the best of all corrected options scores."""
    from deeppack.agents.afterstate import stream as S
    from deeppack.benchmarks import get as bench

    agent = S.stream_agent(kind, "10x10", dead=True, strips=False)  # the model searches
    calls = []
    if kind == "buffer":
        real = S.StrongBuffer._less_dead

        def full(self, free, view, held, discards, moves):
            got = real(self, free, view, held, discards, moves)
            others = {j: [x for x in held if x != j] for j in held}
            want = max(
                [v - self._lost(free, view, others[j]) for v, j, _ in discards]
                + [
                    m[0] - self._lost(self._placed(free, view, m)[0], view, others[m[1]])
                    for m in moves
                ]
            )
            calls.append((max(v for v, *_ in got[0] + got[1]), want, len(got[1]), len(moves)))
            return got

        monkeypatch.setattr(S.StrongBuffer, "_less_dead", full)
    else:
        real = S.StrongLookahead._less_dead

        def full(self, free, item, cell, placements, floor):
            got = real(self, free, item, cell, placements, floor)
            w, h = item
            every = [
                s
                - S.lost_share(
                    G.place(free, *((h, w) if o else (w, h)), r, c), self._rest, cell.rotation
                )
                for s, r, c, o in placements
            ]
            calls.append(
                (max([floor, *(v for v, *_ in got)]), max([floor, *every]), len(got), len(every))
            )
            return got

        monkeypatch.setattr(S.StrongLookahead, "_less_dead", full)
    evaluate(agent, 10, 10, bench("strip-10x10").sequences(4), options=options)
    assert calls and all(abs(a - b) < 1e-6 for a, b, *_ in calls)
    assert any(n < total for _, _, n, total in calls)  # and it did stop early


def test_dead_items__on_by_default_and_refuses_a_non_bool():
    from deeppack.agents.afterstate.stream import stream_agent

    assert stream_agent("buffer", "5x5").dead is True
    assert stream_agent("lookahead", "5x5").dead is True
    for kind in ("buffer", "lookahead"):
        with pytest.raises(ValueError, match="dead must be True or False"):
            stream_agent(kind, "5x5", dead=1)


# ------------------------------------------------------------------ the bins agent's residual
def _bins_agent(residual=None, model="10x10"):
    from deeppack.agents.afterstate.stream import stream_agent

    kw = {} if residual is None else {"residual": residual}
    return stream_agent("bins", model, **kw)


def test_bins_agent__scores_by_the_prior_alone_by_default_where_the_model_has_one():
    import dataclasses

    from deeppack.agents.afterstate import ValueNet
    from deeppack.agents.afterstate.stream import StrongBins

    default, learned = _bins_agent(), _bins_agent(residual=1)
    assert default.residual == 0.0 and learned.residual == 1.0
    nets = [
        ValueNet(dataclasses.replace(n.config, residual_scale=0.0), n.weights) for n in learned.nets
    ]
    by_hand = StrongBins(nets, name="prior", meta=learned.meta)
    by_hand.skip_margin = learned.skip_margin
    env = DeepPackEnv(10, 10, bins=2)
    differs = 0
    for seed in range(3):
        items = env.generator(np.random.default_rng(seed), 10, 10).items * 3
        obs, info = env.reset(seed=seed, options={"items": items})
        for p in (default, learned, by_hand):
            p.reset(seed)
        done = False
        while not done:
            a = default.act(obs, info["action_mask"])
            assert a == by_hand.act(obs, info["action_mask"])  # the prior alone, exactly
            differs += a != learned.act(obs, info["action_mask"])
            obs, _, done, _, info = env.step(a)
    assert differs > 0  # the learned part, when kept, does change decisions


def test_bins_agent__a_model_without_a_prior_keeps_its_value_and_bad_residuals_are_refused():
    assert _bins_agent(model="random-5x5").residual == 1.0  # random-5x5 has no prior
    with pytest.raises(ValueError, match="has none"):
        _bins_agent(residual=0, model="random-5x5")
    for bad in (-0.5, 1.5, "0", True, float("nan")):
        with pytest.raises(ValueError, match="residual must be a number in"):
            _bins_agent(residual=bad)
    with pytest.raises(ValueError, match="lookahead-agent takes"):  # a bins option only
        from deeppack.agents.afterstate.stream import stream_agent

        stream_agent("lookahead", "10x10", residual=0)


def test_bins_max_contact__fills_the_fullest_bin_it_fits_at_max_contact():
    from deeppack.policies.simple import MaxContact

    # one bin: every item at max contact's own placement until one does not fit, then a close
    env = DeepPackEnv(6, 6, bins=1)
    items = env.generator(np.random.default_rng(3), 6, 6).items * 4
    obs, info = env.reset(seed=3, options={"items": items})
    pol, mc, closes, done = get("bins-max-contact"), MaxContact(), 0, False
    while not done:
        a = pol.act(obs, info["action_mask"])
        free = obs[0]
        w, h = info["item"]
        single = np.stack([free, G.item_image(w, h, 6, 6)])
        if G.feasible_map(free, w, h).any():
            assert a == mc.act(single, None)  # the same cell as plain max contact
        else:
            assert a == 36  # close bin 0
            closes += 1
        obs, _, done, _, info = env.step(a)
    assert closes > 0 and info["invalid"] == 0
    # several bins: the fullest one the item fits
    env = DeepPackEnv(5, 5, bins=3)
    obs, info = env.reset(seed=0, options={"items": [(5, 4), (2, 2), (1, 1)]})
    obs, _, _, _, info = env.step(get("bins-max-contact").act(obs, info["action_mask"]))
    obs, _, _, _, info = env.step(get("bins-max-contact").act(obs, info["action_mask"]))
    assert obs[0].sum() == 5 and obs[1].sum() == 21  # 5x4 in bin 0; 2x2 did not fit, bin 1
    a = get("bins-max-contact").act(obs, info["action_mask"])
    assert a // 25 == 0  # the 1x1 goes to the fullest bin it fits: bin 0


@pytest.mark.parametrize(
    "kind, k, heuristic",
    [("lookahead", 2, "lookahead-columns"), ("buffer", 3, "buffer-columns")],
)
def test_stream_agents__strip_gate_hands_strip_streams_to_columns_over_what_they_see(
    kind, k, heuristic
):
    """In a 10 x 10 bin the lookahead and buffer agents hand a stream that still looks like a
    strip cut to ``columns`` over what they see: on strip-10x10 sequences whose book stays open
    every action is the heuristic's; ``strips=False`` plays the model alone."""
    from deeppack.agents.afterstate.stream import stream_agent
    from deeppack.benchmarks import BENCHMARKS

    env = DeepPackEnv(10, 10, **{kind: k})

    def actions(policy, items, seed):
        out = []
        play(env, policy, items, seed, on_step=lambda a, info: out.append(int(a)))
        return out

    same = 0
    for seed, items in enumerate(BENCHMARKS["strip-10x10"].sequences(12)):
        agent = stream_agent(kind, "10x10")
        acts = actions(agent, items, seed)
        if not agent._strips.open:
            continue
        assert acts == actions(get(heuristic), items, seed)
        same += 1
    assert same >= 8
    off = stream_agent(kind, "10x10", strips=False)
    assert off.strip_fallback is None
    with pytest.raises(ValueError, match="bins-agent has no strip gate"):
        stream_agent("bins", "10x10", strips=True)
    with pytest.raises(ValueError, match=f"{kind}-agent has no squares gate"):
        stream_agent(kind, "10x10", squares=True)
