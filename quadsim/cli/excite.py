"""`quadsim excite`: the excitation flight that identifies a profile, to fly on the real vehicle."""

from __future__ import annotations

from pathlib import Path

from quadsim.cli import EXIT_FLIGHT_FAILED, EXIT_OK
from quadsim.cli.common import (add_controller_args, add_force_arg, add_profile_args, controller_from_args,
                                finite_float, positive_float, print_json, profile_from_args, sim_config_from_args,
                                writable_arg)


def add_parser(sub) -> None:
    p = sub.add_parser("excite",
                       help="the excitation flight for quadsim fit: export it for a Crazyflie, fly it here",
                       description="Build the excitation trajectory (hover, vertical and lateral steps, a circle: what "
                                   "quadsim fit needs to identify every parameter it looks for), write it as the "
                                   "Crazyflie polynomial CSV a real vehicle uploads (--export), and fly it in "
                                   "simulation with --profile, recording the flight (--record) and the cfclient CSV "
                                   "logs a radio would give of it (--log). Exit 0 when the simulated flight ends at "
                                   "the hover point, 1 when it fails, 2 on bad input.")
    p.add_argument("--origin", type=finite_float, nargs=3, default=(0.0, 0.0, 1.0), metavar=("X", "Y", "Z"),
                   help="the hover point it starts and ends at, m (default 0 0 1); the circle goes towards +x")
    p.add_argument("--speed", type=positive_float, default=1.5, metavar="V",
                   help="speed round the circle, m/s (default 1.5: enough to show rotor drag)")
    p.add_argument("--export", metavar="FILE.csv", help="write the Crazyflie polynomial trajectory CSV (upload it "
                                                        "with cflib or crazyswarm, start it from hover at the origin)")
    p.add_argument("--record", metavar="FILE.rrd", help="record the simulated flight (a log quadsim fit reads)")
    p.add_argument("--log", metavar="DIR", help="write the cfclient CSV files of the simulated flight into DIR "
                                               "(100 Hz log blocks, as a radio gives them)")
    p.add_argument("--json", action="store_true", help="print the result as JSON")
    add_controller_args(p)
    add_profile_args(p)
    add_force_arg(p, "--export, --record, --log")
    p.set_defaults(run=run)


def run(args) -> int:
    import numpy as np

    from quadsim.errors import QuadsimError
    from quadsim.fit import excitation_trajectory
    from quadsim.fit.cfclient import write_cfclient
    from quadsim.fit.logs import flight_data
    from quadsim.planning.export import CRAZYFLIE_CSV, CRAZYFLIE_MAX_PIECES, crazyflie_csv
    from quadsim.record.metrics import flight_metrics
    from quadsim.record.recording import RECORDING
    from quadsim.sim import Simulator, open_world

    for flag, path, suffix, kind in (("--export", args.export, ".csv", CRAZYFLIE_CSV),
                                     ("--record", args.record, ".rrd", RECORDING)):
        if path is not None:
            if Path(path).suffix != suffix:
                raise QuadsimError(f"{flag} {path}: give a file ending in {suffix}")
            writable_arg(path, flag, (), kind, args.force)
    trajectory, parts = excitation_trajectory(args.origin, args.speed)
    if trajectory.pieces > CRAZYFLIE_MAX_PIECES:
        raise QuadsimError(f"the excitation trajectory has {trajectory.pieces} pieces; a Crazyflie holds "
                           f"{CRAZYFLIE_MAX_PIECES}")
    if args.export:
        from quadsim.atomic import write_atomically

        write_atomically(args.export, crazyflie_csv(trajectory).encode(), kind=CRAZYFLIE_CSV, force=args.force)
    profile = profile_from_args(args)
    world = open_world(center=args.origin, half_size=5.0)
    simulator = Simulator(world, sim_config_from_args(args), controller_from_args(args), profile)
    flight = simulator.run(trajectory)
    metrics = flight_metrics(flight, world, simulator.vehicle)
    if args.record:
        from quadsim.record.recording import record_flight

        record_flight(args.record, world, flight, force=args.force)
    if args.log:
        write_cfclient(args.log, flight_data(flight, profile), battery=profile.battery,
                       accel_noise=profile.imu.accel_noise,
                       gyro_noise=profile.imu.gyro_noise, seed=profile.seed, force=args.force)
    samples = trajectory.sample(np.linspace(0.0, trajectory.duration, 2000))
    if args.json:
        print_json({"duration": trajectory.duration, "pieces": trajectory.pieces,
                    "max_speed": float(np.linalg.norm(samples.velocity, axis=1).max()),
                    "max_acceleration": float(np.linalg.norm(samples.acceleration, axis=1).max()),
                    "parts": [vars(p) for p in parts], "status": str(flight.status), "message": flight.message,
                    **metrics.as_dict(), "export": args.export, "record": args.record, "log": args.log})
    else:
        print(f"excitation        {trajectory.duration:.2f} s in {trajectory.pieces} pieces, up to "
              f"{np.linalg.norm(samples.velocity, axis=1).max():.2f} m/s and "
              f"{np.linalg.norm(samples.acceleration, axis=1).max():.2f} m/s^2")
        for part in parts:
            print(f"  {part.start:5.2f}-{part.end:5.2f} s  {part.name:15s} {part.identifies}")
        print(f"simulated         {flight.status}: {flight.message}; a rotor at a limit in "
              f"{metrics.rotor_limit_steps:.1%} of the control steps")
        for what, path in (("export", args.export), ("recording", args.record), ("cfclient logs", args.log)):
            if path:
                print(f"{what:17s} {path}")
    return EXIT_OK if flight.ok else EXIT_FLIGHT_FAILED
