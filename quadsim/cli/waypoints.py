"""`quadsim waypoints`: step through setpoints (the report's Fig. 2)."""

from __future__ import annotations

from quadsim.cli import EXIT_FLIGHT_FAILED, EXIT_OK
from quadsim.cli.common import (add_controller_args, add_force_arg, add_plot_arg, add_profile_args, check_plot_arg,
                                controller_from_args, point, positive_float, print_json, profile_from_args,
                                sim_config_from_args)
from quadsim.cli.step import MAX_STEP, MIN_DWELL, MIN_HEIGHT, print_metrics
from quadsim.errors import QuadsimError
from quadsim.limits import check_flight_time
from quadsim.sim.experiments import waypoint_response


def add_parser(sub) -> None:
    p = sub.add_parser("waypoints", help="step through a list of setpoints and report each step",
                       description="Hover at the first point, then hold each next point for DWELL seconds; "
                                   "report rise time, overshoot, settling time, steady-state error and "
                                   "damping ratio of every step, measured along its direction.")
    p.add_argument("points", nargs="+", type=point, metavar="X,Y,Z", help="setpoints in metres (at least two)")
    p.add_argument("--dwell", type=positive_float, default=5.0, metavar="S",
                   help="seconds to hold each setpoint (default 5)")
    p.add_argument("--json", action="store_true", help="print the metrics as JSON (a list, one entry per step)")
    add_plot_arg(p, "x, y and z against their setpoints (Fig. 2)")
    add_force_arg(p, "--plot")
    add_controller_args(p)
    add_profile_args(p)
    p.set_defaults(run=run)


def run(args) -> int:
    if len(args.points) < 2:
        raise QuadsimError("waypoints: give at least two points X,Y,Z (the first is where the hover starts)")
    for i, p in enumerate(args.points):
        if p[2] < MIN_HEIGHT:
            raise QuadsimError(f"waypoints: point {i + 1} {list(p)} is below {MIN_HEIGHT} m; raise its z")
    for a, b in zip(args.points, args.points[1:]):
        if a == b:
            raise QuadsimError(f"waypoints: consecutive points {list(a)} are equal; a step needs a change")
        if max(abs(p - q) for p, q in zip(a, b)) > MAX_STEP:
            raise QuadsimError(f"waypoints: {list(a)} -> {list(b)} moves more than {MAX_STEP:g} m on an axis; "
                               "steps that large saturate the rotors")
    if args.dwell < MIN_DWELL:
        raise QuadsimError(f"--dwell {args.dwell:g}: hold each setpoint at least {MIN_DWELL:g} s to measure it")
    check_flight_time(args.dwell * (len(args.points) - 1), f"--dwell {args.dwell:g} for {len(args.points) - 1} steps")
    check_plot_arg(args.plot, args.force)
    flight, metrics = waypoint_response(args.points, args.dwell, sim_config_from_args(args),
                                        controller_from_args(args), profile_from_args(args))
    if args.plot:
        from quadsim.record.plots import plot_waypoint_response

        plot_waypoint_response(flight, metrics, args.points, args.dwell, args.plot, args.force)
    if args.json:
        print_json([{"from": list(a), "to": list(b), **m.as_dict()}
                    for a, b, m in zip(args.points, args.points[1:], metrics)])
    else:
        for a, b, m in zip(args.points, args.points[1:], metrics):
            print(f"step {list(a)} -> {list(b)}")
            print_metrics(m, "  ")
        print(f"flight: {flight.status}, {flight.message}")
        if args.plot:
            print(f"plot in {args.plot}")
    return EXIT_OK if flight.ok and len(metrics) == len(args.points) - 1 else EXIT_FLIGHT_FAILED
