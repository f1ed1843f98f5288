"""`quadsim profiles`: list the shipped profiles, or show one (or a merge of several) key by key."""

from __future__ import annotations

from dataclasses import asdict

from quadsim.cli import EXIT_OK
from quadsim.cli.common import print_json
from quadsim.profiles import load_profile, shipped_profiles
from quadsim.profiles.schema import parameter_keys


def add_parser(sub) -> None:
    p = sub.add_parser("profiles", help="list the shipped profiles (payload, aero, wind, motors, battery, sensors)",
                       description="Without arguments, list the shipped profiles. With names or files, show the "
                                   "profile they merge into (later ones override earlier ones): every parameter, "
                                   "its value and where the value comes from.")
    p.add_argument("profiles", nargs="*", metavar="PROFILE", help="shipped profile name or JSON file")
    p.add_argument("--json", action="store_true", help="print the merged profile as JSON")
    p.set_defaults(run=run)


def run(args) -> int:
    if not args.profiles:
        for path in shipped_profiles():
            profile = load_profile(path)
            print(f"{path.stem:<12} {profile.description}")
        return EXIT_OK
    profile = load_profile(*args.profiles)
    values = asdict(profile)
    if args.json:
        print_json(values)
        return EXIT_OK
    print(f"profile {profile.name} (seed {profile.seed}){' - ideal' if profile.is_ideal else ''}")
    for key in parameter_keys():
        value = values
        for part in key.split("."):
            value = value[part]
        source = profile.sources.get(key)
        print(f"  {key:<28} {value!s:<24}{'  # ' + source if source else ''}")
    return EXIT_OK
