"""`quadsim replay FILE.rrd`: open a flight recording in the rerun viewer, or render it to a PNG."""

from __future__ import annotations

import argparse

from quadsim.cli.common import add_force_arg
from quadsim.errors import RecordingError
from quadsim.record.replay import SCREENSHOT_SIZE, VULKAN_HINT


def add_parser(sub) -> None:
    w, h = SCREENSHOT_SIZE
    p = sub.add_parser(
        "replay", help="open a flight recording (.rrd) in the rerun viewer",
        description="Open a recording written by 'quadsim fly --record FILE.rrd' in the rerun "
                    "viewer shipped with rerun-sdk: the 3D scene (map, plan, vehicle, flown trail) "
                    "beside position, velocity, error, rotor-speed and thrust plots. With "
                    "--screenshot the viewer runs headless instead and saves one picture of it. "
                    "Exit 2 if FILE is missing or is not a rerun recording.",
        epilog=f"{VULKAN_HINT[0].upper()}{VULKAN_HINT[1:]}. WGPU_BACKEND defaults to vulkan.")
    p.add_argument("file", metavar="FILE.rrd", help="the recording to open")
    p.add_argument("--screenshot", metavar="OUT.png",
                   help="render headless to this PNG instead of opening a window")
    p.add_argument("--at", type=float, metavar="SECONDS",
                   help="with --screenshot: the time cursor, s of sim_time (default: the end)")
    p.add_argument("--size", type=_size, default=SCREENSHOT_SIZE, metavar="WxH",
                   help=f"with --screenshot: the picture size in pixels (default {w}x{h})")
    add_force_arg(p, "--screenshot")
    p.set_defaults(run=run)


def _size(text: str) -> tuple[int, int]:
    try:
        w, h = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected WIDTHxHEIGHT in pixels, e.g. 1600x900, got {text!r}")
    if not (64 <= w <= 8192 and 64 <= h <= 8192):
        raise argparse.ArgumentTypeError(f"each side must be 64..8192 pixels, got {text!r}")
    return w, h


def run(args) -> int:
    from quadsim.record import replay

    if args.screenshot is None:
        if args.at is not None:
            raise RecordingError("--at needs --screenshot (in the viewer, move the time cursor)")
        try:
            replay.view(args.file)
        except replay.NoDisplay as e:
            raise replay.NoDisplay(e.path, fix="--screenshot out.png") from None
        return 0
    if not args.screenshot.lower().endswith(".png"):
        raise RecordingError(f"--screenshot {args.screenshot}: the picture must end in .png")
    out = replay.screenshot(args.file, args.screenshot, at=args.at, size=args.size, force=args.force)
    print(f"screenshot  {out}")
    return 0
