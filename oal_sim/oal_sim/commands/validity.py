"""`oal validity`: the period from which each gait's quasi-static motion holds in dynamics (MuJoCo)."""

from __future__ import annotations

import argparse
import json
import sys

#: the committed table and the command that writes it (stored with each gait by --write)
TABLE = "config/gaits/validity.md"
WRITE_COMMAND = "oal validity --write --jobs 2"


def register(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    p = sub.add_parser(
        "validity",
        help="quasi-static vs MuJoCo per gait and period: min_period_s of every gait",
        description="Run every gait of the gait tables (or --gaits) in its design scenario (its post with "
        "--post-at for the gaits designed against one, single_post for the head-contact "
        "ellipses, free ground otherwise) on both engines at each period, and report "
        "displacement and turn per cycle side by side. A period agrees when they differ by "
        "<= 0.02 BL and <= 0.05 rad per cycle; min_period_s is the shortest period from which "
        "every longer tested period agrees. --write stores it with each gait "
        "(config/gaits/*.yaml `validity`) and writes the table to " + TABLE + "; --write --gaits A B "
        "measures only those gaits and merges their rows into the table (the others' rows and "
        "entries untouched).",
    )
    p.add_argument("--gaits", nargs="+", help="gait names (default: every gait of config/gaits)")
    p.add_argument("--periods", nargs="+", type=float, default=None, help="periods in s (default 2 4 8 16)")
    p.add_argument("--jobs", type=int, default=1, help="worker processes (default 1)")
    p.add_argument("--out", help="write the markdown table here")
    p.add_argument(
        "--write",
        action="store_true",
        help=f"store min_period_s with every gait (or those of --gaits; default periods) and write "
        f"{TABLE} (with --gaits: their rows merged into it)",
    )
    p.add_argument("--json", action="store_true", help="print the rows as JSON")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from oal_description.configdir import config_dir
    from oal_gait.gaits.library import GaitLibraryError, find_gait, load_gaits
    from oal_sim.validity import (
        PERIODS_S,
        markdown,
        merge,
        min_period,
        parse_table,
        validity_rows,
        write_validity,
    )

    if args.write and args.periods:
        raise SystemExit("oal validity: --write measures at the default periods; drop --periods")
    if args.jobs < 1:
        raise SystemExit(f"oal validity: --jobs must be >= 1, got {args.jobs}")
    if args.gaits and len(set(args.gaits)) < len(args.gaits):
        raise SystemExit(f"oal validity: --gaits names a gait twice: {' '.join(args.gaits)}")
    try:
        gaits = [find_gait(n) for n in args.gaits] if args.gaits else list(load_gaits().values())
    except GaitLibraryError as exc:
        raise SystemExit(f"oal validity: {exc}") from None
    periods = tuple(args.periods) if args.periods else PERIODS_S
    table_path = config_dir().parent / TABLE
    command = "oal validity " + " ".join(sys.argv[2:])
    if args.write:
        command = WRITE_COMMAND
        if args.gaits:
            command = "oal validity --write --gaits " + " ".join(args.gaits) + (
                f" --jobs {args.jobs}" if args.jobs > 1 else "")
            try:  # before the trials: a table that cannot take the rows is refused up front
                old = table_path.read_text()
                parse_table(old, TABLE)
            except (OSError, ValueError) as exc:
                raise SystemExit(f"oal validity: {exc}") from None
    try:
        rows = validity_rows(gaits, periods, jobs=args.jobs)
    except ValueError as exc:
        raise SystemExit(f"oal validity: {exc}") from None
    table = markdown(rows, command)
    if args.out:
        from pathlib import Path

        Path(args.out).write_text(table)
    if args.write:
        table_path.write_text(merge(old, rows, command, TABLE) if args.gaits else table)
        mins = {g.name: min_period([r for r in rows if r.gait == g.name]) for g in gaits}
        for path in write_validity(gaits, mins, TABLE, command):
            print(f"wrote validity into {path}")
        print(f"wrote {table_path}" + (f" (rows of {', '.join(args.gaits)} merged)" if args.gaits else ""))
    if args.json:
        print(json.dumps([r.to_dict() for r in rows], indent=2))
    elif not args.write:
        print(table, end="")
    return 0
