"""The options every long `oal` command shares for where its tasks run (oal_description/cluster.py):
``--workers N`` (``--jobs`` is an alias), ``--scheduler ADDRESS``, ``--quiet``. Not a subcommand."""

from __future__ import annotations

import argparse
import os


def add_cluster_args(p: argparse.ArgumentParser, default_workers: int | None = None) -> None:
    """Add --workers/--jobs, --scheduler and --quiet to a subcommand's parser."""
    n = default_workers if default_workers is not None else (os.cpu_count() or 1)
    p.add_argument(
        "--workers",
        "--jobs",
        dest="workers",
        type=int,
        default=n,
        help="Dask worker processes of a local cluster on this machine (1: in this process, no "
        "cluster; default %(default)s); --jobs is the same option",
    )
    p.add_argument(
        "--scheduler",
        metavar="ADDRESS",
        default=None,
        help="run on the existing Dask cluster whose scheduler is at ADDRESS (tcp://HOST:PORT) "
        "instead of a local cluster (its workers are its own; README: starting one by hand or on SLURM)",
    )
    p.add_argument("--quiet", action="store_true", help="no progress bar (it goes to stderr, on a terminal)")


def cluster_from_args(args: argparse.Namespace, command: str) -> tuple[int, str | None, bool | None]:
    """(workers, scheduler, progress) of the parsed options; a bad worker count is one clear exit."""
    if args.workers < 1:
        raise SystemExit(f"{command}: --workers must be an integer >= 1, got {args.workers}")
    scheduler = args.scheduler.strip() if args.scheduler else None
    return args.workers, scheduler or None, (False if args.quiet else None)
