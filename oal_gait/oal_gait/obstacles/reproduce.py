"""The paper's claims side by side with this model's numbers (``oal reproduce``).

Model defaults and tolerances: docs/gait-optimizer.md.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field, replace
from functools import partial
from typing import TYPE_CHECKING, Any

import numpy as np
from scipy.interpolate import CubicSpline

from oal_description.cluster import map_ordered
from oal_description.robot import load_robot
from oal_gait.gaits.library import parse_gait
from oal_gait.gaits.paths import ellipse, phases
from oal_gait.mechanics.connection import Model
from oal_gait.mechanics.fs_study import sweep_fs
from oal_gait.mechanics.reconstruction import TWO_PI, GaitPath
from oal_gait.obstacles.lattice import build_dag, lattice_axis, longest_path_fast
from oal_gait.obstacles.one_post import (
    ClosedCycle,
    closed_cycle,
    lattice_cycle,
    robot_post_offset,
)
from oal_gait.obstacles.post_model import (
    DenseFields,
    PostFields,
    PostOptimum,
    box_theta_m,
    contact_consistency,
    dense_displacement,
    dense_fields,
    max_joint_angle,
    optimize_post,
    path_pose_change,
    post_fields_robust,
)
from oal_gait.obstacles.refine import (
    FINAL_STEPS,
    OBJECTIVE,
    Refined,
    default_seeds,
    refine,
)
from oal_gait.obstacles.templates import (
    EffectivePaths,
    EllipseFit,
    closed_table,
    effective_paths,
    fit_ellipse,
    moment_ellipse,
    template_from_fit,
    turning_sense,
)

if TYPE_CHECKING:
    from oal_gait.mechanics.fs_study import FsSweep

#: Lattice n of the theta_m sensitivity rows (coarser: they are context, not claims).
SENSITIVITY_GRID = 20

#: Acceptance bands of the claims (see docs/gait-optimizer.md).
TOLERANCES = {
    "displacement_rel": 0.30,  # |ours - paper| <= 30 % of the paper's value
    "flatness_abs": 0.10,  # "around 0.5"
    "orientation_abs": math.pi / 12,  # "pi/4": within 15 degrees
    "fs_abs": 0.10,  # one step of the f_s sweep
}


@dataclass(frozen=True)
class Settings:
    """Model and optimizer settings of a study (defaults: docs/gait-optimizer.md)."""

    fs: float = 0.5
    ground: str = "coulomb"
    drag_ratio: float = 1.0
    links: int | None = None  # None: the robot of config/robot.yaml
    modes: str = "serpenoid"
    elements_per_link: int = 10
    grid: int = 40
    theta_m: float | None = None  # None: the joint-limit box
    weight_rule: str = "trapezoid"
    threshold_bl: float = 0.1
    dense_phis: int = 10
    fs_values: tuple[float, ...] = tuple(round(0.2 + 0.1 * k, 10) for k in range(14))
    sensitivity_theta_m: tuple[float, ...] = (0.6, 0.8, 1.0)
    refine_evals: int = 150  # Nelder-Mead evaluations of the exact-template refinement


def robot_joint_limits(n_joints: int) -> np.ndarray:
    """Yaw joint limits of config/robot.yaml (for an equal-link chain: the smallest, for all)."""

    lim = load_robot().yaw_limits_rad()
    return lim if lim.size == n_joints else np.full(n_joints, float(lim.min()))


@dataclass
class Study:
    """Lazily computed, cached pieces of the reproduction."""

    settings: Settings = field(default_factory=Settings)
    _fields: dict[int, PostFields] = field(default_factory=dict)
    _posts: dict[tuple[int, str], PostOptimum] = field(default_factory=dict)
    _model: Model | None = None
    _fs: FsSweep | None = None
    friction_eps: dict[int, float | None] = field(default_factory=dict)
    _table: list[dict[str, Any]] | None = None
    _refined: tuple[Refined, EllipseFit] | None = None

    @property
    def model(self) -> Model:
        if self._model is None:
            s = self.settings
            self._model = Model.build(links=s.links, modes=s.modes, fs=s.fs, ground=s.ground,
                                      drag_ratio=s.drag_ratio, elements_per_link=s.elements_per_link)
        return self._model

    @property
    def post_offset(self) -> float:
        """Post centre to midline in contact (m): the project's post on the robot; for other chains the
        same post radius plus half width in body lengths."""
        if self.settings.links is None:
            return robot_post_offset()
        return robot_post_offset() / load_robot().body_length_m * float(self.model.chain.body_length)

    @property
    def theta_m(self) -> float:
        if self.settings.theta_m is not None:
            return float(self.settings.theta_m)
        return box_theta_m(self.model.basis, robot_joint_limits(self.model.chain.n_joints))

    @property
    def lattice(self) -> np.ndarray:
        return lattice_axis(self.settings.grid, self.theta_m)

    def fields(self, i0: int, side: str) -> PostFields:
        if i0 not in self._fields:
            self._fields[i0], self.friction_eps[i0] = post_fields_robust(self.model, i0, "left", self.lattice,
                                                                         self.lattice)
        left = self._fields[i0]
        return left if side == "left" else left.other_side()

    def post(self, i0: int, side: str = "left", algorithm: str = "fast") -> PostOptimum:
        key = (i0, side) if algorithm == "fast" else (i0, f"{side}:{algorithm}")
        if key not in self._posts:
            self._posts[key] = optimize_post(self.model, i0, side, self.settings.grid, self.theta_m,
                                             algorithm=algorithm, weight_rule=self.settings.weight_rule,
                                             fields=self.fields(i0, side))
        return self._posts[key]

    def effective(self, i0: int) -> dict[str, EffectivePaths]:
        out = {}
        for side in ("left", "right"):
            post = self.post(i0, side)
            threshold_m = self.settings.threshold_bl * post.fields.body_length
            out[side] = effective_paths(post.optimum.dag, threshold_m)
        return out

    def template_fit(self, i0: int) -> EllipseFit | None:
        eff = self.effective(i0)
        pts = np.concatenate([eff["left"].points(), eff["right"].points()])
        if np.unique(pts, axis=0).shape[0] < 5:
            return None
        return fit_ellipse(pts)

    def dense(self) -> DenseFields:
        return dense_fields(self.model, self.lattice, self.lattice)

    def dense_sweep(self, amplitude: float | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Forward displacement (BL, forward direction) of the ellipse family vs phi."""
        amp = self.theta_m if amplitude is None else float(amplitude)
        phis = np.linspace(0.0, math.pi / 2, self.settings.dense_phis)
        t = phases(241)
        disp = []
        for phi in phis:
            d = dense_displacement(self.model, ellipse(t, amp, float(phi)))
            disp.append(abs(d))  # the reverse direction gives -d: run the gait forward
        return phis, np.asarray(disp)

    def fs_sweep(self) -> FsSweep:
        """The engine's f_s study (:func:`oal_gait.mechanics.fs_study.sweep_fs`) with its own defaults."""
        if self._fs is None:
            s = self.settings
            self._fs = sweep_fs(s.fs_values, links=s.links, ground=s.ground, drag_ratio=s.drag_ratio)
        return self._fs

    def sensitivity(self) -> dict[float, dict[int, float]]:
        """Best displacement (BL) per i0 at other theta_m, on a coarser lattice (reported, never
        used to pick theta_m)."""
        out = {}
        for tm in self.settings.sensitivity_theta_m:
            sub = Study(replace(self.settings, theta_m=tm, grid=SENSITIVITY_GRID, sensitivity_theta_m=()))
            out[tm] = {i0: sub.post(i0, "left").displacement_bl for i0 in (1, 2, 3)}
        return out

    def theta_m_table(self) -> list[dict[str, Any]]:
        """Best i0 = 1..3 lattice gaits at each theta_m of the table and at the joint-limit box:
        the paper's score and the exact closed cycle of the same path."""
        if self._table is None:
            rows = []
            limits = robot_joint_limits(self.model.chain.n_joints)
            studies = [
                (tm, Study(replace(self.settings, theta_m=tm, grid=SENSITIVITY_GRID, sensitivity_theta_m=())))
                for tm in self.settings.sensitivity_theta_m
            ] + [(None, self)]
            for tm, sub in studies:
                for i0 in (1, 2, 3):
                    post = sub.post(i0, "left")
                    cyc, _ = lattice_cycle(
                        sub.model,
                        i0,
                        "left",
                        post.optimum.path.shapes,
                        joint_limit=limits,
                        offset=self.post_offset,
                    )
                    rows.append(
                        {
                            "theta_m": "box" if tm is None else tm,
                            "theta_m_rad": sub.theta_m,
                            "grid_n": sub.settings.grid,
                            "i0": i0,
                            "paper_bl": post.displacement_bl,
                            "exact_forward_bl": cyc.forward_bl,
                            "exact_lateral_bl": cyc.lateral_bl,
                            "exact_turn_rad": cyc.turn_rad,
                            "exact_contact_fraction": cyc.contact_fraction,
                        }
                    )
            self._table = rows
        return self._table

    def exact_template(self) -> tuple[Refined, EllipseFit]:
        """The refined head-contact gait (left post) and its moment ellipse (centre and second
    moments of the curve: defined for a standing wave's segment too)."""
        if self._refined is None:
            lim = float(robot_joint_limits(self.model.chain.n_joints).min())
            r = refine(
                self.model,
                1,
                "left",
                lim,
                default_seeds(self.model, lim, self.post(1, "left").optimum.path.shapes),
                budget_s=math.inf,
                max_evals=self.settings.refine_evals,
                offset=self.post_offset,
            )  # stop on the evaluation count only: reproducible
            self._refined = (r, moment_ellipse(r.samples(201)[:-1]))
        return self._refined

    def tail_rule(self, i0: int) -> float:
        """Best displacement (BL) with the paper's tail-vertex arc weights on the same fields."""

        post = self.post(i0, "left")
        f = post.fields
        dag = build_dag(f.w1, f.w2, f.v1, post.optimum.dag.potential, weight_rule="tail")
        return longest_path_fast(dag).value / f.body_length

    def parameters(self) -> dict[str, Any]:
        s = self.settings
        return {
            "chain": "robot (config/robot.yaml)" if s.links is None else f"{s.links} equal links, length 1",
            "n_links": self.model.chain.n_links,
            "body_length_m": self.model.chain.body_length,
            "modes": s.modes,
            "elements_per_link": s.elements_per_link,
            "fs": s.fs,
            "ground": s.ground,
            "drag_ratio": s.drag_ratio,
            "theta_m_rad": self.theta_m,
            "theta_m_source": "given"
            if s.theta_m is not None
            else "largest box within the robot joint limits",
            "grid_n": s.grid,
            "weight_rule": s.weight_rule,
            "algorithm": "fast",
            "effective_threshold_bl": s.threshold_bl,
            "dense": {
                "family": "ellipse",
                "amplitude_rad": self.theta_m,
                "theta_rad": math.pi / 4,
                "phis": s.dense_phis,
            },
            "fs_study": "oal_gait.mechanics.fs_study.sweep_fs defaults (see the fs claims' detail)",
            "sensitivity_theta_m_rad": list(s.sensitivity_theta_m),
            "exact_motion": "direct force balance at the actual shape velocity; one fixed post tracked along "
                            "the "
            "body (oal_gait.obstacles.one_post); refine_evals " + str(s.refine_evals),
            "friction_eps_by_i0": {str(k): v for k, v in self.friction_eps.items()},
            "tolerances": TOLERANCES,
            "tuned_to_paper": False,
        }


def _axis_gap_to_diagonal(angle: float) -> float:
    """|angle - pi/4| between axes (angles mod pi), in [0, pi/2]."""
    return abs((angle - math.pi / 4 + math.pi / 2) % math.pi - math.pi / 2)


def ellipse_claims(
    flatness: tuple[str, str], orientation: tuple[str, str], fit: Any, tol_f: float, tol_o: float,
    detail: str,
) -> list[dict[str, Any]]:
    """The paper's two ellipse claims (flatness ~0.5, oriented at ~pi/4) of a fitted ellipse; each
    (id, text)."""
    return [
        _claim(flatness[0], flatness[1], 0.5, round(fit.flatness, 4), abs(fit.flatness - 0.5) <= tol_f,
               f"+-{tol_f}", detail),
        _claim(orientation[0], orientation[1], round(math.pi / 4, 4), round(fit.orientation_rad, 4),
               _axis_gap_to_diagonal(fit.orientation_rad) <= tol_o, f"+-{tol_o:.3f} rad (axis angles mod pi)",
               detail),
    ]


def _claim(
    cid: str, text: str, paper: Any, ours: Any, holds: bool, tolerance: str, detail: str = ""
) -> dict[str, Any]:
    return {
        "id": cid,
        "claim": text,
        "paper": paper,
        "ours": ours,
        "holds": bool(holds),
        "tolerance": tolerance,
        "detail": detail,
    }


def claims(study: Study) -> list[dict[str, Any]]:
    """Every claim of the paper this model can check, with our number and whether it holds."""
    out: list[dict[str, Any]] = []
    rel = TOLERANCES["displacement_rel"]
    paper_disp = {1: 0.35, 2: 0.12, 3: 0.06}
    ours_disp = {}
    table = study.theta_m_table()

    def by_theta(i0: int) -> str:
        return "; ".join(
            f"theta_m {r['theta_m'] if r['theta_m'] == 'box' else format(r['theta_m'], 'g')} "
            f"({r['theta_m_rad']:.3f} rad, n = {r['grid_n']}): paper {r['paper_bl']:.4f} BL, exact "
            f"cycle {r['exact_forward_bl']:+.4f} BL, turn {r['exact_turn_rad']:+.3f} rad"
            for r in table
            if r["i0"] == i0
        )

    for i0, p in paper_disp.items():
        post = study.post(i0, "left")
        d = post.displacement_bl
        pose = path_pose_change(study.model, i0, post.optimum.path.shapes)
        body = post.fields.body_length
        ours_disp[i0] = d
        out.append(
            _claim(
                f"best_displacement_i0_{i0}",
                f"best single-post gait, contact on link {i0}: displacement per interaction (BL)",
                p,
                round(d, 4),
                abs(d - p) <= rel * p,
                f"within {rel:.0%} of the paper",
                f"path {len(post.optimum.path.vertices)} vertices from "
                f"{np.round(post.optimum.path.start, 3).tolist()} "
                f"to {np.round(post.optimum.path.end, 3).tolist()}; V2 non-conservative residual "
                f"{post.optimum.v2_residual:.3f}; exact SE(2) pose change of link {i0} along the path (x, y "
                "in its "
                f"initial axes): x {pose[0] / body:.4f} BL, y {pose[1] / body:.4f} BL, turn {pose[2]:.3f} "
                "rad; "
                f"with the paper's tail-vertex weights {study.tail_rule(i0):.4f} BL; by theta_m (reported, "
                "not "
                f"used to choose it): " + by_theta(i0),
            )
        )
        box = next(r for r in table if r["i0"] == i0 and r["theta_m"] == "box")
        ex = box["exact_forward_bl"]
        out.append(
            _claim(
                f"best_displacement_exact_i0_{i0}",
                f"the paper's best single-post gait for link {i0}, moved exactly (path closed by its return "
                "stroke, one fixed post, direct force balance): centroid displacement per cycle (BL)",
                p,
                round(ex, 4),
                abs(ex - p) <= rel * p,
                f"within {rel:.0%} of the paper",
                f"turn {box['exact_turn_rad']:+.3f} rad per cycle, contact "
                f"{box['exact_contact_fraction']:.0%} of the "
                f"cycle; by theta_m: " + by_theta(i0),
            )
        )
    dec = ours_disp[1] > ours_disp[2] > ours_disp[3]
    out.append(
        _claim(
            "displacement_decreases_head_to_midbody",
            "head contact beats mid-body contact: displacement decreases from i0 = 1 to 3",
            [0.35, 0.12, 0.06],
            [round(ours_disp[k], 4) for k in (1, 2, 3)],
            dec,
            "strictly decreasing",
        )
    )
    thetas = list(dict.fromkeys(r["theta_m"] for r in table))
    series = {
        str(tm): {
            obj: [round(r[key], 4) for r in table if r["theta_m"] == tm]
            for obj, key in (("paper", "paper_bl"), ("exact", "exact_forward_bl"))
        }
        for tm in thetas
    }
    every = all(v[0] > v[1] > v[2] for t in series.values() for v in t.values())
    out.append(
        _claim(
            "displacement_decreases_at_every_theta_m",
            "head contact beats mid-body contact at every theta_m, for the paper's objective and the "
            "exact closed cycle",
            [0.35, 0.12, 0.06],
            series,
            every,
            "strictly decreasing from i0 = 1 to 3 in every row",
            "theta_m values 0.6, 0.8, 1.0 rad (n = 20) and the joint-limit box; no theta_m is tuned",
        )
    )
    right = study.post(1, "right").displacement_bl
    out.append(
        _claim(
            "left_right_mirror",
            "a right-hand post is the mirror image of a left-hand one",
            "symmetric",
            {"left": round(ours_disp[1], 6), "right": round(right, 6)},
            abs(right - ours_disp[1]) <= 1e-9 * max(1.0, abs(right)),
            "equal to 1e-9",
        )
    )

    cons = {
        i0: contact_consistency(study.model, i0, "left", study.theta_m, samples=300, seed=i0)
        for i0 in (1, 2, 3)
    }
    out.append(
        _claim(
            "contact_force_compressive_iff_pressing",
            "the frictionless post pushes (compressive force) exactly when the free motion presses into it",
            "assumed (Sec. Inequality Constraints)",
            {str(k): round(c.fraction, 4) for k, c in cons.items()},
            all(c.fraction == 1.0 for c in cons.values()),
            "every sampled (w, w_dot)",
            f"direct balance solves at {cons[1].samples} random (w, w_dot) per i0, {study.settings.ground} "
            "ground; for viscous drag it holds by construction",
        )
    )
    counts = {i0: study.effective(i0)["left"].count for i0 in (1, 2, 3)}
    out.append(
        _claim(
            "effective_paths_decrease",
            "the number of effective paths (> 0.1 BL) decreases from head to mid-body; none for i0 = 3",
            "decreasing, 0 for i0 = 3",
            counts,
            counts[1] >= counts[2] >= counts[3] and counts[3] == 0,
            "non-increasing and 0 at i0 = 3",
        )
    )
    fit = study.template_fit(1)
    tol_f, tol_o = TOLERANCES["flatness_abs"], TOLERANCES["orientation_abs"]
    if fit is None:
        out.append(
            _claim(
                "ellipse_flatness",
                "effective head-contact gaits fit an ellipse of flatness ~0.5",
                0.5,
                None,
                False,
                f"+-{tol_f}",
                "too few effective paths to fit",
            )
        )
        out.append(
            _claim(
                "ellipse_orientation",
                "fitted ellipse oriented at ~pi/4",
                math.pi / 4,
                None,
                False,
                f"+-{tol_o:.3f} rad",
                "too few effective paths to fit",
            )
        )
    else:
        out += ellipse_claims(
            ("ellipse_flatness", "effective head-contact gaits fit an ellipse of flatness ~0.5"),
            ("ellipse_orientation", "fitted ellipse oriented at ~pi/4 from the w1 axis"), fit, tol_f, tol_o,
            f"left and right effective paths of i0 = 1 together, {counts[1]} per side",
        )
    refined, rfit = study.exact_template()
    rc = refined.cycle
    exact_detail = (
        f"ellipse fitted to the refined head-contact gait (left post, Fourier, {refined.gait.harmonics} "
        f"harmonics, from {refined.seed}): {rc.forward_bl:+.4f} BL, turn {rc.turn_rad:+.3f} rad per "
        f"cycle, contact at phase {rc.contact_phase:.3f}"
        + (
            ""
            if fit is None
            else f"; the lattice fit: flatness {fit.flatness:.3f}, orientation {fit.orientation_rad:.3f} rad"
        )
    )
    out += ellipse_claims(
        ("ellipse_flatness_exact",
         "the best head-contact gait on the exact motion is an ellipse of flatness ~0.5"),
        ("ellipse_orientation_exact", "the best head-contact gait on the exact motion is oriented at ~pi/4"),
        rfit, tol_f, tol_o, exact_detail,
    )
    sweep = study.fs_sweep()
    tol_fs = TOLERANCES["fs_abs"]
    curls = ", ".join(f"{q.fs:.1f}:{q.curl_frobenius:.3f}" for q in sweep.points)
    out.append(
        _claim(
            "fs_largest_curl",
            "the spatial frequency with the largest curl norm",
            0.5,
            round(float(sweep.peak_curl_fs), 3),
            abs(sweep.peak_curl_fs - 0.5) <= tol_fs + 1e-9,
            f"+-{tol_fs}",
            f"forward-row curl Frobenius norm per f_s: {curls}; settings {sweep.settings}",
        )
    )
    walls = ", ".join(f"{q.fs:.1f}:{q.walls_forward_integral:.4f}" for q in sweep.points)
    out.append(
        _claim(
            "fs_walls_backward_peak",
            "between parallel walls the robot moves backward, fastest at f_s = 0.5",
            {"direction": "backward", "peak_fs": 0.5},
            {
                "direction": "backward" if sweep.peak_walls_value < 0 else "forward",
                "peak_fs": round(float(sweep.peak_walls_fs), 3),
                "peak_bl": round(sweep.peak_walls_value, 4),
            },
            sweep.peak_walls_value < 0 and abs(sweep.peak_walls_fs - 0.5) <= tol_fs + 1e-9,
            f"backward and peak within +-{tol_fs}",
            f"exact forward displacement (BL/cycle) per f_s: {walls}; linearised (A(w) w_dot, the "
            "paper's model): " + ", ".join(f"{q.fs:.1f}:{q.walls_linearised:.4f}" for q in sweep.points),
        )
    )
    phis, disp = study.dense_sweep()
    j = int(np.argmax(disp))
    _, half = study.dense_sweep(0.5 * study.theta_m)
    out.append(
        _claim(
            "dense_optimum_travelling_wave",
            "among dense posts the best ellipse gait (phi in [0, pi/2]) is the travelling wave",
            round(math.pi / 2, 4),
            round(float(phis[j]), 4),
            j == phis.size - 1,
            "argmax at phi = pi/2 (the last sweep point)",
            "displacement (BL) per phi: "
            + ", ".join(f"{a:.2f}:{b:.4f}" for a, b in zip(phis, disp, strict=True))
            + f"; at half the amplitude the argmax is phi = {phis[int(np.argmax(half))]:.2f}: "
            + ", ".join(f"{a:.2f}:{b:.4f}" for a, b in zip(phis, half, strict=True)),
        )
    )
    return out


def run_all(settings: Settings | None = None) -> tuple[Study, list[dict[str, Any]]]:
    study = Study(settings or Settings())
    return study, claims(study)


def settings_dict(settings: Settings) -> dict[str, Any]:
    return asdict(settings)


def _library_entry(
    name: str, description: str, detail: str, n_joints: int, fs: float, shape: dict[str, Any]
) -> dict[str, Any]:
    return {
        "name": name,
        "description": description,
        "source": {"kind": "optimizer", "detail": detail},
        "n_yaw_joints": int(n_joints),
        "fs": float(fs),
        "shape": shape,
    }


def _spline_peak(table: np.ndarray, n_joints: int, fs: float) -> float:
    """Peak |joint angle| of a shape table as the gait library interpolates it."""

    raw = {
        "name": "probe",
        "description": "",
        "source": {"kind": "optimizer", "detail": ""},
        "n_yaw_joints": n_joints,
        "fs": fs,
        "shape": {"table": {"space": "shape", "samples": table.tolist()}},
    }
    return float(np.max(parse_gait(raw, "probe").evaluator().max_abs_joint_angles()))


def optimized_library(
    study: Study,
    i0: int = 1,
    samples: int = 101,
    refined: bool = True,
    *,
    workers: int = 1,
    scheduler: str | None = None,
    progress: bool | None = None,
) -> dict[str, Any]:
    """Gait-library data (the schema of oal_gait.gaits.library) of the optimizer's head-contact gaits.

    Tables: the optimal lattice path for a left and for a right post, closed by the straight
    return stroke and resampled uniformly in arc length (``templates.closed_table``).
    Ellipses: the ellipse-family member of the fit to the effective paths of both sides
    (one fit, centred on the shape origin, so the left and right entries share it: the side
    is a matter of when the post is met in the cycle, not of the shape). Every joint angle
    is checked against the robot's limits; an entry that would exceed them is an error.
    The refinements (``refined``) run on ``workers`` Dask workers or the cluster at ``scheduler``.
    """

    s = study.settings
    if s.links is not None or s.modes != "serpenoid":
        raise ValueError("gait-library entries are for the robot of config/robot.yaml with serpenoid modes")
    basis = study.model.basis
    n_joints = study.model.chain.n_joints
    limit = float(robot_joint_limits(n_joints).min())
    cmd = (
        f"oal templates --export <file> --grid {s.grid} --fs {s.fs} --ground {s.ground} "
        f"--drag-ratio {s.drag_ratio}" + (f" --theta-m {s.theta_m}" if s.theta_m is not None else "")
    )
    gaits = []
    for side in ("left", "right"):
        post = study.post(i0, side)
        table = closed_table(post.optimum.path.shapes, samples)
        peak = max_joint_angle(basis, table)
        if peak > limit + 1e-9:
            raise ValueError(
                f"optimal {side} table reaches {peak:.4f} rad, beyond the joint limit {limit} rad"
            )
        # The gait node interpolates tables with a periodic cubic spline, which overshoots a
        # little at the path's corners: shrink the table toward the origin just enough that the
        # interpolated command stays within the limits (the factor is reported).
        factor = 1.0
        for _ in range(3):
            spline_peak = _spline_peak(table * factor, n_joints, s.fs)
            if spline_peak <= limit:
                break
            factor *= (limit / spline_peak) * (1.0 - 1e-6)
        exported = table * factor
        cyc = closed_cycle(
            study.model, table_path(exported), i0, side, 0.0, n_steps=FINAL_STEPS, offset=study.post_offset
        )
        gaits.append(
            _library_entry(
                f"head_contact_{side}_table",
                f"The paper's lattice method: optimal lattice path for a {side}-hand post on link {i0}, "
                f"{post.displacement_bl:.3f} BL by the paper's first-order score (model: {s.ground} ground, "
                "theta_m "
                f"{study.theta_m:.3f} rad, {s.grid + 1}^2 lattice). Open path closed by the straight return "
                f"stroke, {samples} samples uniform in arc length"
                + (
                    f"; scaled by {factor:.6f} so the spline-interpolated command stays within the "
                    f"{limit} rad joint limit"
                    if factor < 1.0
                    else ""
                )
                + f". Exact closed cycle with the post met at phase 0: {cyc.forward_bl:+.3f} BL forward, "
                  "turn "
                f"{cyc.turn_rad:+.3f} rad (see prediction; the refined_link* gaits do better).",
                f"oal optimize --i0 {i0} --side {side} --grid {s.grid} --fs {s.fs} --ground {s.ground}; "
                + cmd,
                n_joints,
                s.fs,
                {"table": {"space": "shape", "samples": exported.tolist()}},
            )
        )
        gaits[-1]["prediction"] = _prediction(
            cyc, "paper's lattice path, exact closed cycle (one fixed post)", design_settings(study)
        )
    fit = study.template_fit(i0)
    if fit is not None:
        eff = study.effective(i0)
        sense = turning_sense(eff["left"].paths + eff["right"].paths)
        templ = template_from_fit(fit, clockwise=sense < 0)
        amp = templ.amplitude

        peak = max_joint_angle(basis, ellipse(phases(721), amp, templ.phi, templ.theta))
        scaled = peak > limit
        if scaled:
            amp *= limit / peak
        for side in ("left", "right"):
            gaits.append(
                _library_entry(
                    f"head_contact_{side}_ellipse",
                    f"Ellipse template fitted to the effective head-contact paths (> {s.threshold_bl} BL) of "
                    "both "
                    f"post sides: flatness {fit.flatness:.3f}, orientation {fit.orientation_rad:.3f} rad, "
                    f"{'clockwise' if sense < 0 else 'counter-clockwise'} like the paths"
                    + (f"; amplitude scaled by {limit / peak:.3f} to the joint limit" if scaled else "")
                    + f". Same template for a {side}-hand post (the fit is shared by both sides).",
                    cmd,
                    n_joints,
                    s.fs,
                    {
                        "template": {
                            "family": "ellipse",
                            "amplitude": float(amp),
                            "phi": float(templ.phi),
                            "theta": float(templ.theta),
                        }
                    },
                )
            )
    if refined:
        gaits.extend(
            refined_entries(
                study, samples, n_joints, limit, cmd, workers=workers, scheduler=scheduler, progress=progress
            )
        )
    return {"library": "optimized", "gaits": gaits}


def design_settings(study: Study) -> dict[str, Any]:
    """The model settings a gait of the optimized library is designed and predicted with."""
    s = study.settings
    return {
        "ground": s.ground,
        "drag_ratio": s.drag_ratio,
        "fs": s.fs,
        "elements_per_link": s.elements_per_link,
        "friction_eps_m_s": float(getattr(study.model.ground, "eps", 0.0)),
        "steps_per_cycle": FINAL_STEPS,
        "body_frame": "com-mean (centroid, mean link orientation)",
        "post_offset_m": study.post_offset,
        "scenario": "one fixed frictionless round post touching link i0's midpoint on the given side at "
        "contact_phase (its centre post_offset_m = post radius + half the body width from the midline); "
        "the body as capsules, the post sliding along links, rolling over joints and tips or wedged on "
        "two links, left when the direct balance's contact force would pull, met again if the body "
        "comes back",
        "objective": OBJECTIVE,
        "joint_limit_rad": float(robot_joint_limits(study.model.chain.n_joints).min()),
    }


def _prediction(cyc: ClosedCycle, method: str, settings: dict[str, Any]) -> dict[str, Any]:
    return {
        "method": method,
        "forward_bl": round(cyc.forward_bl, 6),
        "lateral_bl": round(cyc.lateral_bl, 6),
        "turn_rad": round(cyc.turn_rad, 6),
        "contact_phase": round(cyc.contact_phase, 6),
        "contact_fraction": round(cyc.contact_fraction, 6),
        "i0": cyc.i0,
        "side": cyc.side,
        "model": settings,
    }


def table_path(samples: np.ndarray) -> GaitPath:
    """The shape curve the gait library makes of a table (periodic cubic spline uniform in
    phase), as a GaitPath in t = 2 pi phase: what the robot runs."""
    spline = CubicSpline(np.linspace(0.0, 1.0, len(samples)), samples, axis=0, bc_type="periodic")
    deriv = spline.derivative()
    return GaitPath(
        lambda t: spline(np.mod(np.asarray(t) / TWO_PI, 1.0)),
        lambda t: deriv(np.mod(np.asarray(t) / TWO_PI, 1.0)) / TWO_PI,
        "table",
    )


def refine_left(i0: int, settings: Settings) -> Refined:
    """The refined gait for a left post on link i0 in the model of ``settings`` (a task of its own:
    the exports run the three links on the cluster)."""
    study = Study(settings)
    model = study.model
    limit = float(robot_joint_limits(model.chain.n_joints).min())
    return refine(
        model,
        i0,
        "left",
        limit,
        default_seeds(model, limit, study.post(i0, "left").optimum.path.shapes),
        budget_s=math.inf,
        offset=study.post_offset,
    )  # stop on the evaluation count only: reproducible


def refined_entries(
    study: Study,
    samples: int,
    n_joints: int,
    limit: float,
    cmd: str,
    *,
    workers: int = 1,
    scheduler: str | None = None,
    progress: bool | None = None,
) -> list[dict[str, Any]]:
    """Refined gaits (``oal optimize --refine``) for posts on links 1..3, left and right.

    The left post's gait is refined; the right post's is its mirror image w -> -w at the same
    contact phase. Each entry's prediction is the closed cycle of the exported table itself
    (as the library interpolates it), for its own side, in the design model.
    """
    s = study.settings
    model = study.model
    settings = design_settings(study)
    out = []
    links = (1, 2, 3)
    found = map_ordered(
        partial(refine_left, settings=s), links, workers=workers, scheduler=scheduler, progress=progress,
        label="refinements",
    )
    for i0, r in zip(links, found, strict=True):
        left = r.samples(samples)
        left[-1] = left[0]
        peak = _spline_peak(left, n_joints, s.fs)
        if peak > limit:  # the library's spline of the smooth curve stays within 1e-6 of it
            left *= limit / peak * (1.0 - 1e-9)
        for side, table in (("left", left), ("right", -left)):
            cyc = closed_cycle(
                model,
                table_path(table),
                i0,
                side,
                r.cycle.contact_phase,
                n_steps=FINAL_STEPS,
                offset=study.post_offset,
            )
            pred = _prediction(cyc, "refined Fourier gait, exact closed cycle (one fixed post)", settings)
            desc = (
                f"Refined gait for a {side}-hand post met by link {i0} at phase {cyc.contact_phase:.3f}: "
                f"predicted {cyc.forward_bl:+.3f} BL forward, {cyc.lateral_bl:+.3f} BL lateral, turn "
                f"{cyc.turn_rad:+.3f} rad per cycle (contact {cyc.contact_fraction:.0%} of the cycle). "
                f"Fourier gait ({r.gait.harmonics} harmonics) from {r.seed}"
                + ("" if side == "left" else ", mirrored from the left-post gait")
                + "."
            )
            entry = _library_entry(
                f"refined_link{i0}_{side}",
                desc,
                f"oal optimize --i0 {i0} --side left --refine; " + cmd,
                n_joints,
                s.fs,
                {"table": {"space": "shape", "samples": table.tolist()}},
            )
            entry["prediction"] = pred
            out.append(entry)
    return out
