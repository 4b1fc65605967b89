"""Benchmark of the continuous gait refinement (issues 13, 21): one gait per contact link and side.

For i0 = 1 (--all: 1, 2, 3; --both adds the right post) on the default robot, isotropic Coulomb
ground: ``refine`` with its defaults, as `oal optimize --i0 I --side S --refine` runs it (every
seed at 8 contact phases, then Nelder-Mead for a fixed number of evaluations at 400 steps per
cycle, no time cap). Reports wall and CPU seconds (this process: the search is one process),
objective evaluations, the ratio to issue 21's 60 s target, the refined forward displacement /
turn, and the table's figure for the same post (config/gaits/optimized.yaml's
``refined_link{i0}_{side}`` prediction) with the difference (target: within 0.01 BL). The
first call compiles the contact kernels (numba, cached on disk): a warm-up cycle is run before.

Usage: .venv/bin/python benchmarks/bench_refine.py [--all] [--both]
"""

from __future__ import annotations

import argparse
import os
import sys
import time

from oal_gait.gaits.library import find_gait
from oal_gait.obstacles.one_post import closed_cycle
from oal_gait.obstacles.refine import default_seeds, refine
from oal_gait.obstacles.reproduce import Settings, Study, robot_joint_limits

TARGET_S = 60.0
TOLERANCE_BL = 0.01


def main(argv: list[str]) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--all", action="store_true", help="posts on links 1, 2 and 3 (default: link 1)")
    ap.add_argument("--both", action="store_true", help="also the right post")
    args = ap.parse_args(argv)
    study = Study(Settings())
    model = study.model
    limit = float(robot_joint_limits(model.chain.n_joints).min())
    warm = default_seeds(model, limit, None)[0].gait.path()
    closed_cycle(model, warm, 1, "left", 0.0, n_steps=400, offset=study.post_offset)  # compile the kernels
    print(
        f"model: robot ({model.chain.n_links} links), serpenoid f_s = 0.5, {model.ground}; joint limit "
        f"{limit} rad; {os.cpu_count()} cores, load average {os.getloadavg()[0]:.1f}"
    )
    print(
        f"{'post':<10} {'wall s':>7} {'cpu s':>7} {'evals':>6} {'vs 60 s':>8} {'fwd BL':>8} {'turn':>7} "
        f"{'phase':>6} {'table BL':>9} {'diff BL':>8} {'cap hit':>7}"
    )
    ok = True
    for side in ("left", "right") if args.both else ("left",):
        for i0 in (1, 2, 3) if args.all else (1,):
            path = study.post(i0, side).optimum.path.shapes
            seeds = default_seeds(model, limit, path)
            w0, c0 = time.perf_counter(), time.process_time()
            r = refine(model, i0, side, limit, seeds, offset=study.post_offset)
            wall, cpu = time.perf_counter() - w0, time.process_time() - c0
            pred = find_gait(f"refined_link{i0}_{side}").prediction
            table = float(pred["forward_bl"]) if pred else float("nan")
            diff = r.cycle.forward_bl - table
            print(
                f"{side} i0={i0:<3} {wall:7.1f} {cpu:7.1f} {r.evaluations:6d} {wall / TARGET_S:7.2f}x "
                f"{r.cycle.forward_bl:+8.4f} {r.cycle.turn_rad:+7.3f} {r.cycle.contact_phase:6.3f} "
                f"{table:+9.4f} {diff:+8.4f} {'yes' if r.budget_hit else 'no':>7}"
            )
            ok &= wall < TARGET_S and abs(diff) <= TOLERANCE_BL and not r.budget_hit
    print(f"load average after: {os.getloadavg()[0]:.1f}")
    verdict = "yes" if ok else "NO"
    print(f"every gait under {TARGET_S:g} s and within {TOLERANCE_BL} BL of the table: {verdict}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
