"""The exact online optimum for independent items (deeppack.solvers.online)."""

import numpy as np
import pytest

from deeppack import policies
from deeppack.evaluate import evaluate
from deeppack.generators import PaperRandom
from deeppack.policies.online_optimum import OnlineOptimalPolicy
from deeppack.solvers.online import online_values


def test_online_values__one_item_on_2x2_is_the_mean_area_that_fits():
    types, probs, _ = PaperRandom().item_distribution(2, 2)
    V = online_values(2, 2, types, probs, 1, kernel="numpy")
    # items 1x1, 1x2, 2x1, 2x2 each with probability 1/4, all fit an empty 2x2 bin
    assert V[0][0b1111] == pytest.approx((1 + 2 + 2 + 4) / 4 / 4)
    assert V[0][0b0001] == pytest.approx(1 / 4 / 4)  # one free cell: only the 1x1 fits
    assert V[1].max() == 0.0


def test_online_values__known_optima_for_random_items():
    for side, expected in [(2, 0.88965), (3, 0.93112)]:
        types, probs, n = PaperRandom().item_distribution(side, side)
        V = online_values(side, side, types, probs, n, kernel="numpy")
        assert V[0][(1 << side * side) - 1] == pytest.approx(expected, abs=1e-5)


def test_online_optimal_policy__scores_its_value_and_beats_max_contact_on_3x3():
    types, probs, n = PaperRandom().item_distribution(3, 3)
    V = online_values(3, 3, types, probs, n, kernel="numpy")
    rng = np.random.default_rng(11)
    seqs = [PaperRandom()(rng, 3, 3).items for _ in range(3000)]
    opt = np.array([r.pe for r in evaluate(OnlineOptimalPolicy(3, 3, V), 3, 3, seqs)])
    mc = np.array([r.pe for r in evaluate(policies.get("max-contact"), 3, 3, seqs)])
    half = 1.96 * opt.std() / np.sqrt(len(opt))
    assert abs(opt.mean() - V[0][511]) < half
    diff = opt - mc
    assert diff.mean() > 1.96 * diff.std() / np.sqrt(len(diff))


def test_online_values__refuses_large_bins_and_bad_distributions():
    with pytest.raises(ValueError, match="at most 25"):
        online_values(6, 5, [(1, 1)], [1.0], 30)
    with pytest.raises(ValueError, match="sum to 1"):
        online_values(2, 2, [(1, 1), (2, 2)], [0.5, 0.2], 4)


def test_online_values__numba_kernel_matches_numpy_kernel():
    pytest.importorskip("numba")
    types, probs, n = PaperRandom().item_distribution(3, 2)
    a = online_values(3, 2, types, probs, n, kernel="numba")
    b = online_values(3, 2, types, probs, n, kernel="numpy")
    for x, y in zip(a, b, strict=True):
        np.testing.assert_allclose(x, y, atol=1e-6)
