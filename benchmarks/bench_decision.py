"""Benchmark of the closed-loop decision (issue 20): wall time of Controller.decide() against 50 ms.

The body states are those of an open-loop trial (head_contact_left_ellipse, 16 s period, 3 cycles) in
seeded sparse and dense post arenas; at every cycle boundary (its decision points) the lab controller
(shipped atlas, config/control/atlas.json) is given the trial's marker midline and the gait state and
decides. Timed: decide() (the atlas look-up over every gait and entry phase, the recovery checks) and,
beside it, the lab perception update it needs first (on_midline: the chain fit to the markers). The
load average is printed: the machine is shared, the wall time grows with it; process time shows the
call's own CPU.

Usage: .venv/bin/python benchmarks/bench_decision.py [--seeds N]
"""

from __future__ import annotations

import argparse
import os
import statistics
import time

import numpy as np

from oal_control.atlas import load_atlas
from oal_control.controller import Controller, DecisionSettings
from oal_description.arena import load_arena
from oal_description.robot import load_robot
from oal_gait.gaits.library import find_gait
from oal_sim.world import ShapeDrive, World, simulate_gait

TARGET_MS = 50.0


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=3)
    args = ap.parse_args()
    robot = load_robot()
    atlas = load_atlas()
    period = 16.0
    rows = []
    for arena_name in ("sparse_posts", "dense_posts"):
        decide_ms, decide_cpu, midline_ms, midline_cpu = [], [], [], []
        for seed in range(1, args.seeds + 1):
            arena = load_arena(arena_name, robot, seed=seed)
            world = World(robot, arena)
            drive = ShapeDrive(find_gait("head_contact_left_ellipse").evaluator(), period, 1.0, 0.5 * period)
            rec = simulate_gait(world, drive, 3, 50, mocap_hz=4.0, exact_clearance=False)
            c = Controller(robot, DecisionSettings(), arena, "lab", atlas=atlas)
            for i, t in enumerate(rec.marker_t):
                if abs((t / period) - round(t / period)) > 1e-9:
                    continue  # the controller decides once per cycle (the first state sets its clock)
                cycle, phase = divmod(t / period, 1.0)
                w0, c0 = time.perf_counter(), time.process_time()
                c.on_midline(t, rec.markers[i], True)
                midline_ms.append(1e3 * (time.perf_counter() - w0))
                midline_cpu.append(1e3 * (time.process_time() - c0))
                first = c.status()["gait"] == ""
                w0, c0 = time.perf_counter(), time.process_time()
                c.on_gait_state(t, "head_contact_left_ellipse", int(cycle), phase, True)
                c.decide(t)  # every decision point is timed, whether it switches or keeps the gait
                if first:
                    continue  # the first state only sets the controller's clock
                decide_ms.append(1e3 * (time.perf_counter() - w0))
                decide_cpu.append(1e3 * (time.process_time() - c0))
        rows.append((arena_name, len(decide_ms), statistics.median(decide_ms), max(decide_ms),
                     statistics.median(decide_cpu), max(decide_cpu), statistics.median(midline_ms),
                     statistics.median(midline_cpu)))
    load = os.getloadavg()[0]
    print(f"decision benchmark (load average {load:.1f} on {os.cpu_count()} cores); target decide() < "
          f"{TARGET_MS:.0f} ms")
    print(f"{'arena':14s} {'n':>4s} {'decide wall med ms':>19s} {'max':>7s} {'CPU med':>8s} {'max':>7s} "
          f"{'midline wall med':>17s} {'CPU med':>8s}  ratio wall max/target")
    for name, n, med, mx, cpu, cmx, mmed, mcpu in rows:
        print(f"{name:14s} {n:4d} {med:19.2f} {mx:7.2f} {cpu:8.2f} {cmx:7.2f} {mmed:17.2f} {mcpu:8.2f}  "
              f"{mx / TARGET_MS:.3f}")
    return 0 if all(r[3] < TARGET_MS for r in rows) and np.isfinite(load) else 1


if __name__ == "__main__":
    raise SystemExit(main())
