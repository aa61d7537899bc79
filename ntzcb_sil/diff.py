"""``ntzcb-sil diff BAG_A BAG_B``: compare two bags topic by topic (see :mod:`ntzcb_sil.bagdiff`).

Exit codes: 0 every compared topic matches within the tolerances, 1 a difference, 2 a bag is unreadable.
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from .bagdiff import Tolerance, diff_bags, differs, format_diff
from .bagread import UnfinishedBagError


def _field_tols(items: list[str]) -> dict[str, float]:
    out: dict[str, float] = {}
    for item in items:
        name, sep, value = item.partition("=")
        if not sep:
            raise ValueError(f"--field-atol {item!r}: expected FIELD=ATOL")
        out[name] = float(value)
    return out


def cmd_diff(args: argparse.Namespace) -> int:
    try:
        tol = Tolerance(atol=args.atol, rtol=args.rtol, exact=args.exact, field_atol=_field_tols(args.field_atol),
                        ignore=tuple(args.ignore))
        diffs = diff_bags(args.bag_a, args.bag_b, args.topics or None, tol)
    except (UnfinishedBagError, FileNotFoundError, ValueError) as e:
        print(f"ntzcb-sil diff: {e}")
        return 2
    print(f"A: {args.bag_a}\nB: {args.bag_b}")
    mode = "bit for bit" if tol.exact else f"atol {tol.atol:g}, rtol {tol.rtol:g}"
    print(f"tolerance: {mode}" + (f"; per field {tol.field_atol}" if tol.field_atol else ""))
    for line in format_diff(diffs, limit=args.limit):
        print(line)
    bad = differs(diffs, args.topics or None)
    print("DIFFERENT" if bad else "identical within tolerance")
    return 1 if bad else 0


def register(sub: Any) -> None:
    p = sub.add_parser("diff", help="compare two bags topic by topic with tolerances")
    p.add_argument("bag_a", type=Path)
    p.add_argument("bag_b", type=Path)
    p.add_argument("--topics", nargs="+", default=[], help="topics to compare (default: all in both)")
    p.add_argument("--atol", type=float, default=0.0, help="absolute tolerance of numeric fields")
    p.add_argument("--rtol", type=float, default=0.0, help="relative tolerance of numeric fields")
    p.add_argument("--field-atol", action="append", default=[], metavar="FIELD=ATOL",
                   help="absolute tolerance of one field, e.g. i_xb=1e-9 (repeatable)")
    p.add_argument("--exact", action="store_true", help="bit-for-bit comparison of floating-point values")
    p.add_argument("--ignore", action="append", default=[], metavar="FIELD",
                   help="do not compare FIELD (or TOPIC:FIELD), e.g. header.stamp.sec (repeatable)")
    p.add_argument("--limit", type=int, default=5, help="differing fields shown per topic")
    p.set_defaults(handler=cmd_diff)
