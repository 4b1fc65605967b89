"""The paper's robophysical trends, re-run on the simulator over seeds (paper Sec. "Results").

Studies, seeds and statistics: docs/simulator.md.
"""

from __future__ import annotations

import math
import os
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field
from functools import partial
from pathlib import Path
from typing import Any

import numpy as np

from oal_description.arena import load_arena
from oal_description.robot import load_robot
from oal_gait.gaits.library import find_gait
from oal_gait.gaits.min_period import FALLBACK_PERIOD_S, default_period
from oal_sim.bootstrap import RESAMPLES, Summary, interval_overlaps, paired_difference, summarize
from oal_sim.cluster import map_ordered
from oal_sim.lcp import ContactSolveError
from oal_sim.world import ShapeDrive, World, simulate_gait

WALLS_FS = [
    ("travelling_wave_fs0p25", 0.25),
    ("travelling_wave_fs0p50", 0.5),
    ("travelling_wave_fs0p75", 0.75),
    ("travelling_wave_fs1p00", 1.0),
    ("travelling_wave_fs1p25", 1.25),
    ("travelling_wave_fs1p50", 1.5),
]
PHI_SWEEP = [
    ("ellipse_phi0_theta45", 0.0),
    ("ellipse_phi22p5_theta45", 22.5),
    ("ellipse_phi45_theta45", 45.0),
    ("ellipse_phi67p5_theta45", 67.5),
    ("ellipse_phi90_theta45", 90.0),
]
THETA_SWEEP = [
    ("ellipse_phi45_theta0", 0.0),
    ("ellipse_phi45_theta22p5", 22.5),
    ("ellipse_phi45_theta45", 45.0),
    ("ellipse_phi45_theta67p5", 67.5),
    ("ellipse_phi45_theta81", 81.0),
    ("ellipse_phi45_theta90", 90.0),
    ("ellipse_phi45_theta126", 126.0),
]
STUDY_IDS = (
    "walls_fs",
    "sparse_phi",
    "sparse_theta",
    "dense_phi",
    "sparse_contact",
    "interaction_displacement",
    "beyond_reach",
)
SEED_BASE = 14  # root of the per-seed conditions (start phase, start offset)
PAPER_D_BL = (0.15, 0.03)  # paper Fig. "Minimal obstacle spacing": D = 0.15 +- 0.03 BL
STUCK_LAST_CYCLE_BL = 0.02
REACH_BL = 0.35
DISPLACEMENT = "mean_displacement_per_cycle_bl"


class StudyError(ValueError):
    """Bad study request (unknown id, seed count, workers)."""


@dataclass(frozen=True)
class Settings:
    """How each trial is run (the paper's protocol where it has one) and where: ``jobs`` Dask
    workers on this machine (1: in this process), or the cluster at ``scheduler``."""

    cycles: int = 3
    #: None: each gait at its valid period (oal_gait.gaits.min_period.default_period: its measured
    #: min_period_s, at least 4 s); the quasi-static motion itself does not depend on it
    period_s: float | None = None
    steps_per_cycle: int = 100
    ground: str = "coulomb"
    jobs: int = field(default_factory=lambda: os.cpu_count() or 1)  # workers (processes of one thread)
    resamples: int = RESAMPLES
    scheduler: str | None = None  # address of an existing Dask scheduler (None: a local cluster)
    progress: bool | None = None  # progress bar on stderr (None: when it is a terminal)


@dataclass(frozen=True)
class TrialSpec:
    """One trial: a gait in an arena under the conditions of one seed."""

    gait: str
    arena: str
    seed: int  # study seed index k
    arena_seed: int | None  # layout seed of a random arena (None: the file's deterministic layout)
    start_phase: float  # gait phase (cycles) the ramp leads into
    start_offset: tuple[float, float] = (0.0, 0.0)  # lateral (BL) and heading (rad) offset of the start


def seed_conditions(k: int, random_arena: bool) -> tuple[int | None, float, tuple[float, float]]:
    """(arena seed, start phase, start offset) of study seed k (the same for every gait)."""
    rng = np.random.default_rng([SEED_BASE, k])
    phase = float(rng.uniform(0.0, 1.0))
    if random_arena:
        return k + 1, phase, (0.0, 0.0)
    return None, phase, (float(rng.uniform(-0.02, 0.02)), float(rng.uniform(-0.05, 0.05)))


def trial_specs(gaits: Sequence[str], arena: str, seeds: int, random_arena: bool) -> list[TrialSpec]:
    out = []
    for g in gaits:
        for k in range(seeds):
            a_seed, phase, off = seed_conditions(k, random_arena)
            out.append(TrialSpec(g, arena, k, a_seed, phase, off))
    return out


class PhaseShifted:
    """A gait evaluator started at another phase: joint angles at phase p are the gait's at p + shift."""

    def __init__(self, evaluator: Any, shift: float) -> None:
        self.evaluator = evaluator
        self.shift = float(shift)

    def joint_angles(self, phase: np.ndarray | float) -> np.ndarray:
        return np.asarray(self.evaluator.joint_angles(np.asarray(phase, dtype=float) + self.shift))

    def joint_rates(self, phase: np.ndarray | float) -> np.ndarray:
        return np.asarray(self.evaluator.joint_rates(np.asarray(phase, dtype=float) + self.shift))


def run_trial(spec: TrialSpec, settings: Settings, evaluator: Any | None = None) -> dict[str, Any]:
    """One simulated trial; its summary, or {"error": ...} if the simulation failed (reported).
    ``evaluator``: run this gait evaluator instead of the library gait ``spec.gait`` names (a design
    candidate; the spec's name then only labels it)."""
    try:
        return _run_trial(spec, settings, evaluator)
    except ContactSolveError as exc:
        return {**asdict(spec), "error": str(exc)}


def _run_trial(spec: TrialSpec, settings: Settings, evaluator: Any | None = None) -> dict[str, Any]:
    robot = load_robot()
    arena = load_arena(spec.arena, robot, seed=spec.arena_seed)
    x, y, h = arena.start_pose
    start = (x, y + spec.start_offset[0] * robot.body_length_m, h + spec.start_offset[1])
    g = find_gait(spec.gait) if evaluator is None else None
    if settings.period_s is not None:
        period = settings.period_s
    else:  # the gait's valid period; a design candidate's is not measured: the fallback
        period = default_period(g)[0] if g is not None else FALLBACK_PERIOD_S
    gait = PhaseShifted(g.evaluator() if g is not None else evaluator, spec.start_phase)
    drive = ShapeDrive(gait, period, 1.0, 0.5 * period)
    world = World(robot, arena, settings.ground, start_pose=start)
    rec = simulate_gait(world, drive, settings.cycles, settings.steps_per_cycle, exact_clearance=False)
    out = rec.summary(robot.body_length_m)
    out.update({**asdict(spec), "start": list(start)})
    return out


def run_trials(specs: Sequence[TrialSpec], settings: Settings) -> list[dict[str, Any]]:
    """Every trial, in order, on ``settings.jobs`` Dask workers or the cluster at ``settings.scheduler``
    (the same results as one process: each trial depends on its spec only)."""
    return map_ordered(
        partial(run_trial, settings=settings),
        specs,
        workers=settings.jobs,
        label="study",
        scheduler=settings.scheduler,
        progress=settings.progress,
    )


# ----------------------------------------------------------------------------- evaluation helpers


class Results:
    """Trial results by (gait, arena, seed)."""

    def __init__(self, rows: Sequence[dict[str, Any]], seeds: int, resamples: int) -> None:
        self.rows = {(r["gait"], r["arena"], r["seed"]): r for r in rows}
        self.seeds = seeds
        self.resamples = resamples

    def values(self, gait: str, arena: str, key: str | Callable[[dict[str, Any]], Any]) -> dict[int, float]:
        """Per seed the value (seeds whose trial failed or has no value are left out)."""
        out = {}
        for k in range(self.seeds):
            r = self.rows[(gait, arena, k)]
            if "error" in r:
                continue
            v = key(r) if callable(key) else r.get(key)
            if v is not None and math.isfinite(float(v)):
                out[k] = float(v)
        return out

    def failures(self, gaits: Sequence[str], arena: str) -> list[dict[str, Any]]:
        return [
            self.rows[(g, arena, k)]
            for g in gaits
            for k in range(self.seeds)
            if "error" in self.rows[(g, arena, k)]
        ]

    def jams(self, gaits: Sequence[str], arena: str) -> dict[str, int] | None:
        """Jammed trials per gait, if the world reports jams (summary key ``jammed``)."""
        rows = [self.rows[(g, arena, k)] for g in gaits for k in range(self.seeds)]
        if not any("jammed" in r for r in rows):
            return None
        return {
            g: sum(bool(self.rows[(g, arena, k)].get("jammed")) for k in range(self.seeds)) for g in gaits
        }

    def torques(self, gaits: Sequence[str], arena: str) -> dict[str, Any]:
        """Per gait the seeds' largest servo torque (N m; the world's summary ``max_joint_torque_nm``)."""
        return {g: _sd(self.summary(self.values(g, arena, "max_joint_torque_nm"), 200)) for g in gaits}

    def summary(self, vals: dict[int, float], salt: int = 0) -> Summary | None:
        return summarize(list(vals.values()), self.resamples, rng_seed=SEED_BASE + salt) if vals else None

    def paired(self, a: dict[int, float], b: dict[int, float], salt: int = 0) -> Summary | None:
        common = sorted(set(a) & set(b))
        if len(common) < 2:
            return None
        return paired_difference(
            [a[k] for k in common], [b[k] for k in common], self.resamples, rng_seed=SEED_BASE + salt
        )


def _sd(s: Summary | None) -> dict[str, object] | None:
    return s.to_dict() if s is not None else None


def _fmt(s: Summary | None) -> str:
    if s is None:
        return "n/a"
    return f"{s.mean:+.3f} +- {s.sd:.3f} [{s.ci95[0]:+.3f}, {s.ci95[1]:+.3f}]"


def _best_of(
    res: Results,
    sweep: Sequence[tuple[str, float]],
    arena: str,
    best_x: float,
    key: str,
    lower_is_better: bool = False,
    among: Sequence[float] | None = None,
) -> tuple[bool, dict[str, Any], dict[str, Any]]:
    """Whether gait best_x beats every other (paired intervals of the differences > 0)."""
    vals = {g: res.values(g, arena, key) for g, _ in sweep}
    name = {x: g for g, x in sweep}
    per_gait = {g: _sd(res.summary(v, i)) for i, (g, v) in enumerate(vals.items())}
    diffs: dict[str, Any] = {}
    holds = True
    for g, x in sweep:
        if x == best_x or (among is not None and x not in among):
            continue
        a, b = vals[name[best_x]], vals[g]
        d = res.paired(b, a, 100) if lower_is_better else res.paired(a, b, 100)
        diffs[f"{name[best_x]} vs {g}"] = _sd(d)
        holds = holds and d is not None and d.ci95[0] > 0.0
    return holds, per_gait, diffs


# ----------------------------------------------------------------------------- the studies


@dataclass(frozen=True)
class Study:
    """A trend: which trials it needs and how it judges them."""

    id: str
    arena: str
    gaits: tuple[str, ...]
    random_arena: bool
    judge: Callable[[Results, Settings], list[dict[str, Any]]]
    extra: tuple[tuple[str, str, bool], ...] = ()  # other (gait, arena, random) trials it needs

    def specs(self, seeds: int) -> list[TrialSpec]:
        out = trial_specs(self.gaits, self.arena, seeds, self.random_arena)
        for g, a, rnd in self.extra:
            out += trial_specs([g], a, seeds, rnd)
        return out


def _entry(
    id_: str,
    trend: str,
    paper: str,
    ours: str,
    holds: bool,
    seeds: int,
    per_gait: dict[str, Any],
    numbers: dict[str, Any],
) -> dict[str, Any]:
    return {
        "id": id_,
        "trend": trend,
        "paper": paper,
        "ours": ours,
        "holds": bool(holds),
        "seeds": seeds,
        "per_gait": per_gait,
        "numbers": numbers,
    }


def _sweep_text(per_gait: dict[str, Any], sweep: Sequence[tuple[str, float]]) -> str:
    parts = []
    for g, x in sweep:
        s = per_gait[g]
        parts.append(f"{x:g}: {s['mean']:+.3f}+-{s['sd']:.3f}" if s else f"{x:g}: n/a")
    return ", ".join(parts)


def judge_walls(res: Results, st: Settings) -> list[dict[str, Any]]:
    arena = "parallel_walls"
    backward_each = {}
    for i, (g, _x) in enumerate(WALLS_FS):
        s = res.summary(res.values(g, arena, DISPLACEMENT), i)
        backward_each[g] = s is not None and s.ci95[1] < 0.0
    # largest backward speed at f_s = 0.5: the others minus it is > 0
    peak, per_gait, diffs = _best_of(res, WALLS_FS, arena, 0.5, DISPLACEMENT, lower_is_better=True)
    backward = all(backward_each.values())
    means = {x: per_gait[g]["mean"] for g, x in WALLS_FS if per_gait[g]}
    arg = min(means, key=lambda x: means[x]) if means else float("nan")
    return [
        _entry(
            "walls_fs",
            "parallel walls (0.3 BL): displacement per cycle vs f_s",
            "backward motion for every f_s, largest backward speed near f_s = 0.5",
            f"displacement per cycle (BL) by f_s {_sweep_text(per_gait, WALLS_FS)}; most backward mean at "
            "f_s = "
            f"{arg:g}; backward (95 % interval < 0) for {sum(backward_each.values())}/{len(WALLS_FS)} gaits; "
            "f_s = 0.5 "
            f"more backward than every other (paired intervals) {'yes' if peak else 'no'}",
            backward and peak,
            res.seeds,
            per_gait,
            {
                "backward_by_gait": backward_each,
                "paired_differences": diffs,
                "failed_trials": res.failures([g for g, _ in WALLS_FS], arena),
                "jams": res.jams([g for g, _ in WALLS_FS], arena),
            },
        )
    ]


def _best_entry(
    res: Results,
    id_: str,
    trend: str,
    paper: str,
    sweep: Sequence[tuple[str, float]],
    arena: str,
    best_x: float,
    unit: str,
) -> dict[str, Any]:
    holds, per_gait, diffs = _best_of(res, sweep, arena, best_x, DISPLACEMENT)
    means = {x: per_gait[g]["mean"] for g, x in sweep if per_gait[g]}
    arg = max(means, key=lambda x: means[x]) if means else float("nan")
    gaits = [g for g, _ in sweep]
    return _entry(
        id_,
        trend,
        paper,
        f"displacement per cycle (BL) by {unit} {_sweep_text(per_gait, sweep)}; best mean at {arg:g}; "
        f"{best_x:g} above every other (paired 95 % intervals) {'yes' if holds else 'no'}",
        holds,
        res.seeds,
        per_gait,
        {
            "paired_differences": diffs,
            "failed_trials": res.failures(gaits, arena),
            "jams": res.jams(gaits, arena),
            "max_joint_torque_nm": res.torques(gaits, arena),
        },
    )


def judge_sparse_phi(res: Results, st: Settings) -> list[dict[str, Any]]:
    return [
        _best_entry(
            res,
            "sparse_phi",
            "sparse posts: displacement per cycle vs phi (theta = pi/4)",
            "phi = pi/4 (elliptical gait) best, above standing (0) and travelling (pi/2) waves",
            PHI_SWEEP,
            "sparse_posts",
            45.0,
            "phi (deg)",
        )
    ]


def judge_sparse_theta(res: Results, st: Settings) -> list[dict[str, Any]]:
    return [
        _best_entry(
            res,
            "sparse_theta",
            "sparse posts: displacement per cycle vs theta (phi = pi/4)",
            "theta = pi/4 best (the text also says pi/2 once; the figure and conclusion say pi/4)",
            THETA_SWEEP,
            "sparse_posts",
            45.0,
            "theta (deg)",
        )
    ]


def judge_dense(res: Results, st: Settings) -> list[dict[str, Any]]:
    return [
        _best_entry(
            res,
            "dense_phi",
            "dense posts: displacement per cycle vs phi",
            "travelling wave (phi = pi/2) best",
            PHI_SWEEP,
            "dense_posts",
            90.0,
            "phi (deg)",
        )
    ]


def judge_sparse_contact(res: Results, st: Settings) -> list[dict[str, Any]]:
    arena = "sparse_posts"
    cf_holds, cf, cf_d = _best_of(
        res, PHI_SWEEP, arena, 0.0, "contact_fraction_tau_over_T", lower_is_better=True, among=(45.0, 90.0)
    )
    aa_holds, aa, aa_d = _best_of(
        res, PHI_SWEEP, arena, 90.0, "attack_angle_mean_rad", lower_is_better=True, among=(0.0, 45.0)
    )
    return [
        _entry(
            "sparse_contact",
            "sparse posts: contact fraction tau/T and attack angle vs phi",
            "standing wave (phi = 0) lowest tau/T; travelling wave (phi = pi/2) lowest attack angle",
            f"tau/T by phi {_sweep_text(cf, PHI_SWEEP)} (phi 0 below 45 and 90, paired intervals: "
            f"{'yes' if cf_holds else 'no'}); attack angle (rad) by phi {_sweep_text(aa, PHI_SWEEP)} (phi 90 "
            "below "
            f"0 and 45: {'yes' if aa_holds else 'no'})",
            cf_holds and aa_holds,
            res.seeds,
            cf,
            {
                "contact_fraction_tau_over_T": cf,
                "attack_angle_rad": aa,
                "contact_fraction_differences": cf_d,
                "attack_angle_differences": aa_d,
                "contact_fraction_holds": cf_holds,
                "attack_angle_holds": aa_holds,
            },
        )
    ]


BEYOND_GAIT = "sparse_ellipse"


def _net(r: dict[str, Any]) -> float:
    return float(r["forward_displacement_bl"])


def judge_interaction(res: Results, st: Settings) -> list[dict[str, Any]]:
    far = res.values(BEYOND_GAIT, "beyond_reach_posts", _net)
    free = res.values(BEYOND_GAIT, "free", _net)
    d, d_free = res.summary(far, 1), res.summary(free, 2)
    excess = res.paired(far, free, 3)
    mu, sd = PAPER_D_BL
    holds = d is not None and interval_overlaps(d.ci95, mu - sd, mu + sd)
    return [
        _entry(
            "interaction_displacement",
            "posts beyond reach (gaps >= 0.5 BL): displacement D the post interaction gives the sparse "
            "template",
            f"D = {mu:.2f} +- {sd:.2f} BL (Fig. 'Minimal obstacle spacing')",
            f"D (net forward over {st.cycles} cycles) = {_fmt(d)} BL; same gait and start phases on free "
            "ground "
            f"{_fmt(d_free)}; D minus free ground (paired) {_fmt(excess)}; interval meets the paper's "
            f"{mu - sd:.2f}..{mu + sd:.2f}: {'yes' if holds else 'no'}",
            holds,
            res.seeds,
            {BEYOND_GAIT: _sd(d)},
            {
                "paper_d_bl": {"mean": mu, "sd": sd},
                "free_ground_bl": _sd(d_free),
                "excess_over_free_bl": _sd(excess),
                "failed_trials": res.failures([BEYOND_GAIT], "beyond_reach_posts"),
            },
        )
    ]


def judge_beyond(res: Results, st: Settings) -> list[dict[str, Any]]:
    far_rows = {
        k: r
        for (g, a, k), r in res.rows.items()
        if g == BEYOND_GAIT and a == "beyond_reach_posts" and "error" not in r
    }
    stuck = {
        k: float(abs(r["displacement_per_cycle_bl"][-1]) < STUCK_LAST_CYCLE_BL and _net(r) < REACH_BL)
        for k, r in far_rows.items()
    }
    s_stuck = res.summary(stuck, 4)
    far, near = (
        res.values(BEYOND_GAIT, "beyond_reach_posts", _net),
        res.values(BEYOND_GAIT, "sparse_posts", _net),
    )
    s_far, s_near = res.summary(far, 5), res.summary(near, 6)
    last = res.summary(
        res.values(BEYOND_GAIT, "beyond_reach_posts", lambda r: r["displacement_per_cycle_bl"][-1]), 7
    )
    d_mu, d_sd = PAPER_D_BL
    holds = s_stuck is not None and s_stuck.ci95[0] > 0.5
    return [
        _entry(
            "beyond_reach",
            "posts beyond reach (gaps >= 0.5 BL): stuck after the first interaction",
            f"stuck: D = {d_mu:.2f} +- {d_sd:.2f} BL from the first post, not enough to reach the next (~0.5 "
            "BL)",
            f"stuck (last cycle < {STUCK_LAST_CYCLE_BL} BL and net < {REACH_BL} BL) in a fraction "
            f"{_fmt(s_stuck)} of "
            f"seeds; net forward {_fmt(s_far)} BL (paper D {d_mu:.2f} +- {d_sd:.2f}) beside sparse posts "
            f"{_fmt(s_near)} BL; last cycle {_fmt(last)} BL",
            holds,
            res.seeds,
            {BEYOND_GAIT: _sd(s_far)},
            {
                "stuck_fraction": _sd(s_stuck),
                "net_forward_bl": _sd(s_far),
                "sparse_net_forward_bl": _sd(s_near),
                "last_cycle_bl": _sd(last),
                "paper_d_bl": {"mean": d_mu, "sd": d_sd},
                "failed_trials": res.failures([BEYOND_GAIT], "beyond_reach_posts")
                + res.failures([BEYOND_GAIT], "sparse_posts"),
            },
        )
    ]


def _gaits(sweep: Sequence[tuple[str, float]]) -> tuple[str, ...]:
    return tuple(g for g, _ in sweep)


STUDIES: dict[str, Study] = {
    "walls_fs": Study("walls_fs", "parallel_walls", _gaits(WALLS_FS), False, judge_walls),
    "sparse_phi": Study("sparse_phi", "sparse_posts", _gaits(PHI_SWEEP), True, judge_sparse_phi),
    "sparse_theta": Study("sparse_theta", "sparse_posts", _gaits(THETA_SWEEP), True, judge_sparse_theta),
    "dense_phi": Study("dense_phi", "dense_posts", _gaits(PHI_SWEEP), True, judge_dense),
    "sparse_contact": Study("sparse_contact", "sparse_posts", _gaits(PHI_SWEEP), True, judge_sparse_contact),
    "interaction_displacement": Study(
        "interaction_displacement",
        "beyond_reach_posts",
        (BEYOND_GAIT,),
        True,
        judge_interaction,
        extra=((BEYOND_GAIT, "free", False),),
    ),
    "beyond_reach": Study(
        "beyond_reach",
        "beyond_reach_posts",
        (BEYOND_GAIT,),
        True,
        judge_beyond,
        extra=((BEYOND_GAIT, "sparse_posts", True),),
    ),
}
assert tuple(STUDIES) == STUDY_IDS

PLOTS = {  # picture name: (sweep, x label, arena, summary key)
    "walls_fs": (WALLS_FS, "f_s", "parallel_walls", DISPLACEMENT),
    "sparse_phi": (PHI_SWEEP, "phi (deg)", "sparse_posts", DISPLACEMENT),
    "sparse_theta": (THETA_SWEEP, "theta (deg)", "sparse_posts", DISPLACEMENT),
    "dense_phi": (PHI_SWEEP, "phi (deg)", "dense_posts", DISPLACEMENT),
    "sparse_contact": (PHI_SWEEP, "phi (deg)", "sparse_posts", "contact_fraction_tau_over_T"),
}


def run_study(
    seeds: int = 10, only: str | None = None, settings: Settings | None = None, out: str | Path | None = None
) -> list[dict[str, Any]]:
    """Run the studies (all, or one id) over ``seeds`` seeds; the trend entries; plots into ``out``."""
    if isinstance(seeds, bool) or not isinstance(seeds, int) or seeds < 2:
        raise StudyError(f"seeds must be an integer >= 2 (a spread needs two), got {seeds!r}")
    if only is not None and only not in STUDY_IDS:
        raise StudyError(f"unknown study {only!r}; known: {', '.join(STUDY_IDS)}")
    settings = settings or Settings()
    if settings.jobs < 1:
        raise StudyError(f"jobs must be >= 1, got {settings.jobs}")
    studies = [STUDIES[i] for i in (STUDY_IDS if only is None else (only,))]
    specs = list(dict.fromkeys(s for st in studies for s in st.specs(seeds)))  # shared trials run once
    res = Results(run_trials(specs, settings), seeds, settings.resamples)
    entries = [e for st in studies for e in st.judge(res, settings)]
    if out is not None:
        plot_study(res, [i for i in PLOTS if only in (None, i)], Path(out))
    return entries


def plot_study(res: Results, names: Sequence[str], out: Path) -> list[Path]:
    """One picture per sweep: mean and bootstrap 95 % interval over the seeds, seeds as dots."""
    # matplotlib at first use, so that the Agg backend is chosen before pyplot is imported
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out.mkdir(parents=True, exist_ok=True)
    files = []
    for name in names:
        sweep, xlabel, arena, key = PLOTS[name]
        fig, ax = plt.subplots(figsize=(5, 3.5), dpi=110)
        for i, (g, x) in enumerate(sweep):
            v = list(res.values(g, arena, key).values())
            if not v:
                continue
            s = res.summary(dict(enumerate(v)), i)
            assert s is not None
            ax.errorbar(
                [x],
                [s.mean],
                yerr=[[s.mean - s.ci95[0]], [s.ci95[1] - s.mean]],
                marker="o",
                capsize=3,
                color="C0",
            )
            ax.scatter([x] * len(v), v, s=8, color="0.6", zorder=0)
        ax.axhline(0.0, color="0.8", lw=0.8)
        ax.set_xlabel(xlabel)
        ax.set_ylabel(key.replace("_", " "))
        ax.set_title(f"{name} ({res.seeds} seeds, mean and 95 % CI)")
        fig.tight_layout()
        path = out / f"{name}.png"
        fig.savefig(path)
        plt.close(fig)
        files.append(path)
    return files
