"""`quadsim view MAP`: MuJoCo's interactive viewer on the map's scene, flying the planned mission."""

from __future__ import annotations

from quadsim.cli import EXIT_OK
from quadsim.cli.common import add_plan_args, planner_from_args
from quadsim.cli.mapfile import world_from_args


def add_parser(sub) -> None:
    p = sub.add_parser("view", help="open MuJoCo's interactive viewer on a map and fly it there",
                       description="Compile MAP's scene, plan and fly the mission (as 'quadsim fly'), and replay "
                                   "the flight in MuJoCo's interactive viewer at real time, looping until the "
                                   "window closes. Needs a display; without one, record with 'quadsim fly MAP "
                                   "--record FILE.rrd' instead.")
    add_plan_args(p)
    p.set_defaults(run=run)


def run(args) -> int:
    from quadsim.errors import QuadsimError
    from quadsim.mission import fly
    from quadsim.record.live import NO_DISPLAY, RECORD_INSTEAD, display_available, view_scene

    if not display_available():  # before planning and flying: one line, at once
        raise QuadsimError(f"quadsim view: {NO_DISPLAY}; {RECORD_INSTEAD}")
    world = world_from_args(args)
    result = fly(world, speed=args.speed, planner=planner_from_args(args), start=args.start, goal=args.goal)
    view_scene(result.world, result.flight)
    return EXIT_OK
