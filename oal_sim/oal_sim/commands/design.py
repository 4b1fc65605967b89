"""`oal design`: a gait designed over random arenas of one type (CMA-ES, the simulator in the loop),
tested on other seeds against library gaits, optionally written into a gait library."""

from __future__ import annotations

import argparse
import json
import sys

from oal_description.commands.cluster_args import add_cluster_args, cluster_from_args


def _seeds(text: str) -> tuple[int, ...]:
    """'A:B' (A .. B-1) or 'a,b,c'."""
    try:
        if ":" in text:
            a, b = text.split(":")
            return tuple(range(int(a), int(b)))
        return tuple(int(x) for x in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected seeds as A:B or a,b,c, got {text!r}") from None


def register(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    p = sub.add_parser(
        "design",
        help="design a gait over random arenas (sparse/dense posts) with the simulator in the loop",
        description="CMA-ES over Fourier gaits (3 harmonics, within the joint limits; the start phase is "
        "drawn per seed, so no phase is fixed) on the mean displacement per cycle over the design seeds "
        "(study seeds >= 1000: arena layout and start phase), each candidate a 3-cycle study trial per "
        "seed; then the best gait and the library gaits of --against on the test seeds (the study's "
        "seeds, 0..): mean, 95 %% bootstrap interval and paired differences. --write puts it into a gait "
        "library as NAME with these figures (docs/arena_design.md).",
    )
    p.add_argument("--arena", choices=("sparse_posts", "dense_posts"), default="sparse_posts")
    p.add_argument("--name", default=None, help="gait name (default arena_sparse / arena_dense)")
    p.add_argument("--start", default=None,
                   help="library gait the search starts from (default head_contact_left_ellipse on sparse, "
                        "travelling_wave on dense)")
    p.add_argument("--design-seeds", type=_seeds, default=_seeds("1000:1004"),
                   help="design seeds A:B or a,b (>= 1000; default 1000:1004)")
    p.add_argument("--test-seeds", type=_seeds, default=_seeds("0:50"),
                   help="test seeds A:B or a,b (< 1000; default 0:50)")
    p.add_argument("--against", default=None,
                   help="comma-separated library gaits to test against, or 'all' (every library gait but "
                        "NAME; default: "
                        "head_contact_left_ellipse and travelling_wave on sparse, travelling_wave on dense)")
    p.add_argument("--generations", type=int, default=6, help="CMA-ES generations (default 6)")
    p.add_argument("--popsize", type=int, default=8, help="CMA-ES population (default 8)")
    p.add_argument("--sigma0", type=float, default=0.12, help="initial CMA-ES step in rad (default 0.12)")
    p.add_argument("--cma-seed", type=int, default=21, help="CMA-ES seed (default 21)")
    p.add_argument("--cycles", type=int, default=3, help="gait cycles per trial (default 3)")
    p.add_argument("--steps-per-cycle", type=int, default=100,
                   help="simulation steps per cycle (default 100)")
    p.add_argument("--resamples", type=int, default=10_000, help="bootstrap resamples (default 10000)")
    add_cluster_args(p)
    p.add_argument("--write", metavar="FILE", help="put the gait into this gait library (e.g. "
                   "config/gaits/optimized.yaml)")
    p.add_argument("--out", metavar="FILE", help="write the gait-library entry (table, design and test "
                   "record) as JSON")
    p.add_argument("--reuse", metavar="FILE", help="an earlier --out file: its library gaits' per-seed "
                   "test values (same arena type, trial settings and gait definitions) are not run again")
    p.add_argument("--json", action="store_true", help="print the record as JSON")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from pathlib import Path

    from oal_description.cluster import ClusterError, runner
    from oal_gait.gaits.library import GaitLibraryError
    from oal_sim.design import (
        RECORD_ONLY,
        DesignError,
        DesignSettings,
        design,
        library_entry,
        reusable,
        test,
        write_entry,
    )
    from oal_sim.study import Settings

    if args.cycles < 1 or args.steps_per_cycle < 8 or args.resamples < 100:
        raise SystemExit("oal design: need --cycles >= 1, --steps-per-cycle >= 8, --resamples >= 100")
    workers, scheduler, progress = cluster_from_args(args, "oal design")
    dense = args.arena == "dense_posts"
    name = args.name or ("arena_dense" if dense else "arena_sparse")
    start = args.start or ("travelling_wave" if dense else "head_contact_left_ellipse")
    against = against_gaits(args.against, name, dense)
    trial = Settings(cycles=args.cycles, steps_per_cycle=args.steps_per_cycle, jobs=1, progress=False)
    settings = DesignSettings(
        arena=args.arena, start=start, design_seeds=args.design_seeds, generations=args.generations,
        popsize=args.popsize, sigma0=args.sigma0, cma_seed=args.cma_seed, trial=trial,
    )
    command = (
        f"oal design --arena {args.arena} --name {name} --start {start} --design-seeds "
        f"{_span(args.design_seeds)} --test-seeds {_span(args.test_seeds)} --generations {args.generations} "
        f"--popsize {args.popsize} --sigma0 {args.sigma0:g} --cma-seed {args.cma_seed} "
        f"--cycles {args.cycles} --steps-per-cycle {args.steps_per_cycle} --against {','.join(against)}"
    )
    try:
        known = None
        if args.reuse:
            try:
                earlier = json.loads(Path(args.reuse).read_text())["test"]
            except (OSError, ValueError, KeyError, TypeError) as exc:
                raise DesignError(f"--reuse {args.reuse}: not an `oal design --out` file ({exc})") from None
            known = reusable(earlier, args.arena, trial)
        with runner(workers, scheduler=scheduler, label="oal design") as pool:
            d = design(settings, pool, progress)
            result = test(name, d.table, args.arena, args.test_seeds, against, trial, pool,
                          resamples=args.resamples, progress=progress, known=known)
        entry = library_entry(name, d, result, command)
        if args.write:
            write_entry(Path(args.write), entry)
    except (DesignError, ClusterError, GaitLibraryError) as exc:
        print(f"oal design: {exc}", file=sys.stderr)
        return 2
    record = {"name": name, "command": command, **entry["evaluation"]}
    if args.out:
        Path(args.out).parent.mkdir(parents=True, exist_ok=True)
        # the library entry, as --write puts it, and the per-seed test values (for --reuse)
        extra = {k: v for k, v in result.items() if k in RECORD_ONLY}
        Path(args.out).write_text(json.dumps({**entry, "test": {"arena": args.arena, **extra}}, indent=2))
    if args.json:
        print(json.dumps(record, indent=2))
    else:
        print(f"{name}: design mean {d.design_mean_bl:+.4f} BL per cycle on "
              f"{len(settings.design_seeds)} design seeds (start gait {start}: {_fmt(d.start_mean_bl)}); "
              f"{d.evaluations} candidates, {d.infeasible} infeasible")
        print(f"test on {len(args.test_seeds)} seeds of {args.arena}: {result['mean_bl']:+.4f} BL per "
              f"cycle [{result['ci95'][0]:+.4f}, {result['ci95'][1]:+.4f}], {result['jams']} failed")
        for g, v in result["against"].items():
            print(f"  vs {g}: {v['mean_bl']:+.4f}; difference {v['difference_bl']:+.4f} "
                  f"[{v['difference_ci95'][0]:+.4f}, {v['difference_ci95'][1]:+.4f}] "
                  f"{'above' if v['beats'] else 'NOT above'}")
        if args.write:
            print(f"written into {args.write} as {name}")
    return 0


def against_gaits(spec: str | None, name: str, dense: bool) -> list[str]:
    """The library gaits of ``--against``: 'all' is every library gait but the one designed (the
    other arena gaits included), else the comma-separated names, else the arena type's default."""
    from oal_gait.gaits.library import load_gaits

    if spec == "all":
        return [g for g in load_gaits() if g != name]
    if spec:
        return [g.strip() for g in spec.split(",") if g.strip()]
    return ["travelling_wave"] if dense else ["head_contact_left_ellipse", "travelling_wave"]


def _fmt(x: float | None) -> str:
    return "failed" if x is None else f"{x:+.4f}"


def _span(seeds: tuple[int, ...]) -> str:
    if len(seeds) > 1 and seeds == tuple(range(seeds[0], seeds[-1] + 1)):
        return f"{seeds[0]}:{seeds[-1] + 1}"
    return ",".join(str(k) for k in seeds)
