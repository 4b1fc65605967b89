"""The closed-loop decision and the batch closed loop (issue 20): requests, fallback, recovery, switching.

Truth comes from the simulator (its contacts, its poses and commands), not from the controller's model.
"""

from __future__ import annotations

import math
import sys

import numpy as np
import pytest

from oal_control.atlas import (
    ATLAS_FILE,
    PROVENANCE_KEYS,
    Atlas,
    AtlasError,
    load_atlas,
    parse_atlas,
)
from oal_control.controller import Controller, ControllerError, DecisionSettings
from oal_control.decision import DecisionError, GaitRequest
from oal_description.arena import Arena, load_arena
from oal_description.robot import load_robot
from oal_sim.closed_loop import ClosedLoopError, closed_loop_trial
from oal_sim.world import World

ROBOT = load_robot()
BL = ROBOT.body_length_m
R_POST = 0.03 * BL


def _atlas(favour: str = "travelling_wave", phase_index: int = 1) -> Atlas:
    """A two-gait test atlas in which ``favour`` entered at phases[phase_index] gains 0.1 BL per cycle."""
    gaits = ("head_contact_left_ellipse", "travelling_wave")
    phases, x, y = np.array([0.0, 0.5]), np.array([-0.5, 0.5]), np.array([-0.3, 0.3])
    cells = np.full((2, 2, 2, 2, 4), np.nan)
    free = np.zeros((2, 2, 4))
    free[gaits.index(favour), phase_index, 0] = 0.1
    prov = dict.fromkeys(PROVENANCE_KEYS, "test fixture")
    return Atlas(gaits, phases, x, y, cells, free, prov)


def _arena(posts: list[list[float]]) -> Arena:
    return Arena("test", "", np.array(posts, dtype=float).reshape(-1, 2), R_POST, np.zeros((0, 2, 2)),
                 (0.0, 0.0, 0.0))


# ------------------------------------------------------------------ request and settings


def test_gait_request_is_validated_with_one_clear_line():
    GaitRequest("travelling_wave", 0.0, 1, None, "ok", 0.0)
    for kw, what in [({"phase": 2 * math.pi}, "phase"), ({"direction": 0}, "direction"),
                     ({"gait": ""}, "gait"), ({"compliance": ""}, "compliance")]:
        args = {"gait": "travelling_wave", "phase": 0.0, "direction": 1, "compliance": None, "reason": "",
                "t": 0.0, **kw}
        with pytest.raises(DecisionError, match=what):
            GaitRequest(**args)


def test_bad_controller_input_is_one_clear_error():
    with pytest.raises(ControllerError, match="mode must be one of lab, proprioceptive"):
        Controller(ROBOT, DecisionSettings(), _arena([[1.0, 0.0]]), "vision", atlas=_atlas())
    with pytest.raises(ControllerError, match="needs a post map"):
        Controller(ROBOT, DecisionSettings(), None, "lab", atlas=_atlas())
    with pytest.raises(ControllerError, match="not in the atlas"):
        Controller(ROBOT, DecisionSettings(open_loop_gait="refined_link3_left"), None, "proprioceptive",
                   atlas=_atlas())
    with pytest.raises(ControllerError, match="switch_margin_bl"):
        DecisionSettings(switch_margin_bl=-1.0)


def test_missing_post_map_file_is_one_clear_error(tmp_path):
    world = World(ROBOT, _arena([[1.0, 0.0]]))
    with pytest.raises(ClosedLoopError, match="no such file"):
        closed_loop_trial(ROBOT, world, "lab", "travelling_wave", 16.0, 1, 16, 0.0,
                          post_map=tmp_path / "nope.yaml", atlas=_atlas())


# ------------------------------------------------------------------ the atlas file


def test_shipped_atlas_has_provenance_and_a_cell_reproduces_on_the_simulator():
    from oal_sim.control_atlas import AtlasGrid, _one_cycle

    atlas = load_atlas()
    for k in PROVENANCE_KEYS:
        assert atlas.provenance.get(k), k
    assert "control-atlas" in atlas.provenance["command"]
    # one cell computed again by the simulator (the atlas's own grid and model settings)
    gi, pi = atlas.gaits.index("head_contact_left_ellipse"), 0
    xi, yi = int(np.argmin(np.abs(atlas.x_bl - 0.0))), int(np.argmin(np.abs(atlas.y_bl - 0.15)))
    steps = int(atlas.provenance["model"].split(" steps per cycle")[0].split()[-1])
    grid = AtlasGrid(steps_per_cycle=steps)
    got = _one_cycle("head_contact_left_ellipse", float(atlas.phases[pi]),
                     (float(atlas.x_bl[xi]), float(atlas.y_bl[yi])), grid)
    assert np.allclose(got, atlas.cells[gi, pi, xi, yi], atol=2e-4, equal_nan=True)


def test_atlas_without_provenance_or_with_unknown_keys_is_refused(tmp_path):
    data = _atlas().to_dict()
    data["provenance"].pop("git_commit")
    with pytest.raises(AtlasError, match="provenance lacks"):
        parse_atlas(data)
    data = _atlas().to_dict()
    data["extra"] = 1
    with pytest.raises(AtlasError, match="unknown keys"):
        parse_atlas(data)
    with pytest.raises(AtlasError, match="does not exist"):
        load_atlas(tmp_path / "none.json")
    assert ATLAS_FILE.name == "atlas.json"


# ------------------------------------------------------------------ decisions on fed data


def _tick(c: Controller, t: float, cycle: int, phase: float, gait: str = "head_contact_left_ellipse") -> None:
    c.on_gait_state(t, gait, cycle, phase, True, gait_phase=phase, direction=1)


def test_mocap_dropout_falls_back_to_open_loop_and_says_so():
    world = World(ROBOT, _arena([[2.0, 0.5]]))
    c = Controller(ROBOT, DecisionSettings(open_loop_gait="head_contact_left_ellipse", decisions_per_cycle=2),
                   world.arena, "lab", atlas=_atlas())
    _tick(c, 0.0, 0, 0.0, gait="travelling_wave")
    c.on_midline(0.0, world.markers(), True)
    c.on_midline(0.1, world.markers(), False)  # the markers are gone from here on
    _tick(c, 8.0, 0, 0.5, gait="travelling_wave")
    c.on_midline(8.0, np.full((len(ROBOT.marker_s_m), 2), np.nan), False)
    req = c.decide(8.0)
    assert req is not None and req.gait == "head_contact_left_ellipse" and req.direction == 1
    assert req.reason.startswith("fallback: open loop, mocap stale")
    assert c.status()["state"].startswith("fallback: open loop, mocap stale 8.00 s")
    # the markers come back: closed loop again at the next decision point
    c.on_midline(16.0, world.markers(), True)
    _tick(c, 16.0, 1, 0.0)
    c.decide(16.0)
    assert c.status()["state"] == "closed loop"


def test_frontal_head_contact_reverses_the_wave_truth_from_the_simulator():
    # a post just in front of the straight body's head tip, touching it
    world0 = World(ROBOT, _arena([]))
    tip = world0.world_segments()[0][0]
    post = tip + np.array([0.5 * ROBOT.width_m + R_POST - 1e-4, 0.0])
    world = World(ROBOT, _arena([post.tolist()]))
    truth = world.contacts()
    assert len(truth) and int(truth.link_index[np.argmin(truth.gap)]) == 0 and truth.gap.min() < 1e-3
    c = Controller(ROBOT, DecisionSettings(decisions_per_cycle=2), world.arena, "lab", atlas=_atlas())
    _tick(c, 0.0, 0, 0.0)
    c.on_midline(0.0, world.markers(), True)
    _tick(c, 8.0, 0, 0.5)
    c.on_midline(8.0, world.markers(), True)
    req = c.decide(8.0)
    assert req is not None and req.direction == -1 and "frontal head contact" in req.reason
    assert c.status()["state"] == "closed loop, recovering"


def test_decisions_come_only_at_decision_points():
    world = World(ROBOT, _arena([[2.0, 0.5]]))
    c = Controller(ROBOT, DecisionSettings(decisions_per_cycle=2), world.arena, "lab", atlas=_atlas())
    _tick(c, 0.0, 0, 0.1)
    c.on_midline(0.0, world.markers(), True)
    assert c.decide(0.0) is None  # the first state only sets the clock
    _tick(c, 1.0, 0, 0.2)
    assert c.decide(1.0) is None  # same half cycle
    _tick(c, 6.4, 0, 0.5)
    c.on_midline(6.4, world.markers(), True)
    req = c.decide(6.4)
    assert req is not None and req.gait == "travelling_wave" and abs(req.phase_cycles - 0.5) < 1e-12
    assert c.decide(6.5) is None
    # once per cycle: the ramp-in reports cycle 0 as well; the clock's wrap at t = 0 is a decision point
    c1 = Controller(ROBOT, DecisionSettings(), world.arena, "lab", atlas=_atlas())
    c1.on_midline(-4.0, world.markers(), True)
    _tick(c1, -4.0, 0, 0.75)
    assert c1.decide(-4.0) is None
    c1.on_midline(0.0, world.markers(), True)
    _tick(c1, 0.0, 0, 0.0)
    assert c1.decide(0.0) is not None


# ------------------------------------------------------------------ the batch closed loop


def test_batch_closed_loop_switches_gait_and_stays_continuous():
    robot = ROBOT
    arena = load_arena("sparse_posts", robot, seed=3)
    world = World(robot, arena)
    spc, period = 16, 16.0
    run = closed_loop_trial(robot, world, "lab", "head_contact_left_ellipse", period, 2, spc, 0.0,
                            atlas=_atlas("travelling_wave", 1))
    assert run.decisions and run.decisions[0].gait == "travelling_wave"
    assert "switched to 'travelling_wave'" in run.switches[0]
    rec = run.record
    assert rec.command is not None
    dt = period / spc
    step = np.abs(np.diff(rec.command, axis=0)).max()
    assert step <= world.speed_limit * dt + 1e-9  # the servos' goal moves within the AX-12A speed
    # through the switch the goal moves no faster than the blend's peak joint rate (the schedule's figure)
    # or either gait's own: a continuous command, no jump
    from oal_gait.gaits.library import find_gait
    from oal_gait.gaits.schedule import Motion

    peak = float(run.switches[0].split("peak joint rate ")[1].split()[0])
    for g in ("head_contact_left_ellipse", "travelling_wave"):
        peak = max(peak, Motion.make(find_gait(g), period).peak_rate_rad_s())
    k = int(np.argmin(np.abs(rec.t - run.decisions[0].t)))
    assert np.abs(np.diff(rec.command[k:k + 6], axis=0)).max() <= peak * dt * 1.05
    s = run.summary(robot.body_length_m)
    assert s["decisions"][0]["gait"] == "travelling_wave" and len(s["displacement_per_cycle_bl"]) == 2
    assert s["fallback_steps"] == 0


# ------------------------------------------------------------------ the command line


def _oal(capsys, *args: str) -> tuple[int, str]:
    from oal_bringup.cli import main

    try:
        code = main(list(args))
    except SystemExit as exc:
        code = exc.code if isinstance(exc.code, int) else 1
        if not isinstance(exc.code, int):
            print(exc.code, file=sys.stderr)
    return code, capsys.readouterr().err


def test_sim_controller_bad_input_is_one_line(capsys, tmp_path):
    code, err = _oal(capsys, "sim", "--controller", "vision", "--arena", "sparse_posts", "--out",
                     str(tmp_path))
    assert code != 0 and "--controller must be one of lab, proprioceptive, got 'vision'" in err
    code, err = _oal(capsys, "sim", "--controller", "lab", "--arena", "sparse_posts", "--post-map",
                     str(tmp_path / "missing.yaml"), "--cycles", "1", "--out", str(tmp_path))
    assert code != 0 and "post map" in err and "no such file" in err and len(err.strip().splitlines()) == 1
    code, err = _oal(capsys, "sim", "--arena", "sparse_posts", "--out", str(tmp_path))
    assert code != 0 and "--gait is required (or --controller MODE)" in err
