"""`quadsim compare A B`: two flights of one reference side by side."""

from __future__ import annotations

from quadsim.cli import EXIT_OK
from quadsim.cli.common import add_force_arg, add_plot_arg, check_plot_arg, print_json, writable_arg


def add_parser(sub) -> None:
    p = sub.add_parser("compare", help="compare two flights of one reference (recordings or cfclient logs)",
                       description="Read two flights (each a quadsim recording .rrd, a cfclient .csv or a folder of "
                                   "them), find the clock shift that aligns B with A, and print their per-axis "
                                   "position and velocity differences, each one's Table I tracking errors and lag "
                                   "behind its own reference: sim against sim (before and after a change) or real "
                                   "against sim. Exit 0, or 2 when a log cannot be read or they do not overlap.")
    p.add_argument("a", metavar="A", help="the first flight (its clock is the comparison's)")
    p.add_argument("b", metavar="B", help="the second flight")
    add_plot_arg(p, "x, y, z of both flights and their difference against time")
    p.add_argument("--record", metavar="FILE.rrd", help="write one recording with both flights for the rerun viewer")
    p.add_argument("--json", action="store_true", help="print the comparison as JSON")
    add_force_arg(p, "--plot, --record")
    p.set_defaults(run=run)


def run(args) -> int:
    from quadsim.errors import QuadsimError
    from quadsim.fit import compare_flights, read_log
    from quadsim.fit.compare import plot_comparison, record_comparison
    from quadsim.record.recording import RECORDING

    check_plot_arg(args.plot, args.force)
    if args.record is not None:
        if not args.record.endswith(".rrd"):
            raise QuadsimError(f"--record {args.record}: the recording file must end in .rrd")
        writable_arg(args.record, "--record", [args.a, args.b], RECORDING, args.force)
    a, b = read_log(args.a), read_log(args.b)
    result = compare_flights(a, b)
    if args.plot:
        plot_comparison(a, b, result, args.plot, args.force)
    if args.record:
        record_comparison(a, b, result, args.record, args.force)
    if args.json:
        print_json({**result.as_dict(), "plot": args.plot, "record": args.record})
        return EXIT_OK
    print(f"A                 {result.a}")
    print(f"B                 {result.b}, its clock shifted by {result.shift:+.4f} s onto A's")
    print(f"overlap           {result.overlap:.3f} s")
    print(f"B - A  position   mean |.| x {result.position_mean_abs[0]:.4f}  y {result.position_mean_abs[1]:.4f}  "
          f"z {result.position_mean_abs[2]:.4f} m; RMS x {result.position_rms[0]:.4f}  y {result.position_rms[1]:.4f}"
          f"  z {result.position_rms[2]:.4f}; max x {result.position_max[0]:.4f}  y {result.position_max[1]:.4f}  "
          f"z {result.position_max[2]:.4f}")
    print(f"       velocity   mean |.| x {result.velocity_mean_abs[0]:.4f}  y {result.velocity_mean_abs[1]:.4f}  "
          f"z {result.velocity_mean_abs[2]:.4f} m/s; RMS x {result.velocity_rms[0]:.4f}  "
          f"y {result.velocity_rms[1]:.4f}  z {result.velocity_rms[2]:.4f}")
    print("tracking error    mean absolute against each flight's own reference (the report's Table I)")
    for name, t in (("A", result.tracking_a), ("B", result.tracking_b)):
        if t is None:
            print(f"  {name}              no reference in the log")
            continue
        print(f"  {name} position (m)    x {t.position[0]:.4f}  y {t.position[1]:.4f}  z {t.position[2]:.4f}; "
              f"lag behind the reference {t.lag * 1e3:+.1f} ms")
        print(f"  {name} velocity (m/s)  x {t.velocity[0]:.4f}  y {t.velocity[1]:.4f}  z {t.velocity[2]:.4f}")
    if args.plot:
        print(f"plot              {args.plot}")
    if args.record:
        print(f"recording         {args.record} (quadsim replay {args.record})")
    return EXIT_OK
