"""Regenerate the configuration key tables in docs/ from the engine's schema.

    python scripts/config_docs.py          # rewrite the stale tables
    python scripts/config_docs.py --check  # only report them (exit 1)

The tables sit between ``<!-- config-keys:...:begin/end -->`` markers
(:mod:`relnav.schema_doc`); ``tests/test_schema_docs.py`` fails while they
differ from the schema.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from relnav.schema_doc import refresh

DOCS = Path(__file__).resolve().parents[1] / "docs"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--docs", type=Path, default=DOCS, help="the docs folder")
    parser.add_argument(
        "--check", action="store_true", help="only report the files that differ (exit 1)"
    )
    args = parser.parse_args(argv)
    stale = refresh(args.docs, check=args.check)
    for path in stale:
        print(f"{path}: {'differs from' if args.check else 'regenerated from'} the schema")
    return 1 if stale and args.check else 0


if __name__ == "__main__":
    sys.exit(main())
