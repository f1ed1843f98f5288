"""`quadsim step`: the report's step response (Fig. 1) in MuJoCo."""

from __future__ import annotations

from quadsim.cli import EXIT_FLIGHT_FAILED, EXIT_OK
from quadsim.cli.common import (add_controller_args, add_force_arg, add_plot_arg, add_profile_args, check_plot_arg,
                                controller_from_args, finite_float, print_json, profile_from_args, sim_config_from_args)
from quadsim.errors import QuadsimError
from quadsim.limits import check_flight_time
from quadsim.sim.experiments import AXES, HOVER_POINT, step_response

MIN_HEIGHT = 0.2  # m above the floor for any setpoint
MIN_DWELL = 0.1  # s: a step needs time to respond before it can be measured
MAX_STEP = 20.0  # m: beyond this a step measures the rotors' limits, not the controller


def add_parser(sub) -> None:
    p = sub.add_parser("step", help="fly a step response and report rise, overshoot, settling",
                       description=f"Hover at {list(HOVER_POINT)} m, step the setpoint by SIZE metres along "
                                   "AXIS and report, measured from where the response starts to where it "
                                   "settles (as a control engineer reads a step with an offset): rise time "
                                   "(10-90% of the settled change), overshoot (beyond the settled value, a fraction "
                                   "of the change), settling time (within 2% of the change around the settled "
                                   "value), steady-state error (the settled offset from the command, m) and the "
                                   "damping ratio and natural frequency of a fitted second-order model (the "
                                   "report's Fig. 1).")
    p.add_argument("--axis", choices=sorted(AXES), default="z", help="axis of the step (default z)")
    p.add_argument("--size", type=finite_float, default=0.5, metavar="METRES", help="step size in m (default 0.5)")
    p.add_argument("--duration", type=finite_float, default=5.0, metavar="S",
                   help="how long to hold the new setpoint, s (default 5)")
    p.add_argument("--json", action="store_true", help="print the metrics as JSON")
    add_plot_arg(p, "each axis against its reference, with rise, overshoot and settling marked (Fig. 1)")
    add_force_arg(p, "--plot")
    add_controller_args(p)
    add_profile_args(p)
    p.set_defaults(run=run)


def print_metrics(m, indent: str = "") -> None:
    print(f"{indent}rise time           {m.rise_time:.3f} s")
    print(f"{indent}overshoot           {m.overshoot:.1%}")
    print(f"{indent}settling time (2%)  {m.settling_time:.3f} s")
    print(f"{indent}steady-state error  {m.steady_state_error * 1000:.2f} mm (settled at {m.settled:.1%} of the step)")
    print(f"{indent}damping ratio       {m.damping_ratio:.3f} (fitted; natural frequency {m.natural_frequency:.3f} rad/s)")


def run(args) -> int:
    if args.size == 0:
        raise QuadsimError("--size: a step needs a non-zero size in metres")
    if args.duration < MIN_DWELL:
        raise QuadsimError(f"--duration {args.duration:g}: hold the step at least {MIN_DWELL:g} s to measure it")
    check_flight_time(args.duration, f"--duration {args.duration:g}")
    if abs(args.size) > MAX_STEP:
        raise QuadsimError(f"--size {args.size:g}: steps beyond {MAX_STEP:g} m saturate the rotors; "
                           "use a smaller step")
    if args.axis == "z" and HOVER_POINT[2] + args.size < MIN_HEIGHT:
        raise QuadsimError(f"--size: the target would be below {MIN_HEIGHT} m; "
                           f"use a size above {MIN_HEIGHT - HOVER_POINT[2]:g}")
    check_plot_arg(args.plot, args.force)
    flight, metrics = step_response(args.axis, args.size, args.duration, sim_config_from_args(args),
                                    controller_from_args(args), profile_from_args(args))
    if args.plot:
        from quadsim.record.plots import plot_step_response

        target = list(HOVER_POINT)
        target[AXES[args.axis]] += args.size
        plot_step_response(flight, metrics, HOVER_POINT, target, args.duration, args.plot, args.force)
    if args.json:
        print_json({**metrics.as_dict(), "axis": args.axis, "size": args.size, "status": str(flight.status)})
    else:
        print(f"{args.axis} step of {args.size:g} m ({flight.status})")
        print_metrics(metrics, "  ")
        if args.plot:
            print(f"plot in {args.plot}")
    return EXIT_OK if flight.ok else EXIT_FLIGHT_FAILED
