"""Regenerate the README's scenario results table from ``offroad scenario run-all``.

Run: ``python bench/readme_scenarios.py --jobs 2`` prints the table that
``offroad scenario run-all`` prints; with ``--write`` it also replaces the table between
the ``<!-- scenario-results -->`` markers of ``README.md``, so the README never holds
hand-edited figures.
"""

from __future__ import annotations

import argparse
import re
import subprocess
import sys
import tempfile
from pathlib import Path

README = Path(__file__).resolve().parents[1] / "README.md"
BEGIN, END = "<!-- scenario-results:begin -->", "<!-- scenario-results:end -->"


def splice(readme: str, table: str) -> str:
    """``readme`` with the text between the markers replaced by ``table``."""
    pattern = re.compile(re.escape(BEGIN) + r".*?" + re.escape(END), re.S)
    if not pattern.search(readme):
        raise ValueError(f"README has no {BEGIN} ... {END} block")
    return pattern.sub(lambda _: f"{BEGIN}\n{table.strip()}\n{END}", readme)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--jobs", type=int, default=2, help="parallel scenario processes")
    parser.add_argument("--write", action="store_true", help="update README.md in place")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as out:
        proc = subprocess.run(
            ["offroad", "scenario", "run-all", "--jobs", str(args.jobs), "--out", out],
            capture_output=True,
            text=True,
        )
        table = (Path(out) / "results.md").read_text()
    print(table)
    if args.write:
        README.write_text(splice(README.read_text(), table))
        print(f"updated {README}", file=sys.stderr)
    return proc.returncode


if __name__ == "__main__":
    sys.exit(main())
