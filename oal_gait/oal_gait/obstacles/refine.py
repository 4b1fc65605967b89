"""Continuous gait refinement: Fourier gaits within the joint limits, optimised on the
closed-cycle objective with one fixed post. Search space, objective and seeds: docs/gait_design.md.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
from scipy.optimize import minimize

from oal_description.modes import joint_angles
from oal_gait.gaits import paths as gaitpaths
from oal_gait.gaits.library import TemplateShape, load_gaits
from oal_gait.mechanics.connection import Model
from oal_gait.mechanics.min_perturbation import OffsetField
from oal_gait.mechanics.reconstruction import TWO_PI, GaitPath
from oal_gait.obstacles.cycle_frames import cycle_in_frame
from oal_gait.obstacles.one_post import MAX_TURN_RAD, ClosedCycle, CycleError, closed_cycle, robot_post_offset

HARMONICS = 3
PHASES = 8
PENALTY_PER_RAD = 10.0
#: Post placement tolerance of the design objective (m): the post's centre this much nearer to or
#: farther from the midline (a radius, a body width or a placement off by that much).
ROBUST_M = 0.002
FINAL_STEPS = 400  # steps per cycle of the one-post model in the search and the predictions
MAX_EVALS = 150


@dataclass(frozen=True)
class FourierGait:
    """w(t) = center + sum_j cos_j cos(j t) + sin_j sin(j t); cos, sin (H, 2)."""

    center: np.ndarray
    cos: np.ndarray
    sin: np.ndarray

    @property
    def harmonics(self) -> int:
        return int(self.cos.shape[0])

    def position(self, t: np.ndarray) -> np.ndarray:
        t = np.asarray(t, dtype=float)[..., None, None]
        j = np.arange(1, self.harmonics + 1)[:, None]
        return np.asarray(self.center + np.sum(self.cos * np.cos(j * t) + self.sin * np.sin(j * t), axis=-2))

    def velocity(self, t: np.ndarray) -> np.ndarray:
        t = np.asarray(t, dtype=float)[..., None, None]
        j = np.arange(1, self.harmonics + 1)[:, None]
        return np.asarray(np.sum(j * (self.sin * np.cos(j * t) - self.cos * np.sin(j * t)), axis=-2))

    def path(self) -> GaitPath:
        return GaitPath(self.position, self.velocity, f"fourier(H={self.harmonics})")

    def vector(self) -> np.ndarray:
        return np.concatenate([self.center, self.cos.ravel(), self.sin.ravel()])

    @classmethod
    def from_vector(cls, v: np.ndarray, harmonics: int = HARMONICS) -> FourierGait:
        v = np.asarray(v, dtype=float)
        h2 = 2 * harmonics
        return cls(
            v[:2].copy(), v[2 : 2 + h2].reshape(harmonics, 2), v[2 + h2 : 2 + 2 * h2].reshape(harmonics, 2)
        )

    @classmethod
    def from_samples(cls, points: np.ndarray, harmonics: int = HARMONICS) -> FourierGait:
        """Least-squares (FFT) truncation of a cycle sampled uniformly in phase (n, 2), no repeat."""
        p = np.asarray(points, dtype=float)
        if p.ndim != 2 or p.shape[1] != 2 or p.shape[0] < 2 * harmonics + 1:
            raise CycleError(
                f"need (n >= {2 * harmonics + 1}, 2) samples for {harmonics} harmonics, got {p.shape}"
            )
        f = np.fft.rfft(p, axis=0) / p.shape[0]
        return cls(f[0].real.copy(), 2.0 * f[1 : harmonics + 1].real, -2.0 * f[1 : harmonics + 1].imag)

    @classmethod
    def from_path(cls, path: GaitPath, harmonics: int = HARMONICS, n: int = 256) -> FourierGait:
        return cls.from_samples(np.asarray(path.position(np.arange(n) * (TWO_PI / n))), harmonics)

    def scaled(self, factor: float) -> FourierGait:
        return FourierGait(self.center * factor, self.cos * factor, self.sin * factor)

    def peak_joint_angle(self, basis: np.ndarray, n: int = 256) -> float:
        return float(np.abs(joint_angles(basis, self.position(np.arange(n) * (TWO_PI / n)))).max())

    def within(self, basis: np.ndarray, limit: float) -> FourierGait:
        """This curve, scaled toward the shape origin onto the joint limit if it exceeds it."""
        peak = self.peak_joint_angle(basis)
        return self if peak <= limit else self.scaled(limit / peak * (1.0 - 1e-9))


@dataclass(frozen=True)
class Seed:
    name: str
    gait: FourierGait


@dataclass
class Refined:
    """The refined gait and how it was found."""

    gait: FourierGait
    cycle: ClosedCycle
    score: float
    seed: str
    seconds: float
    evaluations: int
    seed_scores: dict[str, tuple[float, float]] = field(default_factory=dict)  # name -> (score, best phase)
    budget_hit: bool = False  # the search stopped on the time budget, not on max_evals / convergence

    def samples(self, n: int = 101) -> np.ndarray:
        """n samples uniform in phase over one cycle starting at phase 0, last == first."""
        return np.asarray(self.gait.position(np.linspace(0.0, TWO_PI, n)))


OBJECTIVE = (
    f"the worst, over the post's centre 0 and +-{ROBUST_M * 1000:g} mm from its place off the midline, of: "
    f"centroid forward displacement per cycle (BL) - {PENALTY_PER_RAD:g} x max(0, |turn| - "
    f"{MAX_TURN_RAD:g} rad)"
)


def score(cycle: ClosedCycle) -> float:
    """The closed-cycle objective: forward displacement with the turning rule as a penalty."""
    return cycle.forward_bl - PENALTY_PER_RAD * max(0.0, abs(cycle.turn_rad) - MAX_TURN_RAD)


def robust_score(
    model: Model, path: GaitPath, i0: int, side: str, phase: float, n_steps: int, rho: float,
    frame: OffsetField | None = None,
) -> tuple[float, ClosedCycle | None]:
    """The design objective: the worst :func:`score` of the nominal post and of posts whose
    centre is :data:`ROBUST_M` nearer to or farther from the midline (docs/gait_design.md), with
    the nominal cycle; a gait that jams in any of them scores -inf. ``frame``: the motion measured
    in a frame offset from com-mean (minimum perturbation coordinates; default com-mean)."""
    nominal: ClosedCycle | None = None
    worst = math.inf
    for d in (0.0, -ROBUST_M, ROBUST_M):
        try:
            cyc = cycle_in_frame(closed_cycle(model, path, i0, side, phase, n_steps=n_steps, offset=rho + d),
                                 path, float(model.chain.body_length), frame)
        except CycleError:
            return -math.inf, None  # a candidate the model cannot evaluate (e.g. jammed) is never chosen
        nominal = cyc if nominal is None else nominal
        worst = min(worst, score(cyc))
    return worst, nominal


def ellipse_seeds(limit_peak: Callable[[GaitPath], float], limit: float) -> list[Seed]:
    """The ellipse family at the joint limit: phi in {0, +-pi/4, +-pi/2}, theta = pi/4."""
    out = []
    for phi in (0.0, math.pi / 4, -math.pi / 4, math.pi / 2, -math.pi / 2):
        p = GaitPath.ellipse(1.0, phi)
        amp = limit / limit_peak(p)
        out.append(
            Seed(
                f"ellipse(phi={phi:+.3f}) at the joint limit",
                FourierGait.from_path(GaitPath.ellipse(amp * (1.0 - 1e-9), phi)),
            )
        )
    return out


def library_template_seeds() -> list[Seed]:
    """Every ellipse-family template of the gait libraries in config/gaits/."""
    out = []
    for g in load_gaits().values():
        if isinstance(g.shape, TemplateShape):
            s = g.shape
            out.append(Seed(g.name, FourierGait.from_path(GaitPath.ellipse(s.amplitude, s.phi, s.theta))))
    return out


def unique_seeds(seeds: list[Seed]) -> list[Seed]:
    """Seeds with distinct curves (the first name of each is kept)."""
    out: list[Seed] = []
    for sd in seeds:
        v = sd.gait.vector()
        if not any(
            o.gait.vector().shape == v.shape and np.allclose(o.gait.vector(), v, atol=1e-9) for o in out
        ):
            out.append(sd)
    return out


def refine(
    model: Model,
    i0: int,
    side: str,
    limit: float,
    seeds: list[Seed],
    *,
    budget_s: float = 55.0,
    max_evals: int = MAX_EVALS,
    n_steps: int = FINAL_STEPS,
    offset: float | None = None,
    frame: OffsetField | None = None,
) -> Refined:
    """Best Fourier gait and contact phase for a post on link i0 (see module doc).

    Every seed is scored at :data:`PHASES` contact phases; then Nelder-Mead from the best
    seed for ``max_evals`` evaluations (deterministic) unless the time budget ends it first
    (then ``budget_hit``; the seeds are always scored in full). All at one
    resolution (``n_steps`` per cycle), so the result is at least as good as every seed at its
    best phase of the grid. ``frame``: the objective's motion in a frame offset from com-mean.
    """
    if not seeds:
        raise CycleError("refinement needs at least one seed gait")
    if not (math.isfinite(limit) and limit > 0):
        raise CycleError(f"joint limit must be finite and > 0, got {limit!r}")
    t0 = time.perf_counter()
    basis = model.basis
    rho = robot_post_offset() if offset is None else float(offset)
    evals = 0

    def evaluate(g: FourierGait, phase: float) -> tuple[float, ClosedCycle | None]:
        nonlocal evals
        evals += 1
        return robust_score(model, g.path(), i0, side, phase % 1.0, n_steps, rho, frame)

    grid = np.arange(PHASES) / PHASES
    seed_scores: dict[str, tuple[float, float]] = {}
    best: tuple[float, str, FourierGait, float, ClosedCycle] | None = None
    for sd in unique_seeds(seeds):
        g = sd.gait.within(basis, limit)
        for ph in grid:
            val, cyc = evaluate(g, float(ph))
            if val > seed_scores.get(sd.name, (-math.inf, 0.0))[0]:
                seed_scores[sd.name] = (val, float(ph))
            if cyc is not None and (best is None or val > best[0]):
                best = (val, sd.name, g, float(ph), cyc)
    if best is None:
        raise CycleError("no seed gait could be evaluated in the one-post model")
    seed_name = best[1]

    def neg(x: np.ndarray) -> float:
        nonlocal best
        if time.perf_counter() - t0 > budget_s:
            raise _Budget
        g = FourierGait.from_vector(x[:-1]).within(basis, limit)
        val, cyc = evaluate(g, float(x[-1]))
        if cyc is not None and best is not None and val > best[0]:
            best = (val, f"Nelder-Mead from {seed_name}", g, float(x[-1]) % 1.0, cyc)
        return -val if math.isfinite(val) else 1e6

    x0 = np.concatenate([best[2].vector(), [best[3]]])
    scale = np.concatenate([np.full(x0.size - 1, 0.08), [0.5 / PHASES]])
    hit = False
    if max_evals > 0:  # else the seeds only
        try:
            minimize(neg, x0, method="Nelder-Mead",
                     options={"initial_simplex": np.vstack([x0, x0 + np.diag(scale)]),
                              "maxfev": max_evals, "xatol": 1e-4, "fatol": 1e-5})
        except _Budget:
            hit = True
    return Refined(
        gait=best[2],
        cycle=best[4],
        score=best[0],
        seed=best[1],
        seconds=time.perf_counter() - t0,
        evaluations=evals,
        seed_scores=seed_scores,
        budget_hit=hit,
    )


class _Budget(Exception):
    """The time budget of the refinement is spent."""


def lattice_seed(path: np.ndarray) -> Seed:
    """The lattice optimum closed by its straight return stroke, as a Fourier curve."""
    loop = GaitPath.polygon(np.asarray(path, dtype=float))
    return Seed("lattice optimum (paper's method) closed into a cycle", FourierGait.from_path(loop))


def ellipse_peak(basis: np.ndarray) -> Callable[[GaitPath], float]:
    def peak(p: GaitPath) -> float:
        return float(np.abs(joint_angles(basis, p.position(gaitpaths.phases(256, endpoint=False)))).max())

    return peak


def default_seeds(model: Model, limit: float, lattice_path: np.ndarray | None) -> list[Seed]:
    """The gait-library templates, the ellipse family at the joint limit and (if given) the
    lattice optimum closed into a cycle."""
    seeds = library_template_seeds() + ellipse_seeds(ellipse_peak(model.basis), limit)
    if lattice_path is not None:
        seeds.append(lattice_seed(lattice_path))
    return seeds


def refined_info(r: Refined, samples: int = 101) -> dict[str, object]:
    """The `refined` block of `oal optimize --json`."""
    c = r.cycle
    return {
        "forward_bl": c.forward_bl,
        "lateral_bl": c.lateral_bl,
        "turn_rad": c.turn_rad,
        "contact_phase": c.contact_phase,
        "contact_fraction": c.contact_fraction,
        "contact_end": c.end,
        "admissible": c.admissible,
        "max_turn_rad": MAX_TURN_RAD,
        "score": r.score,
        "seed": r.seed,
        "seconds": r.seconds,
        "evaluations": r.evaluations,
        "budget_hit": r.budget_hit,
        "harmonics": r.gait.harmonics,
        "fourier": {"center": r.gait.center.tolist(), "cos": r.gait.cos.tolist(), "sin": r.gait.sin.tolist()},
        "samples": r.samples(samples).tolist(),
        "seed_scores": {k: {"score": v[0], "contact_phase": v[1]} for k, v in r.seed_scores.items()},
        "objective": OBJECTIVE,
    }
