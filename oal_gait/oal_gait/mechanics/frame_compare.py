"""Which body frame makes the height functions predict a gait's motion: the gait library in two frames.

For every shape-space gait of the library, in each frame: the exact net motion per cycle, the
linearised one (A(w) w_dot integrated exactly) and the Lie-bracket corrected body-velocity
integral (area integral of DA = curl + [A1, A2]); the errors of the estimate against both.
Hatton & Choset's claim checked here: in minimum perturbation coordinates the corrected estimate
is closer (docs/min-perturbation.md).
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy.interpolate import CubicSpline

from oal_gait.gaits.library import Gait, TableShape, TemplateShape, load_gaits
from oal_gait.mechanics.connection import Model
from oal_gait.mechanics.reconstruction import TWO_PI, GaitPath, evaluate_gait

#: The frames compared by default.
DEFAULT_FRAMES = ("com-mean", "min-perturbation")
#: Estimate errors closer than this (BL) count as a tie between frames.
TIE_BL = 1e-6


def library_path(gait: Gait) -> GaitPath | None:
    """The shape-space curve of a library gait as a GaitPath in t = 2 pi phase (None: joint-space table)."""
    shape = gait.shape
    if isinstance(shape, TemplateShape):
        return GaitPath(
            lambda t: shape.shape(np.asarray(t) / TWO_PI),
            lambda t: shape.shape_rate(np.asarray(t) / TWO_PI) / TWO_PI,
            gait.name,
        )
    assert isinstance(shape, TableShape)
    if shape.space != "shape":
        return None
    spline: CubicSpline = shape.spline()
    deriv = spline.derivative()
    return GaitPath(
        lambda t: spline(np.mod(np.asarray(t) / TWO_PI, 1.0)),
        lambda t: deriv(np.mod(np.asarray(t) / TWO_PI, 1.0)) / TWO_PI,
        gait.name,
    )


@dataclass(frozen=True)
class FrameRow:
    """One gait in one frame: motions per cycle (x, y in body lengths, theta in rad)."""

    gait: str
    frame: str
    exact: np.ndarray
    linearised: np.ndarray
    DA_estimate: np.ndarray
    curl_estimate: np.ndarray

    @staticmethod
    def _err(a: np.ndarray, b: np.ndarray) -> dict[str, float]:
        return {"xy_bl": float(np.hypot(*(a[:2] - b[:2]))), "theta_rad": float(abs(a[2] - b[2]))}

    def as_dict(self) -> dict[str, Any]:
        return {
            "gait": self.gait,
            "frame": self.frame,
            "exact": self.exact.round(6).tolist(),
            "linearised": self.linearised.round(6).tolist(),
            "DA_estimate": self.DA_estimate.round(6).tolist(),
            "curl_estimate": self.curl_estimate.round(6).tolist(),
            "DA_error_vs_exact": self._err(self.DA_estimate, self.exact),
            "DA_error_vs_linearised": self._err(self.DA_estimate, self.linearised),
            "curl_error_vs_linearised": self._err(self.curl_estimate, self.linearised),
        }


def compare_frames(
    gaits: Iterable[Gait],
    *,
    ground: str = "coulomb",
    drag_ratio: float = 1.0,
    frames: Sequence[str] = DEFAULT_FRAMES,
    n_steps: int = 256,
    n_t: int = 96,
    n_s: int = 6,
    mp_grid: int = 21,
    mp_range: float | None = None,
) -> list[FrameRow]:
    """Every shape-space gait in every frame, on the robot of config/robot.yaml (one model per f_s)."""
    models: dict[tuple[float, str], Model] = {}
    rows = []
    for gait in gaits:
        path = library_path(gait)
        if path is None:
            continue
        for frame in frames:
            key = (gait.fs, frame)
            if key not in models:
                models[key] = Model.default(
                    fs=gait.fs, ground=ground, frame=frame, drag_ratio=drag_ratio, mp_grid=mp_grid,
                    mp_range=mp_range,
                )
            m = models[key]
            if m.chain.n_joints != gait.n_yaw_joints:
                break
            est = evaluate_gait(m, path, n_steps=n_steps, n_t=n_t, n_s=n_s)
            scale = np.array([m.chain.body_length, m.chain.body_length, 1.0])
            rows.append(FrameRow(gait.name, frame, est.exact / scale, est.linearised / scale,
                                 est.DA_estimate / scale, est.curl_estimate / scale))
    return rows


def summary(rows: Sequence[FrameRow]) -> dict[str, Any]:
    """Per frame: mean errors of the DA estimate, and in how many gaits each frame is the closest."""
    frames = list(dict.fromkeys(r.frame for r in rows))
    out: dict[str, Any] = {}
    for ref in ("exact", "linearised"):
        key = f"DA_error_vs_{ref}"
        per = {f: [r.as_dict()[key] for r in rows if r.frame == f] for f in frames}
        out[key] = {
            f: {
                "mean_xy_bl": float(np.mean([e["xy_bl"] for e in v])) if v else math.nan,
                "mean_theta_rad": float(np.mean([e["theta_rad"] for e in v])) if v else math.nan,
            }
            for f, v in per.items()
        }
        by_gait: dict[str, dict[str, float]] = {}
        for r in rows:
            by_gait.setdefault(r.gait, {})[r.frame] = r.as_dict()[key]["xy_bl"]
        closest = dict.fromkeys([*frames, "tie"], 0)
        for g in by_gait.values():
            if len(g) != len(frames):
                continue
            vals = sorted(g.values())
            closest["tie" if vals[1] - vals[0] <= TIE_BL else min(g, key=g.__getitem__)] += 1
        out[f"closest_xy_vs_{ref}"] = closest
    out["gaits"] = len({r.gait for r in rows})
    return out


def library_gaits(names: Sequence[str] | None = None) -> list[Gait]:
    """The gaits of config/gaits/*.yaml (all, or the named ones in that order)."""
    gaits = load_gaits()
    if not names:
        return list(gaits.values())
    unknown = [n for n in names if n not in gaits]
    if unknown:
        raise ValueError(f"unknown gait(s) {', '.join(unknown)}; known gaits: {', '.join(sorted(gaits))}")
    return [gaits[n] for n in names]
