"""`quadsim run SCRIPT.py --map MAP`: a Crazyflie lab script (cflib) against the simulator."""

from __future__ import annotations

from pathlib import Path

from quadsim.cli import EXIT_FLIGHT_FAILED, EXIT_OK
from quadsim.cli.common import (add_controller_args, add_force_arg, add_profile_args, controller_from_args,
                                positive_float, print_json, profile_from_args, sim_config_from_args)
from quadsim.errors import QuadsimError
from quadsim.limits import MAX_FLIGHT_TIME, SCRIPT_TIME, check_flight_time
from quadsim.world import load_world


def add_parser(sub) -> None:
    p = sub.add_parser("run", help="run a Crazyflie lab script (cflib high-level commander) in simulation",
                       description="Run SCRIPT.py, a lab script written for cflib, against a simulated Crazyflie "
                                   "on MAP: its 'import cflib...' lines reach the simulated vehicle (SyncCrazyflie "
                                   "connects to it from any URI; a script may instead define main(cf)); "
                                   "cf.high_level_commander has cflib's takeoff, land, go_to, start_trajectory, "
                                   "define_trajectory and stop; cf.param and cf.log the firmware's parameters and "
                                   "log variables (LogConfig callbacks at their period, SyncLogger); cf.mem the "
                                   "trajectory memory (Poly4D); cf.upload_trajectory(id, CSV) loads what 'quadsim "
                                   "plan --export' writes; time.sleep advances simulated time. The vehicle starts "
                                   "on the floor under the map's start. Exit 0 when it ends at the goal (landed "
                                   "below it counts), 1 otherwise (a crash, an error or exit of the script), 2 on "
                                   "bad input (a sleep past --max-time too).")
    p.add_argument("script", metavar="SCRIPT.py", help="the lab script")
    p.add_argument("--map", required=True, metavar="MAP", help="map file, or the name of a shipped map")
    p.add_argument("--max-time", type=positive_float, default=SCRIPT_TIME, metavar="S",
                   help="simulated seconds the script may sleep in all; a sleep past it is refused before it is "
                        f"flown (default {SCRIPT_TIME:g}, at most {MAX_FLIGHT_TIME:g}: "
                        "quadsim.limits.MAX_FLIGHT_TIME)")
    p.add_argument("--record", metavar="FILE.rrd", help="record the flight for the rerun viewer")
    p.add_argument("--realtime", action="store_true", help="pace the flight at real time (sleep waits)")
    p.add_argument("--json", action="store_true", help="print the result as JSON (fly --json's keys plus "
                                                       "final_position)")
    p.add_argument("--quiet", action="store_true", help="print nothing but errors")
    add_controller_args(p)
    add_profile_args(p)
    add_force_arg(p, "--record")
    p.set_defaults(run=run)


def run(args) -> int:
    from quadsim.commander import run_script
    from quadsim.commander.script import check_script
    from quadsim.control.plugins import controller_label
    from quadsim.record.metrics import flight_metrics

    check_script(args.script)
    check_flight_time(args.max_time, f"--max-time {args.max_time:g}")
    if args.record is not None:
        record = Path(args.record)
        if record.suffix != ".rrd" or not record.parent.is_dir():
            raise QuadsimError(f"--record {record}: give a FILE.rrd in an existing directory")
    world = load_world(args.map)
    config, controller, profile = sim_config_from_args(args), controller_from_args(args), profile_from_args(args)
    cf, flight, wall = run_script(args.script, world, config, realtime=args.realtime, controller=controller,
                                  profile=profile, max_time=args.max_time)
    if args.record:
        from quadsim.record.recording import record_flight

        record_flight(args.record, world, flight, force=args.force)
    metrics = flight_metrics(flight, world, cf.vehicle)
    end = [float(v) for v in flight.end_position]
    if args.json:
        print_json({"map": world.name, "script": args.script, "planner": None,
                    "controller": controller_label(controller), "speed": None,
                    "status": str(flight.status), "message": flight.message, "collided_with": flight.collided_with,
                    **metrics.as_dict(), "planned_path_length": None, "planned_time": None,
                    "planned_mean_speed": None, "speed_capped": None, "planning_time": 0.0,
                    "simulation_time": wall, "wall_time": wall, "final_position": end, "record": args.record})
    elif not args.quiet:
        ex, ey, ez = metrics.mean_abs_position_error
        print(f"status            {flight.status}: {flight.message}")
        print(f"flight time       {metrics.flight_time:.3f} s simulated in {wall:.3f} s")
        print(f"final position    [{end[0]:.3f}, {end[1]:.3f}, {end[2]:.3f}] m")
        print(f"path length       {metrics.path_length:.3f} m; max speed {metrics.max_speed:.3f} m/s")
        print(f"min clearance     {metrics.min_clearance:.3f} m")
        print(f"tracking error    mean |position - setpoint| x {ex:.4f}  y {ey:.4f}  z {ez:.4f} m")
        if args.record:
            print(f"recording         {args.record} (quadsim replay {args.record})")
    return EXIT_OK if flight.ok else EXIT_FLIGHT_FAILED
