"""The paper's conclusions C1, C3 and C4 measured in two body frames, side by side (``oal reproduce``).

The paper's numbered conclusions: C1 a threshold post spacing (one post moves the robot at most
~0.35 BL per interaction), C3 elliptical gaits for sparse posts (0.35 / 0.12 / 0.06 BL for
contact on links 1..3; effective gaits fit an ellipse of flatness ~0.5 at ~pi/4), C4 the
travelling wave for dense posts; each in com-mean and in minimum perturbation coordinates
(docs/min-perturbation.md). What the frame changes:

- the lattice objective V1 (the forward row of the connection with link i0 held laterally) is
  measured in the frame: the exact frame change of the constrained connection from link i0's
  frame (the paper's, reported beside it); V2 and the contact force are the contact link's;
- a closed cycle's exact net motion is conjugated by the frame offset at its start shape;
- optionally the refined gait is searched again with its objective measured in the frame;
- the dense posts hold the lateral and rotational velocity of the frame's axis.

Same tolerances as :func:`reproduce.claims`; nothing is tuned.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from oal_gait.gaits.paths import ellipse, phases
from oal_gait.mechanics.connection import Model, offset_field
from oal_gait.mechanics.min_perturbation import MIN_PERTURBATION, OffsetField
from oal_gait.mechanics.reconstruction import GaitPath
from oal_gait.obstacles.cycle_frames import cycle_in_frame, fields_in_frame
from oal_gait.obstacles.one_post import CycleError, lattice_cycle
from oal_gait.obstacles.post_model import PostFields, dense_displacement
from oal_gait.obstacles.refine import Refined, default_seeds, refine
from oal_gait.obstacles.reproduce import TOLERANCES, Study, _claim, ellipse_claims, robot_joint_limits
from oal_gait.obstacles.templates import EllipseFit, moment_ellipse

#: The frames `oal reproduce` can put side by side.
FRAMES = ("com-mean", MIN_PERTURBATION)
PAPER_DISPLACEMENT = {1: 0.35, 2: 0.12, 3: 0.06}


def check_frames(frames: list[str]) -> list[str]:
    """Validated, de-duplicated frame names (one clear error listing the allowed ones)."""
    out = list(dict.fromkeys(f.strip().lower() for f in frames if f.strip()))
    bad = [f for f in out if f not in FRAMES]
    if bad or not out:
        raise ValueError(
            f"--frames: unknown frame(s) {', '.join(bad) or '(none given)'}; allowed: "
            f"{', '.join(FRAMES)}"
        )
    return out


@dataclass
class FrameStudy(Study):
    """A study with everything frame-dependent measured in ``frame``: the lattice's forward row V1
    (so its optimum, effective paths and ellipse fit), the refined gait's objective, the dense
    posts' held axis; closed cycles' net motions are conjugated into the frame."""

    frame: str = "com-mean"
    _frame_model: Model | None = None
    _in_frame: dict[int, PostFields] = field(default_factory=dict)
    _cycles: dict[int, tuple[float, float]] = field(default_factory=dict)

    @property
    def frame_model(self) -> Model:
        """The study's model in this frame (a min-perturbation frame is built once)."""
        if self._frame_model is None:
            self._frame_model = self.model.with_frame(self.frame)
        return self._frame_model

    @property
    def offset(self) -> OffsetField | None:
        return offset_field(self.frame_model) if self.frame == MIN_PERTURBATION else None

    def fields(self, i0: int, side: str) -> PostFields:
        if i0 not in self._in_frame:
            self._in_frame[i0] = fields_in_frame(self.model, super().fields(i0, "left"), self.frame_model)
        left = self._in_frame[i0]
        return left if side == "left" else left.other_side()

    def exact_lattice(self, i0: int) -> tuple[float, float]:
        """(forward BL, turn rad) per cycle of this frame's best lattice gait for a left post on link
        i0, closed by its return stroke, exactly, measured in this frame (NaN, NaN where the one-post
        model cannot run that cycle, e.g. the post would start inside another link)."""
        if i0 not in self._cycles:
            shapes = self.post(i0, "left").optimum.path.shapes
            try:
                cyc, _ = lattice_cycle(
                    self.model,
                    i0,
                    "left",
                    shapes,
                    joint_limit=robot_joint_limits(self.model.chain.n_joints),
                    offset=self.post_offset,
                )
            except CycleError:
                self._cycles[i0] = (math.nan, math.nan)
                return self._cycles[i0]
            cyc = cycle_in_frame(
                cyc, GaitPath.polygon(shapes), float(self.model.chain.body_length), self.offset
            )
            self._cycles[i0] = (cyc.forward_bl, cyc.turn_rad)
        return self._cycles[i0]

    def dense_sweep(self, amplitude: float | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Dense-post displacement (BL) of the ellipse family vs phi, the posts holding this frame."""
        amp = self.theta_m if amplitude is None else float(amplitude)
        phis = np.linspace(0.0, math.pi / 2, self.settings.dense_phis)
        t = phases(241)
        disp = [
            abs(dense_displacement(self.frame_model, ellipse(t, amp, float(p)), frame=self.frame))
            for p in phis
        ]
        return phis, np.asarray(disp)


def refined_in_frame(study: Study, offset: OffsetField) -> tuple[Refined, EllipseFit]:
    """The study's refinement (same seeds, evaluations and post) with the objective's forward
    displacement measured in the offset frame, and the moment ellipse of the result."""
    lim = float(robot_joint_limits(study.model.chain.n_joints).min())
    seeds = default_seeds(study.model, lim, study.post(1, "left").optimum.path.shapes)
    r = refine(
        study.model,
        1,
        "left",
        lim,
        seeds,
        budget_s=math.inf,
        max_evals=study.settings.refine_evals,
        offset=study.post_offset,
        frame=offset,
    )
    return r, moment_ellipse(r.samples(201)[:-1])


def frame_claims(study: Study, frames: list[str], refined: bool = False) -> list[dict[str, Any]]:
    """C1, C3 and C4 in every frame: rows like :func:`reproduce.claims`, id ``<claim>@<frame>``
    and a ``frame`` key. ``refined=True`` adds the refined-gait ellipse (a refinement per frame
    other than com-mean, whose refinement is the study's)."""
    rel = TOLERANCES["displacement_rel"]
    tol_f, tol_o = TOLERANCES["flatness_abs"], TOLERANCES["orientation_abs"]
    contact = {i0: round(study.post(i0, "left").displacement_bl, 4) for i0 in (1, 2, 3)}
    rows: list[dict[str, Any]] = []
    for frame in check_frames(frames):
        view = FrameStudy(study.settings, frame=frame)
        view._fields, view.friction_eps, view._model = study._fields, study.friction_eps, study._model
        score = {i0: view.post(i0, "left").displacement_bl for i0 in (1, 2, 3)}
        exact = {i0: view.exact_lattice(i0) for i0 in (1, 2, 3)}
        where = f"V1 (the constrained forward row) in the {frame} frame"
        ex = ", ".join(f"link {k}: {exact[k][0]:+.4f} BL, turn {exact[k][1]:+.3f} rad" for k in (1, 2, 3))
        out = [
            _claim(
                "C1_single_post_threshold",
                "C1: one post moves the robot at most ~0.35 BL per interaction (best head-contact gait, "
                "the paper's first-order objective)",
                0.35,
                round(score[1], 4),
                abs(score[1] - 0.35) <= rel * 0.35,
                f"within {rel:.0%} of the paper",
                f"{where}; the same path closed by its return stroke, exactly, measured in {frame}: "
                f"{exact[1][0]:+.4f} BL, turn {exact[1][1]:+.3f} rad per cycle; in the contact link's frame "
                f"(the paper's) the score is {contact[1]:.4f} BL",
            ),
            _claim(
                "C3_sparse_displacement_i0_123",
                "C3: best single-post displacement for contact on links 1, 2, 3 (first-order objective)",
                [0.35, 0.12, 0.06],
                [round(score[k], 4) for k in (1, 2, 3)],
                all(abs(score[k] - p) <= rel * p for k, p in PAPER_DISPLACEMENT.items()),
                f"each within {rel:.0%} of the paper",
                f"{where}; decreasing from link 1 to 3: {score[1] > score[2] > score[3]}; exact closed "
                f"cycles in {frame}: {ex}; contact-frame scores {contact}",
            ),
        ]
        fit = view.template_fit(1)
        eff = view.effective(1)["left"].count
        if fit is None:
            out.append(
                _claim(
                    "C3_ellipse_flatness",
                    "C3: effective head-contact gaits fit an ellipse of flatness ~0.5",
                    0.5,
                    None,
                    False,
                    f"+-{tol_f}",
                    "too few effective paths to fit",
                )
            )
        else:
            detail = f"{where}; left and right effective paths of i0 = 1 together, {eff} per side"
            out += ellipse_claims(
                ("C3_ellipse_flatness", "C3: effective head-contact gaits fit an ellipse of flatness ~0.5"),
                ("C3_ellipse_orientation", "C3: ... oriented at ~pi/4"), fit, tol_f, tol_o, detail,
            )
        if refined:
            r, rfit = study.exact_template() if view.offset is None else refined_in_frame(study, view.offset)
            detail = (
                f"refined head-contact gait (left post) with the exact forward displacement measured in "
                f"{frame}: {r.cycle.forward_bl:+.4f} BL, turn {r.cycle.turn_rad:+.3f} rad per cycle, from "
                f"{r.seed}"
            )
            out += ellipse_claims(
                ("C3_ellipse_flatness_exact",
                 "C3: the best head-contact gait on the exact motion is an ellipse of flatness ~0.5"),
                ("C3_ellipse_orientation_exact", "C3: ... oriented at ~pi/4"), rfit, tol_f, tol_o, detail,
            )
        phis, disp = view.dense_sweep()
        j = int(np.argmax(disp))
        out.append(
            _claim(
                "C4_dense_travelling_wave",
                "C4: among dense posts the best ellipse gait (phi in [0, pi/2]) is the travelling wave",
                round(math.pi / 2, 4),
                round(float(phis[j]), 4),
                j == phis.size - 1,
                "argmax at phi = pi/2 (the last sweep point)",
                f"the posts hold the lateral and rotational velocity of the {frame} frame; exact "
                "displacement (BL) per phi: "
                + ", ".join(f"{a:.2f}:{b:.4f}" for a, b in zip(phis, disp, strict=True)),
            )
        )
        for row in out:
            rows.append(dict(row, id=f"{row['id']}@{frame}", frame=frame))
    return rows


def side_by_side(rows: list[dict[str, Any]]) -> list[str]:
    """Text lines: one per claim, its value and whether it holds in every frame."""
    frames = list(dict.fromkeys(r["frame"] for r in rows))
    ids = list(dict.fromkeys(r["id"].split("@")[0] for r in rows))
    by = {(r["id"].split("@")[0], r["frame"]): r for r in rows}
    lines = [f"{'claim (paper)':<44} " + " ".join(f"{f:>32}" for f in frames)]
    for cid in ids:
        first = next(by[(cid, f)] for f in frames if (cid, f) in by)
        cells = []
        for f in frames:
            r = by.get((cid, f))
            cells.append(
                f"{'-':>32}"
                if r is None
                else f"{str(r['ours']) + (' holds' if r['holds'] else ' FAILS'):>32}"
            )
        lines.append(f"{cid + ' (' + str(first['paper']) + ')':<44} " + " ".join(cells))
    return lines
