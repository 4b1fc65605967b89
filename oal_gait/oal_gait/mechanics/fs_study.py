"""The paper's spatial-frequency study (Fig. "Lie bracket effect"): which f_s gains most from lateral forces.

Measures and defaults: docs/geometric-mechanics.md.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass, field

import numpy as np

from oal_description.modes import ShapeModeError
from oal_description.robot import load_robot
from oal_gait.mechanics.connection import Model, symmetric_axis
from oal_gait.mechanics.height import frobenius, height_grid
from oal_gait.mechanics.reconstruction import GaitPath, exact_displacement, line_integral


@dataclass(frozen=True)
class FsPoint:
    fs: float
    curl_frobenius: float
    walls_forward_integral: float
    walls_linearised: float = math.nan


@dataclass(frozen=True)
class FsSweep:
    points: tuple[FsPoint, ...]
    peak_curl_fs: float
    peak_walls_fs: float
    peak_walls_value: float
    settings: dict[str, object] = field(default_factory=dict)

    def as_dict(self) -> dict[str, object]:
        return {
            "points": [{"fs": p.fs, "curl_frobenius": p.curl_frobenius,
                        "walls_forward_integral": p.walls_forward_integral} for p in self.points],
            "peaks": {"curl_frobenius_fs": self.peak_curl_fs, "walls_forward_integral_fs": self.peak_walls_fs,
                      "walls_forward_integral_value": self.peak_walls_value},
            "walls_linearised": [p.walls_linearised for p in self.points],
            "settings": self.settings,
        }


def default_w_max(links: int | None) -> float:
    """Shape-space half range: the robot's smallest yaw joint limit, or pi/2 for equal-link chains."""
    if links is not None:
        return math.pi / 2

    return float(load_robot().yaw_limits_rad().min())


def sweep_fs(fs_values: Iterable[float], *, links: int | None = None, ground: str = "coulomb",
             drag_ratio: float = 1.0, frame: str = "com-mean", n_grid: int = 31, w_max: float | None = None,
             amplitude: float | None = None, n_steps: int = 128, mp_grid: int = 21,
             mp_range: float | None = None) -> FsSweep:
    """Curl Frobenius norm and parallel-walls forward integral for every f_s (see
    docs/geometric-mechanics.md). frame "min-perturbation" is built per f_s on an mp_grid grid over
    [-mp_range, mp_range]^2 (default: the study's own shape space)."""
    values = [float(f) for f in fs_values]
    if not values:
        raise ShapeModeError("need at least one f_s value")
    for f in values:
        if not (math.isfinite(f) and f > 0):
            raise ShapeModeError(f"spatial frequency f_s must be a finite number > 0, got {f!r}")
    w_max = default_w_max(links) if w_max is None else float(w_max)
    axis = symmetric_axis(w_max, n_grid, "shape-space grid")
    amplitude = 0.5 * w_max if amplitude is None else float(amplitude)
    gait = GaitPath.ellipse(amplitude, math.pi / 2)
    points = []
    for fs in values:
        model = Model.build(
            links=links, modes="serpenoid", fs=fs, ground=ground, drag_ratio=drag_ratio, frame=frame,
            mp_grid=mp_grid, mp_range=w_max if mp_range is None else mp_range,
        )
        hg = height_grid(model, axis, axis)
        bl = model.chain.body_length
        walls = exact_displacement(model, gait, n_steps, fixed=("y", "theta"))[0] / bl
        linear = line_integral(model, gait, n_steps, fixed=("y", "theta"))[0] / bl
        points.append(FsPoint(fs, frobenius(hg.curl[..., 0], axis, axis), float(walls), float(linear)))
    curl = np.array([p.curl_frobenius for p in points])
    walls_v = np.array([p.walls_forward_integral for p in points])
    k_walls = int(np.argmax(np.abs(walls_v)))
    settings: dict[str, object] = {
        "links": links if links is not None else "robot",
        "ground": ground,
        "drag_ratio": drag_ratio,
        "frame": frame,
        **({"mp_grid": mp_grid, "mp_range": w_max if mp_range is None else mp_range}
           if frame == "min-perturbation" else {}),
        "n_grid": n_grid,
        "w_max": w_max,
        "amplitude": amplitude,
        "gait": "travelling wave (ellipse phi=pi/2)",
        "walls_units": "body lengths per cycle",
        "walls_motion": "exact: force balance solved for the actual shape velocity (walls_linearised: A(w) "
                        "w_dot)",
    }
    return FsSweep(
        tuple(points), points[int(np.argmax(curl))].fs, points[k_walls].fs, float(walls_v[k_walls]), settings
    )
