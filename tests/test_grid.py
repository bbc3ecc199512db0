"""The pure grid functions, on small hand-drawn grids and random ones."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from deeppack import grid as G
from deeppack.types import ActionCodec


def grid_from(rows: list[str]) -> np.ndarray:
    """Hand-drawn grid: '#' occupied, '.' free -> free map (1 = free)."""
    return np.array([[0 if ch == "#" else 1 for ch in row] for row in rows], dtype=np.uint8)


# Fig. 2 of the paper: a 6 x 4 bin with two 4-connected clusters of sizes 7 and 4.
FIG2 = grid_from(
    [
        "####..",
        "###...",
        ".....#",
        "...###",
    ]
)


def test_label_clusters__fig2_two_clusters_of_7_and_4():
    labels, n = G.label_clusters(FIG2)
    assert n == 2
    assert sorted(G.cluster_sizes(FIG2)) == [4, 7]
    assert (labels[FIG2 == 1] == 0).all()  # free cells carry label 0


def test_label_clusters__diagonal_cells_are_separate_clusters():
    free = grid_from(["#.", ".#"])
    assert G.cluster_sizes(free) == [1, 1]


def test_cluster_at__size_and_bounding_box():
    c = G.cluster_at(FIG2, 0, 0)
    assert (c.size, c.bbox_area) == (7, 8)
    assert c.compactness == pytest.approx(0.875)
    c2 = G.cluster_at(FIG2, 3, 3)
    assert (c2.size, c2.bbox_area) == (4, 6)


def test_cluster_at__free_cell_raises():
    with pytest.raises(ValueError, match="free"):
        G.cluster_at(FIG2, 2, 0)


def test_feasible_map__hand_drawn():
    free = grid_from(
        [
            "#...",
            "..#.",
            "....",
        ]
    )
    fm = G.feasible_map(free, 2, 2)
    # Only (1, 0) holds a 2 x 2 item: every other top-left either covers a '#' or leaves the bin.
    expected = np.zeros((3, 4), dtype=bool)
    expected[1, 0] = True
    assert (fm == expected).all()


def test_feasible_map__item_larger_than_bin_is_nowhere():
    assert not G.feasible_map(np.ones((3, 3), np.uint8), 4, 1).any()


def test_action_mask__skip_always_allowed_and_int8():
    m = ActionCodec(2, 2).mask(G.feasible_map(np.zeros((2, 2), np.uint8), 1, 1))
    assert m.dtype == np.int8 and m.tolist() == [0, 0, 0, 0, 1]


def test_place__is_pure_and_refuses_overlap():
    free = np.ones((3, 3), np.uint8)
    out = G.place(free, 2, 1, 0, 1)
    assert free.all()
    assert out.tolist() == [[1, 0, 0], [1, 1, 1], [1, 1, 1]]
    with pytest.raises(ValueError, match="does not fit"):
        G.place(out, 1, 1, 0, 2)
    with pytest.raises(ValueError, match="does not fit"):
        G.place(out, 2, 1, 2, 2)  # outside the bin


def test_contact_map__counts_walls_and_neighbours():
    free = grid_from(["...", ".#.", "..."])
    cm = G.contact_map(free, 1, 1)
    assert cm[0, 0] == 2  # two walls
    assert cm[0, 1] == 2  # top wall + the occupied centre below
    assert cm[1, 0] == 2  # left wall + centre to the right


def test_item_image_roundtrip():
    img = G.item_image(2, 3, 5, 4)
    assert img.shape == (4, 5) and img.dtype == np.uint8
    assert img[:3, :2].sum() == 0 and img.sum() == 20 - 6
    assert G.item_from_image(img) == (2, 3)
    assert G.item_from_image(G.item_image(0, 0, 5, 4)) == (0, 0)


@pytest.mark.parametrize(
    "item",
    [(0, 1), (1, 0), (6, 1), (1, 5), (1.5, 1), "ab", (1, 2, 3), None, (True, 1)],
    ids=str,
)
def test_validate_item__rejects_with_message_naming_item(item):
    with pytest.raises(ValueError, match="item"):
        G.validate_item(item, 5, 4)


def test_validate_free__rejects_non_binary_and_wrong_rank():
    with pytest.raises(ValueError, match="binary"):
        G.validate_free(np.full((2, 2), 3))
    with pytest.raises(ValueError, match="2-D"):
        G.validate_free(np.ones(4))


@settings(max_examples=150, deadline=None)
@given(
    data=st.data(),
    H=st.integers(1, 7),
    W=st.integers(1, 7),
)
def test_feasible_map__matches_brute_force(data, H, W):
    cells = data.draw(st.lists(st.integers(0, 1), min_size=H * W, max_size=H * W))
    free = np.array(cells, dtype=np.uint8).reshape(H, W)
    w = data.draw(st.integers(1, W))
    h = data.draw(st.integers(1, H))
    fm = G.feasible_map(free, w, h)
    for r in range(H):
        for c in range(W):
            assert fm[r, c] == G.fits(free, w, h, r, c)
    cm = G.contact_map(free, w, h)
    padded = np.pad(free, 1, constant_values=0)
    for r, c in zip(*np.nonzero(fm), strict=True):
        rr, cc = r + 1, c + 1
        brute = (
            (padded[rr - 1, cc : cc + w] == 0).sum()
            + (padded[rr + h, cc : cc + w] == 0).sum()
            + (padded[rr : rr + h, cc - 1] == 0).sum()
            + (padded[rr : rr + h, cc + w] == 0).sum()
        )
        assert cm[r, c] == brute


def _contact_by_hand(free: np.ndarray, w: int, h: int, r: int, c: int) -> int:
    """Unit edges of a w x h item at (r, c) that touch an occupied cell or a wall, one by one."""
    H, W = free.shape

    def blocked(i: int, j: int) -> bool:
        return not (0 <= i < H and 0 <= j < W) or free[i, j] == 0

    edges = [(r - 1, c + j) for j in range(w)] + [(r + h, c + j) for j in range(w)]
    edges += [(r + i, c - 1) for i in range(h)] + [(r + i, c + w) for i in range(h)]
    return sum(blocked(i, j) for i, j in edges)


def test_contact_map__equals_a_cell_by_cell_count_on_random_grids():
    rng = np.random.default_rng(3)
    for _ in range(300):
        H, W = (int(v) for v in rng.integers(1, 9, 2))
        free = (rng.random((H, W)) < rng.uniform(0.2, 1.0)).astype(np.uint8)
        w, h = int(rng.integers(1, W + 2)), int(rng.integers(1, H + 2))
        cm = G.contact_map(free, w, h)
        assert cm.shape == (H, W) and cm.dtype == np.int32
        for r in range(H):
            for c in range(W):
                want = _contact_by_hand(free, w, h, r, c) if r + h <= H and c + w <= W else 0
                assert cm[r, c] == want, (free, w, h, r, c)
