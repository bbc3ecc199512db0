"""``deeppack pack``: one depth frame and one item in, one placement out (paper section IV)."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from . import size_arg

HELP = "choose where to put an item from an overhead depth frame of the bin (and draw it)"

AGENT_DEFAULT = "agent:6x6"
FALLBACK_POLICY = "max-contact"


def _numbers(text: str) -> list[float]:
    try:
        vals = [float(v) for v in text.replace(";", ",").split(",")]
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"expected comma-separated numbers, got {text!r}"
        ) from None
    if len(vals) not in (4, 8):
        raise argparse.ArgumentTypeError(
            "region is x0,y0,x1,y1 (a rectangle) or 8 numbers: the TL, TR, BR, BL corners"
        )
    return vals


def add_arguments(parser: argparse.ArgumentParser) -> None:
    from ..vision.depth import (
        DEFAULT_MIN_VALID,
        DEFAULT_OCCUPIED_FRACTION,
        DEFAULT_THRESHOLD_MM,
    )

    g = parser.add_argument_group("input (default: the shipped example frames)")
    g.add_argument("--example", action="store_true", help="use the shipped example frames")
    g.add_argument("--depth", type=Path, help="depth frame of the bin (16-bit PNG in mm, or .npy)")
    g.add_argument(
        "--reference",
        type=Path,
        nargs="+",
        help="depth frame(s) of the empty bin, same camera (several: their per-pixel median)",
    )
    g.add_argument("--item", type=Path, help="depth frame of the item alone in the empty bin")
    g.add_argument(
        "--item-box",
        action="store_true",
        help="with --item: round the item up to its bounding box (default: an L- or T-shaped "
        "item is packed as its cells, a mask)",
    )
    g.add_argument("--item-mask", type=Path, help="binary top-view mask of the item (PNG, .npy)")
    g.add_argument(
        "--mm-per-px", type=float, default=None, help="the mask's scale (with --item-mask)"
    )
    g.add_argument(
        "--item-mm",
        type=size_arg("--item-mm", float),
        metavar="WxH",
        help="the item's size in mm instead",
    )
    g.add_argument(
        "--item-cells",
        type=size_arg("--item-cells", float),
        metavar="WxH",
        help="the item's size in cells",
    )
    g.add_argument("--units", choices=("auto", "mm", "m"), default="auto", help="depth units")
    c = parser.add_argument_group("calibration")
    c.add_argument("--grid", default="6x6", help="grid WxH in cells (default 6x6)")
    c.add_argument(
        "--region",
        type=_numbers,
        help="the bin floor's corners in pixels: x0,y0,x1,y1 or TL,TR,BR,BL as 8 numbers "
        "(default: detected in the reference frame)",
    )
    c.add_argument(
        "--bin-mm",
        type=size_arg("--bin-mm", float),
        metavar="WxH",
        help="the floor's size in mm (reports positions)",
    )
    c.add_argument(
        "--focal-px",
        type=float,
        default=None,
        help="focal length in pixels: finds the camera's nadir from the floor's tilt "
        "(default: nadir at the image centre, exact for a level camera)",
    )
    c.add_argument(
        "--threshold-mm",
        type=float,
        default=DEFAULT_THRESHOLD_MM,
        help=f"height above the floor that counts as occupied (default {DEFAULT_THRESHOLD_MM:g})",
    )
    c.add_argument(
        "--occupied-fraction",
        type=float,
        default=DEFAULT_OCCUPIED_FRACTION,
        help="a cell is occupied above this fraction of its pixels (default 0: any part)",
    )
    c.add_argument(
        "--min-valid",
        type=float,
        default=DEFAULT_MIN_VALID,
        help=f"cells with fewer valid pixels are unknown = occupied (default {DEFAULT_MIN_VALID})",
    )
    c.add_argument(
        "--flying-mm",
        type=float,
        default=None,
        help="drop flying pixels (mixed depths at edges) standing out by this much (off)",
    )
    o = parser.add_argument_group("decision and output")
    o.add_argument(
        "--policy",
        default=None,
        help=f"policy name (default agent:WxH for the grid, e.g. {AGENT_DEFAULT}, when a "
        f"trained model loads, else {FALLBACK_POLICY})",
    )
    o.add_argument("--json", action="store_true", help="print the result as JSON")
    o.add_argument(
        "--out",
        type=Path,
        default=None,
        help="annotated picture, like the paper's Fig. 8 (default: annotated.png in the current "
        "folder, or annotated-2.png, ... when taken); an existing file needs --force",
    )
    o.add_argument("--force", action="store_true", help="replace an existing --out file")
    o.add_argument("--no-image", action="store_true", help="do not write the picture")


def choose_policy(name: str | None, grid: tuple[int, int]) -> tuple[object, str, str]:
    """``(policy, name, note)``: ``name``, else the trained agent for the grid
    (``agent:6x6`` for the paper's real setup) when it loads, else max-contact, saying why."""
    from .. import policies

    if name is not None:
        return policies.get(name), name, ""
    agent = f"agent:{grid[0]}x{grid[1]}"
    try:
        return policies.get(agent), agent, ""
    except Exception as exc:  # no model, no torch, or not built yet: fall back, say why
        if isinstance(exc, ValueError) and str(exc).startswith("no model named"):
            reason = f"no trained model for a {grid[0]} x {grid[1]} grid"
        else:
            reason = " ".join(str(exc).split()) or type(exc).__name__
        note = f"{agent} not available ({reason}); using {FALLBACK_POLICY}"
        return policies.get(FALLBACK_POLICY), FALLBACK_POLICY, note


def run(args: argparse.Namespace) -> int:
    import numpy as np

    from ..fileio import check_out_file, free_name
    from ..types import ActionCodec
    from ..vision import (
        Calibration,
        VisionError,
        item_from_depth,
        item_from_mask,
        item_from_mm,
        item_shape_from_depth,
        observation,
    )
    from ..vision import examples as ex
    from ..vision.depth import parse_grid
    from ..vision.io import read_depth, read_mask

    if not args.no_image:  # before any work, so a refusal loses nothing
        args.out = (
            free_name("annotated.png") if args.out is None else check_out_file(args.out, args.force)
        )
    use_example = args.example or (args.depth is None and args.reference is None)
    depth_path, ref_path, item_path = args.depth, args.reference, args.item
    bin_mm = args.bin_mm
    if use_example:
        d = ex.data_dir()
        depth_path = depth_path or d / ex.FILES["depth"]
        ref_path = ref_path or [d / ex.FILES["reference"]]
        if (
            item_path is None
            and args.item_mm is None
            and args.item_cells is None
            and args.item_mask is None
        ):
            item_path = d / ex.FILES["item"]
        bin_mm = bin_mm or ex.BIN_MM
    if depth_path is None or ref_path is None:
        raise VisionError("give both --depth and --reference (or --example)")
    n_items = sum(x is not None for x in (item_path, args.item_mm, args.item_cells, args.item_mask))
    if n_items != 1:
        raise VisionError(
            "give the item once: --item FRAME, --item-mask MASK, --item-mm WxH or --item-cells WxH"
        )
    grid = parse_grid(args.grid)
    region = None
    if args.region is not None:
        region = args.region if len(args.region) == 4 else np.reshape(args.region, (4, 2))

    refs = [read_depth(p, units=args.units) for p in ref_path]
    if len({r.shape for r in refs}) > 1:
        raise VisionError("the reference frames differ in size")
    reference = refs[0] if len(refs) == 1 else np.stack(refs)
    depth = read_depth(depth_path, units=args.units)
    cal = Calibration(reference, grid=grid, region=region, bin_mm=bin_mm, focal_px=args.focal_px)
    reading = cal.read(
        depth,
        threshold_mm=args.threshold_mm,
        occupied_fraction=args.occupied_fraction,
        min_valid=args.min_valid,
        flying_mm=args.flying_mm,
    )
    item_depth = None
    if item_path is not None:
        item_depth = read_depth(item_path, units=args.units)
        measure = item_from_depth if args.item_box else item_shape_from_depth
        item = measure(
            item_depth, cal, threshold_mm=args.threshold_mm, name=f"item frame {item_path}"
        )
        item_src = str(item_path)
    elif args.item_mask is not None:
        if cal.cell_mm is None or args.mm_per_px is None:
            raise VisionError("--item-mask needs --mm-per-px and the bin's size (--bin-mm WxH)")
        item = item_from_mask(read_mask(args.item_mask), args.mm_per_px, cal.cell_mm, grid)
        item_src = f"mask {args.item_mask} at {args.mm_per_px:g} mm/px"
    elif args.item_mm is not None:
        if cal.cell_mm is None:
            raise VisionError("--item-mm needs the bin's size: give --bin-mm WxH")
        item = item_from_mm(args.item_mm, cal.cell_mm, grid)
        item_src = f"{args.item_mm[0]:g} x {args.item_mm[1]:g} mm"
    else:
        w, h = args.item_cells
        if w != int(w) or h != int(h):
            raise VisionError("--item-cells takes whole cells, like 2x2")
        item = (int(w), int(h))
        item_src = "given in cells"
    obs, mask = observation(reading.free, item)

    policy, policy_name, note = choose_policy(args.policy, grid)
    action = int(policy.act(obs, mask))  # type: ignore[attr-defined]
    if not (0 <= action < mask.size) or not mask[action]:
        raise VisionError(f"policy {policy_name} chose action {action}, not a feasible one")
    cell = ActionCodec(*grid).decode(action)

    result: dict[str, object] = {
        "action": action,
        "skip": cell is None,
        "cell": None if cell is None else {"row": cell[0], "col": cell[1]},
        "pixel": None,
        "mm": None,
        "item_cells": [int(item[0]), int(item[1])],
        "item_mask": None if getattr(item, "rectangular", True) else item.rows,  # type: ignore[union-attr]
        "item_source": item_src,
        "policy": policy_name,
        "policy_note": note or None,
        "grid": reading.free.tolist(),
        "unknown_cells": np.argwhere(reading.unknown).tolist(),
        "region": cal.corners.round(2).tolist(),
        "region_detected": region is None,
        "depth": str(depth_path),
        "reference": [str(p) for p in ref_path],
        "annotated": None,
    }
    if cell is not None:
        x, y = cal.cell_to_pixel(*cell)
        result["pixel"] = [round(x, 1), round(y, 1)]
        mm = cal.cell_to_mm(*cell)
        result["mm"] = None if mm is None else [round(mm[0], 1), round(mm[1], 1)]
    if not args.no_image:
        from ..vision.annotate import fig8, save_png

        title = f"{Path(depth_path).name}: {policy_name}"
        img = fig8(depth, cal, reading, item, cell, item_depth=item_depth, title=title)
        result["annotated"] = str(save_png(img, args.out))

    if args.json:
        print(json.dumps(result))
        return 0
    refs_text = ", ".join(str(p) for p in ref_path)
    print(f"bin: {depth_path}  (reference {refs_text}; grid {grid[0]}x{grid[1]})")
    corners = " ".join(f"({x:g}, {y:g})" for x, y in cal.corners.round(1))
    print(f"region: {corners}  ({'detected' if region is None else 'given'})")
    print("grid seen (. free, # occupied, ? unknown = treated as occupied):")
    for r in range(grid[1]):
        row = [
            "?" if reading.unknown[r, c] else ("." if reading.free[r, c] else "#")
            for c in range(grid[0])
        ]
        print("  " + " ".join(row))
    shape = "" if getattr(item, "rectangular", True) else f", irregular: rows {item.rows}"  # type: ignore[union-attr]
    print(f"item: {item[0]} x {item[1]} cells ({item_src}{shape})")
    print(f"policy: {policy_name}" + (f"  [{note}]" if note else ""))
    if cell is None:
        print("decision: skip (the item fits nowhere)")
    else:
        line = f"decision: place the item's top-left corner at cell row {cell[0]}, col {cell[1]}"
        line += f"; image pixel (x {result['pixel'][0]}, y {result['pixel'][1]})"  # type: ignore[index]
        if result["mm"] is not None:
            line += (
                f"; {result['mm'][0]:g} mm right, {result['mm'][1]:g} mm down "  # type: ignore[index]
                "from the bin's top-left corner"
            )
        print(line)
    if result["annotated"]:
        print(f"picture: {result['annotated']}")
    return 0
