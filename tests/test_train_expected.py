"""The staged-DP trainer for independent items (deeppack.train_expected)."""

from __future__ import annotations

import numpy as np
import pytest

from deeppack import grid as G
from deeppack.agents.afterstate import (
    StrongNetConfig,
    afterstate_features,
    export_net,
    load_model,
    torch_mlp,
)
from deeppack.generators import PaperRandom
from deeppack.solvers.online import online_values
from deeppack.train_expected import (
    ExpectedTrainConfig,
    Placements,
    expected_backup,
    rollout,
    train,
)


def _bits_to_free(g: int, width: int, height: int) -> np.ndarray:
    return np.array([(g >> i) & 1 for i in range(width * height)], np.uint8).reshape(height, width)


def test_expected_backup__equals_enumerating_items_and_placements_on_the_grid() -> None:
    import torch

    torch.manual_seed(0)
    W, H = 3, 2
    types, probs, _ = PaperRandom().item_distribution(W, H)
    cfg = StrongNetConfig(width=W, height=H, hidden=(8, 4))
    model = torch_mlp(cfg)
    net = export_net(model, cfg)
    pl = Placements(W, H, types)
    states = np.array([0b111111, 0b110110, 0b000001, 0b011011], np.int64)
    disc = np.array([0.0, 2.0, 5.0, 1.0], np.float32)
    got = expected_backup(model, pl, np.array(probs), states, 2, disc)
    for g, d, value in zip(states, disc, got, strict=True):
        free = _bits_to_free(int(g), W, H)
        total = 0.0
        for (w, h), p in zip(types, probs, strict=True):
            skip = afterstate_features(free, 3, int(d) + w * h)
            best = float(net.values(skip[None])[0])
            for r, c in zip(*np.nonzero(G.feasible_map(free, w, h)), strict=True):
                after = free.copy()
                after[r : r + h, c : c + w] = 0
                v = w * h / (W * H) + float(
                    net.values(afterstate_features(after, 3, int(d))[None])[0]
                )
                best = max(best, v)
            total += p * best
        assert value == pytest.approx(total, abs=1e-5)


def test_rollout__episodes_place_only_free_cells_and_count_pe() -> None:
    import torch

    torch.manual_seed(1)
    W = H = 3
    types, probs, n = PaperRandom().item_distribution(W, H)
    model = torch_mlp(StrongNetConfig(width=W, height=H, hidden=(8, 4)))
    pl = Placements(W, H, types)
    states, pe = rollout(model, pl, np.array(probs), n, 50, 0.2, np.random.default_rng(0))
    assert len(states) == n
    free_cells = np.array([bin(int(g)).count("1") for g in states[-1][0]])
    np.testing.assert_allclose(pe, 1 - free_cells / 9)  # placed area = the cells no longer free
    for (f0, _), (f1, _) in zip(states, states[1:], strict=False):
        assert np.all(f1 & ~f0 == 0)  # cells only ever become occupied


def test_train__exact_teacher_on_3x3_gets_near_the_online_optimum(tmp_path) -> None:
    types, probs, n = PaperRandom().item_distribution(3, 3)
    optimum = float(online_values(3, 3, types, probs, n, kernel="numpy")[0][511])
    cfg = ExpectedTrainConfig(
        net=StrongNetConfig(width=3, height=3, hidden=(64, 32)),
        rounds=3,
        episodes=3000,
        steps_per_stage=100,
        val_episodes=1500,
        teacher="exact",
        teacher_cache=str(tmp_path / "tables"),
    )
    res = train(cfg, tmp_path / "m", tmp_path / "curve.csv", verbose=False)
    # round 0 (random weights) is far below; the regression on the optimum gets within 1.5 pp
    assert res["curve"][0]["val_pe"] < optimum - 0.03
    assert res["best"]["val_pe"] > optimum - 0.015
    assert (tmp_path / "tables" / "V_s0.npy").is_file()
    policy = load_model(tmp_path / "m.json")
    assert policy.meta["trainer"] == "deeppack.train_expected"


def test_train__refuses_generators_without_independent_items(tmp_path) -> None:
    cfg = ExpectedTrainConfig(net=StrongNetConfig(width=3, height=3), generator="cut", rounds=1)
    with pytest.raises(ValueError, match="does not draw items independently"):
        train(cfg, tmp_path / "m", verbose=False)
    with pytest.raises(ValueError, match="at most 62"):
        Placements(8, 8, [(1, 1)])
