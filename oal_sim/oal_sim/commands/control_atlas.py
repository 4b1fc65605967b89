"""`oal control-atlas`: build the closed-loop controller's atlas of one-post outcomes (config/control)."""

from __future__ import annotations

import argparse


def register(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    p = sub.add_parser(
        "control-atlas", help="build the controller's atlas of one-post outcomes (quasi-static simulator)",
        description="Simulate one cycle of every atlas gait from each entry phase with one post at each grid "
                    "point around the body (oal_sim.control_atlas) and write the atlas with its provenance "
                    "(default config/control/atlas.json).")
    p.add_argument("--out", default=None, help="atlas file (default config/control/atlas.json)")
    p.add_argument("--jobs", type=int, default=1, help="worker processes (default 1)")
    p.add_argument("--steps-per-cycle", type=int, default=50, help="simulation steps per cycle (default 50)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    import shlex
    import sys
    import time
    from pathlib import Path

    from oal_control.atlas import ATLAS_FILE
    from oal_sim.control_atlas import AtlasGrid, build_atlas

    if args.jobs < 1:
        raise SystemExit(f"oal control-atlas: --jobs must be >= 1, got {args.jobs}")
    if args.steps_per_cycle < 8:
        raise SystemExit(f"oal control-atlas: --steps-per-cycle must be >= 8, got {args.steps_per_cycle}")
    out = Path(args.out) if args.out else ATLAS_FILE
    command = "oal " + " ".join(shlex.quote(a) for a in sys.argv[1:])
    t0 = time.perf_counter()
    atlas = build_atlas(AtlasGrid(steps_per_cycle=args.steps_per_cycle), command, args.jobs)
    atlas.save(out)
    print(f"wrote {out}: {atlas.cells.shape[:4]} cells in {time.perf_counter() - t0:.0f} s")
    return 0
