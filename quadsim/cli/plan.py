"""`quadsim plan MAP`: plan a minimum-snap trajectory and summarise it (or print JSON, export CSV)."""

from __future__ import annotations

import json
import math
import warnings

from quadsim.atomic import write_atomically
from quadsim.cli.common import add_plan_args, controller_from_args, json_safe, planner_from_args, writable_arg
from quadsim.cli.mapfile import world_from_args
from quadsim.control.plugins import controller_label, controller_limits
from quadsim.errors import QuadsimError
from quadsim.planning.export import CRAZYFLIE_MAX_PIECES, crazyflie_csv
from quadsim.planning.pipeline import STAGES, plan
from quadsim.planning.plugin import is_spec
from quadsim.world import resolve_map_path


def add_parser(sub) -> None:
    p = sub.add_parser(
        "plan", help="plan a trajectory (A* + pruning + minimum snap) and print it",
        description="Plan from the map's start to its goal: occupancy grid, A*, pruning, segment "
                    "timing, minimum snap, clearance certificate (and repair), and the slow-down to what "
                    "the vehicle can fly (default, fast). Prints the waypoints, segment durations, total "
                    "time, path length, speeds, maximum acceleration, the feasibility peaks and binding "
                    "constraint, the certified clearance and the wall time of each stage; warns when the "
                    "requested speed was capped. Exit 2 on bad input, 3 if no path exists.")
    add_plan_args(p)
    p.add_argument("--controller", default="se3", metavar="SPEC",
                   help="plan for this controller as `quadsim fly --controller SPEC` does: within the "
                        "feasibility limits it declares, if any (pid: the firmware's velocity and tilt caps; "
                        "default se3: the vehicle's own limits); checked as fly checks it")
    p.add_argument("--json", action="store_true", help="print a JSON object instead of text")
    p.add_argument("--export", metavar="TRAJ.csv",
                   help="write the trajectory as a Crazyflie polynomial CSV (uav_trajectories / "
                        "crazyswarm format)")
    p.set_defaults(run=run)


def run(args) -> int:
    world = world_from_args(args)
    if args.export:
        writable_arg(args.export, "--export", inputs=[resolve_map_path(args.map)])
    controller = controller_from_args(args)
    declared = controller_limits(controller)
    result = plan(world, speed=args.speed, planner=planner_from_args(args), start=args.start, goal=args.goal,
                  limits=declared)
    warn_if_capped(result)
    if args.export:
        if not hasattr(result.trajectory, "coefficients"):
            raise QuadsimError(f"--export {args.export}: planner '{result.planner}' returned a trajectory "
                               "that is not piecewise polynomial; only those export to the Crazyflie format")
        if result.trajectory.pieces > CRAZYFLIE_MAX_PIECES:
            warnings.warn(f"{args.export}: {result.trajectory.pieces} pieces exceed the "
                          f"{CRAZYFLIE_MAX_PIECES} a Crazyflie's trajectory memory holds",
                          stacklevel=1)
        write_atomically(args.export, crazyflie_csv(result.trajectory).encode(), inputs=[resolve_map_path(args.map)])
    if args.json:
        print(json.dumps(json_safe(_as_dict(result, args, controller)), allow_nan=False))
    else:
        _print_text(result, args, controller, declared)
    return 0


def warn_if_capped(result) -> None:
    """The warning line a capped plan deserves (stderr, through the CLI's warning format)."""
    message = result.cap_message()
    if message is not None:
        warnings.warn(message, stacklevel=1)


def _as_dict(result, args, controller: str) -> dict:
    collision = None if result.safety is None else result.safety.first
    clearance = result.clearance
    return {
        "map": args.map,
        "planner": result.planner,
        "controller": controller_label(controller),
        "controller_limits": None if result.controller_limits is None else result.controller_limits.declared(),
        "speed": args.speed,
        "start": result.path[0].tolist(),
        "goal": result.path[-1].tolist(),
        "waypoints": result.waypoints.tolist(),
        "segment_durations": result.segment_durations.tolist(),
        "total_time": result.total_time,
        "path_length": result.path_length,
        "astar_cost": result.astar_cost,
        "max_speed": result.max_speed,
        "max_acceleration": result.max_acceleration,
        "clear": None if result.safety is None else result.safety.clear,
        "first_collision": None if collision is None else
        {"time": collision.time, "point": collision.point.tolist()},
        "repairs": result.repairs,
        "time_stretch": result.time_stretch,
        "speed_capped": result.speed_capped,
        "mean_speed": result.mean_speed,
        "feasibility": result.feasibility.as_dict(),
        "certified_clearance": None if clearance is None else clearance.lower_bound,
        "clearance_certified": None if clearance is None else clearance.clear,
        "timings_ms": result.timings_ms,
        "export": args.export,
    }


def _print_text(result, args, controller: str, declared) -> None:
    def vec(v) -> str:
        return "[" + ", ".join(f"{x:7.3f}" for x in v) + "]"

    print(f"map          {args.map}")
    print(f"planner      {result.planner}  (speed {args.speed:g} m/s)")
    said = declared.describe() if declared is not None else ""  # the controller's feasibility_limits
    if said:
        how = (f"planned within its limits: {said}" if result.controller_limits is not None
               else f"its limits: {said}; planner '{result.planner}' keeps its own timing")
        print(f"controller   {controller_label(controller)}  ({how})")
    searched = "user planner" if is_spec(result.planner) else "A* path"
    print(f"waypoints    {len(result.waypoints)}  ({searched}: {len(result.path)} points, "
          f"{result.astar_cost:.2f} m)")
    for i, w in enumerate(result.waypoints):
        duration = f"  -> {result.segment_durations[i]:6.3f} s" if i < len(result.segment_durations) else ""
        print(f"  {i:3d} {vec(w)} m{duration}")
    print(f"total time   {result.total_time:.3f} s")
    print(f"path length  {result.path_length:.3f} m (of the trajectory)")
    print(f"max speed    {result.max_speed:.3f} m/s")
    print(f"max accel    {result.max_acceleration:.3f} m/s^2")
    f = result.feasibility
    print(f"mean speed   {result.mean_speed:.3f} m/s" + ("  (capped: the request was infeasible)" if result.speed_capped else ""))
    print(f"feasibility  {'feasible' if f.feasible else 'INFEASIBLE'}: binding {f.binding} at {f.utilisation:.0%} of its "
          f"limit; peak rotor {f.peaks['rotor_fraction']:.0%} of its thrust, tilt "
          f"{math.degrees(f.peaks['tilt']):.1f} deg, body rate {f.peaks['body_rate']:.2f} rad/s")
    if result.clearance is not None:
        c = result.clearance
        print(f"clearance    certified >= {c.lower_bound:.3f} m from every block and wall "
              f"({'meets' if c.clear else 'BELOW'} the margin {c.required:g} m)")
    certified = result.safety is result.clearance
    if result.safety is not None and result.safety.clear:
        print(f"collision    none ({'certified' if certified else 'dense check'}, {result.safety.samples} samples; "
              f"{result.repairs} repair rounds)")
    elif result.safety is not None:
        c = result.safety.first
        what = "nearer than the margin" if certified else "in an occupied voxel"
        print(f"collision    first {what} at t = {c.time:.3f} s, {vec(c.point)} m "
              f"(planner '{result.planner}' does not repair)")
    print("stage times  " + ", ".join(f"{k} {result.timings_ms[k]:.1f}" for k in STAGES)
          + f"; total {result.timings_ms['total']:.1f} ms")
    if args.export:
        print(f"exported     {args.export} ({result.trajectory.pieces} pieces)")
