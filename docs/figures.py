"""Every picture in docs/, made from real flights by the commands a user types.

    python docs/figures.py                 # all of them
    python docs/figures.py hoops step      # some of them
    python docs/figures.py --out /tmp/pics recording

The two viewer pictures are a flight recorded with `quadsim fly MAP --record` and rendered by
`quadsim replay --screenshot` (the rerun viewer, headless: it needs a Vulkan driver, e.g.
Debian's mesa-vulkan-drivers; the picture leaves out the viewer's top panel and its badges,
and this script cuts the empty strip left in its place).
The plots are the `--plot` figures of `quadsim step`, `quadsim waypoints` and
`quadsim fly` (needs quadsim[plot]). docs/figures.md says what each shows.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
from pathlib import Path

DOCS = Path(__file__).resolve().parent

# name -> (the map recorded, the time cursor in s of sim_time, None: the end of the flight)
VIEWER = {
    "recording": ("switchback", 4.0),
    "hoops": ("hoops", None),
}
# name -> the quadsim command that draws it, its --plot target appended
PLOTS = {
    "step": ["step", "--axis", "z", "--size", "0.5"],
    "lab_step": ["step", "--axis", "z", "--size", "0.5", "--profile", "lab", "--gain-scale", "0.7"],
    "waypoints": ["waypoints", "0,0,1", "1,0,1", "1,1,1", "1,1,1.5", "0,0,1", "--dwell", "4"],
    "map3_flight": ["fly", "map3"],
}
FIGURES = (*VIEWER, *PLOTS)


def quadsim(*args: str) -> None:
    """Run one quadsim command as a user does, stopping at the first failure."""
    subprocess.run([sys.executable, "-m", "quadsim", *args, "--quiet" if args[0] == "fly" else "--json"],
                   check=True, stdout=subprocess.DEVNULL)


def viewer_picture(name: str, out: Path) -> Path:
    map_name, at = VIEWER[name]
    png = out / f"{name}.png"
    with tempfile.TemporaryDirectory() as tmp:
        rrd = Path(tmp) / f"{map_name}.rrd"
        quadsim("fly", map_name, "--record", str(rrd))
        replay = ["replay", str(rrd), "--screenshot", str(png)] + ([] if at is None else ["--at", str(at)])
        subprocess.run([sys.executable, "-m", "quadsim", *replay], check=True, stdout=subprocess.DEVNULL)
    crop_blank_top(png)
    return png


def crop_blank_top(png: Path) -> None:
    """Cut the empty strip the headless viewer leaves above its panels (where its top panel was:
    rows nearly all one colour) from the PNG."""
    import matplotlib.image
    import numpy as np

    picture = matplotlib.image.imread(png)
    rows = 0
    while rows < len(picture) // 4:
        row = picture[rows].reshape(-1, picture.shape[2])
        if np.mean(np.all(np.isclose(row, np.median(row, axis=0), atol=0.02), axis=1)) < 0.98:
            break
        rows += 1
    if rows:
        matplotlib.image.imsave(png, picture[rows:])


def plot_picture(name: str, out: Path) -> Path:
    png = out / f"{name}.png"
    quadsim(*PLOTS[name], "--plot", str(png))
    return png


def make(name: str, out: Path = DOCS) -> Path:
    """docs/NAME.png (or OUT/NAME.png), made afresh."""
    out.mkdir(parents=True, exist_ok=True)
    return viewer_picture(name, out) if name in VIEWER else plot_picture(name, out)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("names", nargs="*", metavar="NAME",
                    help=f"which pictures ({', '.join(FIGURES)}; default all)")
    ap.add_argument("--out", type=Path, default=DOCS, help="the folder to write them to (default docs/)")
    args = ap.parse_args(argv)
    unknown = [n for n in args.names if n not in FIGURES]
    if unknown:
        ap.error(f"no picture named {', '.join(unknown)}; the pictures are {', '.join(FIGURES)}")
    for name in args.names or FIGURES:
        print(make(name, args.out))
    return 0


if __name__ == "__main__":
    sys.exit(main())
