"""`quadsim fly MAP`: check, plan, fly in MuJoCo, print the result, optionally record it."""

from __future__ import annotations

import dataclasses
import sys
from pathlib import Path

from quadsim.cli import EXIT_FLIGHT_FAILED, EXIT_INTERRUPTED, EXIT_OK, EXIT_WRITE_FAILED
from quadsim.cli.common import (add_controller_args, add_plan_args, add_plot_arg, add_profile_args, add_record_rate_arg,
                                check_plot_arg, controller_from_args, planner_from_args, print_json, profile_from_args,
                                record_every_from_args, sim_config_from_args, writable_arg)
from quadsim.cli.mapfile import world_from_args
from quadsim.cli.plan import warn_if_capped
from quadsim.control.plugins import controller_label
from quadsim.errors import QuadsimError, WriteError
from quadsim.mission import FlightResult, fly
from quadsim.sim import FlightError, FlightInterrupted


def add_parser(sub) -> None:
    p = sub.add_parser("fly", help="plan a map and fly it in MuJoCo (the main job)",
                       description="Check MAP, plan a minimum-snap trajectory from start to goal, fly it with "
                                   "the SE(3) controller (or --controller) against MuJoCo physics, and print the result: status, "
                                   "flight time, path length, speeds, clearance, rotor saturation, wall times "
                                   "and the report's Table I tracking errors. Exit 0 at the goal, 1 when the "
                                   "flight fails, 2 on bad input, 3 when there is no path, 4 when the "
                                   "recording cannot be written (the result is printed all the same).")
    add_plan_args(p)
    p.add_argument("--record", metavar="FILE.rrd", help="record the flight for the rerun viewer")
    add_record_rate_arg(p, needs="--record")
    add_plot_arg(p, "the map, waypoints, planned and flown paths in 3D beside the tracking errors (Fig. 3)")
    p.add_argument("--json", action="store_true", help="print the result as JSON")
    p.add_argument("--quiet", action="store_true", help="print nothing but errors; the exit code tells the outcome")
    v = p.add_argument_group("live view")
    v.add_argument("--view", action="store_true", help="stream the flight to a rerun viewer (spawned; needs a display)")
    v.add_argument("--connect", metavar="URL", help="with --view: stream to the viewer or server at URL instead "
                                                   "(rerun+http://HOST:PORT/proxy, e.g. of 'rerun --serve-grpc')")
    v.add_argument("--realtime", action="store_true", help="with --view: send the flight at real-time pace")
    add_controller_args(p)
    add_profile_args(p)
    p.set_defaults(run=run)


def print_result(r: FlightResult) -> None:
    m = r.metrics
    ex, ey, ez = m.mean_abs_position_error
    vx, vy, vz = m.mean_abs_velocity_error
    print(f"status            {r.flight.status}: {r.flight.message}")
    print(f"flight time       {m.flight_time:.3f} s (planned {r.plan.total_time:.3f} s)")
    print(f"path length       {m.path_length:.3f} m flown (planned {r.plan.path_length:.3f} m)")
    print(f"speed             mean {m.mean_speed:.3f} m/s, max {m.max_speed:.3f} m/s")
    print(f"min clearance     {m.min_clearance:.3f} m (vehicle centre to nearest obstacle)")
    print(f"rotor saturation  {m.peak_rotor_saturation:.0%} of the thrust limit at peak; a rotor at a limit in "
          f"{m.rotor_limit_steps:.1%} of the control steps")
    print(f"wall time         planning {r.planning_time * 1e3:.1f} ms, simulation {r.simulation_time * 1e3:.1f} ms "
          f"({m.flight_time / max(r.simulation_time, 1e-9):.0f}x real time)")
    print("tracking error    mean absolute (the report's Table I)")
    print(f"  position (m)    x {ex:.4f}  y {ey:.4f}  z {ez:.4f}")
    print(f"  velocity (m/s)  x {vx:.4f}  y {vy:.4f}  z {vz:.4f}")


def _record(path, result_world, flight, the_plan, every: int) -> None:
    from quadsim.record.recording import record_flight

    record_flight(path, result_world, flight, the_plan, every=every)


def _open_view(connect, world, realtime):
    from quadsim.record.live import LiveStream, open_stream

    return LiveStream(open_stream(connect), world, realtime)


def run(args) -> int:
    if args.record is not None:
        if Path(args.record).suffix != ".rrd":
            raise QuadsimError(f"--record {args.record}: the recording file must end in .rrd")
        writable_arg(args.record, "--record")  # now, not after the flight
    every = record_every_from_args(args, args.record is not None, needs="--record")
    check_plot_arg(args.plot)
    if (args.connect is not None or args.realtime) and not args.view:
        raise QuadsimError(f"{'--connect' if args.connect is not None else '--realtime'} needs --view")
    config, controller = sim_config_from_args(args), controller_from_args(args)
    world = world_from_args(args)
    live = _open_view(args.connect, world, args.realtime) if args.view else None
    try:
        result = fly(world, speed=args.speed, planner=planner_from_args(args), start=args.start, goal=args.goal,
                     config=config, controller=controller if live is None else live.controller(controller, config),
                     profile=profile_from_args(args))
    except (FlightInterrupted, FlightError) as e:
        if live is not None:
            live.finish(e.flight, e.plan)
        if args.record:
            _record(args.record, e.world, e.flight, e.plan, every)
            print(f"{e.flight.message}: recorded the flight so far to {args.record}", file=sys.stderr)
        if isinstance(e, FlightError):
            raise  # a bug in quadsim, not a user mistake: the traceback helps
        if not args.record:
            print(e.flight.message, file=sys.stderr)
        return EXIT_INTERRUPTED
    if not args.quiet:
        warn_if_capped(result.plan)
    record, failed = None, None  # a recording that fails keeps the flight's result: printed below
    if args.record:
        try:
            _record(args.record, result.world, result.flight, result.plan, every)
            record = args.record
        except WriteError as e:
            failed = (f"error: {e}", EXIT_WRITE_FAILED)
        except KeyboardInterrupt:
            failed = (f"interrupted while recording: {args.record} was not written", EXIT_INTERRUPTED)
    if live is not None:
        live.finish(result.flight, result.plan)
        result = dataclasses.replace(result, controller=controller_label(controller))  # not the streaming wrapper's
    if args.plot:
        from quadsim.record.plots import plot_flight

        plot_flight(result, args.plot)
    if args.json:
        print_json({**result.as_dict(), "record": record})
    elif not args.quiet:
        print_result(result)
        if record:
            print(f"recording         {record} (quadsim replay {record})")
        if args.plot:
            print(f"plot              {args.plot}")
    if failed:
        print(failed[0], file=sys.stderr)
        return failed[1]
    return EXIT_OK if result.ok else EXIT_FLIGHT_FAILED
