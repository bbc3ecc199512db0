"""Perception end to end: depth frame -> grid, item footprint, the env's observation, the CLI.

Pins: at the camera's defaults the recovered grid equals the true one on every cell for aligned
boxes; the missing-depth rule; item rounding; every bad input is one line and exit 2.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from deeppack import grid as G
from deeppack.cli import main
from deeppack.env import DeepPackEnv
from deeppack.vision import (
    Calibration,
    DepthCamera,
    Scene,
    VisionError,
    bin_grid,
    detect_region,
    item_from_depth,
    item_from_mask,
    item_from_mm,
    observation,
    parse_grid,
)
from deeppack.vision import examples as ex
from deeppack.vision.sim import measure, random_scene, run_episode

pytest.importorskip("PIL")

CAM = DepthCamera()  # the defaults: 640 x 480, 1 mm noise, 1 % dropouts, level
SMALL = DepthCamera(resolution=(320, 240))


def flat_frame(rows: int = 60, cols: int = 80, floor: float = 1000.0) -> np.ndarray:
    return np.full((rows, cols), floor, dtype=np.float32)


# A hand-made orthographic set-up: region = pixels [10, 70) x [0, 60), 6 x 6 grid of 10 px
# cells, floor at 1000 mm, nadir in the middle; a raised pixel at depth 900 stands 100 mm up
# and, 100 mm of 1000, moves 10 % towards the nadir (parallax), so use raised blocks.
RECT = (10, 0, 70, 60)


def hand_cal(**kw: object) -> Calibration:
    return Calibration(flat_frame(), grid=(6, 6), region=RECT, **kw)


@pytest.mark.parametrize("detect", [True, False], ids=["region-detected", "region-given"])
@pytest.mark.parametrize("grid", ["6x6", "10x10", "5x3"])
def test_camera_defaults__aligned_boxes_recovered_on_every_cell(detect: bool, grid: str) -> None:
    acc = measure(CAM, n_scenes=4, grid=grid, seed=7, detect=detect)
    assert acc.cells > 0
    assert acc.correct == acc.cells, acc


def test_camera__tilt_exact_when_nadir_known() -> None:
    cam = DepthCamera(resolution=(320, 240), tilt_deg=3.0)
    rng = np.random.default_rng(3)
    empty = Scene()
    cal = Calibration(cam.render(empty, rng), "6x6", nadir_px=cam.nadir_pixel(empty))
    for _ in range(4):
        scene = random_scene(rng)
        assert (cal.read(cam.render(scene, rng)).free == scene.true_grid()).all()


def test_camera__tilt_exact_when_focal_length_known() -> None:
    cam = DepthCamera(resolution=(320, 240), tilt_deg=4.0)
    acc = measure(cam, n_scenes=4, seed=5, focal_px=cam.focal_px)
    assert acc.correct == acc.cells, acc


def test_camera__detected_region_within_a_pixel_of_the_true_corners() -> None:
    empty = Scene()
    found = detect_region(CAM.render(empty, rng=1))
    assert np.abs(found - CAM.floor_corners(empty)).max() <= 1.0


def test_observation__equals_the_env_observation_for_the_same_bin() -> None:
    env = DeepPackEnv(6, 6, generator="cut")
    obs, info = env.reset(seed=4)
    rng = np.random.default_rng(0)
    cal = Calibration(SMALL.render(Scene(), rng), "6x6")
    placements: list[tuple[int, int, int, int]] = []
    for _ in range(4):
        a = int(np.flatnonzero(info["action_mask"])[0])
        item = env.current_item
        obs, _, done, _, info = env.step(a)
        if info["placement"]["placed"]:
            p = info["placement"]
            placements.append((p["row"], p["col"], p["width"], p["height"]))
        if done:
            break
    scene = Scene.from_placements(placements, "6x6", rng=rng)
    seen, mask = observation(cal.read(SMALL.render(scene, rng)).free, env.current_item)
    assert seen.dtype == obs.dtype == np.uint8 and seen.shape == obs.shape
    np.testing.assert_array_equal(seen, obs)
    np.testing.assert_array_equal(mask, info["action_mask"])
    assert item is not None


def test_depth__any_part_marks_a_cell_and_fraction_option_ignores_it() -> None:
    depth = flat_frame()
    depth[33:35, 43:45] = 980  # 2 x 2 pixels, 20 mm up, inside cell (row 3, col 3)
    cal = hand_cal()
    r = cal.read(depth)
    expect = np.ones((6, 6), np.uint8)
    expect[3, 3] = 0
    np.testing.assert_array_equal(r.free, expect)
    assert cal.read(depth, occupied_fraction=0.1).free.all()  # 4 of 100 pixels
    assert cal.read(depth, threshold_mm=25).free.all()  # 20 mm is below the threshold


def test_depth__parallax_moves_a_tall_box_top_onto_its_footprint() -> None:
    # Nadir at the image centre = bin point (3, 3). A box on cell (row 4, col 4), 200 mm high
    # under a floor at 1000 mm: its top (t = 800 / 1000) appears enlarged away from the nadir,
    # over bin points [4.25, 5.5) on both axes, i.e. reaching into cells 5. Its feet are back in
    # [4, 5): only cell (4, 4) is occupied.
    depth = flat_frame()
    depth[43:55, 53:65] = 800.0
    expect = np.ones((6, 6), np.uint8)
    expect[4, 4] = 0
    np.testing.assert_array_equal(hand_cal().read(depth).free, expect)
    raw = (flat_frame() - depth > 15)[0:60, 10:70].reshape(6, 10, 6, 10).any(axis=(1, 3))
    assert raw[5, 5] and raw[4, 5] and raw[5, 4]  # what reading pixels in place would say


def test_depth__missing_rule_unknown_cells_are_occupied_and_flagged() -> None:
    depth = flat_frame()
    depth[0:10, 10:20] = np.nan  # cell (0, 0) all missing
    depth[10:20, 20:25] = 0  # cell (1, 1) half missing: 50 % valid, not below min_valid
    r = hand_cal().read(depth)
    assert r.unknown[0, 0] and r.free[0, 0] == 0
    assert not r.unknown[1, 1] and r.free[1, 1] == 1
    assert r.unknown.sum() == 1
    assert math.isclose(float(r.valid_fraction[1, 1]), 0.5)
    r2 = hand_cal().read(depth, min_valid=0.6)
    assert r2.unknown[1, 1] and r2.free[1, 1] == 0


def test_depth__reference_holes_are_filled_from_the_floor_plane() -> None:
    ref = flat_frame()
    ref[20:40, 30:50] = np.nan
    cal = Calibration(ref, grid=(6, 6), region=RECT)
    assert cal.read(flat_frame()).free.all()


def test_depth__floor_depth_and_plane_references() -> None:
    depth = flat_frame()
    depth[5:8, 12:15] = 950
    a = Calibration(1000.0, "6x6", region=RECT, image_shape=(60, 80)).read(depth).free
    b = Calibration((0.0, 0.0, 1.0), "6x6", region=RECT, image_shape=(60, 80), units="m")
    np.testing.assert_array_equal(a, b.read(depth).free)
    assert a[0, 0] == 0 and a.sum() == 35


def test_depth__metres_and_integer_frames_read_the_same() -> None:
    depth = flat_frame()
    depth[33:35, 43:45] = 900
    cal = hand_cal()
    np.testing.assert_array_equal(cal.read(depth).free, cal.read(depth / 1000.0, units="m").free)
    np.testing.assert_array_equal(cal.read(depth).free, cal.read(depth.astype(np.uint16)).free)


@pytest.mark.parametrize(
    "make, message",
    [
        (lambda: np.zeros((60, 80, 3)), "2-D"),
        (lambda: np.ones((60, 80), dtype=bool), "dtype"),
        (lambda: np.full((60, 80), "x"), "dtype"),
        (lambda: flat_frame(40, 80), "reference is 80 x 60"),
        (lambda: np.zeros((60, 80)), "all missing"),
        (lambda: np.full((60, 80), np.nan), "all missing"),
        (lambda: -flat_frame(), "negative"),
    ],
    ids=["colour", "bool", "strings", "other-size", "all-zero", "all-nan", "negative"],
)
def test_depth__bad_frames_raise_one_clear_error(make, message: str) -> None:  # noqa: ANN001
    with pytest.raises(VisionError, match=message):
        hand_cal().read(make())


@pytest.mark.parametrize(
    "region, message",
    [
        ((10, 0, 90, 60), "outside"),
        ((-5, 0, 70, 60), "outside"),
        ([[10, 0], [70, 60], [70, 0], [10, 60]], "convex"),
        ((1, 2, 3), "corners"),
        ((10, 0, 12, 60), "too small"),
        ([[0, 0], [np.nan, 0], [1, 1], [0, 1]], "finite"),
    ],
    ids=["right", "left", "crossed", "three", "thin", "nan"],
)
def test_region__bad_regions_raise_one_clear_error(region: object, message: str) -> None:
    with pytest.raises(VisionError, match=message):
        Calibration(flat_frame(), grid=(6, 6), region=region)


def test_region__detection_needs_a_rim() -> None:
    with pytest.raises(VisionError, match="border"):
        detect_region(flat_frame())
    with pytest.raises(VisionError, match="all missing"):
        detect_region(np.zeros((60, 80)))


def test_bin_grid__one_shot_equals_calibration() -> None:
    depth = flat_frame()
    depth[50:60, 60:70] = 800
    np.testing.assert_array_equal(
        bin_grid(depth, flat_frame(), "6x6", RECT).free, hand_cal().read(depth).free
    )


@pytest.mark.parametrize(
    "size_mm, cells",
    [
        ((200, 200), (2, 2)),
        ((204, 100), (2, 1)),
        ((206, 100), (3, 1)),
        ((1, 1), (1, 1)),
        ((600, 90), (6, 1)),
        ((99.9, 300.1), (1, 3)),
    ],
)
def test_item__mm_round_up_within_tolerance(size_mm: tuple[float, float], cells: tuple) -> None:
    assert item_from_mm(size_mm, (100, 100), (6, 6)) == cells


def test_item__larger_than_the_bin_is_an_error() -> None:
    with pytest.raises(VisionError, match="larger than the bin"):
        item_from_mm((700, 100), (100, 100), (6, 6))
    with pytest.raises(VisionError, match="does not fit"):
        observation(np.ones((6, 6), np.uint8), (7, 1))


def test_item__mask_extent_in_cells() -> None:
    mask = np.zeros((50, 50), bool)
    mask[10:30, 5:45] = True  # 40 x 20 px at 5 mm/px = 200 x 100 mm
    assert item_from_mask(mask, 5.0, (100, 100), (6, 6)) == (2, 1)
    assert item_from_mask(mask.astype(np.uint8) * 255, (5.0, 10.0), (100, 100), (6, 6)) == (2, 2)
    with pytest.raises(VisionError, match="empty"):
        item_from_mask(np.zeros((5, 5)), 1.0, (100, 100), (6, 6))


@pytest.mark.parametrize(
    "w_mm, h_mm, cells",
    [(200, 200, (2, 2)), (100, 300, (1, 3)), (600, 100, (6, 1)), (150, 250, (2, 3))],
)
def test_item__from_depth_on_the_camera(w_mm: float, h_mm: float, cells: tuple) -> None:
    from deeppack.vision import Box

    rng = np.random.default_rng(1)
    cal = Calibration(CAM.render(Scene(), rng), "6x6")
    frame = CAM.render(Scene(boxes=[Box(300, 300, w_mm, h_mm, 90)]), rng)
    assert item_from_depth(frame, cal) == cells


def test_item__turned_item_gets_the_cells_that_hold_it() -> None:
    from deeppack.vision import Box

    rng = np.random.default_rng(2)
    cal = Calibration(SMALL.render(Scene(), rng), "6x6")
    frame = SMALL.render(Scene(boxes=[Box(300, 300, 190, 190, 100, yaw_deg=20)]), rng)
    assert item_from_depth(frame, cal) == (3, 3)  # 190 mm turned 20 deg spans 243 mm


def test_item__no_item_in_the_frame_is_an_error() -> None:
    with pytest.raises(VisionError, match="no item"):
        item_from_depth(flat_frame(), hand_cal())


def test_grid_spec_parsing() -> None:
    assert parse_grid("6x6") == (6, 6) and parse_grid("10x4") == (10, 4) and parse_grid(5) == (5, 5)
    for bad in ("6x", "axb", "0x3", (1, 2, 3), True, None):
        with pytest.raises(VisionError):
            parse_grid(bad)


def test_io__png_round_trip_and_errors(tmp_path) -> None:  # noqa: ANN001
    from PIL import Image

    from deeppack.vision.io import read_depth, write_depth_png

    d = flat_frame()
    d[3, 4] = np.nan
    p = write_depth_png(tmp_path / "d.png", d)
    back = read_depth(p)
    assert back.dtype == np.float32 and np.isnan(back[3, 4])
    np.testing.assert_array_equal(np.nan_to_num(back), np.nan_to_num(d))
    np.save(tmp_path / "m.npy", d / 1000.0)
    np.testing.assert_allclose(np.nan_to_num(read_depth(tmp_path / "m.npy")), np.nan_to_num(d))
    (tmp_path / "junk.png").write_bytes(b"not an image at all")
    with pytest.raises(VisionError, match="cannot read"):
        read_depth(tmp_path / "junk.png")
    Image.new("RGB", (8, 8)).save(tmp_path / "rgb.png")
    with pytest.raises(VisionError, match="one channel"):
        read_depth(tmp_path / "rgb.png")
    with pytest.raises(FileNotFoundError):
        read_depth(tmp_path / "missing.png")


def test_examples__shipped_frames_are_the_regenerated_ones() -> None:
    from deeppack.vision.io import read_depth

    for kind, frame in ex.frames().items():
        shipped = read_depth(ex.data_dir() / ex.FILES[kind])
        np.testing.assert_array_equal(np.nan_to_num(shipped), np.nan_to_num(np.rint(frame)))


def test_examples__perceived_grid_is_the_true_one() -> None:
    frames, scenes = ex.frames(), ex.scenes()
    cal = Calibration(frames["reference"], ex.GRID, bin_mm=ex.BIN_MM)
    np.testing.assert_array_equal(cal.read(frames["depth"]).free, scenes["depth"].true_grid())
    assert item_from_depth(frames["item"], cal) == (2, 2)


def test_camera_episode__policy_sees_the_true_bin_at_defaults() -> None:
    from deeppack.policies import get

    ep = run_episode(get("max-contact"), camera=SMALL, seed=3)
    assert ep.steps
    for s in ep.steps:
        assert s.item_seen == s.item
        np.testing.assert_array_equal(s.reading.free, s.free_true)
        assert not s.invalid
    assert ep.pe == G.packing_efficiency(ep.final_free)


# ---------------------------------------------------------------------------- command line
def test_cli_pack__example_text_and_json(tmp_path, capsys) -> None:  # noqa: ANN001
    out = tmp_path / "a.png"
    assert main(["pack", "--example", "--policy", "max-contact", "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert "decision: place" in text and "row 0, col 4" in text and "400 mm right" in text
    assert out.stat().st_size > 1000
    assert main(["pack", "--json", "--no-image", "--policy", "first-fit"]) == 0
    res = json.loads(capsys.readouterr().out)
    assert res["cell"] == {"row": 0, "col": 4} and res["item_cells"] == [2, 2]
    assert res["grid"] == ex.scenes()["depth"].true_grid().tolist()
    assert res["mm"] == [400.0, 0.0] and res["annotated"] is None


def test_cli_pack__skip_when_nothing_fits(capsys) -> None:  # noqa: ANN001
    assert main(["pack", "--example", "--item-cells", "5x5", "--no-image", "--json"]) == 0
    res = json.loads(capsys.readouterr().out)
    assert res["skip"] is True and res["cell"] is None


def test_cli_pack__default_policy_is_named() -> None:
    from deeppack.commands.pack import choose_policy

    _policy, name, note = choose_policy(None, (6, 6))
    assert name in ("agent:6x6", "max-contact")
    assert (name == "max-contact") == bool(note)


def _bad_inputs(tmp_path) -> dict[str, list[str]]:  # noqa: ANN001
    from PIL import Image

    from deeppack.vision.io import write_depth_png

    d = ex.data_dir()
    ref, dep = str(d / "empty.png"), str(d / "bin.png")
    (tmp_path / "junk.png").write_bytes(b"\x89PNG\r\n\x1a\n garbage")
    Image.new("RGB", (32, 24)).save(tmp_path / "rgb.png")
    write_depth_png(tmp_path / "small.png", np.full((120, 160), 1500.0))
    write_depth_png(tmp_path / "none.png", np.zeros((240, 320)))
    np.save(tmp_path / "cube.npy", np.ones((4, 4, 4)))
    np.save(tmp_path / "text.npy", np.array([["a", "b"], ["c", "d"]]))
    t = str(tmp_path)
    base = ["pack", "--no-image", "--reference", ref, "--item-cells", "2x2"]
    return {
        "missing-file": [*base, "--depth", f"{t}/nope.png"],
        "unreadable": [*base, "--depth", f"{t}/junk.png"],
        "colour-image": [*base, "--depth", f"{t}/rgb.png"],
        "3-d-npy": [*base, "--depth", f"{t}/cube.npy"],
        "string-npy": [*base, "--depth", f"{t}/text.npy"],
        "other-size": [*base, "--depth", f"{t}/small.png"],
        "all-missing": [*base, "--depth", f"{t}/none.png"],
        "region-outside": [*base, "--depth", dep, "--region", "10,10,400,200"],
        "item-too-large": ["pack", "--example", "--item-cells", "7x1", "--no-image"],
        "item-mm-too-large": ["pack", "--example", "--item-mm", "650x100", "--no-image"],
        "bad-grid": ["pack", "--example", "--grid", "0x6", "--no-image"],
        "no-reference": ["pack", "--depth", dep, "--item-cells", "1x1"],
        "bad-policy": ["pack", "--example", "--policy", "nope", "--no-image"],
    }


@pytest.mark.parametrize(
    "case",
    [
        "missing-file",
        "unreadable",
        "colour-image",
        "3-d-npy",
        "string-npy",
        "other-size",
        "all-missing",
        "region-outside",
        "item-too-large",
        "item-mm-too-large",
        "bad-grid",
        "no-reference",
        "bad-policy",
    ],
)
def test_cli_pack__bad_input_is_one_line_and_exit_2(case: str, tmp_path, capsys) -> None:  # noqa: ANN001
    assert main(_bad_inputs(tmp_path)[case]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("deeppack pack: error: ")
    assert "Traceback" not in err


def test_cli_demo__writes_strip_gif_and_steps(tmp_path, capsys) -> None:  # noqa: ANN001
    args = ["demo", "--out", str(tmp_path), "--resolution", "160x120", "--max-steps", "3"]
    assert main([*args, "--policy", "max-contact"]) == 0
    assert "cells read right" in capsys.readouterr().out
    from PIL import Image

    with Image.open(tmp_path / "demo.gif") as im:
        assert im.n_frames == 3
    assert (tmp_path / "strip.png").stat().st_size > 1000
    steps = json.loads((tmp_path / "steps.json").read_text())
    assert len(steps["steps"]) == 3 and steps["policy"] == "max-contact"


def test_true_grid__any_part_and_margin() -> None:
    from deeppack.vision import Box

    s = Scene(boxes=[Box(101, 100, 200, 200, 100)])  # 1 mm into column 2
    assert s.true_grid()[0].tolist() == [0, 0, 0, 1, 1, 1]
    assert s.true_grid(margin_mm=3)[0].tolist() == [0, 0, 1, 1, 1, 1]
    turned = Scene(boxes=[Box(300, 300, 100, 100, 100, yaw_deg=45)]).true_grid()
    assert (turned == 0).sum() == 4  # a diamond over the four centre cells, not their corners


def test_cli_pack__without_pillow_names_the_extra(monkeypatch, capsys) -> None:  # noqa: ANN001
    import sys

    monkeypatch.setitem(sys.modules, "PIL", None)  # import PIL now fails
    assert main(["pack", "--example", "--no-image"]) == 2
    err = capsys.readouterr().err
    assert "deeppack[vision]" in err and err.count("\n") == 1


def test_vision__imports_without_pillow() -> None:
    import subprocess
    import sys

    code = (
        "import sys; sys.modules['PIL'] = None; import deeppack.vision as v; "
        "from deeppack.commands import pack, demo; "
        "print(v.Calibration.__name__, 'PIL' in sys.modules and sys.modules['PIL'] is not None)"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.split() == ["Calibration", "False"]


@pytest.mark.parametrize(
    "extra",
    [["--grid", "0x0"], ["--dropout", "1.5"], ["--resolution", "4x3"], ["--bin-mm", "axb"]],
    ids=["grid", "dropout", "resolution", "bin-mm"],
)
def test_cli_demo__bad_input_is_one_line_and_exit_2(extra, tmp_path, capsys) -> None:  # noqa: ANN001
    assert main(["demo", "--out", str(tmp_path), "--policy", "first-fit", *extra]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("deeppack demo: error: ")


def test_cli_pack__item_from_a_mask(tmp_path, capsys) -> None:  # noqa: ANN001
    mask = np.zeros((60, 60), bool)
    mask[5:45, 10:30] = True  # 20 x 40 px at 5 mm/px: 100 x 200 mm, 1 x 2 cells
    np.save(tmp_path / "m.npy", mask)
    args = ["pack", "--example", "--item-mask", str(tmp_path / "m.npy"), "--mm-per-px", "5"]
    assert main([*args, "--json", "--no-image", "--policy", "first-fit"]) == 0
    assert json.loads(capsys.readouterr().out)["item_cells"] == [1, 2]


def test_camera_wrapper__defaults_show_the_true_observation() -> None:
    from deeppack.policies import get
    from deeppack.vision.wrappers import CameraObservation

    env = CameraObservation(DeepPackEnv(6, 6, generator="cut"))
    pol = get("max-contact")
    obs, info = env.reset(seed=2)
    done, steps = False, 0
    while not done:
        assert obs.shape == (2, 6, 6) and obs.dtype == np.uint8
        np.testing.assert_array_equal(obs, info["true_observation"])
        np.testing.assert_array_equal(info["action_mask"], info["true_action_mask"])
        obs, _r, done, _t, info = env.step(pol.act(obs, info["action_mask"]))
        steps += 1
    assert steps > 2 and info["perception"]["cells_wrong"] == 0


def test_camera_wrapper__a_noisy_camera_changes_what_the_policy_sees() -> None:
    from deeppack.vision.wrappers import CameraObservation

    noisy = DepthCamera(resolution=(160, 120), noise_mm=8.0)
    env = CameraObservation(DeepPackEnv(6, 6, generator="cut"), camera=noisy)
    obs, info = env.reset(seed=0)
    assert info["perception"]["cells_wrong"] > 0
    assert (obs[0] <= info["true_observation"][0]).all()  # noise reads occupied, never free


def test_depth__flying_pixels_can_be_dropped() -> None:
    # A step from the floor (1000) to a 100 mm top (900) at x = 40, and one pixel on the edge
    # reading a mix of the two (950): flying_mm drops exactly that pixel, not the step's own.
    depth = flat_frame()
    depth[:, 40:] = 900.0
    depth[42, 39] = 950.0
    cal = hand_cal()
    u0, _v0, _t0, valid0 = cal.feet(depth)
    u1, _v1, _t1, valid1 = cal.feet(depth, flying_mm=10.0)
    assert u0.size - u1.size == 1 and valid0.sum() - valid1.sum() == 1
    np.testing.assert_array_equal(cal.read(depth, flying_mm=10.0).free, cal.read(depth).free)
    with pytest.raises(VisionError, match="flying_mm"):
        cal.read(depth, flying_mm=-1)


@pytest.mark.parametrize("noise_mm", [1.0, 5.0], ids=["noise-1mm", "noise-5mm"])
def test_item__every_size_at_low_resolution_and_noise(noise_mm: float) -> None:
    from deeppack.vision import Box

    cam = DepthCamera(resolution=(160, 120), noise_mm=noise_mm)
    rng = np.random.default_rng(0)
    cal = Calibration(np.stack([cam.render(Scene(), rng) for _ in range(5)]), "6x6")
    for w in range(1, 7):
        for h in (1, 4, 6):
            box = Box(300 + (37 if w < 6 else 0), 300, 100 * w, 100 * h, rng.uniform(60, 150))
            assert item_from_depth(cam.render(Scene(boxes=[box]), rng), cal) == (w, h)


def test_item__rounds_up_past_the_tolerance() -> None:
    from deeppack.vision import Box

    rng = np.random.default_rng(0)
    cal = Calibration(CAM.render(Scene(), rng), "6x6")
    sizes = {190: 2, 200: 2, 204: 2, 208: 3, 290: 3, 310: 4}
    for mm, cells in sizes.items():
        frame = CAM.render(Scene(boxes=[Box(300, 300, mm, 150, 100)]), rng)
        assert item_from_depth(frame, cal)[0] == cells, mm


def test_grid_panel__outlines_an_irregular_items_cells_not_its_bounding_box():
    pytest.importorskip("PIL")
    from deeppack.types import Item
    from deeppack.vision.annotate import BLUE, grid_panel

    free = np.ones((6, 6), np.uint8)
    ell = Item.from_mask([[1, 0], [1, 1]])  # the bounding box's top-right cell is not the item's
    out = grid_panel(free, corner=(1, 1), item=ell)
    rect = grid_panel(free, corner=(1, 1), item=Item(2, 2))
    cell, m = 240 // 6, 240 // 6 // 5 + 2
    y = 1 * cell + m  # the top edge of row 1
    x_in, x_out = 1 * cell + m + cell // 2, 2 * cell + m + cell // 2  # mid cells (1,1) and (1,2)
    assert tuple(out[y, x_in]) == BLUE and tuple(rect[y, x_in]) == BLUE
    assert tuple(rect[y, x_out]) == BLUE and tuple(out[y, x_out]) != BLUE


# ---------------------------------------------------------------------- frames held in memory
def test_read_depth_bytes__equals_read_depth_of_the_same_file(tmp_path):
    """An upload read in memory is the file read from disk, for a 16-bit PNG (0 = missing),
    a millimetre .npy and a metre .npy; a bad upload's error names it, not a temp path."""
    from deeppack.vision.io import read_depth, read_depth_bytes, write_depth_png

    rng = np.random.default_rng(3)
    mm = rng.uniform(300, 900, (40, 60)).astype(np.float32)
    mm[5, 7] = np.nan
    png = write_depth_png(tmp_path / "d.png", mm)
    np.save(tmp_path / "mm.npy", mm)
    np.save(tmp_path / "m.npy", mm / 1000.0)
    for name in ("d.png", "mm.npy", "m.npy"):
        p = tmp_path / name
        want = read_depth(p)
        got = read_depth_bytes(p.read_bytes(), "upload")
        np.testing.assert_array_equal(np.isnan(got), np.isnan(want))
        np.testing.assert_array_equal(got[~np.isnan(got)], want[~np.isnan(want)])
    assert np.isnan(read_depth_bytes(png.read_bytes())[5, 7])
    with pytest.raises(VisionError, match="cannot read depth.png"):
        read_depth_bytes(png.read_bytes()[:60], "depth.png")
    with pytest.raises(VisionError, match="neither a PNG nor a .npy"):
        read_depth_bytes(b"hello", "depth.png")


def test_as_depth_mm__unsigned_fast_path_equals_the_general_rule():
    """A uint16 frame (a PNG's) converts as the general rule converts its float copy."""
    from deeppack.vision.depth import as_depth_mm

    raw = np.random.default_rng(4).integers(0, 2000, (30, 40)).astype(np.uint16)
    raw[0, :5] = 0
    for units in ("mm", "m"):
        a, b = as_depth_mm(raw, units=units), as_depth_mm(raw.astype(np.float64), units=units)
        np.testing.assert_array_equal(np.isnan(a), np.isnan(b))
        np.testing.assert_allclose(a[~np.isnan(a)], b[~np.isnan(b)], rtol=1e-6)


def test_cell_corners__are_cell_to_pixel_of_every_corner():
    cal = Calibration(flat_frame(), grid=(6, 4), region=RECT)
    corners = cal.cell_corners()
    assert len(corners) == 5 and all(len(r) == 7 for r in corners)
    for r in range(5):
        for c in range(7):
            x, y = cal.cell_to_pixel(r, c)
            assert corners[r][c] == [round(x, 1), round(y, 1)]
