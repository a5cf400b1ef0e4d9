"""The study's answer table, generated from the numbers: docs/ANSWER.md and the README's "The answer".

    python benchmarks/answer_table.py --check      # exit 1 if docs/ANSWER.md or the README's table is stale
    python benchmarks/answer_table.py --write      # write both (docs/ANSWER.md atomically; README between markers)

Both models run (the forward one on every core, about a minute on two busy cores): the table is
`twin answer --markdown` for the shipped van. The README carries the same table between the lines
`<!-- answer:begin -->` and `<!-- answer:end -->`.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
ANSWER_MD = ROOT / "docs" / "ANSWER.md"
README = ROOT / "README.md"
BEGIN, END = "<!-- answer:begin -->", "<!-- answer:end -->"
TITLE = "# The study's question, and the twin's answer\n\n"


def table() -> str:
    import twin
    from twin.studies import answer

    return answer.format_markdown(answer.run_answer(twin.load_vehicle()), "python benchmarks/answer_table.py --write")


def readme_with(readme: str, md: str) -> str:
    """The README text with the answer table between the markers (ValueError where they are missing)."""
    if readme.count(BEGIN) != 1 or readme.count(END) != 1 or readme.index(BEGIN) > readme.index(END):
        raise ValueError(f"README.md needs one {BEGIN} line and one {END} line after it")
    head, rest = readme.split(BEGIN)
    _, tail = rest.split(END)
    return f"{head}{BEGIN}\n{md}{END}{tail}"


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    g = ap.add_mutually_exclusive_group(required=True)
    g.add_argument("--write", action="store_true", help="write docs/ANSWER.md and the README's table")
    g.add_argument("--check", action="store_true", help="exit 1 if either differs from a fresh computation")
    args = ap.parse_args()
    from twin.io import write_text

    md = table()
    want_doc = TITLE + md
    readme = README.read_text(encoding="utf-8")
    try:
        want_readme = readme_with(readme, md)
    except ValueError as exc:
        print(f"answer_table: {exc}", file=sys.stderr)
        return 2
    if args.check:
        stale = [p.name for p, want in ((ANSWER_MD, want_doc), (README, want_readme))
                 if not p.is_file() or p.read_text(encoding="utf-8") != want]
        print(md)
        if stale:
            print(f"stale: {', '.join(stale)} (python benchmarks/answer_table.py --write)", file=sys.stderr)
            return 1
        print("docs/ANSWER.md and the README's table are current")
        return 0
    write_text(ANSWER_MD, want_doc)
    write_text(README, want_readme)
    print(md)
    print(f"written: {ANSWER_MD.relative_to(ROOT)}, the README's table")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
