"""Replaces the generated block of one section of BENCHMARKS.md with stdin.

    target/release/mpf-bench demo | python3 bench/update_benchmarks.py demo

The block is the text between `<!-- bench:NAME -->` and `<!-- /bench:NAME -->`; a line with the
command and the date is written above the tables. Prose around the block is left alone."""

import datetime
import pathlib
import re
import sys


def main():
    name = sys.argv[1]
    command = sys.argv[2] if len(sys.argv) > 2 else f"mpf-bench {name}"
    path = pathlib.Path(__file__).resolve().parent.parent / "BENCHMARKS.md"
    text = path.read_text()
    begin, end = f"<!-- bench:{name} -->", f"<!-- /bench:{name} -->"
    if begin not in text or end not in text:
        sys.exit(f"BENCHMARKS.md has no {begin} ... {end} block")
    body = sys.stdin.read().strip()
    stamp = datetime.date.today().isoformat()
    block = f"{begin}\n`{command}` ({stamp}):\n\n{body}\n{end}"
    text = re.sub(re.escape(begin) + r".*?" + re.escape(end), lambda _: block, text, flags=re.S)
    path.write_text(text)


if __name__ == "__main__":
    main()
