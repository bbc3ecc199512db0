"""Symmetry averaging for the strong agent: "none" is the plain scorer, and with a symmetry the
policy is equivariant: turning or mirroring the bin and its item turns or mirrors its choice."""

import numpy as np
import pytest

import deeppack
from deeppack.agents.afterstate import SYMMETRIES, score_placements, score_symmetric
from deeppack.env import DeepPackEnv
from deeppack.generators import make_generator


def _states(side: int, n: int, seed: int = 0):
    """(free, item) pairs from max-contact-free random play on guillotine cuts."""
    rng = np.random.default_rng(seed)
    env = DeepPackEnv(side, side, generator="cut")
    out = []
    for _ in range(n):
        obs, info = env.reset(seed=int(rng.integers(1 << 30)))
        done = False
        while not done:
            out.append((obs.copy(), info["action_mask"].copy()))
            feasible = np.flatnonzero(info["action_mask"][:-1])
            a = int(rng.choice(feasible)) if feasible.size else side * side
            obs, _, done, _, info = env.step(a)
    return out


def _frame(obs: np.ndarray, turn: bool, flip_rows: bool, flip_cols: bool) -> np.ndarray:
    """The observation in a frame: the bin moved, the item image redrawn top-left."""
    free = obs[0]
    cells = obs[1] == 0
    h, w = int(cells.any(1).sum()), int(cells.any(0).sum())
    if turn:
        free, (w, h) = free.T, (h, w)
    if flip_rows:
        free = free[::-1]
    if flip_cols:
        free = free[:, ::-1]
    out = np.ones((2, *free.shape), np.uint8)
    out[0] = free
    out[1, :h, :w] = 0
    return out


def _map(action: int, side: int, w: int, h: int, frame) -> int:
    if action == side * side:
        return action
    r, c = divmod(action, side)
    turn, flip_rows, flip_cols = frame
    if turn:
        r, c, w, h = c, r, h, w
    if flip_rows:
        r = side - r - h
    if flip_cols:
        c = side - c - w
    return r * side + c


def test_score_symmetric__none_is_score_placements():
    policy = deeppack.load("5x5", symmetry="none")
    for obs, _mask in _states(5, 20):
        free = obs[0]
        w, h = int((obs[1] == 0).any(0).sum()), int((obs[1] == 0).any(1).sum())
        a = score_placements(policy.nets, free, w, h, 3, 2)
        b = score_symmetric(policy.nets, free, w, h, 3, 2, symmetry="none")
        assert (a.rows == b.rows).all() and (a.scores == b.scores).all()


@pytest.mark.parametrize("symmetry", ["transpose", "d4"])
def test_score_symmetric__is_equivariant_under_its_frames(symmetry):
    # Turning or mirroring the bin and its item gives every placement the same score (up to
    # float summation order), so the policy's choice turns with the bin, ties aside.
    policy = deeppack.load("5x5")
    for obs, _mask in _states(5, 30, seed=1)[::3]:
        w, h = int((obs[1] == 0).any(0).sum()), int((obs[1] == 0).any(1).sum())
        ref = score_symmetric(policy.nets, obs[0], w, h, 4, 3, symmetry=symmetry)
        want = {_map(int(r) * 5 + int(c), 5, w, h, (False,) * 3): s for r, c, s in
                zip(ref.rows, ref.cols, ref.scores[:-1], strict=True)}  # fmt: skip
        for frame in SYMMETRIES[symmetry][1:]:
            f = _frame(obs, *frame)
            wf, hf = (h, w) if frame[0] else (w, h)
            got = score_symmetric(policy.nets, f[0], wf, hf, 4, 3, symmetry=symmetry)
            seen = {int(r) * 5 + int(c): s for r, c, s in
                    zip(got.rows, got.cols, got.scores[:-1], strict=True)}  # fmt: skip
            assert len(seen) == len(want)
            for a, s in want.items():
                assert abs(seen[_map(a, 5, w, h, frame)] - s) < 1e-5
            assert abs(got.scores[-1] - ref.scores[-1]) < 1e-5


def test_score_symmetric__without_symmetry_the_model_is_not_equivariant():
    # The check above can fail: the plain scorer of a trained model does depend on the frame.
    policy = deeppack.load("5x5")
    worst = 0.0
    for obs, _mask in _states(5, 10, seed=2):
        w, h = int((obs[1] == 0).any(0).sum()), int((obs[1] == 0).any(1).sum())
        a = score_symmetric(policy.nets, obs[0], w, h, 2, 0)
        b = score_symmetric(policy.nets, obs[0].T.copy(), h, w, 2, 0)
        worst = max(worst, abs(float(a.scores[-1] - b.scores[-1])))
    assert worst > 1e-3


def test_strong_policy__turning_a_rectangular_bin_is_refused():
    policy = deeppack.load("8x5")
    policy.symmetry = "flips"
    with pytest.raises(ValueError, match="square"):
        policy.symmetry = "transpose"
    with pytest.raises(ValueError, match="unknown symmetry"):
        deeppack.load("5x5", symmetry="mirror")


def test_strong_policy__symmetric_choice_is_feasible_on_every_generator():
    policy = deeppack.load("10x10", symmetry="transpose")
    env = DeepPackEnv(10, 10)
    for name in ("strip", "turned:strip", "paper-random", "cut"):
        rng = np.random.default_rng(0)
        for _ in range(5):
            obs, info = env.reset(options={"items": make_generator(name)(rng, 10, 10).items})
            policy.reset()
            done = False
            while not done:
                obs, _, done, _, info = env.step(policy.act(obs, info["action_mask"]))
            assert info["invalid"] == 0


def _frame_by_frame(net, free, w, h, t, d, symmetry, mask=None):
    """The averaged scores computed one frame at a time with score_placements (the reference
    the one-pass scoring must equal to the last bit: ties between mirror images decide)."""
    from deeppack import grid as G
    from deeppack.agents.afterstate.scoring import frame_masks, frame_views, select_candidates

    feas = G.feasible_map(free, w, h) if mask is None else G.mask_feasible_map(free, mask)
    rows, cols, _ = select_candidates(free, w, h, feas, net.config.top_k, False, mask)
    total = np.zeros(rows.size + 1, np.float32)
    views = frame_views(free, w, h, rows, cols, symmetry)
    masks = [None] * len(views) if mask is None else frame_masks(mask, symmetry)
    for (f, wf, hf, r, c), m in zip(views, masks, strict=True):
        only = np.zeros(f.shape, bool)
        only[r, c] = True
        dec = score_placements(net, f, wf, hf, t, d, only, m)
        grid = np.zeros(f.shape, np.float32)
        grid[dec.rows, dec.cols] = dec.scores[:-1]
        total[:-1] += grid[r, c]
        total[-1] += dec.scores[-1]
    return total / len(views)


@pytest.mark.parametrize("model", ["5x5", "10x10", "8x5"])
def test_score_symmetric__one_pass_equals_frame_by_frame_to_the_last_bit(model):
    net = deeppack.load(model, gate=False)._scorer
    H, W = net.config.height, net.config.width
    rng = np.random.default_rng(3)
    names = ["flips"] + ([] if W != H else ["transpose", "transposed", "d4"])
    for _ in range(40):
        free = (rng.random((H, W)) < 0.65).astype(np.uint8)
        w, h = int(rng.integers(1, 4)), int(rng.integers(1, 4))
        if not deeppack.grid.feasible_map(free, w, h).any():
            continue
        for sym in names:
            want = _frame_by_frame(net, free, w, h, 4, 3, sym)
            for reuse in (False, True, True):  # the second True reads the kept products
                got = score_symmetric(net, free, w, h, 4, 3, None, sym, reuse=reuse).scores
                np.testing.assert_array_equal(got, want)


def test_score_symmetric__one_pass_equals_frame_by_frame_for_masks_too():
    from deeppack import grid as G
    from deeppack.generators import make_generator

    net = deeppack.load("poly-cut-6x6", gate=False)._scorer
    rng = np.random.default_rng(5)
    shapes = [it for it in make_generator("poly-cut")(rng, 6, 6).items if not it.mask.all()]
    assert shapes
    for k in range(30):
        free = (rng.random((6, 6)) < 0.7).astype(np.uint8)
        mask = shapes[k % len(shapes)].mask
        if not G.mask_feasible_map(free, mask).any():
            continue
        h, w = mask.shape
        for sym in ("flips", "transpose", "d4"):
            want = _frame_by_frame(net, free, w, h, 2, 1, sym, mask)
            got = score_symmetric(net, free, w, h, 2, 1, None, sym, mask, reuse=True).scores
            np.testing.assert_array_equal(got, want)
