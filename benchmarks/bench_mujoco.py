"""Benchmark of the MuJoCo engine (issue 22): speed as real-time factor, agreement with quasi-static per case.

Cases (both engines, the same drive, oal_sim.engines.run_trial, no per-state exact clearance):
free ground (travelling_wave at 4 s, sparse_ellipse at 8 s: their valid periods), parallel walls
(travelling_wave, 4 s), one post (refined_link1_left with its --post-at 1:left at 16 s, its valid
period), and the demo's trial among sparse posts (head_contact_left_ellipse, 8 s). Each: a
half-period ramp and one cycle (the post case: one cycle from rest). Figures: forward displacement
(BL) and turn (rad) of the cycle in each engine, their difference (relative on free ground: the
target is 3 %), and MuJoCo's real-time factor = simulated s / wall s and / CPU s (process time),
best of --repeat runs. Target: >= 2x real time on free ground with agreement kept. On this shared
machine the wall time grows with the load average (printed); the CPU figure is the engine's own.
A sweep of the engine's settings (time step, ground spheres, noslip iterations) on free ground
shows what each costs in agreement (--sweep).

Usage: .venv/bin/python benchmarks/bench_mujoco.py [--repeat N] [--sweep]
"""

from __future__ import annotations

import argparse
import os
import time
from dataclasses import dataclass

import numpy as np

from oal_description.arena import Arena, load_arena
from oal_description.mjcf import MjcfOptions
from oal_description.robot import Robot, load_robot
from oal_gait.gaits.library import find_gait
from oal_sim.engines import run_trial
from oal_sim.mujoco_world import MujocoWorld, simulate_gait_mujoco
from oal_sim.post_at import contact_phase, parse_post_at, post_at_arena
from oal_sim.world import ShapeDrive

TARGET_RTF = 2.0
TARGET_FREE_REL = 0.03


@dataclass(frozen=True)
class Case:
    name: str
    gait: str
    period_s: float
    arena: str | None = None
    post_at: str | None = None


CASES = (
    Case("free: travelling_wave", "travelling_wave", 4.0, arena="free"),
    Case("free: sparse_ellipse", "sparse_ellipse", 8.0, arena="free"),
    Case("parallel walls: travelling_wave", "travelling_wave", 4.0, arena="parallel_walls"),
    Case("one post: refined_link1_left", "refined_link1_left", 16.0, post_at="1:left"),
    Case("sparse posts: head_contact_left_ellipse", "head_contact_left_ellipse", 8.0, arena="sparse_posts"),
)


def scenario(robot: Robot, case: Case) -> tuple[Arena, ShapeDrive, float]:
    g = find_gait(case.gait)
    if case.post_at:
        post = parse_post_at(case.post_at, len(robot.yaw_joints) + 1)
        phase = contact_phase(post, g.prediction)
        return (
            post_at_arena(robot, post, g.evaluator().joint_angles(phase)),
            ShapeDrive(g.evaluator(), case.period_s, 1.0, 0.0),
            phase,
        )
    assert case.arena is not None
    return (
        load_arena(case.arena, robot),
        ShapeDrive(g.evaluator(), case.period_s, 1.0, 0.5 * case.period_s),
        0.0,
    )


def motion(robot: Robot, rec: object) -> tuple[float, float]:
    d = rec.displacement_per_cycle()[0]  # type: ignore[attr-defined]
    return float(d[0] / robot.body_length_m), float(d[2])


def timed_mujoco(
    robot: Robot, arena: Arena, drive: ShapeDrive, phase: float, options: MjcfOptions | None = None
) -> tuple[object, float, float, float]:
    t_start = (-drive.ramp_s if drive.ramp_s > 0 else 0.0) + phase * drive.period_s
    world = MujocoWorld(robot, arena, r0=drive.angles(np.array(t_start)), options=options)
    w0, c0 = time.perf_counter(), time.process_time()
    rec = simulate_gait_mujoco(world, drive, 1, 100, exact_clearance=False, start_phase=phase)
    wall, cpu = time.perf_counter() - w0, time.process_time() - c0
    sim = float(rec.t[-1] - rec.t[0])
    return rec, sim, wall, cpu


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--repeat", type=int, default=2, help="MuJoCo runs per case (best is kept)")
    ap.add_argument("--sweep", action="store_true", help="also sweep the engine's settings on free ground")
    args = ap.parse_args()
    robot = load_robot()
    print(f"load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores; MuJoCo settings {MjcfOptions()}")
    print(
        f"{'case':<42} {'T s':>4} {'QS fwd':>8} {'MJ fwd':>8} {'d fwd':>8} {'QS turn':>8} {'MJ turn':>8} "
        f"{'rtf wall':>8} {'rtf cpu':>8}  agreement"
    )
    ok = True
    for case in CASES:
        arena, drive, phase = scenario(robot, case)
        qs = motion(
            robot, run_trial("quasistatic", robot, arena, drive, 1, start_phase=phase, exact_clearance=False)
        )
        best_wall = best_cpu = 0.0
        mj = (0.0, 0.0)
        for _ in range(max(1, args.repeat)):
            rec, sim, wall, cpu = timed_mujoco(robot, arena, drive, phase)
            mj = motion(robot, rec)
            best_wall, best_cpu = max(best_wall, sim / wall), max(best_cpu, sim / cpu)
        d_fwd, d_turn = mj[0] - qs[0], mj[1] - qs[1]
        if case.arena == "free":
            rel = d_fwd / qs[0]
            verdict = f"{rel:+.1%} of QS (target {TARGET_FREE_REL:.0%})"
            ok &= abs(rel) <= TARGET_FREE_REL and best_cpu >= TARGET_RTF
        else:
            verdict = (
                f"{'within' if abs(d_fwd) <= 0.02 and abs(d_turn) <= 0.05 else 'OUTSIDE'} 0.02 BL / 0.05 rad"
            )
        print(
            f"{case.name:<42} {case.period_s:>4g} {qs[0]:>+8.4f} {mj[0]:>+8.4f} {d_fwd:>+8.4f} "
            f"{qs[1]:>+8.3f} "
            f"{mj[1]:>+8.3f} {best_wall:>7.1f}x {best_cpu:>7.1f}x  {verdict}",
            flush=True,
        )
    if args.sweep:
        print("\nsettings sweep, free ground travelling_wave 4 s (QS figure in the first table):")
        case = CASES[0]
        arena, drive, phase = scenario(robot, case)
        for change in (
            {},
            {"timestep_s": 5e-4},
            {"timestep_s": 2e-3},
            {"spheres_per_link": 2},
            {"spheres_per_link": 5},
            {"noslip_iterations": 2},
            {"noslip_iterations": 50},
            {"friction_damping": 1.0},
            {"friction_damping": 3.0},
        ):
            rec, sim, wall, cpu = timed_mujoco(robot, arena, drive, phase, MjcfOptions(**change))  # type: ignore[arg-type]
            print(
                f"  {str(change) or 'defaults':<32} fwd {motion(robot, rec)[0]:+.5f} BL  "
                f"rtf wall {sim / wall:5.1f}x cpu {sim / cpu:5.1f}x",
                flush=True,
            )
    print(
        f"targets (free ground within {TARGET_FREE_REL:.0%}, >= {TARGET_RTF:g}x real time of CPU): "
        f"{'met' if ok else 'NOT met'}"
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
