"""The one-post model replayed in the simulator (`oal sim --post-at`, stiff servos): a check
against a solver this model does not use (the simulator's implicit cone program with its own
contact detection, exact Coulomb cones and a compliant post), and the refined gaits'
predictions against what the simulated robot does with them."""

from __future__ import annotations

import csv
import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from oal_description.configdir import config_dir
from oal_gait.gaits import library as gaitlib
from oal_gait.gaits.library import TemplateShape, find_gait
from oal_gait.mechanics.connection import Model
from oal_gait.mechanics.reconstruction import GaitPath, reconstruct
from oal_gait.obstacles.one_post import closed_cycle
from oal_gait.obstacles.reproduce import table_path

OAL = Path(sys.executable).with_name("oal")
PERIOD = 4.0
MODEL = Model.default()


def _simulate(tmp_path: Path, gait: str, post_at: str, steps: int) -> tuple[dict[str, object], np.ndarray]:
    """One cycle of ``oal sim --post-at`` with stiff servos on the design's isotropic ground:
    its summary and the com-mean frame's poses at the step ends."""
    res = subprocess.run(
        [str(OAL), "sim", "--gait", gait, "--post-at", post_at, "--cycles", "1", "--servo", "stiff",
         "--drag-ratio", "1", "--period", str(PERIOD), "--steps-per-cycle", str(steps), "--no-animation",
         "--out", str(tmp_path), "--json"],
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert res.returncode == 0, res.stderr
    summary = json.loads(res.stdout)
    assert summary["frame"] == "com-mean"
    with (tmp_path / "body.csv").open() as fh:
        rows = list(csv.DictReader(fh))
    pose = np.array([[float(r["x_m"]), float(r["y_m"]), float(r["heading_rad"])] for r in rows])
    return summary, pose[: steps + 1]


@pytest.mark.parametrize(
    "i0, side, phase, steps, mm",
    [
        (2, "left", 0.25, 400, 2.0),  # slides along link 2, then over the joint to link 3
        (1, "left", 0.25, 400, 2.0),  # slides to the head tip and rolls over its round end
        (3, "right", 0.6, 400, 2.0),
    ],
)
def test_contact_phase_moves_the_centroid_as_the_simulator_does(tmp_path, i0, side, phase, steps, mm):
    """The library's travelling wave with one post: through the model's first contact phase the
    modelled centroid and the simulated one agree within 2 mm and 0.01 rad (the issue's replay
    bound); over the whole cycle, within 0.02 BL and 0.05 rad."""
    gait = find_gait("travelling_wave")
    shape = gait.shape
    assert isinstance(shape, TemplateShape)
    path = GaitPath.ellipse(shape.amplitude, shape.phi, shape.theta)
    cyc = closed_cycle(MODEL, path, i0, side, phase, n_steps=steps)
    m = cyc.s.size - 1  # steps of the first contact phase
    assert m > 20
    summary, pose = _simulate(tmp_path, gait.name, f"{i0}:{side}:{phase}", steps)
    err = np.hypot(*(cyc.centroid[: m + 1, :2] - pose[: m + 1, :2]).T)
    assert err.max() < mm * 1e-3, (int(err.argmax()), float(err.max()))
    assert np.abs(cyc.centroid[: m + 1, 2] - pose[: m + 1, 2]).max() < 0.01
    body = MODEL.chain.body_length
    assert abs(summary["displacement_per_cycle_bl"][0] - cyc.forward_bl) < 0.02  # type: ignore[index]
    assert abs(pose[-1, 1] / body - cyc.lateral_bl) < 0.02
    assert abs(summary["turn_per_cycle_rad"] - cyc.turn_rad) < 0.05  # type: ignore[operator]


def _refined() -> list[gaitlib.Gait]:
    lib = gaitlib.load_library(config_dir() / "gaits" / "optimized.yaml")
    return [g for g in lib.gaits if g.name.startswith("refined_link") and g.name.endswith("_left")]


@pytest.mark.parametrize("name", [g.name for g in _refined()])
def test_refined_gait_moves_the_simulated_robot_as_predicted(tmp_path, name):
    """`oal sim --gait refined_linkN_left --post-at N:left` (the gait's stored contact phase by
    default) moves and turns as the gait's prediction says, within 0.02 BL and 0.05 rad, and the
    post helps: the same gait on free ground moves less."""
    gait = find_gait(name)
    p = gait.prediction
    assert p is not None
    summary, _ = _simulate(tmp_path, name, f"{p['i0']}:{p['side']}", 400)
    assert summary["start_phase"] == pytest.approx(p["contact_phase"])
    forward = summary["displacement_per_cycle_bl"][0]  # type: ignore[index]
    assert abs(forward - p["forward_bl"]) < 0.02, (forward, p["forward_bl"])
    assert abs(summary["turn_per_cycle_rad"] - p["turn_rad"]) < 0.05  # type: ignore[operator]
    table = table_path(np.asarray(gait.shape.samples))  # type: ignore[union-attr]
    t0 = 2 * math.pi * p["contact_phase"]
    late = GaitPath(
        lambda t: table.position(np.asarray(t) + t0), lambda t: table.velocity(np.asarray(t) + t0)
    )
    free = reconstruct(MODEL, late, 200).displacement  # the same cycle on free ground (engine, exact)
    assert p["forward_bl"] > free[0] / MODEL.chain.body_length + 0.01
