"""The look-ahead's predictions of recorded jobs are those recorded before it was made cheaper (issue 20).

tests/data/lookahead_jobs.json holds 16 predict calls of four lab closed-loop trials with the
predictions made then (main a19eb69; provenance in the file). Replayed, the first job of two trials
(each a new predictor, as in its trial) must give the recorded predictions: bit for bit on this
machine (the step programs' rounding feeds the contact events, so a change to the arithmetic
shows as ~1e-6 BL); the bound is the issue's 1e-9 BL.
"""

from __future__ import annotations

import math
from pathlib import Path

from oal_control.lookahead import Prediction
from oal_description.robot import load_robot
from oal_sim.lookahead_jobs import load_jobs, prediction_diff, replay

JOBS = Path(__file__).resolve().parent / "data" / "lookahead_jobs.json"


def test_job_file_is_complete() -> None:
    jobs = load_jobs(JOBS)
    assert len(jobs) == 16
    assert {(j.arena, j.seed) for j in jobs} == {(a, s) for a in ("sparse_posts", "beyond_reach_posts")
                                                 for s in (1, 2)}
    assert all(len(j.candidates) == len(j.predictions) == 21 and j.candidates[0] is None for j in jobs)


def test_replay_gives_the_recorded_predictions() -> None:
    jobs = load_jobs(JOBS)
    firsts = [j for j in jobs if j.arena == "beyond_reach_posts" and j.state.t == 0.0]  # one per seed
    assert len(firsts) == 2
    for r in replay(load_robot(), firsts):
        assert r.max_diff <= 1e-9, (r.job.arena, r.job.seed, r.max_diff)
        assert r.solves > 1000  # the world stepped (and split steps at contact events)


def test_prediction_diff_flags_a_jam_change() -> None:
    p = load_jobs(JOBS)[0].predictions
    flipped = [Prediction(x.forward_bl, x.turn_rad, not x.jammed) for x in p]
    assert prediction_diff(p, p) == 0.0
    assert prediction_diff(p, flipped) == math.inf
