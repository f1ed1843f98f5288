"""`quadsim fit LOG... -o mycf.json`: identify a profile from flight logs."""

from __future__ import annotations

import sys
from pathlib import Path

from quadsim.cli import EXIT_OK
from quadsim.cli.common import add_force_arg, positive_float, print_json, writable_arg


def add_parser(sub) -> None:
    p = sub.add_parser("fit", help="identify a profile (payload, motors, drag, battery, mocap) from flight logs",
                       description="Read flight logs (quadsim recordings .rrd, cfclient CSV files or folders of them), "
                                   "identify the parameters a profile holds from the vehicle's equations of motion "
                                   "(payload mass and centre of mass, motor time constant, rotor and body drag, "
                                   "battery, mocap latency, noise and rate), and write them as a profile that "
                                   "--profile flies. Each value comes with its uncertainty and how it was found; what "
                                   "the logs cannot identify keeps the base profile's value and is named. Exit 0 "
                                   "when the profile is written, 2 when the logs identify nothing or cannot be read.")
    p.add_argument("logs", nargs="+", metavar="LOG", help="a recording (.rrd), a cfclient .csv, or a folder of the "
                                                           ".csv files of one flight's log blocks")
    p.add_argument("-o", "--output", required=True, metavar="FILE.json", help="the profile to write")
    p.add_argument("--base", action="append", default=[], metavar="PROFILE",
                   help="the profile the logs were flown in (shipped name or file; repeat to compose): its "
                        "structure (architecture, estimator, radio) and the values the logs cannot identify; "
                        "default ideal (the schema's defaults). For a lab like the report's, --base lab")
    p.add_argument("--mass", type=positive_float, metavar="KG",
                   help="the weighed take-off mass, kg: with it the thrust coefficient is identified too (without "
                        "it the model's k_f is taken and the mass is thrust over acceleration)")
    p.add_argument("--json", action="store_true", help="print the estimates as JSON")
    add_force_arg(p, "-o")
    p.set_defaults(run=run)


def run(args) -> int:
    from quadsim.errors import QuadsimError
    from quadsim.fit import fit_profile, read_log, write_fitted_profile
    from quadsim.fit.fitted import PROFILE

    if Path(args.output).suffix != ".json":
        raise QuadsimError(f"-o {args.output}: the profile is a JSON file; give a name ending in .json")
    writable_arg(args.output, "-o", args.logs, PROFILE, args.force)
    logs = [read_log(path) for path in args.logs]
    result = fit_profile(logs, base=args.base or None, mass=args.mass)
    for line in result.problems:
        print(f"warning: {line}", file=sys.stderr)
    write_fitted_profile(result, args.output, args.base, args.force)
    if args.json:
        print_json({"profile": args.output, "logs": list(result.logs), "seconds": result.seconds,
                    "estimates": {k: _entry(e) for k, e in result.estimates.items()},
                    "checks": {k: _entry(e) for k, e in result.checks.items()},
                    "residuals": result.residuals, "problems": list(result.problems)})
        return EXIT_OK
    print(f"fitted {result.seconds:.1f} s of flight from {len(result.logs)} log{'s' * (len(result.logs) > 1)}")
    for key, e in result.estimates.items():
        print(f"  {key:22s} {_value(e):34s} {'identified' if e.identified else 'NOT identified'}")
    for key, e in result.checks.items():
        print(f"  check: {key:15s} {_value(e)}")
    for name, value in result.residuals.items():
        print(f"  residual: {name} {value:.3g}")
    missing = result.not_identified
    if missing:
        print("not identified (the base profile's values stand; see the sources in the file for why): "
              + ", ".join(missing))
    print(f"profile           {args.output} (quadsim fly MAP --profile {args.output})")
    return EXIT_OK


def _entry(e) -> dict:
    return {"value": list(e.value) if isinstance(e.value, tuple) else e.value,
            "sigma": list(e.sigma) if isinstance(e.sigma, tuple) else e.sigma,
            "identified": e.identified, "how": e.how}


def _value(e) -> str:
    if e.value is None:
        return "-"
    if isinstance(e.value, bool):
        return str(e.value).lower()
    if isinstance(e.value, tuple):
        sigma = e.sigma if isinstance(e.sigma, tuple) else (0.0,) * len(e.value)
        return "[" + ", ".join(f"{v:.4g}" for v in e.value) + "] +- [" + ", ".join(f"{s:.2g}" for s in sigma) + "]"
    return f"{e.value:.5g} +- {e.sigma:.2g}" if e.sigma is not None else f"{e.value:.5g}"
