"""``deeppack demo``: pack a generated sequence from synthetic depth frames; strip and GIF."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from . import size_arg

HELP = "pack a generated sequence seen through a synthetic depth camera; write a strip and a GIF"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--out",
        type=Path,
        default=None,
        help="output folder (default: deeppack-demo, or deeppack-demo-2, ... when taken); a "
        "non-empty folder needs --force",
    )
    parser.add_argument("--force", action="store_true", help="write into a non-empty --out")
    parser.add_argument("--grid", default="6x6", help="grid WxH in cells (default 6x6)")
    parser.add_argument("--bin-mm", default="600x600", help="the bin floor in mm (default 600x600)")
    parser.add_argument(
        "--generator",
        default="cut",
        help="item sequence generator (default cut: perfectly packable)",
    )
    parser.add_argument("--seed", type=int, default=0, help="seed for items, heights and noise")
    parser.add_argument(
        "--policy",
        default=None,
        help="policy (default agent:WxH for the grid when it loads, else max-contact)",
    )
    cam = parser.add_argument_group("synthetic camera")
    cam.add_argument(
        "--resolution", type=size_arg("--resolution"), default=(320, 240), help="COLSxROWS pixels"
    )
    cam.add_argument("--noise-mm", type=float, default=1.0, help="Gaussian depth noise (mm)")
    cam.add_argument("--dropout", type=float, default=0.01, help="fraction of missing pixels")
    cam.add_argument("--tilt-deg", type=float, default=0.0, help="camera tilt from vertical")
    cam.add_argument("--offset-mm", type=float, default=0.0, help="boxes land up to this far off")
    cam.add_argument("--yaw-deg", type=float, default=0.0, help="boxes land turned up to this")
    parser.add_argument("--max-steps", type=int, default=None, help="stop after N items")
    parser.add_argument("--fps", type=float, default=1.0, help="GIF frames per second")
    parser.add_argument(
        "--colours", type=int, default=24, help="palette size of the PNG strip and the GIF"
    )
    parser.add_argument("--panel-px", type=int, default=130, help="size of each strip panel")
    parser.add_argument("--frame-px", type=int, default=160, help="size of each GIF panel")


def run(args: argparse.Namespace) -> int:
    import numpy as np

    from ..fileio import check_out_dir, free_name
    from ..types import parse_size
    from ..vision import DepthCamera, VisionError
    from ..vision.annotate import RED, caption, depth_panel, fig8, hstack, save_gif, save_png
    from ..vision.depth import parse_grid
    from ..vision.sim import decode, run_episode
    from .pack import choose_policy

    out: Path = (
        free_name("deeppack-demo") if args.out is None else check_out_dir(args.out, args.force)
    )
    grid = parse_grid(args.grid)
    try:
        bin_mm = parse_size(args.bin_mm, "--bin-mm", float)
    except ValueError as exc:
        raise VisionError(str(exc)) from None
    if not 0 <= args.dropout < 1:
        raise VisionError(f"--dropout must be in [0, 1), got {args.dropout}")
    if args.noise_mm < 0:
        raise VisionError(f"--noise-mm must be >= 0, got {args.noise_mm}")
    camera = DepthCamera(
        resolution=args.resolution,
        noise_mm=args.noise_mm,
        dropout=args.dropout,
        tilt_deg=args.tilt_deg,
    )
    policy, policy_name, note = choose_policy(args.policy, grid)
    ep = run_episode(
        policy,
        camera=camera,
        grid=grid,
        bin_mm=bin_mm,
        generator=args.generator,
        seed=args.seed,
        offset_mm=args.offset_mm,
        yaw_deg=args.yaw_deg,
        max_steps=args.max_steps,
    )
    cal = ep.calibration
    out.mkdir(parents=True, exist_ok=True)
    print(f"policy: {policy_name}" + (f"  [{note}]" if note else ""))
    print(f"{'step':>4}  {'item':>5}  {'seen':>5}  {'grid read':>9}  action")
    pairs, frames, records = [], [], []
    cells_ok = cells = 0
    for k, s in enumerate(ep.steps, 1):
        cell = decode(s.action, grid)
        ok = int((s.reading.free == s.free_true).sum())
        cells_ok += ok
        cells += s.free_true.size
        seen = "?" if s.item_seen is None else f"{s.item_seen[0]}x{s.item_seen[1]}"
        act = "skip" if cell is None else f"row {cell[0]}, col {cell[1]}"
        if s.invalid:
            act += "  (infeasible in the real bin: not placed)"
        print(
            f"{k:>4}  {s.item[0]}x{s.item[1]:<3}  {seen:>5}  {ok:>3}/{s.free_true.size:<5}  {act}"
        )
        a = caption(
            depth_panel(s.item_depth, cal, None, size_px=args.panel_px, grid_lines=False), f"{k}(a)"
        )
        b = caption(
            depth_panel(
                s.bin_depth, cal, cell, colour=RED, size_px=args.panel_px, item=s.item_seen
            ),
            f"{k}(b) " + ("no action" if cell is None else f"{cell[0]},{cell[1]}"),
        )
        pairs.append(hstack([a, b], gap=4))
        seen_item = s.item_seen or s.item
        frames.append(
            fig8(
                s.bin_depth,
                cal,
                s.reading,
                seen_item,
                cell,
                s.item_depth,
                f"step {k}: {policy_name}",
            )
        )
        records.append(
            {
                "step": k,
                "item": list(s.item),
                "item_seen": None if s.item_seen is None else list(s.item_seen),
                "cells_read_right": ok,
                "action": s.action,
                "placement": s.placement,
                "infeasible": s.invalid,
            }
        )
    final = caption(
        depth_panel(ep.final_depth, cal, None, size_px=args.panel_px), f"end: PE {ep.pe:.2f}"
    )
    per_row = 4
    rows = [hstack(pairs[i : i + per_row], gap=16) for i in range(0, len(pairs), per_row)]
    rows[-1] = hstack([rows[-1], final], gap=16) if len(pairs) % per_row else rows[-1]
    if len(pairs) % per_row == 0:
        rows.append(final)
    from ..vision.annotate import vstack

    strip_path = save_png(vstack(rows, gap=10), out / "strip.png", colours=args.colours)
    gif_path = save_gif(frames, out / "demo.gif", fps=args.fps, colours=args.colours)
    summary = {
        "policy": policy_name,
        "policy_note": note or None,
        "grid": list(grid),
        "bin_mm": list(bin_mm),
        "camera": {
            "resolution": list(args.resolution),
            "noise_mm": args.noise_mm,
            "dropout": args.dropout,
            "tilt_deg": args.tilt_deg,
        },
        "offset_mm": args.offset_mm,
        "yaw_deg": args.yaw_deg,
        "seed": args.seed,
        "generator": args.generator,
        "pe": ep.pe,
        "cell_accuracy": cells_ok / max(cells, 1),
        "steps": records,
        "final_grid": np.asarray(ep.final_free).tolist(),
    }
    (out / "steps.json").write_text(json.dumps(summary, indent=1) + "\n")
    pct = 100 * cells_ok / max(cells, 1)
    print(f"PE {ep.pe:.3f}; cells read right {cells_ok}/{cells} ({pct:.1f} %)")
    print(f"wrote {strip_path}, {gif_path}, {out / 'steps.json'}")
    return 0
