"""Gait design over an arena distribution: CMA-ES on the expected displacement per cycle of a
Fourier gait among random arenas of one type, the quasi-static simulator in the loop, then a test
on other seeds against the gait library. Method, seeds and budget: docs/arena_design.md.
"""

from __future__ import annotations

import hashlib
import math
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field, replace
from functools import partial
from pathlib import Path
from typing import Any

import numpy as np

from oal_description.cluster import Runner
from oal_description.modes import serpenoid_basis
from oal_description.robot import load_robot
from oal_gait.gaits.library import Gait, GaitEvaluator, find_gait, load_gaits, parse_gait
from oal_gait.obstacles.refine import HARMONICS, FourierGait
from oal_sim.bootstrap import RESAMPLES, paired_difference, summarize
from oal_sim.study import DISPLACEMENT, Settings, TrialSpec, run_trial, seed_conditions

ARENAS = ("sparse_posts", "dense_posts")
#: Design seeds are study seed indices from here on; the test seeds are the study's own 0, 1, ...
#: (the study's arenas and start phases, `oal_sim.study.seed_conditions`), so the two never meet.
DESIGN_SEED_BASE = 1000
#: CMA-ES's value for a candidate with a failed (jammed) trial: worse than any gait that moves
#: (displacements are a fraction of a body length per cycle).
INFEASIBLE = 10.0
#: Test-result keys kept in the `--out` record only, not in the library entry (per-seed values).
RECORD_ONLY = ("per_seed_bl", "reused", "digests", "trial")
SAMPLES = 101  # table samples of a designed gait (as the optimized library's tables)
FS = 0.5  # the serpenoid spatial frequency of the shape space (the robot's gaits)


class DesignError(ValueError):
    """The design cannot be run or found nothing feasible (the message says why)."""


@dataclass(frozen=True)
class DesignSettings:
    """One design run: where, from what, with which seeds and budget."""

    arena: str = "sparse_posts"
    start: str = "head_contact_left_ellipse"  # library gait whose Fourier fit is the CMA-ES mean at start
    design_seeds: tuple[int, ...] = tuple(range(DESIGN_SEED_BASE, DESIGN_SEED_BASE + 4))
    generations: int = 6
    popsize: int = 8
    sigma0: float = 0.12  # rad, the initial step of the Fourier coefficients
    cma_seed: int = 21
    harmonics: int = HARMONICS
    trial: Settings = field(default_factory=lambda: Settings(jobs=1, progress=False))

    def check(self) -> None:
        if self.arena not in ARENAS:
            raise DesignError(
                f"arena {self.arena!r} is not a random arena type; allowed: {', '.join(ARENAS)}"
            )
        if not self.design_seeds or any(k < DESIGN_SEED_BASE for k in self.design_seeds):
            raise DesignError(
                f"design seeds must be non-empty study seeds >= {DESIGN_SEED_BASE} (below are test seeds), "
                f"got {list(self.design_seeds)}"
            )
        for name, v, lo in (("generations", self.generations, 1), ("popsize", self.popsize, 2),
                            ("harmonics", self.harmonics, 1)):
            if isinstance(v, bool) or not isinstance(v, int) or v < lo:
                raise DesignError(f"{name} must be an integer >= {lo}, got {v!r}")
        if not (math.isfinite(self.sigma0) and self.sigma0 > 0):
            raise DesignError(f"sigma0 must be > 0 rad, got {self.sigma0!r}")


def joint_limit() -> float:
    """The robot's smallest yaw joint limit (rad): every designed gait stays within it."""
    return float(load_robot().yaw_limits_rad().min())


def gait_from_table(name: str, table: np.ndarray, description: str = "design candidate") -> Gait:
    """A library gait of a shape table (periodic cubic spline, as the gait node plays it)."""
    raw = {
        "name": name,
        "description": description,
        "source": {"kind": "optimizer", "detail": "oal design"},
        "n_yaw_joints": int(load_robot().yaw_limits_rad().size),
        "fs": FS,
        "shape": {"table": {"space": "shape", "samples": np.asarray(table, dtype=float).tolist()}},
    }
    return parse_gait(raw, name)


def candidate_table(x: np.ndarray, harmonics: int, limit: float) -> np.ndarray:
    """The table (SAMPLES, 2; last == first) of Fourier vector x, scaled toward the shape origin so
    that the played (spline) joint angles stay within ``limit``."""
    basis = serpenoid_basis(int(load_robot().yaw_limits_rad().size), FS)
    g = FourierGait.from_vector(np.asarray(x, dtype=float), harmonics).within(basis, limit)
    table = np.asarray(g.position(np.linspace(0.0, 2.0 * math.pi, SAMPLES)))
    table[-1] = table[0]
    if not np.all(np.isfinite(table)):
        raise DesignError("a candidate gait is not finite")
    for _ in range(3):  # the spline through the samples overshoots them a little
        peak = float(np.max(gait_from_table("probe", table).evaluator().max_abs_joint_angles()))
        if peak <= limit:
            break
        table = table * (limit / peak * (1.0 - 1e-9))
    return table


def start_vector(name: str, harmonics: int) -> np.ndarray:
    """Fourier vector of a library gait's shape curve (its CMA-ES start)."""
    ev = find_gait(name).evaluator()
    shape = ev.shape(np.arange(256) / 256.0)
    if shape is None:
        raise DesignError(f"start gait {name!r} has no shape-space curve (a joint-space table)")
    return FourierGait.from_samples(np.asarray(shape), harmonics).vector()


@dataclass(frozen=True)
class TableTrial:
    """One trial of a gait given by its table (or a library gait by name: table None)."""

    gait: str
    table: tuple[tuple[float, float], ...] | None
    spec: TrialSpec


def trial_spec(gait: str, arena: str, k: int) -> TrialSpec:
    a_seed, phase, off = seed_conditions(k, True)
    return TrialSpec(gait, arena, k, a_seed, phase, off)


def run_table_trial(task: TableTrial, settings: Settings) -> dict[str, Any]:
    """The study's trial of the task's gait (a Dask task: top level, its inputs only)."""
    ev: GaitEvaluator | None = None
    if task.table is not None:
        ev = gait_from_table(task.gait, np.asarray(task.table)).evaluator()
    return run_trial(task.spec, settings, ev)


def _as_tuple(table: np.ndarray) -> tuple[tuple[float, float], ...]:
    return tuple((float(a), float(b)) for a, b in np.asarray(table))


def table_id(table: np.ndarray) -> str:
    return hashlib.sha1(np.ascontiguousarray(np.asarray(table, dtype=float)).tobytes()).hexdigest()[:12]


def _value(row: dict[str, Any]) -> float | None:
    """A trial's displacement per cycle (BL), None if it failed or has none."""
    if "error" in row:
        return None
    v = row.get(DISPLACEMENT)
    return float(v) if v is not None and math.isfinite(float(v)) else None


@dataclass
class Design:
    """The designed gait and how it was found."""

    settings: DesignSettings
    table: np.ndarray
    vector: np.ndarray
    design_mean_bl: float
    start_mean_bl: float | None
    evaluations: int  # candidates evaluated (each on every design seed)
    trials: int
    infeasible: int
    history: list[dict[str, float | int | None]]

    def record(self) -> dict[str, Any]:
        s = self.settings
        return {
            "arena": s.arena,
            "start": s.start,
            "design_seeds": list(s.design_seeds),
            "generations": s.generations,
            "popsize": s.popsize,
            "sigma0_rad": s.sigma0,
            "cma_seed": s.cma_seed,
            "harmonics": s.harmonics,
            "trial": _trial_record(s.trial),
            "design_mean_bl": self.design_mean_bl,
            "start_design_mean_bl": self.start_mean_bl,
            "candidates": self.evaluations,
            "trials": self.trials,
            "infeasible_candidates": self.infeasible,
            "history": self.history,
        }


def _scores(rows: Sequence[dict[str, Any]], n_seeds: int) -> list[float | None]:
    """Mean displacement per candidate over its design seeds; None if any trial failed."""
    out: list[float | None] = []
    for i in range(0, len(rows), n_seeds):
        vals = [_value(r) for r in rows[i : i + n_seeds]]
        ok = [v for v in vals if v is not None]
        out.append(None if len(ok) < len(vals) else float(np.mean(ok)))
    return out


def design(settings: DesignSettings, pool: Runner, progress: bool | None = None) -> Design:
    """CMA-ES (the ``cma`` package, seeded) over the Fourier vector: each generation's candidates,
    scaled into the joint limits and played as tables, run on every design seed on ``pool``.
    The best feasible candidate seen (the start gait's fit included) is the design."""
    import cma

    settings.check()
    limit = joint_limit()
    x0 = start_vector(settings.start, settings.harmonics)
    seeds = settings.design_seeds
    run = partial(run_table_trial, settings=settings.trial)

    def evaluate(xs: Sequence[np.ndarray], label: str) -> tuple[list[np.ndarray], list[float | None]]:
        tables = [candidate_table(x, settings.harmonics, limit) for x in xs]
        tasks = [
            TableTrial(f"candidate_{table_id(t)}", _as_tuple(t), trial_spec("candidate", settings.arena, k))
            for t in tables
            for k in seeds
        ]
        rows = pool.map(run, tasks, label=label, progress=progress)
        return tables, _scores(rows, len(seeds))

    (t0,), (s0,) = evaluate([x0], "design start")
    best: tuple[float, np.ndarray, np.ndarray] | None = None if s0 is None else (s0, t0, x0)
    evaluations, infeasible = 1, int(s0 is None)
    history: list[dict[str, float | int | None]] = [
        {"generation": 0, "best_bl": s0, "mean_feasible_bl": s0, "feasible": int(s0 is not None)}
    ]
    es = cma.CMAEvolutionStrategy(
        x0, settings.sigma0, {"popsize": settings.popsize, "seed": settings.cma_seed, "verbose": -9}
    )
    for gen in range(1, settings.generations + 1):
        xs = [np.asarray(x) for x in es.ask()]
        tables, scores = evaluate(xs, f"design {settings.arena} generation {gen}/{settings.generations}")
        evaluations += len(xs)
        feas = [s for s in scores if s is not None]
        infeasible += len(xs) - len(feas)
        es.tell(xs, [-s if s is not None else INFEASIBLE for s in scores])
        for x, t, sc in zip(xs, tables, scores, strict=True):
            if sc is not None and (best is None or sc > best[0]):
                best = (sc, t, x)
        history.append({"generation": gen, "best_bl": None if best is None else best[0],
                        "mean_feasible_bl": float(np.mean(feas)) if feas else None, "feasible": len(feas)})
    if best is None:
        raise DesignError(
            f"no feasible gait: all {evaluations} candidates jammed or failed on the design seeds "
            f"{list(seeds)} of {settings.arena} (start {settings.start!r}); try another start or sigma0"
        )
    return Design(settings, best[1], best[2], best[0], s0, evaluations, evaluations * len(seeds),
                  infeasible, history)


def test(
    name: str,
    table: np.ndarray,
    arena: str,
    test_seeds: Sequence[int],
    against: Sequence[str],
    trial: Settings,
    pool: Runner,
    *,
    resamples: int = RESAMPLES,
    progress: bool | None = None,
    known: dict[str, dict[int, float | None]] | None = None,
) -> dict[str, Any]:
    """The gait of ``table`` and each library gait of ``against`` on the test seeds (the study's
    seeds: arena layouts and start phases); the mean and 95 % bootstrap interval of the designed
    gait and the paired differences (designed - other) on the seeds where both ran. ``known``: per
    seed values of library gaits already run under these settings (`reusable`), not run again.
    The result's ``per_seed_bl`` holds every gait's per-seed values (None: the trial failed)."""
    if any(k >= DESIGN_SEED_BASE or k < 0 for k in test_seeds) or len(set(test_seeds)) < 2:
        raise DesignError(f"test seeds must be >= 2 distinct study seeds in 0..{DESIGN_SEED_BASE - 1}")
    unknown = [g for g in against if g not in load_gaits()]
    if unknown:
        raise DesignError(f"unknown library gait(s) to test against: {unknown}")
    known = {g: v for g, v in (known or {}).items() if g in against and set(test_seeds) <= set(v)}
    run = [g for g in against if g not in known]
    tab = _as_tuple(table)
    tasks = [TableTrial(name, tab, trial_spec(name, arena, k)) for k in test_seeds]
    tasks += [TableTrial(g, None, trial_spec(g, arena, k)) for g in run for k in test_seeds]
    rows = pool.map(partial(run_table_trial, settings=trial), tasks, label=f"test {name} on {arena}",
                    progress=progress)
    n = len(test_seeds)
    per = {g: dict(zip(test_seeds, (_value(r) for r in rows[i * n : (i + 1) * n]), strict=True))
           for i, g in enumerate([name, *run])}
    per.update({g: {k: v[k] for k in test_seeds} for g, v in known.items()})
    ours = {k: v for k, v in per[name].items() if v is not None}
    if len(ours) < 2:
        raise DesignError(f"{name} ran on fewer than 2 of the {n} test seeds of {arena}")
    s = summarize(list(ours.values()), resamples, rng_seed=21)
    vs: dict[str, Any] = {}
    for i, g in enumerate(against):
        theirs = {k: v for k, v in per[g].items() if v is not None}
        common = sorted(set(ours) & set(theirs))
        d = paired_difference([ours[k] for k in common], [theirs[k] for k in common], resamples,
                              rng_seed=100 + i)
        m = summarize(list(theirs.values()), resamples, rng_seed=200 + i)
        vs[g] = {"mean_bl": m.mean, "ci95": list(m.ci95), "jams": n - len(theirs),
                 "difference_bl": d.mean, "difference_ci95": list(d.ci95), "paired_seeds": len(common),
                 "beats": bool(d.ci95[0] > 0.0)}
    return {
        "arena": arena,
        "test_seeds": list(test_seeds),
        "mean_bl": s.mean,
        "sd_bl": s.sd,
        "ci95": list(s.ci95),
        "jams": n - len(ours),
        "resamples": resamples,
        "against": vs,
        "beats_all": all(v["beats"] for v in vs.values()),
        "per_seed_bl": {g: {str(k): v for k, v in per[g].items()} for g in [name, *against]},
        "reused": sorted(known),
        "digests": {g: gait_digest(g) for g in against},
        "trial": _trial_record(trial),
    }


def _trial_record(trial: Settings) -> dict[str, Any]:
    """The trial settings that change a trial's outcome."""
    keep = ("cycles", "period_s", "steps_per_cycle", "ground")
    return {k: v for k, v in asdict(trial).items() if k in keep}


def gait_digest(name: str) -> str:
    """A digest of a library gait's joint angles (256 phases): per-seed values are reused only for
    the same gait."""
    q = np.asarray(find_gait(name).evaluator().joint_angles(np.arange(256) / 256.0), dtype=float)
    return hashlib.sha1(np.ascontiguousarray(q).tobytes()).hexdigest()[:12]


def reusable(record: dict[str, Any], arena: str, trial: Settings) -> dict[str, dict[int, float | None]]:
    """Per-seed test values of the library gaits in an earlier `oal design --out` record that were
    run in the same arena type under the same trial settings and whose definitions are unchanged."""
    if record.get("arena") != arena or record.get("trial") != _trial_record(trial):
        raise DesignError(
            f"the earlier test record is of {record.get('arena')!r} with trial {record.get('trial')}, "
            f"not {arena!r} with {_trial_record(trial)}: nothing to reuse"
        )
    per, digests = record.get("per_seed_bl", {}), record.get("digests", {})
    return {g: {int(k): (None if v is None else float(v)) for k, v in per[g].items()}
            for g in digests if g in per and g in load_gaits() and digests[g] == gait_digest(g)}


def library_entry(name: str, d: Design, result: dict[str, Any], command: str) -> dict[str, Any]:
    """The gait-library entry (config/gaits/optimized.yaml) of a designed and tested gait."""
    beaten = [g for g, v in result["against"].items() if v["beats"]]
    not_beaten = [g for g, v in result["against"].items() if not v["beats"]]
    desc = (
        f"Designed over random {d.settings.arena} arenas (CMA-ES on the mean displacement per cycle over "
        f"{len(d.settings.design_seeds)} design seeds, the simulator in the loop): "
        f"{result['mean_bl']:+.3f} BL per cycle on {len(result['test_seeds'])} test seeds "
        f"[{result['ci95'][0]:+.3f}, {result['ci95'][1]:+.3f}]; above (paired 95 % interval > 0) "
        f"{len(beaten)} of {len(result['against'])} library gaits tested"
        + (f" (not: {', '.join(not_beaten)})" if not_beaten else "")
        + "."
    )
    raw = gait_from_table(name, d.table)
    return {
        "name": name,
        "description": desc,
        "source": {"kind": "optimizer", "detail": command},
        "n_yaw_joints": raw.n_yaw_joints,
        "fs": raw.fs,
        "shape": {"table": {"space": "shape", "samples": np.asarray(d.table).tolist()}},
        "evaluation": {"method": "arena-distribution design, quasi-static simulator",
                       **{k: v for k, v in result.items() if k not in RECORD_ONLY}, "design": d.record()},
    }


def write_entry(file: Path, entry: dict[str, Any]) -> None:
    """Put ``entry`` into the gait library file (replacing a gait of the same name in place, else at
    the end). Only the entry's own lines are written: the other gaits keep their text (comments,
    one-line ``validity`` entries that `oal validity --write` replaces), checked by reading back."""
    import yaml

    from oal_gait.gaits.library import parse_library

    text = file.read_text()
    data = yaml.safe_load(text)
    names = [g["name"] for g in data["gaits"]]
    lines = text.splitlines(keepends=True)
    starts = [i for i, line in enumerate(lines) if line.startswith("- name: ")]
    if len(starts) != len(names):
        raise DesignError(f"{file}: expected each of its {len(names)} gaits to start with a '- name:' line "
                          f"at column 0, found {len(starts)}: write the entry by hand")
    block = yaml.safe_dump([entry], sort_keys=False, default_flow_style=None, width=100)
    if entry["name"] in names:
        i = names.index(entry["name"])
        end = starts[i + 1] if i + 1 < len(starts) else len(lines)
        lines[starts[i] : end] = [block]
    else:
        if lines and not lines[-1].endswith("\n"):
            lines[-1] += "\n"
        lines.append(block)
    out = "".join(lines)
    back = yaml.safe_load(out)
    want = [entry if g["name"] == entry["name"] else g for g in data["gaits"]]
    want += [] if entry["name"] in names else [entry]
    if back != {**data, "gaits": yaml.safe_load(yaml.safe_dump(want, sort_keys=False))}:
        raise DesignError(f"{file}: the entry {entry['name']!r} does not read back as written (aliases or "
                          "a key after the gaits list?): write it by hand")
    parse_library(back, file)  # refuse to write what the library would not read
    file.write_text(out)


def with_trial(settings: DesignSettings, **trial: Any) -> DesignSettings:
    return replace(settings, trial=replace(settings.trial, **trial))
