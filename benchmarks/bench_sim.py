"""Benchmark of the simulator (issues 9, 14): real-time factor of a 3-cycle trial in each arena.

A trial as `oal sim` runs it (no ROS) with the servo model on (robot.yaml's AX-12As: torque
limit, compliance, speed; one convex program per step, oal_sim.quasistatic): the paper's
sparse template (sparse_ellipse, config/gaits/paper.yaml) at a 4 s period, half-period ramp-in
and 3 cycles on dry friction, at 200 steps per cycle and at the default 100 of
`oal sim`/`oal study`, without the per-state exact clearance (the study's setting; `oal sim`
adds it). Real-time factor = simulated seconds / wall seconds, best (and median) of --repeat runs; the
target is 20x. The load average is printed: on a shared machine the wall time grows with it,
and the CPU seconds of the run (process time) show how much of the wall time was the trial's.
On a virtual machine whose neighbours share its caches the same run can take up to twice as
long at no load (seen here: 0.59 to 1.2 s for the dense trial): the cases run round robin,
so each samples the slow and the fast spells; the best of its runs is the machine's speed, the
median what a busy spell gives.
"solves" counts the step programs (Clarabel solves): a split step or a damped move through a
servo snap solves more than one, which is what makes the dense arena the slowest.

Usage: .venv/bin/python benchmarks/bench_sim.py [--repeat N] [--gait NAME]
"""

from __future__ import annotations

import argparse
import math
import os
import statistics
import time
from dataclasses import dataclass

from oal_description.arena import load_arena
from oal_description.robot import Robot, load_robot
from oal_gait.gaits.library import find_gait
from oal_sim.world import ShapeDrive, World, simulate_gait

ARENAS = ("free", "parallel_walls", "single_post", "sparse_posts", "dense_posts", "beyond_reach_posts")
TARGET = 20.0


@dataclass(frozen=True)
class Run:
    sim_s: float
    wall_s: float
    cpu_s: float
    solves: int
    yield_steps: int


def trial(robot: Robot, arena_name: str, gait: str, steps: int, servo: str = "ax12a") -> Run:
    arena = load_arena(arena_name, robot)
    drive = ShapeDrive(find_gait(gait).evaluator(), 4.0, 1.0, 2.0)
    world = World(robot, arena, "coulomb", servo=servo)
    t0, c0 = time.perf_counter(), time.process_time()
    rec = simulate_gait(world, drive, 3, steps, exact_clearance=False)
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    return Run(float(rec.t[-1] - rec.t[0]), wall, cpu, world.solves, rec.solver_counts.get("yield", 0))


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=5, help="runs per case: best and median (default 5)")
    ap.add_argument("--gait", default="sparse_ellipse", help="gait of the library (default sparse_ellipse)")
    ap.add_argument(
        "--servo", default="ax12a", choices=("ax12a", "rigid", "stiff"), help="joint model (default ax12a)"
    )
    args = ap.parse_args()
    robot = load_robot()
    print(
        f"3-cycle trial of {args.gait}, period 4 s + 2 s ramp (14 s simulated), dry friction, servo "
        f"{args.servo}; "
        f"target {TARGET:.0f}x; load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores"
    )
    print(
        f"{'arena':<20} {'steps/cycle':>11} {'sim s':>6} {'wall s':>7} {'CPU s':>6} {'RTF':>6} {'target':>6} "
        f"{'RTF/target':>10} {'median':>7} {'solves':>6} {'yield steps':>11}"
    )
    worst = math.inf
    cases = [(name, steps) for name in ARENAS for steps in (200, 100)]
    runs: dict[tuple[str, int], list[Run]] = {case: [] for case in cases}
    for _ in range(args.repeat):  # round robin: every case samples the machine's slow and fast spells alike
        for name, steps in cases:
            runs[(name, steps)].append(trial(robot, name, args.gait, steps, args.servo))
    for name, steps in cases:
        best = min(runs[(name, steps)], key=lambda r: r.wall_s)
        rtf = best.sim_s / best.wall_s
        median = best.sim_s / statistics.median(r.wall_s for r in runs[(name, steps)])
        if steps == 100:
            worst = min(worst, rtf)
        print(
            f"{name:<20} {steps:>11} {best.sim_s:>6.1f} {best.wall_s:>7.3f} {best.cpu_s:>6.3f} "
            f"{rtf:>5.1f}x {TARGET:>5.0f}x {rtf / TARGET:>10.2f} {median:>6.1f}x {best.solves:>6} "
            f"{best.yield_steps:>11}"
        )
    print(f"load average after the runs {os.getloadavg()[0]:.1f}")
    print(
        f"slowest arena at the default 100 steps/cycle: {worst:.1f}x real time "
        f"({'meets' if worst >= TARGET else 'below'} "
        f"the {TARGET:.0f}x target)"
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
