"""The results table of benchmarks/README.md, made from the results files in benchmarks/results/.

    python benchmarks/table.py           # rewrite the table between the markers in benchmarks/README.md
    python benchmarks/table.py --check   # exit 1 if the README's table is not what the files make

Each benchmark script writes benchmarks/results/NAME.json (benchmarks/results.py); this script
turns every figure in them into a row (benchmark, what, measured, target, met) and lists the
machines, library versions and commands the files were measured with beneath (each file also
holds the load average before and after its run). tests/test_docs.py checks
that the committed README holds exactly this table.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
RESULTS = HERE / "results"
README = HERE / "README.md"
START, END = "<!-- results-table:start -->", "<!-- results-table:end -->"


def number(value: float) -> str:
    """A figure as people read it: three significant digits, thousands separated."""
    if math.isnan(value):
        return "n/a"
    if abs(value) >= 100:
        return f"{value:,.0f}"
    if abs(value) >= 10:
        return f"{value:.1f}"
    return f"{value:.3g}"


def verdict(met: bool | None) -> str:
    return {True: "met", False: "**missed**", None: ""}[met]


def load(folder: Path = RESULTS) -> list[dict]:
    return [json.loads(p.read_text()) for p in sorted(folder.glob("*.json"))]


def render(results: list[dict]) -> str:
    """The Markdown between the markers: the table, then the machines it was measured on."""
    lines = ["| benchmark | what | measured | target | |", "| --- | --- | --- | --- | --- |"]
    for r in results:
        for f in r["figures"]:
            script = Path(r["command"].split()[1]).stem  # its section in the README
            lines.append(f"| [{r['benchmark']}](#{script}) | {f['what']} | "
                         f"{number(f['value'])} {f['unit']} | {f['target'] or ''} | {verdict(f['met'])} |")
    machines: dict[str, list[str]] = {}
    for r in results:
        m = r["machine"]
        libs = ", ".join(f"{k} {v}" for k, v in sorted(m["libraries"].items()))
        key = f"{m['cpu']}, {m['cores']} cores, {m['os']}, Python {m['python']}; {libs}"
        machines.setdefault(key, []).append(f"`{r['command']}` ({r['date']})")
    lines.append("")
    for key, runs in machines.items():
        lines.append(f"Measured on {key}, by " + "; ".join(runs) + ".")
    return "\n".join(lines) + "\n"


def replace_table(text: str, table: str) -> str:
    if START not in text or END not in text:
        raise SystemExit(f"{README}: the markers {START} and {END} are missing")
    head, rest = text.split(START, 1)
    return f"{head}{START}\n{table}{END}{rest.split(END, 1)[1]}"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--check", action="store_true", help="only check that the README's table is current")
    args = ap.parse_args(argv)
    text = README.read_text()
    new = replace_table(text, render(load()))
    if args.check:
        if new != text:
            print(f"{README}: the results table is stale; run python benchmarks/table.py", file=sys.stderr)
            return 1
        return 0
    README.write_text(new)
    print(f"table written to {README}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
