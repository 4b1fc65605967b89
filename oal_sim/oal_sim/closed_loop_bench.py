"""The closed-loop benchmark (issue 20, item 5): closed loop (lab, proprioceptive) against open-loop gaits.

Protocol: docs/closed-loop.md. Arena seeds are split: the design seeds (1..design_seeds) choose each
open-loop gait's best start phase and were the only ones used to tune the controller; the test seeds
(TEST_SEED_BASE + k, k < seeds) give every figure. Every trial starts straight at the arena's start
pose, ramps in over half a period and runs ``cycles`` cycles; the shorter horizons (3 cycles, as the
paper) are the first cycles of the same trials. Statistics: percentile bootstrap over seeds,
differences paired by seed (oal_sim.bootstrap).
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from dataclasses import asdict, dataclass
from functools import partial
from pathlib import Path
from typing import Any

import numpy as np

from oal_control.controller import PLANNERS, DecisionSettings
from oal_description.arena import load_arena
from oal_description.robot import load_robot
from oal_gait.gaits.library import find_gait
from oal_sim.bootstrap import RESAMPLES, Summary, paired_difference, summarize
from oal_sim.closed_loop import closed_loop_trial
from oal_sim.cluster import map_ordered
from oal_sim.study import REACH_BL, STUCK_LAST_CYCLE_BL, PhaseShifted
from oal_sim.world import ShapeDrive, TrialRecord, World, is_jam, simulate_gait

ARENAS = ("sparse_posts", "dense_posts", "beyond_reach_posts")
#: The open-loop gaits: the libraries' distinct gaits (head_contact_right_ellipse is the left one's
#: template, the same joint angles, so it is run once) without the lattice tables and the paper's sweeps;
#: with the gaits designed over arena distributions (issue 21, config/gaits/optimized.yaml).
OPEN_LOOP_GAITS = (
    "head_contact_left_ellipse",
    "refined_link1_left",
    "refined_link1_right",
    "refined_link2_left",
    "refined_link2_right",
    "refined_link3_left",
    "refined_link3_right",
    "travelling_wave",
    "sparse_ellipse",
    "arena_sparse",
    "arena_dense",
)
CONTROLLERS = ("lab", "proprioceptive")
START_PHASES = (0.0, 0.25, 0.5, 0.75)
TEST_SEED_BASE = 100  # test arena seeds 101, 102, ...
CONTROLLER_START_GAIT = "head_contact_left_ellipse"  # the controllers' first gait with --start fixed
START_RULES = ("best", "fixed")  # best: the best open-loop gait of the screening at its best phase


class BenchError(ValueError):
    """Bad benchmark input (seeds, cycles, horizons, a screening file); one line says what."""


@dataclass(frozen=True)
class BenchSettings:
    seeds: int = 50
    design_seeds: int = 4
    cycles: int = 10
    horizons: tuple[int, ...] = (3, 10)
    period_s: float = 16.0
    steps_per_cycle: int = 50
    screen_cycles: int = 3
    jobs: int = 2
    top: int = 0  # open-loop gaits per arena type kept for the test seeds (best on design seeds); 0 = all
    on: str = "test"  # "test" or "design": the seeds the evaluation runs on (design: tuning only)
    resamples: int = RESAMPLES
    arenas: tuple[str, ...] = ARENAS
    controllers: tuple[str, ...] = CONTROLLERS
    gaits: tuple[str, ...] = ()  # open-loop gaits evaluated (empty: the screening's, see top)
    lab_planner: str = "lookahead"  # the lab controller's planner (oal_control.controller.PLANNERS)
    proprio_planner: str = "atlas"  # the proprioceptive controller's planner
    start: str = "fixed"  # the controllers' first gait (START_RULES, controller_start)

    def __post_init__(self) -> None:
        if not self.arenas or any(a not in ARENAS for a in self.arenas):
            raise BenchError(f"arenas {self.arenas} must be among {', '.join(ARENAS)}")
        if self.seeds < 1 or self.design_seeds < 1:
            raise BenchError(f"need seeds >= 1 and design_seeds >= 1, got {self.seeds}, {self.design_seeds}")
        if not self.horizons or any(h < 1 or h > self.cycles for h in self.horizons):
            raise BenchError(f"horizons {self.horizons} must be in 1..cycles ({self.cycles})")
        if not self.controllers or any(c not in CONTROLLERS for c in self.controllers):
            raise BenchError(f"controllers {self.controllers} must be among {', '.join(CONTROLLERS)}")
        if any(g not in OPEN_LOOP_GAITS for g in self.gaits):
            raise BenchError(f"gaits {self.gaits} must be among {', '.join(OPEN_LOOP_GAITS)}")
        for name in ("lab_planner", "proprio_planner"):
            if getattr(self, name) not in PLANNERS:
                raise BenchError(f"{name} must be one of {', '.join(PLANNERS)}, got {getattr(self, name)!r}")
        if self.start not in START_RULES:
            raise BenchError(f"start must be one of {', '.join(START_RULES)}, got {self.start!r}")
        if self.on not in ("test", "design"):
            raise BenchError(f"'on' must be 'test' or 'design', got {self.on!r}")

    def arena_seeds(self) -> list[int]:
        if self.on == "design":
            return list(range(1, self.design_seeds + 1))
        return [TEST_SEED_BASE + 1 + k for k in range(self.seeds)]


@dataclass(frozen=True)
class Task:
    kind: str  # "open", "lab", "proprioceptive"
    gait: str  # open: the gait; closed: its start gait
    arena: str
    arena_seed: int
    phase: float
    cycles: int


def record_metrics(rec: TrialRecord, body_length: float) -> dict[str, Any]:
    """Per-cycle forward advance (BL) and jam flags (the world's jam rule applied to each cycle)."""
    d = rec.displacement_per_cycle()
    jam = []
    for k in range(rec.cycles):
        k0, k1 = rec.cycle_start_index(k), rec.cycle_start_index(k + 1)
        held = bool(rec.yielding is not None and rec.yielding[k0:k1].any())
        jam.append(is_jam(held, d[k], body_length))
    return {"forward_bl": (d[:, 0] / body_length).tolist(), "turn_rad": d[:, 2].tolist(), "jam": jam}


def run_task(task: Task, settings: BenchSettings) -> dict[str, Any]:
    """One trial's metrics (or its error, reported), with its CPU time."""
    c0 = time.process_time()
    robot = load_robot()
    arena = load_arena(task.arena, robot, seed=task.arena_seed)
    world = World(robot, arena)
    out: dict[str, Any] = asdict(task)
    try:
        if task.kind == "open":
            drive_gait = PhaseShifted(find_gait(task.gait).evaluator(), task.phase)
            drive = ShapeDrive(drive_gait, settings.period_s, 1.0, 0.5 * settings.period_s)
            rec = simulate_gait(world, drive, task.cycles, settings.steps_per_cycle, exact_clearance=False)
        else:
            planner = settings.lab_planner if task.kind == "lab" else settings.proprio_planner
            run = closed_loop_trial(robot, world, task.kind, task.gait, settings.period_s, task.cycles,
                                    settings.steps_per_cycle, task.phase,
                                    settings=DecisionSettings.for_planner(planner))
            rec = run.record
            out["planner"] = planner
            out["lookahead_solves"] = run.lookahead_solves
            out["decisions"] = len(run.decisions)
            out["reversals"] = sum(d.direction < 0 for d in run.decisions)
            out["decision_ms_max"] = max(run.decision_ms, default=0.0)
            out["fallback_steps"] = run.fallback_steps
        out.update(record_metrics(rec, robot.body_length_m))
    except Exception as exc:  # a failed solve is a reported result, not a crash of the benchmark
        out["error"] = f"{type(exc).__name__}: {exc}"
    out["cpu_s"] = time.process_time() - c0
    return out


# --------------------------------------------------------------------------- screening (design seeds)


def screen(settings: BenchSettings, gaits: Sequence[str] = OPEN_LOOP_GAITS) -> dict[str, Any]:
    """Each gait's mean over the design seeds at each start phase; its best phase per arena type."""
    tasks = [Task("open", g, a, s, p, settings.screen_cycles) for a in settings.arenas for g in gaits
             for p in START_PHASES for s in range(1, settings.design_seeds + 1)]
    rows = map_ordered(partial(run_task, settings=settings), tasks, workers=settings.jobs, label="screening")
    table: dict[str, dict[str, Any]] = {a: {} for a in settings.arenas}
    for a in settings.arenas:
        for g in gaits:
            means = {}
            for p in START_PHASES:
                vals = [float(np.mean(r["forward_bl"])) for r in rows
                        if r["arena"] == a and r["gait"] == g and r["phase"] == p and "error" not in r]
                means[str(p)] = float(np.mean(vals)) if vals else -math.inf
            best = max(START_PHASES, key=lambda p: means[str(p)])
            table[a][g] = {"best_phase": best, "mean_by_phase_bl": means}
    return {"design_seeds": list(range(1, settings.design_seeds + 1)), "cycles": settings.screen_cycles,
            "start_phases": list(START_PHASES), "table": table,
            "cpu_s": float(sum(r["cpu_s"] for r in rows)), "trials": len(rows)}


# --------------------------------------------------------------------------- evaluation


def _open_set(screening: dict[str, Any], arena: str, top: int) -> list[str]:
    table = screening["table"][arena]
    ranked = sorted(table, key=lambda g: -max(table[g]["mean_by_phase_bl"].values()))
    keep = ranked if top <= 0 else ranked[:top]
    if "travelling_wave" in table and "travelling_wave" not in keep:
        keep.append("travelling_wave")  # the dense-posts reference
    return keep


def _stats(vals: dict[int, float], resamples: int, salt: int) -> Summary | None:
    return summarize(list(vals.values()), resamples, salt) if vals else None


def _d(s: Summary | None) -> dict[str, object] | None:
    return s.to_dict() if s is not None else None


def controller_start(table: dict[str, Any], rule: str) -> tuple[str, float]:
    """The closed loop's first gait and phase in an arena type: "best", the open-loop gait that went
    furthest on the design seeds at its best phase (as a lab would start it); "fixed",
    CONTROLLER_START_GAIT at its best design phase."""
    if rule == "best":
        g = max(table, key=lambda n: max(table[n]["mean_by_phase_bl"].values()))
        return g, float(table[g]["best_phase"])
    return CONTROLLER_START_GAIT, float(table.get(CONTROLLER_START_GAIT, {"best_phase": 0.0})["best_phase"])


def evaluate(settings: BenchSettings, screening: dict[str, Any]) -> dict[str, Any]:
    seeds = settings.arena_seeds()
    tasks: list[Task] = []
    for a in settings.arenas:
        first, start = controller_start(screening["table"][a], settings.start)
        for g in settings.gaits or _open_set(screening, a, settings.top):
            phase = screening["table"][a][g]["best_phase"]
            tasks += [Task("open", g, a, s, phase, settings.cycles) for s in seeds]
        tasks += [Task(c, first, a, s, start, settings.cycles)
                  for c in settings.controllers for s in seeds]
    t0 = time.perf_counter()
    rows = map_ordered(partial(run_task, settings=settings), tasks, workers=settings.jobs, label="benchmark")
    wall = time.perf_counter() - t0
    return {"rows": rows, "wall_s": wall, "cpu_s": float(sum(r["cpu_s"] for r in rows)), "seeds": seeds}


def _name(r: dict[str, Any]) -> str:
    return f"closed_loop_{r['kind']}" if r["kind"] != "open" else str(r["gait"])


def judge(settings: BenchSettings, rows: Sequence[dict[str, Any]]) -> dict[str, Any]:
    """Per arena type and horizon: means, intervals, jam and stuck fractions, paired differences, targets."""
    out: dict[str, Any] = {}
    errors = [r for r in rows if "error" in r]
    good = [r for r in rows if "error" not in r]
    failed_seeds = {(r["arena"], r["arena_seed"]) for r in errors}
    salt = 0
    for a in sorted({r["arena"] for r in rows}, key=ARENAS.index):
        by: dict[str, dict[int, dict[str, Any]]] = {}
        for r in good:
            if r["arena"] == a and (a, r["arena_seed"]) not in failed_seeds:
                by.setdefault(_name(r), {})[r["arena_seed"]] = r
        per_h: dict[str, Any] = {}
        for h in settings.horizons:
            cfgs: dict[str, Any] = {}
            means: dict[str, dict[int, float]] = {}
            for name, rs in by.items():
                m = {k: float(np.mean(r["forward_bl"][:h])) for k, r in rs.items()}
                jam = {k: float(r["jam"][h - 1]) for k, r in rs.items()}
                stuck = {k: float(abs(r["forward_bl"][h - 1]) < STUCK_LAST_CYCLE_BL
                                  and sum(r["forward_bl"][:h]) < REACH_BL) for k, r in rs.items()}
                salt += 1
                means[name] = m
                cfgs[name] = {"mean_bl_per_cycle": _d(_stats(m, settings.resamples, salt)),
                              "jam_fraction": float(np.mean(list(jam.values()))) if jam else None,
                              "stuck_fraction": float(np.mean(list(stuck.values()))) if stuck else None}
            open_names = [n for n in cfgs if not n.startswith("closed_loop_")]
            best = max(open_names, key=lambda n: cfgs[n]["mean_bl_per_cycle"]["mean"]) if open_names else None
            entry: dict[str, Any] = {"configs": cfgs, "best_open_loop": best}
            for c in CONTROLLERS:
                name = f"closed_loop_{c}"
                if name not in means or best is None:
                    continue
                seeds_common = sorted(set(means[name]) & set(means[best]))
                diff = paired_difference([means[name][k] for k in seeds_common],
                                         [means[best][k] for k in seeds_common], settings.resamples, salt)
                res: dict[str, Any] = {"minus_best_open_loop": diff.to_dict()}
                b = cfgs[best]["mean_bl_per_cycle"]["mean"]
                mine = cfgs[name]["mean_bl_per_cycle"]["mean"]
                res["ratio_to_best_open_loop"] = mine / b if b > 0 else None
                if "travelling_wave" in means:
                    common = sorted(set(means[name]) & set(means["travelling_wave"]))
                    res["minus_travelling_wave"] = paired_difference(
                        [means[name][k] for k in common], [means["travelling_wave"][k] for k in common],
                        settings.resamples, salt + 1).to_dict()
                entry[name] = res
            entry["targets"] = _targets(a, entry, cfgs, best)
            per_h[str(h)] = entry
        out[a] = per_h
    return {"by_arena": out, "errors": errors}


def _targets(arena: str, entry: dict[str, Any], cfgs: dict[str, Any], best: str | None) -> dict[str, Any]:
    lab = entry.get("closed_loop_lab")
    if lab is None or best is None:
        return {}
    t: dict[str, Any] = {}
    jl, jb = cfgs["closed_loop_lab"]["jam_fraction"], cfgs[best]["jam_fraction"]
    t["jams_not_more_than_best_open_loop"] = bool(jl <= jb)
    if arena == "sparse_posts":
        ratio = lab["ratio_to_best_open_loop"]
        t["sparse_ratio_at_least_1.5"] = bool(ratio is not None and ratio >= 1.5)
        t["sparse_paired_interval_above_0"] = bool(lab["minus_best_open_loop"]["ci95"][0] > 0)
    elif arena == "dense_posts" and "minus_travelling_wave" in lab:
        ci = lab["minus_travelling_wave"]["ci95"]
        t["dense_not_below_travelling_wave"] = bool(ci[1] >= 0)
        t["dense_interval_lower_bound_at_least_0"] = bool(ci[0] >= 0)
    elif arena == "beyond_reach_posts":
        t["beyond_stuck_not_more_than_best_open_loop"] = bool(
            cfgs["closed_loop_lab"]["stuck_fraction"] <= cfgs[best]["stuck_fraction"])
    return t


def plot_bench(result: dict[str, Any], out: Path) -> None:
    """Bars of the mean displacement per cycle (95 % interval) per configuration, per arena and horizon."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    by = result["by_arena"]
    arenas = [a for a in ARENAS if a in by]
    horizons = list(next(iter(by.values())).keys())
    fig, axes = plt.subplots(len(horizons), len(arenas), figsize=(5 * len(arenas), 4 * len(horizons)),
                             squeeze=False)
    for i, h in enumerate(horizons):
        for j, a in enumerate(arenas):
            ax = axes[i][j]
            cfgs = by[a][h]["configs"]
            names = sorted(cfgs, key=lambda n: (not n.startswith("closed_loop_"), n))
            m = [cfgs[n]["mean_bl_per_cycle"]["mean"] for n in names]
            st = [cfgs[n]["mean_bl_per_cycle"] for n in names]
            lo = [s["mean"] - s["ci95"][0] for s in st]
            hi = [s["ci95"][1] - s["mean"] for s in st]
            colors = ["tab:red" if n.startswith("closed_loop_") else "tab:gray" for n in names]
            ax.bar(range(len(names)), m, yerr=[lo, hi], color=colors, capsize=3)
            ax.set_xticks(range(len(names)), [n.replace("closed_loop_", "CL ") for n in names], rotation=60,
                          ha="right", fontsize=7)
            ax.axhline(0.0, color="k", lw=0.5)
            ax.set_title(f"{a}, {h} cycles", fontsize=9)
            ax.set_ylabel("BL per cycle")
    fig.tight_layout()
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=110)
    plt.close(fig)
