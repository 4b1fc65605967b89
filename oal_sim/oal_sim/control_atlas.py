"""Build the controller's atlas of one-post outcomes (oal_control.atlas) on the quasi-static simulator.

Each cell is one cycle of a gait from its shape at an entry phase (no ramp, as `oal sim --post-at`),
the body frame at the origin heading +x, one post of the arenas' radius (0.03 BL) placed at a grid
point of the marker frame; the outcome is the marker frame's displacement over the cycle. The
cells are mapped over processes by oal_sim.cluster.map_ordered (one task per gait and phase).
"""

from __future__ import annotations

import datetime
import math
import subprocess
from dataclasses import dataclass
from functools import partial
from pathlib import Path

import numpy as np

from oal_control.atlas import CHANNELS, Atlas, marker_frame, to_frame
from oal_description.arena import Arena
from oal_description.chain import capsule_post_gaps
from oal_description.robot import load_robot
from oal_gait.gaits.library import find_gait
from oal_sim.cluster import map_ordered
from oal_sim.post_at import DEFAULT_RADIUS_BL
from oal_sim.world import ShapeDrive, World, simulate_gait

#: The atlas's candidate gaits: the designed one-post gaits both sides, the travelling wave.
ATLAS_GAITS = (
    "head_contact_left_ellipse",  # head_contact_right_ellipse is the same template (config/gaits)
    "refined_link1_left",
    "refined_link1_right",
    "refined_link2_left",
    "refined_link2_right",
    "travelling_wave",
)
#: Clearance (m) a grid post keeps from the body at the start; closer cells are NaN.
START_CLEARANCE_M = 0.002
#: A post farther than this (m) from every state of the free cycle is never touched: the free outcome
#: (the free motion satisfies the post's contact conditions, so it is the motion with the post too).
SWEEP_CLEARANCE_M = 0.005


@dataclass(frozen=True)
class AtlasGrid:
    gaits: tuple[str, ...] = ATLAS_GAITS
    phases: tuple[float, ...] = (0.0, 0.25, 0.5, 0.75)
    x_bl: tuple[float, ...] = tuple(round(-0.5 + 0.1 * i, 3) for i in range(12))
    y_bl: tuple[float, ...] = tuple(round(-0.35 + 0.1 * i, 3) for i in range(8))
    period_s: float = 16.0
    steps_per_cycle: int = 50


def _one_cycle(gait: str, phase: float, post_bl: tuple[float, float] | None, grid: AtlasGrid,
               sweep: np.ndarray | None = None) -> list[float]:
    """The outcome (CHANNELS) of one cycle with one post at post_bl (marker frame, BL), or NaNs.

    ``sweep``: (S, L, 2, 2) the free cycle's link segments (world); a post that stays farther than
    SWEEP_CLEARANCE_M from all of them is never touched, and the cycle is the free one (None is returned
    for the caller to copy it)."""
    robot = load_robot()
    bl = robot.body_length_m
    ev = find_gait(gait).evaluator()
    r0 = ev.joint_angles(phase)
    empty = Arena("free", "", np.zeros((0, 2)), DEFAULT_RADIUS_BL * bl, np.zeros((0, 2, 2)), (0.0, 0.0, 0.0))
    f0 = marker_frame(World(robot, empty, r0=r0).markers())
    posts = np.zeros((0, 2))
    if post_bl is not None:
        c, s = math.cos(f0[2]), math.sin(f0[2])
        px, py = post_bl[0] * bl, post_bl[1] * bl
        posts = np.array([[f0[0] + c * px - s * py, f0[1] + s * px + c * py]])
        if sweep is not None:
            a, b = sweep[:, :, 0].reshape(-1, 2), sweep[:, :, 1].reshape(-1, 2)
            gap = capsule_post_gaps(a, b, 0.5 * robot.width_m, posts, DEFAULT_RADIUS_BL * bl)[2]
            if gap.min() > SWEEP_CLEARANCE_M:
                return []
    arena = Arena("atlas_cell", "", posts, DEFAULT_RADIUS_BL * bl, np.zeros((0, 2, 2)), (0.0, 0.0, 0.0))
    world = World(robot, arena, r0=r0, start_tol_m=1.0)
    if post_bl is not None and world.min_clearance() < START_CLEARANCE_M:
        return [math.nan] * len(CHANNELS)
    rec = simulate_gait(world, ShapeDrive(ev, grid.period_s), 1, grid.steps_per_cycle, start_phase=phase)
    f1 = marker_frame(world.markers())
    d = to_frame(f0, f1[None, :2])[0] / bl
    turn = math.remainder(f1[2] - f0[2], 2 * math.pi)
    if post_bl is None and sweep is not None:  # the caller asked for the free cycle's sweep
        sweep[...] = np.stack(world_segments_of(world, rec.r, rec.pose), axis=2)
    return [float(d[0]), float(d[1]), turn, float(rec.jammed(bl))]


def world_segments_of(world: World, shapes: np.ndarray, poses: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(head ends, tail ends), each (S, L, 2), of the links at recorded shapes and body poses."""
    heads, tails = zip(*(world.world_segments(p, r) for p, r in zip(poses, shapes, strict=True)), strict=True)
    return np.array(heads), np.array(tails)


def _row(task: tuple[str, float], grid: AtlasGrid) -> list[list[float]]:
    """The free cycle, then every cell of one gait and entry phase (x major, y minor)."""
    gait, phase = task
    sweep = np.zeros((grid.steps_per_cycle + 1, len(load_robot().planar_link_lengths()), 2, 2))
    free = _one_cycle(gait, phase, None, grid, sweep)
    out = [free]
    for x in grid.x_bl:
        for y in grid.y_bl:
            cell = _one_cycle(gait, phase, (x, y), grid, sweep)
            out.append(cell if cell else list(free))
    return out


def git_commit() -> str:
    """The commit of the working tree this runs from (with '+dirty' when it has changes)."""
    root = Path(__file__).resolve().parents[2]
    try:
        head = subprocess.run(["git", "-C", str(root), "rev-parse", "HEAD"], capture_output=True, text=True,
                              check=True).stdout.strip()
        dirty = subprocess.run(["git", "-C", str(root), "status", "--porcelain", "--untracked-files=no"],
                               capture_output=True, text=True, check=True).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return "unknown (not a git checkout)"
    return head + ("+dirty" if dirty else "")


def build_atlas(grid: AtlasGrid, command: str, workers: int = 1) -> Atlas:
    """Every cell of the grid (and the free cycles), mapped over ``workers`` processes."""
    commit, started = git_commit(), datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds")
    tasks = [(g, p) for g in grid.gaits for p in grid.phases]
    rows = map_ordered(partial(_row, grid=grid), tasks, workers=workers, label="control atlas")
    ng, npp, nx, ny = len(grid.gaits), len(grid.phases), len(grid.x_bl), len(grid.y_bl)
    free = np.zeros((ng, npp, len(CHANNELS)))
    cells = np.zeros((ng, npp, nx, ny, len(CHANNELS)))
    it = iter(rows)
    for gi in range(ng):
        for pi in range(npp):
            row = next(it)
            free[gi, pi] = row[0]
            cells[gi, pi] = np.array(row[1:]).reshape(nx, ny, len(CHANNELS))
    provenance = {
        "command": command,
        "model": "oal_sim.world quasi-static (robot.yaml ax12a servos, coulomb ground), one post of radius "
                 f"{DEFAULT_RADIUS_BL} BL, one cycle from the gait's shape at the entry phase, no ramp, "
                 f"{grid.steps_per_cycle} steps per cycle, period {grid.period_s:g} s",
        "grid": f"{ng} gaits x phases {list(grid.phases)} x x_bl {grid.x_bl[0]}..{grid.x_bl[-1]} step 0.1 "
                f"x y_bl {grid.y_bl[0]}..{grid.y_bl[-1]} step 0.1 (marker frame)",
        "date": started,
        "git_commit": commit,
    }
    return Atlas(tuple(grid.gaits), np.array(grid.phases), np.array(grid.x_bl), np.array(grid.y_bl),
                 cells, free, provenance)
