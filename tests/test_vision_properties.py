"""Property tests: random garbage into the perception functions gives only ``VisionError``.

Never an IndexError, a numpy traceback or a silent wrong shape: each input is either read or
refused with a one-line ``VisionError`` (a ``ValueError``).
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from deeppack.vision import (
    Calibration,
    VisionError,
    as_depth_mm,
    item_from_depth,
    item_from_mask,
    item_from_mm,
    observation,
    parse_grid,
    parse_region,
)

SETTINGS = settings(max_examples=50, deadline=None, suppress_health_check=[HealthCheck.too_slow])

dtypes = st.one_of(
    hnp.integer_dtypes(),
    hnp.unsigned_integer_dtypes(),
    hnp.floating_dtypes(),
    hnp.boolean_dtypes(),
    hnp.complex_number_dtypes(),
    st.just(np.dtype("U3")),
    st.just(np.dtype(object)),
)
arrays = dtypes.flatmap(
    lambda dt: hnp.arrays(dt, hnp.array_shapes(min_dims=0, max_dims=4, min_side=0, max_side=7))
)
junk = st.one_of(
    arrays,
    st.none(),
    st.integers(),
    st.floats(),
    st.text(max_size=5),
    st.lists(st.one_of(st.integers(), st.floats(), st.text(max_size=2)), max_size=9),
    st.lists(st.lists(st.floats(), max_size=3), max_size=4),
)

# One good calibration to feed frames to: 40 x 30 floor, region the whole image but a margin.
CAL = Calibration(np.full((30, 40), 1000.0), grid=(4, 3), region=(2, 2, 38, 28))


def refused_or_ok(fn, *args, **kwargs) -> object:  # noqa: ANN001
    try:
        return fn(*args, **kwargs)
    except VisionError as exc:
        msg = str(exc)
        assert msg and "\n" not in msg
        return None


@SETTINGS
@given(junk)
def test_as_depth_mm__garbage(x: object) -> None:
    out = refused_or_ok(as_depth_mm, x)
    if out is not None:
        assert out.ndim == 2 and out.dtype == np.float32
        assert not (np.nan_to_num(out, nan=1.0) <= 0).any()


@SETTINGS
@given(junk)
def test_read__garbage_frames(x: object) -> None:
    out = refused_or_ok(CAL.read, x)
    if out is not None:
        assert out.free.shape == (3, 4) and out.free.dtype == np.uint8


@SETTINGS
@given(
    hnp.arrays(
        np.float64,
        (30, 40),
        elements=st.one_of(st.floats(-10, 3000), st.just(np.nan), st.just(0.0)),
    )
)
def test_read__random_depth_values(x: np.ndarray) -> None:
    out = refused_or_ok(CAL.read, x)
    filtered = refused_or_ok(CAL.read, x, flying_mm=10.0)
    assert (out is None) == (filtered is None)
    if out is not None:
        assert set(np.unique(out.free)) <= {0, 1}
        assert not (out.unknown & (out.free == 1)).any()


@SETTINGS
@given(junk, st.one_of(junk, st.sampled_from(["6x6", "3x2", (2, 2)])), junk)
def test_calibration__garbage_reference_grid_region(
    ref: object, grid: object, region: object
) -> None:
    refused_or_ok(Calibration, ref, grid=grid, region=region)


@SETTINGS
@given(
    st.lists(st.floats(-50, 100, allow_nan=False), min_size=4, max_size=8),
    st.integers(2, 60),
    st.integers(2, 60),
)
def test_region__random_corners(vals: list[float], rows: int, cols: int) -> None:
    if len(vals) == 8:
        vals = np.reshape(vals, (4, 2)).tolist()
    refused_or_ok(Calibration, np.full((rows, cols), 900.0), grid=(2, 2), region=vals)
    refused_or_ok(parse_region, vals, (rows, cols))


@SETTINGS
@given(junk)
def test_parse_grid__garbage(x: object) -> None:
    out = refused_or_ok(parse_grid, x)
    if out is not None:
        assert all(isinstance(v, int) and v >= 1 for v in out)


@SETTINGS
@given(junk, st.one_of(st.floats(), st.integers(), junk))
def test_item_from_mask__garbage(mask: object, scale: object) -> None:
    out = refused_or_ok(item_from_mask, mask, scale, (100, 100), (6, 6))
    if out is not None:
        assert 1 <= out[0] <= 6 and 1 <= out[1] <= 6


@SETTINGS
@given(junk, junk)
def test_item_from_mm__garbage(size: object, cell: object) -> None:
    refused_or_ok(item_from_mm, size, cell, (6, 6))


@SETTINGS
@given(junk)
def test_item_from_depth__garbage(x: object) -> None:
    refused_or_ok(item_from_depth, x, CAL)


@SETTINGS
@given(junk, junk)
def test_observation__garbage(free: object, item: object) -> None:
    out = refused_or_ok(observation, free, item)
    if out is not None:
        obs, mask = out
        assert obs.ndim == 3 and obs.shape[0] == 2 and mask.dtype == np.int8


@settings(max_examples=25, deadline=None)
@given(st.binary(max_size=200), st.sampled_from([".png", ".npy", ".bin"]))
def test_read_depth__random_bytes(
    tmp_path_factory: pytest.TempPathFactory, data: bytes, ext: str
) -> None:
    pytest.importorskip("PIL")
    from deeppack.vision.io import read_depth

    p = tmp_path_factory.mktemp("junk") / f"f{ext}"
    p.write_bytes(data)
    refused_or_ok(read_depth, p)
