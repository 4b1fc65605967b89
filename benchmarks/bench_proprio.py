"""Benchmark of proprioceptive perception (issue 20): wall time of ProprioPerception.update() per joint_states
message against 10 ms.

The joint states are those of an open-loop trial (head_contact_left_ellipse, 4 s period, 25 Hz, the
half-period ramp and one cycle) in seeded sparse and dense post arenas, read as the driver gives them
(positions in ticks, the present load through the AX-12A register model of config/servo_load.yaml).
Every update is timed: the free-ground solve, the force signatures, the fits and the tracker. The load
average is printed: the machine is shared, the wall time grows with it; process time shows the call's own
CPU.

Usage: .venv/bin/python benchmarks/bench_proprio.py [--seeds N]
"""

from __future__ import annotations

import argparse
import os
import statistics
import time

import numpy as np

from oal_control.perception.proprio import ProprioPerception
from oal_description.arena import load_arena
from oal_description.robot import load_robot
from oal_driver.mock.load_register import LoadRegisterModel, load_noise
from oal_driver.protocol.units import RAD_PER_TICK
from oal_gait.gaits.library import find_gait
from oal_sim.world import ShapeDrive, World, simulate_gait

TARGET_MS = 10.0


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=1)
    args = ap.parse_args()
    robot = load_robot()
    period = 4.0
    rows = []
    for arena_name in ("sparse_posts", "dense_posts"):
        wall, cpu = [], []
        for seed in range(2001, 2001 + args.seeds):
            arena = load_arena(arena_name, robot, seed=seed)
            world = World(robot, arena, start_pose=arena.start_pose)
            drive = ShapeDrive(find_gait("head_contact_left_ellipse").evaluator(), period, 1.0, 0.5 * period)
            rec = simulate_gait(world, drive, 1, 100, exact_clearance=False)
            assert rec.joint_torque is not None
            loads = LoadRegisterModel.for_robot(robot, load_noise(), seed=seed)
            pp = ProprioPerception(robot)
            for k in range(len(rec.contacts)):
                t = float(rec.t[k + 1])
                goal = drive.angles(np.array(t))
                position = np.rint(rec.r[k + 1] / RAD_PER_TICK) * RAD_PER_TICK
                load = loads.effort_nm(rec.joint_torque[k], robot.actuator.torque_limit)
                w0, c0 = time.perf_counter(), time.process_time()
                pp.update(t, goal, position, load)
                wall.append(1e3 * (time.perf_counter() - w0))
                cpu.append(1e3 * (time.process_time() - c0))
        rows.append((arena_name, len(wall), statistics.median(wall), float(np.percentile(wall, 90)),
                     max(wall), statistics.median(cpu), float(np.percentile(cpu, 90))))
    load = os.getloadavg()[0]
    print(f"proprioceptive perception benchmark (load average {load:.1f} on {os.cpu_count()} cores); target "
          f"update() < {TARGET_MS:.0f} ms per joint_states message")
    print(f"{'arena':14s} {'n':>4s} {'wall med ms':>12s} {'p90':>7s} {'max':>7s} {'CPU med':>8s} "
          f"{'p90':>7s}  ratio wall p90/target")
    for name, n, med, p90, mx, cmed, cp90 in rows:
        print(f"{name:14s} {n:4d} {med:12.2f} {p90:7.2f} {mx:7.2f} {cmed:8.2f} {cp90:7.2f}  "
              f"{p90 / TARGET_MS:.3f}")
    return 0 if all(r[3] < TARGET_MS for r in rows) else 1


if __name__ == "__main__":
    raise SystemExit(main())
