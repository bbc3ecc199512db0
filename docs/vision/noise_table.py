"""Measure the perception's cell accuracy as sensor noise, dropouts, misalignment and tilt grow.

Usage: python docs/vision/noise_table.py [--scenes N] [--out FILE [--force]]

Without ``--out`` the table goes to a fresh ``runs/noise_table-YYYYmmdd-HHMMSS.md``, so a quick
run never replaces the shipped ``docs/vision/noise_table.md``; an existing ``--out`` file is
replaced only with ``--force`` (the README's table: ``--out docs/vision/noise_table.md --force``).

Each row renders ``N`` random scenes (boxes on a random guillotine cut of a 6 x 6 grid over a
600 x 600 mm bin, each piece kept with probability 1/2, heights 60-150 mm) with the synthetic
camera (640 x 480, 45 deg field of view, 1.5 m above the floor), calibrates on the camera's
empty-bin frames (the median of 5) with the region detected, reads each frame with the default
rule (unless the row says otherwise) and compares with the true grid (a cell is occupied when
any part of it is covered, exactly). "Occupied read free" are the dangerous errors; in brackets
those where a box reaches more than 3 mm into the cell (the default rule ignores intrusions
under about 1.5 pixels, 3 mm here). Seeds are fixed; the README's table is this output.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

from deeppack.fileio import check_out_file, fresh_dir
from deeppack.vision import Calibration, DepthCamera, Scene
from deeppack.vision.sim import measure

ROWS: list[tuple[str, dict, dict, dict]] = [
    # label, camera overrides, scene overrides, read overrides
    ("defaults (noise 1 mm, 1 % dropouts, level, aligned)", {}, {}, {}),
    ("defaults, edge_px 0.5", {}, {}, {"edge_px": 0.5}),
    ("noise 3 mm", {"noise_mm": 3.0}, {}, {}),
    ("noise 5 mm", {"noise_mm": 5.0}, {}, {}),
    ("noise 8 mm", {"noise_mm": 8.0}, {}, {}),
    ("noise 5 mm, occupied_fraction 0.02", {"noise_mm": 5.0}, {}, {"occupied_fraction": 0.02}),
    (
        "noise 8 mm, threshold 40 mm, occupied_fraction 0.02",
        {"noise_mm": 8.0},
        {},
        {"threshold_mm": 40.0, "occupied_fraction": 0.02},
    ),
    ("dropouts 10 %", {"dropout": 0.10}, {}, {}),
    ("dropouts 40 %", {"dropout": 0.40}, {}, {}),
    ("dropouts 60 % (cells under 50 % valid: unknown)", {"dropout": 0.60}, {}, {}),
    ("dropouts 60 %, min_valid 0.3", {"dropout": 0.60}, {}, {"min_valid": 0.3}),
    ("flying pixels: half the edge pixels mix two depths", {"flying_pixels": 0.5}, {}, {}),
    (
        "flying pixels 50 %, flying_mm 10 (dropped)",
        {"flying_pixels": 0.5},
        {},
        {"flying_mm": 10.0},
    ),
    ("misaligned: offset up to 2 mm", {}, {"offset_mm": 2.0}, {}),
    ("misaligned: offset up to 5 mm", {}, {"offset_mm": 5.0}, {}),
    ("misaligned: offset up to 15 mm", {}, {"offset_mm": 15.0}, {}),
    ("misaligned: turned up to 3 deg", {}, {"yaw_deg": 3.0}, {}),
    ("misaligned: 15 mm and 5 deg", {}, {"offset_mm": 15.0, "yaw_deg": 5.0}, {}),
    (
        "misaligned 15 mm + 5 deg, edge_px 0.5",
        {},
        {"offset_mm": 15.0, "yaw_deg": 5.0},
        {"edge_px": 0.5},
    ),
    ("tilt 1 deg", {"tilt_deg": 1.0}, {}, {}),
    ("tilt 2 deg", {"tilt_deg": 2.0}, {}, {}),
    ("tilt 4 deg", {"tilt_deg": 4.0}, {}, {}),
    ("tilt 4 deg, nadir pixel given", {"tilt_deg": 4.0}, {}, {"nadir": True}),
    (
        "tilt 4 deg, focal length given (nadir from the reference)",
        {"tilt_deg": 4.0},
        {},
        {"focal": True},
    ),
    ("640 x 480 -> 320 x 240 pixels", {"resolution": (320, 240)}, {}, {}),
    (
        "320 x 240, misaligned 15 mm + 5 deg",
        {"resolution": (320, 240)},
        {"offset_mm": 15.0, "yaw_deg": 5.0},
        {},
    ),
]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenes", type=int, default=25)
    parser.add_argument(
        "--out",
        type=Path,
        default=None,
        help="output file (default: a fresh runs/noise_table-YYYYmmdd-HHMMSS.md)",
    )
    parser.add_argument("--force", action="store_true", help="replace an existing --out file")
    args = parser.parse_args()
    if args.scenes < 1:
        parser.error("--scenes must be at least 1")
    try:
        if args.out is None:
            args.out = fresh_dir("noise_table").with_suffix(".md")
        else:
            check_out_file(args.out, args.force)
    except ValueError as exc:
        parser.error(str(exc))
    lines = [
        f"| condition ({args.scenes} scenes each, 6 x 6 grid) | cell accuracy | grids exact "
        "| occupied read free (of them > 3 mm deep) | free read occupied |",
        "|---|---:|---:|---:|---:|",
    ]
    t0 = time.perf_counter()
    for label, cam_kw, scene_kw, read_kw in ROWS:
        cam = DepthCamera(**cam_kw)
        read_kw = dict(read_kw)
        if read_kw.pop("focal", False):
            read_kw["focal_px"] = cam.focal_px
        if read_kw.pop("nadir", False):
            acc = _measure_with_nadir(cam, args.scenes, **scene_kw)
        else:
            acc = measure(cam, n_scenes=args.scenes, seed=11, **scene_kw, **read_kw)
        lines.append(
            f"| {label} | {100 * acc.cell_accuracy:.2f} % | {acc.exact}/{acc.scenes} "
            f"| {acc.false_free} ({acc.false_free_deep}) | {acc.false_occupied} |"
        )
        print(lines[-1], flush=True)
    text = "\n".join(lines) + "\n"
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(text)
    print(f"wrote {args.out} in {time.perf_counter() - t0:.0f} s")


def _measure_with_nadir(cam: DepthCamera, n: int, **scene_kw: float):  # noqa: ANN202
    import numpy as np

    from deeppack.vision.sim import Accuracy, random_scene

    rng = np.random.default_rng(11)
    empty = Scene()
    refs = np.stack([cam.render(empty, rng) for _ in range(5)])
    cal = Calibration(refs, (6, 6), nadir_px=cam.nadir_pixel(empty))
    acc = Accuracy()
    for _ in range(n):
        scene = random_scene(rng, (6, 6), **scene_kw)
        truth, deep = scene.true_grid((6, 6)), scene.true_grid((6, 6), margin_mm=3.0)
        acc.add(cal.read(cam.render(scene, rng)).free, truth, deep)
    return acc


if __name__ == "__main__":
    main()
