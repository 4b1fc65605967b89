"""The simulator's two engines behind one call: quasi-static (oal_sim.world), MuJoCo (oal_sim.mujoco_world).

Both return a :class:`oal_sim.world.TrialRecord` on the same time grid, so every figure (the
summary, the study's metrics, the validity table) is computed once, in one place, for both.
MuJoCo is imported only when its engine is used.
"""

from __future__ import annotations

import numpy as np

from oal_description.arena import Arena
from oal_description.robot import Robot
from oal_sim.world import DEFAULT_COMPLIANCE_M_PER_N, ShapeDrive, TrialRecord, World, simulate_gait

#: the engines of `oal sim`, `oal mock-world` and the validity table; the first is the default
ENGINES = ("quasistatic", "mujoco")


class EngineError(ValueError):
    """An unknown engine, or an option the chosen engine does not have (the message says which)."""


def check_engine(name: str) -> str:
    """The engine name, or one clear error naming the allowed ones."""
    if name not in ENGINES:
        raise EngineError(f"unknown engine {name!r}; allowed: {', '.join(ENGINES)}")
    return name


def check_engine_args(
    engine: str,
    *,
    ground: str = "coulomb",
    servo: str = "ax12a",
    compliance: float | None = None,
    drag_ratio: float | None = None,
) -> None:
    """Refuse the quasi-static engine's options that the MuJoCo model does not have."""
    check_engine(engine)
    if engine != "mujoco":
        return
    if ground != "coulomb":
        raise EngineError(f"--engine mujoco has dry Coulomb ground only, not --ground {ground}")
    if servo != "ax12a":
        raise EngineError(f"--engine mujoco has robot.yaml's AX-12A servos only, not --servo {servo}")
    if compliance is not None:
        raise EngineError(
            "--compliance is the quasi-static engine's contact spring; MuJoCo has its own "
            "contact model (docs/mujoco.md)"
        )
    if drag_ratio is not None and drag_ratio != 1.0:
        raise EngineError(f"--engine mujoco has isotropic friction only, not --drag-ratio {drag_ratio}")


def run_trial(
    engine: str,
    robot: Robot,
    arena: Arena,
    drive: ShapeDrive,
    cycles: int,
    *,
    steps_per_cycle: int = 100,
    start_phase: float = 0.0,
    mocap_hz: float = 120.0,
    exact_clearance: bool = True,
) -> TrialRecord:
    """One batch trial of the drive in the arena on an engine (robot.yaml's servos, Coulomb ground).

    The body starts in the drive's shape at its first instant (the ramp's straight pose, or the
    gait's shape at ``start_phase`` without a ramp), at the arena's start pose.
    """
    check_engine(engine)
    period = drive.period_s
    t_start = (-drive.ramp_s if drive.ramp_s > 0 else 0.0) + start_phase * period
    r0 = drive.angles(np.array(t_start))
    if engine == "mujoco":
        from oal_sim.mujoco_world import MujocoWorld, simulate_gait_mujoco

        mjw = MujocoWorld(robot, arena, r0=r0)
        return simulate_gait_mujoco(
            mjw, drive, cycles, steps_per_cycle, mocap_hz, exact_clearance, start_phase
        )
    world = World(robot, arena, "coulomb", r0=r0, compliance_m_per_n=DEFAULT_COMPLIANCE_M_PER_N)
    return simulate_gait(world, drive, cycles, steps_per_cycle, mocap_hz, exact_clearance, start_phase)
